"""The coat-speed least squares of one girder bay station (``ff3d cover girder_bay``'s
first station, planned at constant speed): :func:`ff3d.coverage.speed.coat_speed_fractions`
(knots and the active-set solver) beside scipy's ``lsq_linear`` (trust-region reflective
with LSMR, every step an unknown, capped at 40 iterations of at most 100 LSMR ones, as
the station planner solved it before), on the same problem: wall time, the objective
each reaches (per step, the same function) and the share of the region within
tolerance the film would have (linear in the speed's ``g``)."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from ff3d.coverage import speed as speed_mod
from ff3d.coverage.surface import refined_surface
from ff3d.data import scene_file
from ff3d.scene import load_scene
from ff3d.stations import cover as cover_mod
from ff3d.stations.assemble import plan_station
from ff3d.stations.place import place
from ff3d.stations.setcover import solve_set_cover
from ff3d.stations.split import share_out, station_path
from ff3d.stations.study import rolls_of


def station_problem(station: int = 0) -> tuple[Any, Any, Any]:
    """``(coat, trajectory, planner)``: the girder bay's station planned at constant speed
    and its coat over the region its least squares evens out."""
    scene = load_scene(scene_file("girder_bay"))
    st = scene.stations
    assert st is not None
    placement = place(scene)
    targets = placement.targets
    reach, rolled = cover_mod.planned_reach(placement, st.min_score)
    chosen = list(solve_set_cover(reach, placement.score, time_limit_s=st.time_limit_s).chosen)
    band = 2.0 * scene.spray.width_m
    share = share_out(targets, reach[chosen], placement.study.score[chosen], rolled[chosen], band=band, n_rolls=rolls_of(scene))  # fmt: skip
    union = refined_surface(targets.layout, scene.spray)
    vtarget = cover_mod._vertex_targets(targets, union)
    vst = np.where(vtarget >= 0, share.target_station[np.maximum(vtarget, 0)], -1)
    W = scene.spray.width_m
    T = placement.candidates.poses[chosen[station]]
    layout = cover_mod._station_layout(targets.layout, union, vst == station, W)
    assert scene.path is not None
    cp = station_path(targets, share, station, T[:3, 3], layout, step_m=float(scene.path.spacing_m), tilt_max=st.angle_tol_rad)  # fmt: skip
    assert cp is not None
    plain = scene.replace(planner=dataclasses.replace(scene.planner, coat_speed=False))
    traj, _ = plan_station(cover_mod._station_scene(plain, T), cp)
    inner = cover_mod._interior(targets, union, vtarget, share.target_station, station, W)
    assert traj.coat is not None
    return dataclasses.replace(traj.coat, surface=inner), traj, scene.planner


def _lsq_linear(coat: Any, traj: Any, cfg: Any) -> tuple[np.ndarray, float]:
    """The speed fractions as ``lsq_linear`` solved them (every step an unknown)."""
    from scipy.optimize import lsq_linear
    from scipy.sparse import coo_matrix, vstack

    f = speed_mod._speed_fractions(traj.s, cfg.speed_mps, cfg.dt_s)
    system = speed_mod._film_system(coat, traj.spray_on, f)
    assert system is not None
    A, free, col, w = system
    target = coat.spray.target_dry_um
    lam = speed_mod.COAT_SPEED_SMOOTHING * float(coat.surface.weight.sum()) * target**2
    pairs = np.flatnonzero(speed_mod._runs(free))
    n = len(pairs)
    D = coo_matrix((np.r_[-np.ones(n), np.ones(n)], (np.r_[np.arange(n), np.arange(n)], np.r_[col[pairs], col[pairs + 1]])), shape=(n, int(free.sum())))  # fmt: skip
    t0 = time.perf_counter()
    g = lsq_linear(
        vstack([A, math.sqrt(lam) * D]).tocsr(), np.r_[target * w, np.zeros(n)],
        bounds=(1.0 / cfg.coat_speed_max, 1.0 / cfg.coat_speed_min), tol=1e-6,
        lsmr_tol="auto", lsmr_maxiter=100, max_iter=40,
    ).x  # fmt: skip
    out = f.copy()
    out[free] = 1.0 / g
    return out, time.perf_counter() - t0


def _judge(coat: Any, traj: Any, cfg: Any, fractions: np.ndarray) -> tuple[float, float]:
    """The per-step objective the fractions reach and the share within tolerance."""
    f = speed_mod._speed_fractions(traj.s, cfg.speed_mps, cfg.dt_s)
    system = speed_mod._film_system(coat, traj.spray_on, f)
    assert system is not None
    A, free, col, w = system
    target, tol = coat.spray.target_dry_um, coat.spray.tolerance
    lam = speed_mod.COAT_SPEED_SMOOTHING * float(coat.surface.weight.sum()) * target**2
    g = 1.0 / fractions[free]
    r = A @ g - target * w
    pairs = np.flatnonzero(speed_mod._runs(free))
    d = g[col[pairs + 1]] - g[col[pairs]]
    film = (A @ g) / w
    within = float(np.sum(w**2 * (np.abs(film - target) <= tol * target)) / np.sum(w**2))
    return float(r @ r + lam * d @ d), within


def bench_coat_speed(station: int = 0) -> dict[str, Any]:
    """Both solvers on one station's problem (module docstring)."""
    coat, traj, cfg = station_problem(station)
    t0 = time.perf_counter()
    new = speed_mod.coat_speed_fractions(coat, traj.s, traj.spray_on, cfg.speed_mps, cfg.dt_s, cfg.coat_speed_min, cfg.coat_speed_max)  # fmt: skip
    new_s = time.perf_counter() - t0
    old, old_s = _lsq_linear(coat, traj, cfg)
    (new_obj, new_in), (old_obj, old_in) = (
        _judge(coat, traj, cfg, new),
        _judge(coat, traj, cfg, old),
    )
    system = speed_mod._film_system(coat, traj.spray_on, speed_mod._speed_fractions(traj.s, cfg.speed_mps, cfg.dt_s))  # fmt: skip
    assert system is not None
    return {
        "steps": int(traj.n_steps), "unknowns_per_step": int(system[1].sum()),
        "vertices": int(system[0].shape[0]), "pairs": int(system[0].nnz),
        "knots_s": new_s, "lsq_linear_s": old_s, "speedup": old_s / new_s,
        "knots_objective": new_obj, "lsq_linear_objective": old_obj,
        "knots_within": new_in, "lsq_linear_within": old_in,
    }  # fmt: skip


def lines(r: dict[str, Any]) -> list[str]:
    import os

    head = f"girder bay station: {r['steps']} steps, {r['unknowns_per_step']} spraying, {r['vertices']} map vertices, {r['pairs']} deposit pairs (load {os.getloadavg()[0]:.1f})"  # fmt: skip
    rows = [
        (name, r[f"{key}_s"], r[f"{key}_objective"], r[f"{key}_within"])
        for name, key in (("knots + active set", "knots"), ("lsq_linear (before)", "lsq_linear"))
    ]
    body = [f"  {n:<20} {t:8.2f} s   objective {o:.4g}   within tolerance {w:.2%}" for n, t, o, w in rows]  # fmt: skip
    return [head, *body, f"  speed-up {r['speedup']:.1f}x"]


__all__ = ["bench_coat_speed", "lines", "station_problem"]
