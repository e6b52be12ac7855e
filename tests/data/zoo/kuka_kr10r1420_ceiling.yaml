format: ff3d-scene/2
name: kuka_kr10r1420_ceiling
description: 'The zoo: kuka_kr10r1420 paints a ceiling 1.52 m high (reach R 1.49 m).'
robot:
  urdf: kuka_kr10r1420/urdf/kuka_kr10r1420.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.298}
planner: {speed_mps: 0.0659, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [5.969541763504986, 5.969541763504986, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.62]
  work_surface: true
- name: duct
  cylinder: {radius: 0.06, length: 5.969541763504986}
  pose:
    xyz: [0.97, 0.0, 1.43]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.4477, -0.2985, 1.52]
    - [0.8208, -0.2985, 1.52]
    - [0.8208, 0.2985, 1.52]
    - [0.4477, 0.2985, 1.52]
    direction: [0, 1, 0]
    spacing_m: 0.075
    overspray_m: 0.0
