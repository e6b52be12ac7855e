format: ff3d-scene/2
name: ur3e_ceiling
description: 'The zoo: ur3e paints a ceiling 0.64 m high (reach R 0.60 m).'
robot:
  urdf: ur3e/urdf/ur3e.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.12}
planner: {speed_mps: 0.0264, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [2.3918210254911747, 2.3918210254911747, 0.2]
  pose:
    xyz: [0.0, 0.0, 0.741]
  work_surface: true
- name: duct
  cylinder: {radius: 0.024, length: 2.3918210254911747}
  pose:
    xyz: [0.389, 0.0, 0.605]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.1794, -0.1196, 0.641]
    - [0.3289, -0.1196, 0.641]
    - [0.3289, 0.1196, 0.641]
    - [0.1794, 0.1196, 0.641]
    direction: [0, 1, 0]
    spacing_m: 0.03
    overspray_m: 0.0
