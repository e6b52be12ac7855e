# The paper's case 2 (the wall under the ceiling) at three spot speeds and two stream
# lengths: 6 plans. Run it with `ff3d sweep examples/sweeps/case2_speed.yaml --out out/`;
# docs/sweeps.md explains every key.
name: case2_speed
scenes: [case2_wall]                 # names in scenes/, or scene files beside this one
grid:                                # every combination (dotted paths into the scene)
  planner.speed_mps: [0.02, 0.03, 0.04]
  stream.length_m: [0.35, 0.40]    # 0.35 m: the wrist is out of reach near the corner;
                                   # those plans are ik_failure rows, not a crash
random: {samples: 0, seed: 1}        # no random draws here
keep_plans: false                    # true: out/plans/NNNNN.json for every plan
