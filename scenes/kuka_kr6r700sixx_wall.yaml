format: ff3d-scene/2
name: kuka_kr6r700sixx_wall
description: >
  A small OPW arm with negative axes and a zero offset (KUKA KR 6 R700 sixx in
  ROS-Industrial's frame layout: A1, A4, A6 turn the other way, A2 is offset by -90 deg;
  analytic IK with the fitted signs and offsets) paints a wall in vertical strokes up
  under a shelf 0.3 m deep, with a 45 deg gun. Protected links and home are derived.
  With the force fields off, the wrist and the gun run into the shelf.
robot:
  urdf: kuka_kr6r700sixx
  base: {xyz: [0.0, 0.0, 0.0], rpy: [0, 0, 0]}
  tool: {xyz: [0.0, 0.0, 0.06], rpy: [0, 0.7853981633974483, 0]}   # a 45 deg gun
stream: {length_m: 0.20, spot_margin_m: 0.02}
planner: {speed_mps: 0.03, dt_s: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
obstacles:
  - name: wall
    box: {size: [0.1, 2.0, 1.5]}
    pose: {xyz: [0.75, 0.0, 0.75]}
    work_surface: true
    color: [0.85, 0.83, 0.78]
  - name: shelf
    box: {size: [0.3, 2.0, 0.06]}
    pose: {xyz: [0.55, 0.0, 0.78]}
    color: [0.55, 0.45, 0.35]
path:
  surface: wall
  waypoints:
    - [0.7, -0.2, 0.45]
    - [0.7, -0.2, 0.735]
    - [0.7, -0.1, 0.735]
    - [0.7, -0.1, 0.45]
    - [0.7, 0.0, 0.45]
    - [0.7, 0.0, 0.735]
    - [0.7, 0.1, 0.735]
    - [0.7, 0.1, 0.45]
