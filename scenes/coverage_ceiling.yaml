format: ff3d-scene/2
name: coverage_ceiling
description: >
  Paper case 1's ceiling, coated instead of traced: the region of the ceiling between
  the flank (along the wall, its face at y = -0.47 m) and the ventilator duct (its side
  at x = 0.42 m, 50 mm below the ceiling) is painted by a raster of passes along y,
  spaced by the spray model (auto), reaching 30 mm past the region, with the spray off
  in the turn-arounds. Near the duct and the flank the force fields tilt the stream,
  and the coat shows what that costs; with the fields off the wrist runs into the flank,
  the stream through the duct, and the last passes are out of reach.
robot:
  urdf: denso_vs6556
  base: {xyz: [0.0, -0.10, 1.95], rpy: [0, 0, 0]}   # on the lift platform
  tool: {xyz: [0, 0, 0], rpy: [0, 0, 0]}         # gun folded into the stream (as the paper)
  home: [0.0, 0.0, 1.5708, 0.0, -1.5708, 0.0]
stream: {length_m: 0.30, spot_margin_m: 0.02}     # the nominal standoff of the spray
planner: {speed_mps: 0.03, dt_s: 0.1, km: 2.0, ksp: 2.0, moment_mode: switch, fields: true}
spray:
  model: beta               # a round spray, beta profile at the standoff
  width_m: 0.10             # spray diameter at 300 mm
  beta: 2.5
  flow_lpm: 0.0325          # wet paint; with the auto spacing and 30 mm/s: about 100 µm dry
  solids: 0.5
  transfer_efficiency: 0.6
  target_dry_um: 100
  tolerance: 0.2            # 80 to 120 µm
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
  coverage:
    region: [[0.10, -0.42, 3.0], [0.42, -0.42, 3.0], [0.42, 0.15, 3.0], [0.10, 0.15, 3.0]]
    direction: [0, 1, 0]    # passes along y: towards the flank and back
    spacing_m: auto         # from the spray model
    overspray_m: 0.03       # m past the region on every side, spray on
    pattern: raster
    edge_pass: false
