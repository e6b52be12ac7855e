format: ff3d-scene/2
name: case1_ceiling
description: >
  Paper case 1 (section 4.1): the robot, lifted under a ceiling, paints it along a
  serpentine with the stream normal to the ceiling. A flank (beam) runs along the wall
  at the wall-ceiling corner next to the passes' ends, and a ventilator duct hangs from
  the ceiling beside the flank, across the far end of the painted area. With the force
  fields off, the wrist runs into the flank and the stream through the duct.
robot:
  urdf: denso_vs6556
  base: {xyz: [0.0, -0.10, 1.95], rpy: [0, 0, 0]}   # on the lift platform
  tool: {xyz: [0, 0, 0], rpy: [0, 0, 0]}         # gun folded into the stream (as the paper)
  home: [0.0, 0.0, 1.5708, 0.0, -1.5708, 0.0]
stream: {length_m: 0.30, spot_margin_m: 0.02}        # case 1 stream length not given: 300 mm
planner: {speed_mps: 0.03, dt_s: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
obstacles:
  - name: ceiling
    box: {size: [3.0, 3.0, 0.2]}
    pose: {xyz: [0.3, 0.0, 3.1]}
    work_surface: true
    color: [0.85, 0.85, 0.80]
  - name: wall
    box: {size: [3.0, 0.2, 1.8]}
    pose: {xyz: [0.3, -0.72, 2.1]}
    color: [0.80, 0.78, 0.72]
  - name: flank
    box: {size: [3.0, 0.15, 0.36]}
    pose: {xyz: [0.3, -0.545, 2.82]}
    color: [0.55, 0.45, 0.35]
  - name: ventilator
    cylinder: {radius: 0.10, length: 1.97, sections: 96}
    pose: {xyz: [0.52, 0.515, 2.85], rpy: [1.5707963267948966, 0, 0]}
    color: [0.70, 0.72, 0.76]
path:
  surface: ceiling
  waypoints:
    - [0.08, 0.20, 3.0]
    - [0.08, -0.46, 3.0]
    - [0.17, -0.46, 3.0]
    - [0.17, 0.20, 3.0]
    - [0.26, 0.20, 3.0]
    - [0.26, -0.46, 3.0]
    - [0.35, -0.46, 3.0]
    - [0.35, 0.20, 3.0]
    - [0.44, 0.10, 3.0]
    - [0.44, -0.30, 3.0]
