format: ff3d-scene/2
name: fanuc_r1000ia80f_ceiling
description: 'The zoo: fanuc_r1000ia80f paints a ceiling 1.93 m high (reach R 2.40
  m).'
robot:
  urdf: fanuc_r1000ia80f/urdf/fanuc_r1000ia80f.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.1059, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [9.586543971853292, 9.586543971853292, 0.2]
  pose:
    xyz: [0.0, 0.0, 2.028]
  work_surface: true
- name: duct
  cylinder: {radius: 0.096, length: 9.586543971853292}
  pose:
    xyz: [1.558, 0.0, 1.784]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.719, -0.4793, 1.928]
    - [1.3181, -0.4793, 1.928]
    - [1.3181, 0.4793, 1.928]
    - [0.719, 0.4793, 1.928]
    direction: [0, 1, 0]
    spacing_m: 0.12
    overspray_m: 0.0
