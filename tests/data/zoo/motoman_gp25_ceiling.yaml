format: ff3d-scene/2
name: motoman_gp25_ceiling
description: 'The zoo: motoman_gp25 paints a ceiling 1.73 m high (reach R 1.83 m).'
robot:
  urdf: motoman_gp25/urdf/motoman_gp25.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0806, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [7.303613247044559, 7.303613247044559, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.8270000000000002]
  work_surface: true
- name: duct
  cylinder: {radius: 0.073, length: 7.303613247044559}
  pose:
    xyz: [1.187, 0.0, 1.617]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.5478, -0.3652, 1.727]
    - [1.0042, -0.3652, 1.727]
    - [1.0042, 0.3652, 1.727]
    - [0.5478, 0.3652, 1.727]
    direction: [0, 1, 0]
    spacing_m: 0.091
    overspray_m: 0.0
