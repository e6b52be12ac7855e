"""The exact check per paper case: ``python benchmarks/bench_verify.py``.

The compiled check (``ff3d.verify``) beside its FCL twin (``verify_reference``, round
one's check) on the same plan, medians, and their ratio.
"""

from __future__ import annotations

from app.bench.engine import CASES, bench_case


def main() -> None:
    print(f"{'case':18} {'steps':>6} {'verify ms':>10} {'FCL twin ms':>12} {'ratio':>7}")
    for name in CASES:
        c = bench_case(name, repeats=9)
        print(
            f"{name:18} {c['steps']:6d} {c['verify_ms']:10.1f} {c['verify_ms_reference']:12.1f}"
            f" {c['verify_speedup']:6.1f}x"
        )


if __name__ == "__main__":
    main()
