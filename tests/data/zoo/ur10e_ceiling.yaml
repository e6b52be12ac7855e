format: ff3d-scene/2
name: ur10e_ceiling
description: 'The zoo: ur10e paints a ceiling 1.16 m high (reach R 1.36 m).'
robot:
  urdf: ur10e/urdf/ur10e.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.272}
planner: {speed_mps: 0.06, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [5.430104879392822, 5.430104879392822, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.264]
  work_surface: true
- name: duct
  cylinder: {radius: 0.054, length: 5.430104879392822}
  pose:
    xyz: [0.882, 0.0, 1.083]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.4073, -0.2715, 1.164]
    - [0.7466, -0.2715, 1.164]
    - [0.7466, 0.2715, 1.164]
    - [0.4073, 0.2715, 1.164]
    direction: [0, 1, 0]
    spacing_m: 0.068
    overspray_m: 0.0
