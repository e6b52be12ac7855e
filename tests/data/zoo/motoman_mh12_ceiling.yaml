format: ff3d-scene/2
name: motoman_mh12_ceiling
description: 'The zoo: motoman_mh12 paints a ceiling 1.54 m high (reach R 1.53 m).'
robot:
  urdf: motoman_mh12/urdf/motoman_mh12.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0678, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [6.137570802381428, 6.137570802381428, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.6400000000000001]
  work_surface: true
- name: duct
  cylinder: {radius: 0.061, length: 6.137570802381428}
  pose:
    xyz: [0.997, 0.0, 1.448]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.4603, -0.3069, 1.54]
    - [0.8439, -0.3069, 1.54]
    - [0.8439, 0.3069, 1.54]
    - [0.4603, 0.3069, 1.54]
    direction: [0, 1, 0]
    spacing_m: 0.077
    overspray_m: 0.0
