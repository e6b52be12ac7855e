format: ff3d-scene/2
name: case3_variable_stream
description: >
  Paper case 3 (the hanging ventilator under the ceiling) with a variable stream: the
  spray's standoff may be anywhere in 300-400 mm (length_m: [min, max], nominal 350 mm,
  as the paper's). The fields push the length as well as turn the stream, a spring pulls
  it back to nominal: on the upper stroke the stream shortens by up to 30 mm, the wrist
  rises less towards the ceiling and the smallest clearance grows (compare
  case3_ventilator).
robot:
  urdf: denso_vs6556
  base: {xyz: [-0.42, 0.0, 2.065], rpy: [0, 0, 0]}   # on the lift platform
  tool: {xyz: [0, 0, 0], rpy: [0, 0, 0]}
  home: [0.0, 0.3, 1.3, 0.0, -0.1, 0.0]
stream: {length_m: [0.30, 0.40], spot_margin_m: 0.02, length_ksp: 2.0}   # nominal 350 mm
planner: {speed_mps: 0.03, dt_s: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
obstacles:
  - name: ventilator
    cylinder: {radius: 0.20, length: 2.0, sections: 128}
    pose: {xyz: [0.6, 0.0, 2.5], rpy: [1.5707963267948966, 0, 0]}   # axis along y
    work_surface: true
    color: [0.72, 0.74, 0.78]
  - name: ceiling
    box: {size: [2.4, 3.0, 0.2]}
    pose: {xyz: [0.4, 0.0, 2.9]}
    color: [0.80, 0.80, 0.76]
  - name: hanger_left
    box: {size: [0.03, 0.03, 0.1]}
    pose: {xyz: [0.6, -0.6, 2.75]}
    color: [0.45, 0.45, 0.48]
  - name: hanger_right
    box: {size: [0.03, 0.03, 0.1]}
    pose: {xyz: [0.6, 0.6, 2.75]}
    color: [0.45, 0.45, 0.48]
path:
  surface: ventilator
  follow_surface: true      # strokes and arcs on the duct's surface
  spacing_m: 0.005
  waypoints:
    - [0.418738, -0.2, 2.415476]
    - [0.418738, 0.2, 2.415476]
    - [0.404741, 0.2, 2.456712]
    - [0.404741, -0.2, 2.456712]
    - [0.4, -0.2, 2.5]
    - [0.4, 0.2, 2.5]
    - [0.404741, 0.2, 2.543288]
    - [0.404741, -0.2, 2.543288]
    - [0.418738, -0.2, 2.584524]
    - [0.418738, 0.2, 2.584524]
