format: ff3d-scene/2
name: abb_j6_offset_wall
description: >
  The reported failure of a robot ff3d had never seen: an ABB IRB 4600-style arm whose
  J6 axis is 20 mm off J4's (not OPW: the numeric IK) with a 60 deg gun paints a wall in
  three horizontal strokes 0.8 m long, the lowest 0.23 m above the floor, with a 0.30 m
  stream. With the three protected links derived before (stream, forearm, upper arm) the
  forearm's field pushes from step 425 on, the spring is switched off while it does, the
  stream tilts to 69 deg and the wrist (link_4's fork, link_5) goes into the wall; the
  wrist's and flange's own fields keep it out.
robot:
  urdf: robots/abb_irb4600_j6_offset_20mm/abb_irb4600_j6_offset_20mm.urdf
  base: {xyz: [0.0, 0.0, 0.0], rpy: [0, 0, 0]}
  tool: {xyz: [0.0, 0.0, 0.0], rpy: [0, 1.0471975511965976, 0]}   # a 60 deg gun
stream: {length_m: 0.30, spot_margin_m: 0.02}
planner: {speed_mps: 0.05, dt_s: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
obstacles:
  - name: wall
    box: {size: [0.2, 4.0, 3.0]}
    pose: {xyz: [1.42, 0.0, 1.5]}
    work_surface: true
path:
  surface: wall
  waypoints:
    - [1.32, -0.10, 0.83]
    - [1.32, 0.70, 0.83]
    - [1.32, 0.70, 0.53]
    - [1.32, -0.10, 0.53]
    - [1.32, -0.10, 0.23]
    - [1.32, 0.70, 0.23]
