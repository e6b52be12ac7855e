format: ff3d-scene/2
name: staubli_rx160_wall
description: 'The zoo: staubli_rx160 paints a wall 1.51 m in front of it (reach R
  1.70 m).'
robot:
  urdf: staubli_rx160/urdf/staubli_rx160.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0511, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 6.815220249269225, 6.815220249269225]
  pose:
    xyz: [1.607, 0.0, 0.55]
  work_surface: true
- name: ledge
  box:
    size: [0.45, 6.815220249269225, 0.08519025311586531]
  pose:
    xyz: [1.2819999999999998, 0.0, 0.9759512655793265]
path:
  surface: wall
  waypoints:
  - [1.507, -0.426, 0.8056]
  - [1.507, 0.426, 0.8056]
  - [1.507, 0.426, 0.55]
  - [1.507, -0.426, 0.55]
  - [1.507, -0.426, 0.2944]
  - [1.507, 0.426, 0.2944]
