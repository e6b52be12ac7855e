"""The summary tables the command line prints: one plan (:func:`summary_table`), several
modes side by side (:func:`modes_table`) and the coat's rows (:func:`coat_rows`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    pass


def _fmt(value: Any, unit: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value}{' ' + unit if unit else ''}"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        a = abs(value)
        text = f"{value:.4f}" if a == 0 or 1e-3 <= a < 1e4 else f"{value:.3e}"
        return f"{text}{' ' + unit if unit else ''}"
    return str(value)


def _time(t: Any) -> str:
    return f"{t:.1f} s" if isinstance(t, (int, float)) and math.isfinite(t) else "-"


#: (key, label, unit) rows of :func:`summary_table`.
_ROWS = (
    ("scene", "scene", ""),
    ("fields", "force fields", ""),
    ("completed", "completed", ""),
    ("steps", "steps", ""),
    ("planned_steps", "planned steps", ""),
    ("sim_time_s", "simulated time", "s"),
    ("compute_time_s", "compute time", "s"),
    ("path_length_m", "path length", "m"),
    ("spot_travel_m", "spot travel", "m"),
    ("max_spot_path_error_m", "max spot path error", "m"),
    ("spot_speed_min_mps", "spot speed min", "m/s"),
    ("spot_speed_max_mps", "spot speed max", "m/s"),
    ("nozzle_speed_max_mps", "nozzle speed max", "m/s"),
    ("max_joint_speed_rad_s", "max joint speed", "rad/s"),
    ("repulsive_steps", "repulsive steps", ""),
    ("min_clearance_m", "min clearance", "m"),
    ("verify_time_s", "verify time", "s"),
    ("prepare_s", "prepare time", "s"),
    ("plan_s", "plan time", "s"),
    ("compile_s", "compile time", "s"),
    ("stream_ang_acc_rms_rad_s2", "stream ang. accel. RMS", "rad/s²"),
    ("stream_ang_acc_max_rad_s2", "stream ang. accel. max", "rad/s²"),
    ("stream_reversals", "stream reversals", ""),
    ("nozzle_speed_jitter_mps", "nozzle speed jitter", "m/s"),
    ("stream_length_min_m", "stream length min", "m"),
    ("stream_length_max_m", "stream length max", "m"),
    ("joint_limit_steps", "joint-limit field steps", ""),
)


def _summary_rows(s: Mapping[str, Any]) -> list[tuple[str, str]]:
    rows = [(label, _fmt(s.get(key), unit)) for key, label, unit in _ROWS]
    for name, v in (s.get("min_cx") or {}).items():
        rows.append((f"min Cx {name}", _fmt(v)))
    for name, v in (s.get("max_force") or {}).items():
        rows.append((f"max force {name}", _fmt(v)))
    for name, v in (s.get("min_clearance_by_class_m") or {}).items():
        rows.append((f"min clearance {name}", _fmt(v, "m")))
    rows += coat_rows(s.get("coat") or {})
    for key, label in (
        ("collisions", "collisions"),
        ("joint_limit_violations", "joint limit violations"),
        ("joint_speed_violations", "joint speed violations"),
        ("ik_failures", "IK failures"),
    ):
        v = s.get(key)
        rows.append((label, "-" if v is None else str(len(v))))
    rem = s.get("remedies")
    if rem:
        chosen = rem.get("chosen") or ("none needed" if not rem.get("needed") else "none safe")
        rows.append(("remedy", str(chosen)))
    return rows


def _detail_lines(s: Mapping[str, Any]) -> list[str]:
    out = []
    for a in (s.get("remedies") or {}).get("tried") or []:
        out.append(
            f"  remedy tried: {a['remedy']} {a.get('changes') or ''}: {a['steps']} steps, "
            f"{a['colliding_steps']} colliding, min clearance {_fmt(a.get('min_clearance_m'), 'm')}"
        )
    for f in s.get("ik_failures") or []:
        out.append(f"  IK failure: {f.get('message', f)}")
    for c in s.get("collisions") or []:
        out.append(
            f"  collision: {c.get('body')} with {c.get('obstacle')}, steps {c.get('first_step')}"
            f"-{c.get('last_step')} (t={_time(c.get('first_time_s'))} to "
            f"{_time(c.get('last_time_s'))}), min distance {_fmt(c.get('min_distance_m'), 'm')}"
        )
    for v in s.get("joint_limit_violations") or []:
        out.append(
            f"  joint limit: {v.get('joint')}, steps {v.get('first_step')}-{v.get('last_step')},"
            f" worst {_fmt(v.get('worst_rad'), 'rad')}"
        )
    for v in s.get("joint_speed_violations") or []:
        out.append(
            f"  joint speed: {v.get('joint')}, steps {v.get('first_step')}-{v.get('last_step')},"
            f" max {_fmt(v.get('max_speed_rad_s'), 'rad/s')} (limit {_fmt(v.get('limit_rad_s'), 'rad/s')})"
        )
    return out


def summary_table(
    summary: Mapping[str, Any],
    *,
    compare: Mapping[str, Any] | None = None,
    titles: tuple[str, str] = ("fields on", "fields off"),
) -> str:
    """A fixed-width text table of a plan summary (``Trajectory.summary()``), SI units.

    With ``compare`` (a second summary, e.g. the fields-off plan) the two are side by side
    under ``titles``. Collisions, violations and IK failures are listed below the table.
    """
    rows = _summary_rows(summary)
    if compare is None:
        w0 = max(len(r[0]) for r in rows)
        w1 = max(len(r[1]) for r in rows)
        lines = [f"{label:<{w0}}  {value:>{w1}}" for label, value in rows]
        rule = "-" * (w0 + 2 + w1)
        details = _detail_lines(summary)
    else:
        other = dict(_summary_rows(compare))
        labels = [r[0] for r in rows] + [lb for lb in other if lb not in dict(rows)]
        a, b = dict(rows), other
        w0 = max(len(lb) for lb in labels)
        w1 = max(len(titles[0]), *(len(a.get(lb, "")) for lb in labels))
        w2 = max(len(titles[1]), *(len(b.get(lb, "")) for lb in labels))
        lines = [f"{'':<{w0}}  {titles[0]:>{w1}}  {titles[1]:>{w2}}"]
        lines += [f"{lb:<{w0}}  {a.get(lb, ''):>{w1}}  {b.get(lb, ''):>{w2}}" for lb in labels]
        rule = "-" * (w0 + 4 + w1 + w2)
        details = [f"[{titles[0]}]", *_detail_lines(summary)] if _detail_lines(summary) else []
        if _detail_lines(compare):
            details += [f"[{titles[1]}]", *_detail_lines(compare)]
    return "\n".join([rule, *lines, rule, *details])


#: The rows of :func:`modes_table`: what the moment modes, the joint-limit field and a
#: variable stream change (labels of :func:`_summary_rows`; "max force" and "min
#: clearance" stand for their rows per link and per body class).
_MODE_LABELS = (
    "completed",
    "steps",
    "stream ang. accel. RMS",
    "stream ang. accel. max",
    "stream reversals",
    "nozzle speed jitter",
    "nozzle speed max",
    "max joint speed",
    "min clearance",
    "max force",
    "joint-limit field steps",
    "stream length min",
    "stream length max",
    "collisions",
    "IK failures",
)


def modes_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """Plan summaries side by side, one column each (the paper's mode and what goes past
    it, :mod:`ff3d.pipeline.modes`), on the rows the modes change; then the first column's RMS
    angular acceleration over each other's, and each plan's IK failure."""
    names = list(summaries)
    cols = {n: dict(_summary_rows(s)) for n, s in summaries.items()}
    first = cols[names[0]]
    labels = [
        lb for want in _MODE_LABELS for lb in first if lb == want or lb.startswith(want + " ")
    ]
    w0 = max(len(lb) for lb in labels)
    ws = [max(len(n), *(len(cols[n].get(lb, "")) for lb in labels)) for n in names]
    lines = [f"{'':<{w0}}  " + "  ".join(f"{n:>{w}}" for n, w in zip(names, ws))]
    for lb in labels:
        lines.append(f"{lb:<{w0}}  " + "  ".join(f"{cols[n].get(lb, ''):>{w}}" for n, w in zip(names, ws)))  # fmt: skip
    rule = "-" * len(lines[0])
    notes = []
    key = "stream_ang_acc_rms_rad_s2"
    base = summaries[names[0]].get(key)
    for n in names[1:]:
        other = summaries[n].get(key)
        if base and other:
            notes.append(f"stream ang. accel. RMS, {names[0]} / {n}: {base / other:.2f}x")
    for n in names:
        for f in summaries[n].get("ik_failures") or []:
            notes.append(f"[{n}] IK failure: {f.get('message', f)}")
    return "\n".join([rule, *lines, rule, *notes])


#: (key, label, unit, scale) rows of the coat in :func:`summary_table`.
_COAT_ROWS = (
    ("mean_um", "coat mean", "µm", 1.0),
    ("std_um", "coat std", "µm", 1.0),
    ("cv", "coat CV", "%", 100.0),
    ("min_um", "coat min", "µm", 1.0),
    ("max_um", "coat max", "µm", 1.0),
    ("within_tolerance_frac", "coat within tolerance", "%", 100.0),
    ("uncovered_m2", "coat uncovered", "m²", 1.0),
    ("region_area_m2", "coat region", "m²", 1.0),
    ("overspray_frac", "coat overspray", "%", 100.0),
    ("paint_l", "paint used", "L", 1.0),
    ("m2_per_h", "area painted per hour", "m²/h", 1.0),
    ("cycle_time_s", "cycle time", "s", 1.0),
    ("spacing_m", "pass spacing", "m", 1.0),
    ("passes", "passes", "", 1.0),
)


def coat_rows(coat: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The coat block's rows of :func:`summary_table` (none for a waypoint path)."""
    if not coat:
        return []
    rows = [("coat target", f"{coat['target_dry_um']:g} µm ± {coat['tolerance'] * 100:g} %")]
    for key, label, unit, scale in _COAT_ROWS:
        v = coat.get(key)
        rows.append((label, _fmt(v * scale if isinstance(v, float) else v, unit)))
    return rows


