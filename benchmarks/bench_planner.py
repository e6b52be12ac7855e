"""Planner speed per paper case: ``python benchmarks/bench_planner.py``.

Steps, whole-plan time, time per step, and the exact check's time, medians of 9 runs,
beside the paper's 41 ms per step (MATLAB 7.1, Pentium 4 2.8 GHz).
"""

from __future__ import annotations

from app.bench.engine import CASES, PAPER_STEP_MS, bench_case


def main() -> None:
    print(
        f"{'case':18} {'steps':>6} {'plan ms':>8} {'us/step':>8} {'vs paper':>9} {'verify ms':>10}"
    )
    for name in CASES:
        c = bench_case(name, repeats=9)
        ratio = PAPER_STEP_MS * 1e3 / c["step_us_median"]
        print(
            f"{name:18} {c['steps']:6d} {c['plan_ms']:8.1f} {c['step_us_median']:8.1f} {ratio:8.0f}x {c['verify_ms']:10.1f}"
        )


if __name__ == "__main__":
    main()
