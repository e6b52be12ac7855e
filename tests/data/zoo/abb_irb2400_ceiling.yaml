format: ff3d-scene/2
name: abb_irb2400_ceiling
description: 'The zoo: abb_irb2400 paints a ceiling 1.74 m high (reach R 1.61 m).'
robot:
  urdf: abb_irb2400/urdf/abb_irb2400.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0713, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [6.456205933181095, 6.456205933181095, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.8410000000000002]
  work_surface: true
- name: duct
  cylinder: {radius: 0.065, length: 6.456205933181095}
  pose:
    xyz: [1.049, 0.0, 1.644]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.4842, -0.3228, 1.741]
    - [0.8877, -0.3228, 1.741]
    - [0.8877, 0.3228, 1.741]
    - [0.4842, 0.3228, 1.741]
    direction: [0, 1, 0]
    spacing_m: 0.081
    overspray_m: 0.0
