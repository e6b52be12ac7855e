format: ff3d-scene/2
name: case2_corner
description: >
  The corner of paper case 2 (section 4.2, Fig. 6, point 2): the same wall under the
  same ceiling, the lift 85 mm higher, vertical strokes that run up to 5 mm under the
  ceiling and along the corner before coming down. There the ceiling pushes the wrist
  (the forearm's field) and the stream (its own field) down, and in the paper's mode
  (eq. 14 switching) the spring pulls the stream back up towards the wall's normal each
  time the push lets go: the stream's orientation and the nozzle's speed fluctuate, as
  the paper reports. `ff3d plan case2_corner --compare-modes` sets this paper mode
  beside the damped mode (planner.moment_mode: damped), which removes the oscillation.
robot:
  urdf: denso_vs6556
  base: {xyz: [0.095, 0.0, 2.30], rpy: [0, 0, 0]}   # on the lift platform, 85 mm above case 2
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
    - [1.0, -0.20, 2.600]
    - [1.0, -0.20, 2.995]
    - [1.0, -0.10, 2.995]
    - [1.0, -0.10, 2.600]
    - [1.0, 0.00, 2.600]
    - [1.0, 0.00, 2.995]
    - [1.0, 0.10, 2.995]
    - [1.0, 0.10, 2.600]
