format: ff3d-scene/2
name: ur3e_wall
description: 'The zoo: ur3e paints a wall 0.61 m in front of it (reach R 0.60 m).'
robot:
  urdf: ur3e/urdf/ur3e.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.12}
planner: {speed_mps: 0.0179, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 2.3918210254911747, 2.3918210254911747]
  pose:
    xyz: [0.709, 0.0, 0.15185]
  work_surface: true
- name: ledge
  box:
    size: [0.27, 2.3918210254911747, 0.029897762818639685]
  pose:
    xyz: [0.474, 0.0, 0.3013388140931984]
path:
  surface: wall
  waypoints:
  - [0.609, -0.1495, 0.2415]
  - [0.609, 0.1495, 0.2415]
  - [0.609, 0.1495, 0.1519]
  - [0.609, -0.1495, 0.1519]
  - [0.609, -0.1495, 0.0622]
  - [0.609, 0.1495, 0.0622]
