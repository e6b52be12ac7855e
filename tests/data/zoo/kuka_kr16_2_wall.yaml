format: ff3d-scene/2
name: kuka_kr16_2_wall
description: 'The zoo: kuka_kr16_2 paints a wall 1.55 m in front of it (reach R 1.76
  m).'
robot:
  urdf: kuka_kr16_2/urdf/kuka_kr16_2.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0529, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 7.057763655101759, 7.057763655101759]
  pose:
    xyz: [1.647, 0.0, 0.675]
  work_surface: true
- name: ledge
  box:
    size: [0.45, 7.057763655101759, 0.088222045688772]
  pose:
    xyz: [1.3219999999999998, 0.0, 1.11611022844386]
path:
  surface: wall
  waypoints:
  - [1.547, -0.4411, 0.9397]
  - [1.547, 0.4411, 0.9397]
  - [1.547, 0.4411, 0.675]
  - [1.547, -0.4411, 0.675]
  - [1.547, -0.4411, 0.4103]
  - [1.547, 0.4411, 0.4103]
