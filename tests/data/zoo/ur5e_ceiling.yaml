format: ff3d-scene/2
name: ur5e_ceiling
description: 'The zoo: ur5e paints a ceiling 0.89 m high (reach R 0.96 m).'
robot:
  urdf: ur5e/urdf/ur5e.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.193}
planner: {speed_mps: 0.0426, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [3.8554847397389187, 3.8554847397389187, 0.2]
  pose:
    xyz: [0.0, 0.0, 0.989]
  work_surface: true
- name: duct
  cylinder: {radius: 0.039, length: 3.8554847397389187}
  pose:
    xyz: [0.627, 0.0, 0.831]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.2892, -0.1928, 0.889]
    - [0.5301, -0.1928, 0.889]
    - [0.5301, 0.1928, 0.889]
    - [0.2892, 0.1928, 0.889]
    direction: [0, 1, 0]
    spacing_m: 0.048
    overspray_m: 0.0
