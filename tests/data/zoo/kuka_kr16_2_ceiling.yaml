format: ff3d-scene/2
name: kuka_kr16_2_ceiling
description: 'The zoo: kuka_kr16_2 paints a ceiling 1.87 m high (reach R 1.76 m).'
robot:
  urdf: kuka_kr16_2/urdf/kuka_kr16_2.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0779, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [7.057763655101759, 7.057763655101759, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.969]
  work_surface: true
- name: duct
  cylinder: {radius: 0.071, length: 7.057763655101759}
  pose:
    xyz: [1.147, 0.0, 1.763]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.5293, -0.3529, 1.869]
    - [0.9704, -0.3529, 1.869]
    - [0.9704, 0.3529, 1.869]
    - [0.5293, 0.3529, 1.869]
    direction: [0, 1, 0]
    spacing_m: 0.088
    overspray_m: 0.0
