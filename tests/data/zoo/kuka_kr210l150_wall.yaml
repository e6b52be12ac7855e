format: ff3d-scene/2
name: kuka_kr210l150_wall
description: 'The zoo: kuka_kr210l150 paints a wall 2.55 m in front of it (reach R
  3.31 m).'
robot:
  urdf: kuka_kr210l150/urdf/kuka_kr210l150.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0992, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 13.224238634175016, 13.224238634175016]
  pose:
    xyz: [2.649, 0.0, 0.75019]
  work_surface: true
- name: ledge
  box:
    size: [0.45, 13.224238634175016, 0.1653029829271877]
  pose:
    xyz: [2.324, 0.0, 1.5767049146359384]
path:
  surface: wall
  waypoints:
  - [2.549, -0.8265, 1.2461]
  - [2.549, 0.8265, 1.2461]
  - [2.549, 0.8265, 0.7502]
  - [2.549, -0.8265, 0.7502]
  - [2.549, -0.8265, 0.2543]
  - [2.549, 0.8265, 0.2543]
