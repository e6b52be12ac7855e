format: ff3d-scene/2
name: case2_wall
description: >
  Paper case 2 (section 4.2): a vertical wall under the ceiling is painted with the
  stream horizontal (400 mm), in vertical strokes that run up into the wall-ceiling
  corner. Near the corner the ceiling pushes the wrist and the stream down while the
  spot stays on the wall. With the force fields off, the wrist runs into the ceiling.
robot:
  urdf: denso_vs6556
  base: {xyz: [0.095, 0.0, 2.215], rpy: [0, 0, 0]}   # on the lift platform
  tool: {xyz: [0, 0, 0], rpy: [0, 0, 0]}
  home: [0.0, 0.3, 1.3, 0.0, -0.1, 0.0]
stream: {length_m: 0.40, spot_margin_m: 0.02}           # paper: 400 mm
planner: {speed_mps: 0.03, dt_s: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
obstacles:
  - name: wall
    box: {size: [0.2, 3.0, 2.0]}
    pose: {xyz: [1.1, 0.0, 2.0]}
    work_surface: true
    color: [0.85, 0.83, 0.78]
  - name: ceiling
    box: {size: [2.4, 3.0, 0.2]}
    pose: {xyz: [0.0, 0.0, 3.1]}
    color: [0.80, 0.80, 0.76]
path:
  surface: wall
  waypoints:
    - [1.0, -0.20, 2.70]
    - [1.0, -0.20, 2.97]
    - [1.0, -0.10, 2.97]
    - [1.0, -0.10, 2.45]
    - [1.0, 0.00, 2.45]
    - [1.0, 0.00, 2.97]
    - [1.0, 0.10, 2.97]
    - [1.0, 0.10, 2.45]
    - [1.0, 0.20, 2.45]
    - [1.0, 0.20, 2.97]
