format: ff3d-scene/2
name: girder_bay
description: >
  A steel I-girder 10 m long on two supports in a paint bay, its web 1.2 m deep between
  30 mm flanges, with five transverse stiffeners (150 mm wide, 15 mm thick) welded to the
  web's front 2 m apart. An ABB IRB 4600-60/2.05 with a 45 deg spray gun stands on the bay
  floor in front of it. One station reaches about 3 m of the girder: `ff3d place` maps
  where the base reaches what, `ff3d cover` chooses the stations (a set cover of the
  target points), plans each with the coverage planner and lays the union coat on the
  web side: the web's bays and the stiffeners' faces between the flanges (every face of
  the web mesh facing within 95 deg of +y, split into patches that face one way).
robot:
  urdf: abb_irb4600_60_205
  base: {xyz: [2.0, 1.4, 0.0], rpy: [0, 0, -1.5707963267948966]}   # one station; cover moves it
  tool: {xyz: [0.0, 0.0, 0.15], rpy: [0, 0.7853981633974483, 0]}   # a 45 deg gun
stream: {length_m: 0.30, spot_margin_m: 0.02}
planner: {speed_mps: 0.10, dt_s: 0.05, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true, coat_speed: true, coat_speed_min: 0.4, coat_speed_max: 2.0}
spray:
  model: beta
  width_m: 0.10
  beta: 2.5
  flow_lpm: 0.1086          # with the auto spacing (54 mm) at 0.1 m/s: about 100 µm dry
  solids: 0.5
  transfer_efficiency: 0.6
  target_dry_um: 100
  tolerance: 0.2
obstacles:
  - name: web
    mesh: {file: girder_bay_web.stl}
    work_surface: true
    color: [0.55, 0.60, 0.66]
  - name: top_flange
    box: {size: [10.0, 0.40, 0.03]}
    pose: {xyz: [5.0, 0.0, 1.845]}
    color: [0.50, 0.55, 0.60]
  - name: bottom_flange
    box: {size: [10.0, 0.40, 0.03]}
    pose: {xyz: [5.0, 0.0, 0.615]}
    color: [0.50, 0.55, 0.60]
  - name: support_left
    box: {size: [0.40, 0.30, 0.60]}
    pose: {xyz: [0.5, 0.0, 0.30]}
    color: [0.45, 0.42, 0.40]
  - name: support_right
    box: {size: [0.40, 0.30, 0.60]}
    pose: {xyz: [9.5, 0.0, 0.30]}
    color: [0.45, 0.42, 0.40]
path:
  surface: web
  coverage:
    faces_facing: {normal: [0, 1, 0], max_angle_deg: 95}
    direction: [0, 0, 1]    # passes run up and down (along the stiffeners)
    spacing_m: auto
stations:
  area: [[-0.5, 1.0], [10.5, 1.0], [10.5, 1.5], [-0.5, 1.5]]   # the bay floor in front
  z: 0.0
  yaw: -1.5707963267948966  # facing the girder
  grid_m: 0.25
  angle_tol_rad: 0.35
  target_spacing_m: 0.1
  move_speed_mps: 0.3
  setup_s: 600
