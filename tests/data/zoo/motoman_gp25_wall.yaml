format: ff3d-scene/2
name: motoman_gp25_wall
description: 'The zoo: motoman_gp25 paints a wall 1.59 m in front of it (reach R 1.83
  m).'
robot:
  urdf: motoman_gp25/urdf/motoman_gp25.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0548, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 7.303613247044559, 7.303613247044559]
  pose:
    xyz: [1.687, 0.0, 0.505]
  work_surface: true
- name: ledge
  box:
    size: [0.45, 7.303613247044559, 0.091295165588057]
  pose:
    xyz: [1.3619999999999999, 0.0, 0.961475827940285]
path:
  surface: wall
  waypoints:
  - [1.587, -0.4565, 0.7789]
  - [1.587, 0.4565, 0.7789]
  - [1.587, 0.4565, 0.505]
  - [1.587, -0.4565, 0.505]
  - [1.587, -0.4565, 0.2311]
  - [1.587, 0.4565, 0.2311]
