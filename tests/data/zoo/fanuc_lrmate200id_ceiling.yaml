format: ff3d-scene/2
name: fanuc_lrmate200id_ceiling
description: 'The zoo: fanuc_lrmate200id paints a ceiling 0.95 m high (reach R 0.79
  m).'
robot:
  urdf: fanuc_lrmate200id/urdf/fanuc_lrmate200id.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.159}
planner: {speed_mps: 0.0351, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [3.178765070680278, 3.178765070680278, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.047]
  work_surface: true
- name: duct
  cylinder: {radius: 0.032, length: 3.178765070680278}
  pose:
    xyz: [0.517, 0.0, 0.899]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.2384, -0.1589, 0.947]
    - [0.4371, -0.1589, 0.947]
    - [0.4371, 0.1589, 0.947]
    - [0.2384, 0.1589, 0.947]
    direction: [0, 1, 0]
    spacing_m: 0.04
    overspray_m: 0.0
