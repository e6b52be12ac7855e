# Cases 2 and 3, the forearm's field drawn at random (seeded: the same 8 draws each run
# and for both scenes) and the lift platform at two heights: 2 x 2 x 8 = 32 plans.
name: fields_random
scenes: [case2_wall, case3_ventilator]
grid:
  robot.base.xyz[2]: [2.2, 2.25]     # m, the lift's height
random:
  samples: 8
  seed: 1
  ranges:
    fields.forearm.kf: [10, 40]      # a protected link by name, or fields[1].kf
    fields.forearm.er: [0.08, 0.25]
figures: [min_clearance_m, collisions, sim_time_s, max_force.forearm, repulsive_steps]
