format: ff3d-scene/2
name: kuka_kr210l150_ceiling
description: 'The zoo: kuka_kr210l150 paints a ceiling 2.97 m high (reach R 3.31 m).'
robot:
  urdf: kuka_kr210l150/urdf/kuka_kr210l150.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.146, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [13.224238634175016, 13.224238634175016, 0.2]
  pose:
    xyz: [0.0, 0.0, 3.069]
  work_surface: true
- name: duct
  cylinder: {radius: 0.132, length: 13.224238634175016}
  pose:
    xyz: [2.149, 0.0, 2.771]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.9918, -0.6612, 2.969]
    - [1.8183, -0.6612, 2.969]
    - [1.8183, 0.6612, 2.969]
    - [0.9918, 0.6612, 2.969]
    direction: [0, 1, 0]
    spacing_m: 0.165
    overspray_m: 0.0
