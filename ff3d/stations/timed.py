"""Every station of a job timed for its controller: each station's plan run through the
time law and its timed path checked exactly between the samples, as ``ff3d plan --timed``
does for one plan (:func:`ff3d.pipeline.timed.plan_timed`), so that each station's plan in
the cover file exports as a controller program (``ff3d export COVER.json --station K``)."""

from __future__ import annotations

from ff3d.pipeline.timed import attach_timed
from ff3d.stations.cover import CoverResult


def time_stations(result: CoverResult, *, speed_scale: float | None = None) -> None:
    """Time every station's plan in place (its ``extra["timed"]``: the plan file's
    ``robot``, ``export`` and ``timed`` keys); ``speed_scale`` as for one plan (default the
    scene's ``export.speed_scale``)."""
    for station in result.stations:
        attach_timed(station.trajectory, station.prepared, speed_scale=speed_scale)


__all__ = ["time_stations"]
