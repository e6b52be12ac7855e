format: ff3d-scene/2
name: fanuc_lrmate200id_wall
description: 'The zoo: fanuc_lrmate200id paints a wall 0.78 m in front of it (reach
  R 0.79 m).'
robot:
  urdf: fanuc_lrmate200id/urdf/fanuc_lrmate200id.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.159}
planner: {speed_mps: 0.0238, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 3.178765070680278, 3.178765070680278]
  pose:
    xyz: [0.876, 0.0, 0.33]
  work_surface: true
- name: ledge
  box:
    size: [0.309, 3.178765070680278, 0.03973456338350348]
  pose:
    xyz: [0.6215, 0.0, 0.5286728169175174]
path:
  surface: wall
  waypoints:
  - [0.776, -0.1987, 0.4492]
  - [0.776, 0.1987, 0.4492]
  - [0.776, 0.1987, 0.33]
  - [0.776, -0.1987, 0.33]
  - [0.776, -0.1987, 0.2108]
  - [0.776, 0.1987, 0.2108]
