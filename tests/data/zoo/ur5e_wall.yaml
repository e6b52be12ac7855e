format: ff3d-scene/2
name: ur5e_wall
description: 'The zoo: ur5e paints a wall 0.92 m in front of it (reach R 0.96 m).'
robot:
  urdf: ur5e/urdf/ur5e.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.193}
planner: {speed_mps: 0.0289, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 3.8554847397389187, 3.8554847397389187]
  pose:
    xyz: [1.02, 0.0, 0.1625]
  work_surface: true
- name: ledge
  box:
    size: [0.343, 3.8554847397389187, 0.04819355924673649]
  pose:
    xyz: [0.7485, 0.0, 0.40346779623368245]
path:
  surface: wall
  waypoints:
  - [0.92, -0.241, 0.3071]
  - [0.92, 0.241, 0.3071]
  - [0.92, 0.241, 0.1625]
  - [0.92, -0.241, 0.1625]
  - [0.92, -0.241, 0.0179]
  - [0.92, 0.241, 0.0179]
