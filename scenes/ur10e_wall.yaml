format: ff3d-scene/2
name: ur10e_wall
description: >
  A non-OPW arm (Universal Robots UR10e: parallel shoulder, elbow and wrist-1 axes and an
  offset wrist; numeric IK warm-started from the previous step) paints a wall in vertical
  strokes up under a ledge 0.4 m deep, with a 45 deg gun. Protected links and home are
  derived (the forearm from the elbow's axis to past the wrist). With the force fields
  off, the forearm, the wrist and the gun run into the ledge.
robot:
  urdf: ur10e
  base: {xyz: [0.0, 0.0, 0.0], rpy: [0, 0, 0]}
  tool: {xyz: [0.0, 0.0, 0.08], rpy: [0, 0.7853981633974483, 0]}   # a 45 deg gun
stream: {length_m: 0.30, spot_margin_m: 0.02}
planner: {speed_mps: 0.04, dt_s: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
obstacles:
  - name: wall
    box: {size: [0.1, 2.5, 2.0]}
    pose: {xyz: [1.05, 0.0, 1.0]}
    work_surface: true
    color: [0.85, 0.83, 0.78]
  - name: ledge
    box: {size: [0.4, 2.5, 0.08]}
    pose: {xyz: [0.8, 0.0, 1.04]}
    color: [0.55, 0.45, 0.35]
path:
  surface: wall
  waypoints:
    - [1.0, -0.3, 0.6]
    - [1.0, -0.3, 0.985]
    - [1.0, -0.15, 0.985]
    - [1.0, -0.15, 0.6]
    - [1.0, 0.0, 0.6]
    - [1.0, 0.0, 0.985]
    - [1.0, 0.15, 0.985]
    - [1.0, 0.15, 0.6]
