format: ff3d-scene/2
name: motoman_mh12_wall
description: 'The zoo: motoman_mh12 paints a wall 1.40 m in front of it (reach R 1.53
  m).'
robot:
  urdf: motoman_mh12/urdf/motoman_mh12.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.046, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 6.137570802381428, 6.137570802381428]
  pose:
    xyz: [1.497, 0.0, 0.45]
  work_surface: true
- name: ledge
  box:
    size: [0.45, 6.137570802381428, 0.07671963502976786]
  pose:
    xyz: [1.172, 0.0, 0.8335981751488393]
path:
  surface: wall
  waypoints:
  - [1.397, -0.3836, 0.6802]
  - [1.397, 0.3836, 0.6802]
  - [1.397, 0.3836, 0.45]
  - [1.397, -0.3836, 0.45]
  - [1.397, -0.3836, 0.2198]
  - [1.397, 0.3836, 0.2198]
