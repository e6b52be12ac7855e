format: ff3d-scene/2
name: fanuc_r1000ia80f_wall
description: 'The zoo: fanuc_r1000ia80f paints a wall 1.96 m in front of it (reach
  R 2.40 m).'
robot:
  urdf: fanuc_r1000ia80f/urdf/fanuc_r1000ia80f.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0719, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 9.586543971853292, 9.586543971853292]
  pose:
    xyz: [2.058, 0.0, 0.45]
  work_surface: true
- name: ledge
  box:
    size: [0.45, 9.586543971853292, 0.11983179964816615]
  pose:
    xyz: [1.7329999999999999, 0.0, 1.0491589982408307]
path:
  surface: wall
  waypoints:
  - [1.958, -0.5992, 0.8095]
  - [1.958, 0.5992, 0.8095]
  - [1.958, 0.5992, 0.45]
  - [1.958, -0.5992, 0.45]
  - [1.958, -0.5992, 0.0905]
  - [1.958, 0.5992, 0.0905]
