format: ff3d-scene/2
name: abb_irb2400_wall
description: 'The zoo: abb_irb2400 paints a wall 1.45 m in front of it (reach R 1.61
  m).'
robot:
  urdf: abb_irb2400/urdf/abb_irb2400.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0484, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 6.456205933181095, 6.456205933181095]
  pose:
    xyz: [1.5490000000000002, 0.0, 0.615]
  work_surface: true
- name: ledge
  box:
    size: [0.45, 6.456205933181095, 0.08070257416476369]
  pose:
    xyz: [1.224, 0.0, 1.0185128708238185]
path:
  surface: wall
  waypoints:
  - [1.449, -0.4035, 0.8571]
  - [1.449, 0.4035, 0.8571]
  - [1.449, 0.4035, 0.615]
  - [1.449, -0.4035, 0.615]
  - [1.449, -0.4035, 0.3729]
  - [1.449, 0.4035, 0.3729]