def timed_table(timed: Mapping[str, Any]) -> str:
    """A timed plan's ``timed`` block (docs/plan-format.md) as a text table: the cycle
    time against the planned one, the limits, the stretches of stroke the law slowed
    (each listed below) and the exact check of the path between the samples."""
    planned, cycle = timed.get("planned_duration_s"), timed.get("duration_s")
    gain = 1.0 - cycle / planned if isinstance(planned, float) and planned > 0 and isinstance(cycle, float) else None  # fmt: skip
    lim = timed.get("limits") or {}
    spans = timed.get("limited_spans") or []
    check = timed.get("verification")
    rows = [
        ("cycle time (time law)", _fmt(cycle, "s")),
        ("cycle time (fixed dt)", _fmt(planned, "s")),
        ("time law gain", "-" if gain is None else f"{100 * gain:.1f} %"),
        ("speed scale", f"{lim['speed_scale']:g}" if "speed_scale" in lim else "-"),
        ("limited spans", str(len(spans))),
        ("time law time", _fmt(timed.get("compute_time_s"), "s")),
    ]
    if check is None:
        rows.append(("between samples", "not checked"))
    else:
        rows += [
            ("between samples", "ok" if check.get("ok") else "FAILED"),
            ("  configurations checked", _fmt(check.get("samples"))),
            ("  largest motion between", _fmt(check.get("motion_m"), "m")),
            ("  min clearance", _fmt(check.get("min_clearance_m"), "m")),
            ("  clearance lower bound", _fmt(check.get("clearance_lower_bound_m"), "m")),
            ("  collisions", str(len(check.get("collisions") or []))),
            ("  joint limit violations", str(len(check.get("joint_limit_violations") or []))),
        ]
    w0, w1 = max(len(r[0]) for r in rows), max(len(r[1]) for r in rows)
    lines = [f"{label:<{w0}}  {value:>{w1}}" for label, value in rows]
    rule = "-" * (w0 + 2 + w1)
    details = [f"  acceleration limits: {lim.get('acceleration_source') or '-'}"]
    details += [
        f"  slower: stroke {sp.get('stroke')}, {_time(sp.get('start_s'))} to {_time(sp.get('end_s'))},"
        f" {_fmt(sp.get('mean_speed_mps'), 'm/s')} (min {_fmt(sp.get('min_speed_mps'), 'm/s')}) of"
        f" {_fmt(sp.get('planned_speed_mps'), 'm/s')}: {sp.get('cause')}"
        for sp in spans
    ]  # fmt: skip
    for c in (check or {}).get("collisions") or []:
        details.append(
            f"  collision between samples: {c.get('body')} with {c.get('obstacle')}, planned"
            f" time {_time(c.get('first_tau_s'))} to {_time(c.get('last_tau_s'))},"
            f" {_fmt(c.get('min_distance_m'), 'm')}"
        )
    for v in (check or {}).get("joint_limit_violations") or []:
        details.append(f"  joint limit between samples: {v.get('joint')}, planned time {_time(v.get('first_tau_s'))}")  # fmt: skip
    return "\n".join([rule, *lines, rule, *details])


__all__ = ["coat_rows", "modes_table", "summary_table", "timed_table"]
