format: ff3d-scene/2
name: fanuc_m10ia_wall
description: 'The zoo: fanuc_m10ia paints a wall 1.39 m in front of it (reach R 1.52
  m).'
robot:
  urdf: fanuc_m10ia/urdf/fanuc_m10ia.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0456, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 6.073708749306877, 6.073708749306877]
  pose:
    xyz: [1.487, 0.0, 0.45]
  work_surface: true
- name: ledge
  box:
    size: [0.45, 6.073708749306877, 0.07592135936633597]
  pose:
    xyz: [1.162, 0.0, 0.8296067968316798]
path:
  surface: wall
  waypoints:
  - [1.387, -0.3796, 0.6778]
  - [1.387, 0.3796, 0.6778]
  - [1.387, 0.3796, 0.45]
  - [1.387, -0.3796, 0.45]
  - [1.387, -0.3796, 0.2222]
  - [1.387, 0.3796, 0.2222]
