format: ff3d-scene/2
name: ur10e_wall
description: 'The zoo: ur10e paints a wall 1.25 m in front of it (reach R 1.36 m).'
robot:
  urdf: ur10e/urdf/ur10e.urdf
  tool:
    xyz: [0.0, 0.0, 0.1]
    rpy: [0, 0, 0]
stream: {length_m: 0.272}
planner: {speed_mps: 0.0407, dt_s: 0.1}
obstacles:
- name: wall
  box:
    size: [0.2, 5.430104879392822, 5.430104879392822]
  pose:
    xyz: [1.354, 0.0, 0.1807]
  work_surface: true
- name: ledge
  box:
    size: [0.422, 5.430104879392822, 0.06787631099241027]
  pose:
    xyz: [1.043, 0.0, 0.5200815549620513]
path:
  surface: wall
  waypoints:
  - [1.254, -0.3394, 0.3843]
  - [1.254, 0.3394, 0.3843]
  - [1.254, 0.3394, 0.1807]
  - [1.254, -0.3394, 0.1807]
  - [1.254, -0.3394, -0.0229]
  - [1.254, 0.3394, -0.0229]
