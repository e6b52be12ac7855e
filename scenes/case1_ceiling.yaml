format: ff3d-scene/1
name: case1_ceiling
description: >
  Paper case 1 (section 4.1): the robot on a lift platform paints a ceiling; a flank
  (beam) on the wall and a hanging ventilator duct beside the path.
robot:
  urdf: denso_vs6556
  base: {xyz: [0.0, 0.0, 2.0], rpy: [0, 0, 0]}
  home: [0.0, 0.0, 1.5708, 0.0, -1.5708, 0.0]
stream: {length: 0.3, spot_margin: 0.02}
planner: {speed: 0.03, dt: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
obstacles:
  - name: ceiling
    box: {size: [3.0, 3.0, 0.2]}
    pose: {xyz: [0.3, 0.0, 3.07], rpy: [0, 0, 0]}
    work_surface: true
  - name: wall
    box: {size: [3.0, 0.2, 1.6]}
    pose: {xyz: [0.3, 0.85, 2.17], rpy: [0, 0, 0]}
  - name: flank
    box: {size: [3.0, 0.25, 0.3]}
    pose: {xyz: [0.3, 0.625, 2.82], rpy: [0, 0, 0]}
  - name: ventilator
    cylinder: {radius: 0.12, length: 3.0}
    pose: {xyz: [0.3, -0.45, 2.80], rpy: [0, 1.5708, 0]}
path:
  surface: ceiling
  waypoints:
    - [0.25, -0.35, 2.97]
    - [0.25, 0.35, 2.97]
    - [0.45, 0.35, 2.97]
    - [0.45, -0.35, 2.97]
