"""FK and IK speed: ``python benchmarks/bench_kinematics.py``.

Medians over repeated runs of 1,000 random in-limit configurations of the Denso
VS-6556: FK one configuration at a time and batched, IK (nearest solution) per call.
"""

from __future__ import annotations

from app.bench.engine import bench_kinematics


def main() -> None:
    r = bench_kinematics(repeats=9)
    print(f"FK one at a time : {r['fk_us_single']:.2f} us per configuration (target <= 20)")
    print(f"FK batched       : {r['fk_us_batched']:.3f} us per configuration (target <= 2)")
    print(f"IK nearest       : {r['ik_us_median']:.2f} us per call (target <= 30)")


if __name__ == "__main__":
    main()
