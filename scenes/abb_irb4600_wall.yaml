format: ff3d-scene/2
name: abb_irb4600_wall
description: >
  A big painting-class OPW arm (ABB IRB 4600-60/2.05, zero pose with the forearm
  horizontal; analytic IK with OPW's zero offset on J3) paints a wall in vertical strokes
  that run up under a ledge sticking 0.5 m out of the wall. The spray gun points 45 deg
  off the flange axis (150 mm out), which keeps the wrist away from its singularity.
  No protected links and no home are given: the forearm's and upper arm's fields are
  derived from the URDF, the start is the IK solution at the first waypoint with the
  most margin to the joint limits. With the force fields off, the wrist runs into the
  ledge at the top of every stroke.
robot:
  urdf: abb_irb4600_60_205
  base: {xyz: [0.0, 0.0, 0.0], rpy: [0, 0, 0]}
  tool: {xyz: [0.0, 0.0, 0.15], rpy: [0, 0.7853981633974483, 0]}   # a 45 deg gun
stream: {length_m: 0.40, spot_margin_m: 0.02}
planner: {speed_mps: 0.05, dt_s: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
obstacles:
  - name: wall
    box: {size: [0.2, 4.0, 3.0]}
    pose: {xyz: [1.7, 0.0, 1.5]}
    work_surface: true
    color: [0.85, 0.83, 0.78]
  - name: ledge
    box: {size: [0.5, 4.0, 0.15]}
    pose: {xyz: [1.35, 0.0, 1.975]}
    color: [0.55, 0.45, 0.35]
path:
  surface: wall
  waypoints:
    - [1.6, -0.4, 1.2]
    - [1.6, -0.4, 1.87]
    - [1.6, -0.2, 1.87]
    - [1.6, -0.2, 1.2]
    - [1.6, 0.0, 1.2]
    - [1.6, 0.0, 1.87]
    - [1.6, 0.2, 1.87]
    - [1.6, 0.2, 1.2]
