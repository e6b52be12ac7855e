format: ff3d-scene/2
name: joint_limit_behind
description: >
  A strip of ceiling behind the robot (case 1's lift and ceiling), next to the arm's
  back, beside a short duct: there J1 would have to turn past its 170 deg limit, and in
  the paper's method the plan stops at that step ("beyond the limit of joint_1"). The
  joint-limit field (planner.joint_limit_gain > 0) turns the stream, the only freedom
  there is, so that the wrist stays off the limit, and the plan completes; `ff3d plan
  joint_limit_behind --compare-modes` shows both. With the fields off the stream also
  runs through the duct.
robot:
  urdf: denso_vs6556
  base: {xyz: [0.0, -0.10, 1.95], rpy: [0, 0, 0]}   # on the lift platform (case 1)
  tool: {xyz: [0, 0, 0], rpy: [0, 0, 0]}
  home: [0.0, 0.0, 1.5708, 0.0, -1.5708, 0.0]
stream: {length_m: 0.30, spot_margin_m: 0.02}
planner:
  speed_mps: 0.03
  dt_s: 0.1
  km: 2.0
  ksp: 2.0
  moment_mode: switch
  fields: true
  joint_limit_gain: 20.0         # the joint-limit field's torque at a limit
  joint_limit_margin_rad: 0.2    # it acts within 0.2 rad (11.5 deg) of a limit
obstacles:
  - name: ceiling
    box: {size: [3.0, 3.0, 0.2]}
    pose: {xyz: [0.3, 0.0, 3.1]}
    work_surface: true
    color: [0.85, 0.85, 0.80]
  - name: duct
    cylinder: {radius: 0.06, length: 0.40, sections: 96}   # along x, 40 mm under the ceiling
    pose: {xyz: [-0.25, 0.21, 2.90], rpy: [0, 1.5707963267948966, 0]}
    color: [0.70, 0.72, 0.76]
path:
  surface: ceiling
  waypoints:
    - [0.20, 0.15, 3.0]
    - [-0.42, 0.15, 3.0]
    - [-0.42, -0.05, 3.0]
    - [-0.32, -0.05, 3.0]
    - [-0.32, 0.15, 3.0]
