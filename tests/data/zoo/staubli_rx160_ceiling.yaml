format: ff3d-scene/2
name: staubli_rx160_ceiling
description: 'The zoo: staubli_rx160 paints a ceiling 1.72 m high (reach R 1.70 m).'
robot:
  urdf: staubli_rx160/urdf/staubli_rx160.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0753, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [6.815220249269225, 6.815220249269225, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.8170000000000002]
  work_surface: true
- name: duct
  cylinder: {radius: 0.068, length: 6.815220249269225}
  pose:
    xyz: [1.107, 0.0, 1.615]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.5111, -0.3408, 1.717]
    - [0.9371, -0.3408, 1.717]
    - [0.9371, 0.3408, 1.717]
    - [0.5111, 0.3408, 1.717]
    direction: [0, 1, 0]
    spacing_m: 0.085
    overspray_m: 0.0
