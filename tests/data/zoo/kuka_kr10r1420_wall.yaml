format: ff3d-scene/2
name: kuka_kr10r1420_wall
description: 'The zoo: kuka_kr10r1420 paints a wall 1.37 m in front of it (reach R
  1.49 m).'
robot:
  urdf: kuka_kr10r1420/urdf/kuka_kr10r1420.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.298}
planner: {speed_mps: 0.0448, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 5.969541763504986, 5.969541763504986]
  pose:
    xyz: [1.4680000000000002, 0.0, 0.45]
  work_surface: true
- name: ledge
  box:
    size: [0.448, 5.969541763504986, 0.07461927204381233]
  pose:
    xyz: [1.1440000000000001, 0.0, 0.8230963602190616]
path:
  surface: wall
  waypoints:
  - [1.368, -0.3731, 0.6739]
  - [1.368, 0.3731, 0.6739]
  - [1.368, 0.3731, 0.45]
  - [1.368, -0.3731, 0.45]
  - [1.368, -0.3731, 0.2261]
  - [1.368, 0.3731, 0.2261]
