format: ff3d-scene/2
name: fanuc_m10ia_ceiling
description: 'The zoo: fanuc_m10ia paints a ceiling 1.53 m high (reach R 1.52 m).'
robot:
  urdf: fanuc_m10ia/urdf/fanuc_m10ia.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.3}
planner: {speed_mps: 0.0671, dt_s: 0.1}
obstacles:
- name: ceiling
  box:
    size: [6.073708749306877, 6.073708749306877, 0.2]
  pose:
    xyz: [0.0, 0.0, 1.633]
  work_surface: true
- name: duct
  cylinder: {radius: 0.061, length: 6.073708749306877}
  pose:
    xyz: [0.987, 0.0, 1.442]
    rpy: [1.5707963267948966, 0, 0]
path:
  surface: ceiling
  coverage:
    region:
    - [0.4555, -0.3037, 1.533]
    - [0.8351, -0.3037, 1.533]
    - [0.8351, 0.3037, 1.533]
    - [0.4555, 0.3037, 1.533]
    direction: [0, 1, 0]
    spacing_m: 0.076
    overspray_m: 0.0
