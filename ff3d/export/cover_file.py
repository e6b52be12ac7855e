"""The files of a reach study and of a job of several stations: ``ff3d-place/1``
(:meth:`ff3d.stations.place.PlaceResult.to_dict`) and ``ff3d-cover/1``
(:func:`cover_to_dict`: every station with its ``ff3d-plan/1`` plan, the order, the moves
and the union coat), both in docs/plan-format.md. Bytes first, written atomically.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from ff3d.data import write_atomic
from ff3d.export.plan_file import json_safe, plan_to_dict
from ff3d.stations.cover import CoverResult
from ff3d.stations.place import PlaceResult

COVER_FORMAT = "ff3d-cover/1"


def _station(result: CoverResult, k: int, coat_map: bool) -> dict[str, Any]:
    p = result.stations[k]
    traj = p.trajectory
    return {
        "index": p.index,
        "candidate": p.candidate,
        "base_pose": np.asarray(p.T_world_base, dtype=np.float64),
        "targets": p.targets,
        "area_m2": p.area_m2,
        "collisions": p.collisions,
        "completed": traj.completed,
        "coat": p.coat,
        "reconfigurations": [
            {"first_step": a, "last_step": b, "clear": c}
            for a, b, c in traj.extra.get("reconfigurations", [])
        ],
        "pieces": traj.extra.get("pieces", []),
        "plan": plan_to_dict(traj, coat_map=coat_map),
    }


def cover_to_dict(result: CoverResult, *, plan_coat_maps: bool = False) -> dict[str, Any]:
    """The file ``ff3d-cover/1`` (docs/plan-format.md) as a JSON-safe dict; each station's
    ``plan`` is a complete ``ff3d-plan/1`` object (its own coat map left out unless
    ``plan_coat_maps``: the union coat's map is the job's)."""
    sc, st = result.set_cover, result.coat.statistics
    return json_safe(
        {
            "format": COVER_FORMAT,
            "scene": result.scene.name,
            "robot": result.scene.robot.label,
            "station_count": result.station_count,
            "lower_bound_stations": sc.lower_bound,
            "lp_bound": sc.lp_bound,
            "gap": sc.gap,
            "set_cover": {
                "method": sc.method,
                "optimal": sc.optimal,
                "solve_time_s": sc.solve_time_s,
                "candidates": len(result.placement.candidates),
                "targets": len(result.placement.targets),
            },
            "stations": [_station(result, k, plan_coat_maps) for k in range(result.station_count)],
            "order": result.job["order"],
            "moves": result.job["moves"],
            "coat": {
                **st,
                "stations": [p.coat for p in result.stations],
                "map": result.map,
            },
            "unreached": result.unreached,
            "unpainted": result.unpainted,
            "collisions": result.collisions,
            **{k: v for k, v in result.job.items() if k not in ("order", "moves")},
            "compute_time_s": result.compute_time_s,
        }
    )


def cover_json_bytes(result: CoverResult) -> bytes:
    """:func:`cover_to_dict` as strict compact JSON ending in a newline, UTF-8."""
    text = json.dumps(cover_to_dict(result), allow_nan=False, separators=(",", ":"))
    return (text + "\n").encode("utf-8")


def write_cover_json(result: CoverResult, path: str | os.PathLike[str]) -> None:
    """Write :func:`cover_json_bytes` to ``path`` atomically."""
    write_atomic(path, cover_json_bytes(result))


def place_json_bytes(result: PlaceResult, *, records: bool = True) -> bytes:
    """:meth:`PlaceResult.to_dict` as strict compact JSON ending in a newline, UTF-8."""
    text = json.dumps(json_safe(result.to_dict(records=records)), allow_nan=False, separators=(",", ":"))  # fmt: skip
    return (text + "\n").encode("utf-8")


def write_place_json(result: PlaceResult, path: str | os.PathLike[str], *, records: bool = True) -> None:  # fmt: skip
    """Write :func:`place_json_bytes` to ``path`` atomically."""
    write_atomic(path, place_json_bytes(result, records=records))


__all__ = [
    "COVER_FORMAT",
    "cover_json_bytes",
    "cover_to_dict",
    "place_json_bytes",
    "write_cover_json",
    "write_place_json",
]
