"""KUKA KRL: a ``.src`` (``DEF name()``: ``PTP`` to each axis target, ``$VEL_AXIS`` the
move's speed in percent, ``C_DIS`` approximation within ``$APO.CDIS``, the spray by
``TRIGGER WHEN DISTANCE=1`` on the target where it switches, so that the advance run
never stops) and its ``.dat`` (``DECL E6AXIS XPk={A1 .., A6 ..}``, degrees).
WorkVisual or the smartPAD loads the pair (docs/export.md).
"""

from __future__ import annotations

from ff3d.export.program import Program
from ff3d.export.registry import Format, register

MAX_NAME = 24
#: The move to the first target, from wherever the arm is (percent of top speed).
APPROACH_PERCENT = 10
#: KRL's $OUT range on a KR C4.
OUTPUTS = (1, 4096)


#: One target of the .dat file: its index, then A1..A6 in degrees (the external axes 0).
_DECL = (
    "  DECL E6AXIS XP{}={{"
    + ",".join(f"A{i} {{:.4f}}" for i in range(1, 7))
    + ",E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}}"
)


def render(p: Program) -> dict[str, bytes]:
    """``NAME.src`` and ``NAME.dat``."""
    name = p.program_name("KRL", max_len=MAX_NAME)
    out = p.check_output("KRL", *OUTPUTS)
    approx = p.spec.zone_m > 0
    # every axis gets the move's percentage: PTP moves the axes together, the leading
    # one at that share of its top speed
    percents, note = p.percent_speeds()
    src = ["&ACCESS RVP", "&REL 1", f"DEF {name}()"]
    src += [f"  ; {c}" for c in p.comment_lines()]
    src += [f"  ; $VEL_AXIS per move: {note}"]
    src += [f"  $OUT[{out}] = FALSE", f"  $APO.CDIS = {p.spec.zone_m * 1e3:.3f}"]
    src += [f"  $VEL_AXIS[{i}] = {APPROACH_PERCENT}" for i in range(1, 7)]
    src += ["  PTP XP1"]
    switch = dict(p.switches())
    if switch.get(0):
        src.append(f"  $OUT[{out}] = TRUE")
    last = APPROACH_PERCENT
    for k, pct in enumerate(percents, start=1):
        if pct != last:
            src += [f"  $VEL_AXIS[{i}] = {pct}" for i in range(1, 7)]
            last = pct
        if k in switch:
            state = "TRUE" if switch[k] else "FALSE"
            src.append(f"  TRIGGER WHEN DISTANCE=1 DELAY=0 DO $OUT[{out}] = {state}")
        c = " C_DIS" if approx and k < p.n_targets - 1 else ""
        src.append(f"  PTP XP{k + 1}{c}")
    src += ["END", ""]
    q = p.q_deg.tolist()  # plain floats format fastest
    dat = ["&ACCESS RVP", "&REL 1", f"DEFDAT {name}"]
    dat += [_DECL.format(k, *qk) for k, qk in enumerate(q, start=1)]  # one format a target
    dat += ["ENDDAT", ""]
    return {f"{name}.src": "\n".join(src).encode(), f"{name}.dat": "\n".join(dat).encode()}


FORMAT = register(
    Format(
        name="krl",
        suffixes=(".src", ".dat"),
        description="KUKA KRL .src/.dat pair: PTP to E6AXIS targets, $VEL_AXIS per move, TRIGGER for the spray",
        render=render,
        loads_with="WorkVisual (add to the project and deploy) or the smartPAD's navigator",
    )
)

__all__ = ["FORMAT", "render"]
