"""Reach studies and jobs of several stations (``ff3d place``, ``ff3d cover``, ``POST
/place``, ``POST /cover``): what both faces call.

:func:`stations_scene` reads a scene (a name in ``scenes/`` or, for the API, an inline
document) and checks that it can be studied (a ``stations`` section and a coverage
target), naming the field; :func:`run_stations` runs :func:`ff3d.stations.place.place`
or :func:`ff3d.stations.cover.cover` and :func:`result_bytes` gives its file
(``ff3d-place/1``, ``ff3d-cover/1``). :func:`summary_rows` are the numbers the CLI prints.

:class:`StationsJob` is one such run as an API job: a study takes seconds to minutes and
a job of several stations minutes, so it runs in a process of its own (spawned; it loads
the compiled kernels from their cache), reports its progress (the fraction done and what
it is doing) through a queue, and its file becomes the job's one item in the jobs
database (:class:`app.service.jobs.JobStore`). At most :data:`MAX_RUNNING` run at once
(the others wait ``queued``): each uses ``workers`` cores.
"""

from __future__ import annotations

import logging
import multiprocessing
import queue
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from app.service.errors import ApiError, InvalidScene
from app.service.jobs import BatchRun, BatchSink
from app.service.planning import ItemResult, read_named_scene
from app.service.pool import PlanPool
from ff3d.errors import InputError, PlanError, SceneError, report
from ff3d.processes import exit_with_parent

if TYPE_CHECKING:
    from ff3d.scene import Scene
    from ff3d.stations.cover import CoverResult
    from ff3d.stations.place import PlaceResult

log = logging.getLogger("ff3d.api")

Kind = Literal["place", "cover"]
#: Each kind's file format.
FORMATS: dict[str, str] = {"place": "ff3d-place/1", "cover": "ff3d-cover/1"}
#: Stations jobs running at once on a server (each on its ``workers`` cores).
MAX_RUNNING = 1
_RUNNING = threading.BoundedSemaphore(MAX_RUNNING)
#: How often a waiting job looks whether it was cancelled, s.
_POLL_S = 0.25


def check_stations_scene(scene: Scene) -> None:
    """Refuse a scene that cannot be studied, naming the field.

    Raises:
        SceneError: no ``stations`` section, or no coverage target (``path.coverage``).
    """
    if scene.stations is None:
        raise SceneError(
            "stations",
            f"scene {scene.name!r} has no stations section: say where the base may stand "
            "(stations.area, a floor polygon; docs/scene-format.md)",
        )
    if scene.path is None or scene.path.coverage is None:
        raise SceneError(
            "path.coverage",
            f"scene {scene.name!r} has no coverage target (path.coverage): nothing to reach",
        )


def stations_scene(scene_arg: str | Mapping[str, Any]) -> Scene:
    """The scene of a request (a name in ``scenes/`` or an inline document; its mesh
    files only from ``scenes/``), checked by :func:`check_stations_scene`.

    Raises:
        ApiError: an unknown name, a name outside ``scenes/``, an unreadable file;
            InvalidScene (422) at the field the engine names.
    """
    from ff3d.data import scenes_dir
    from ff3d.scene import scene_from_dict

    if isinstance(scene_arg, str):
        doc, source, base = read_named_scene(scene_arg)
    else:
        doc, source, base = dict(scene_arg), "request", scenes_dir()
    try:
        scene = scene_from_dict(doc, source=source, base_dir=base)
        check_stations_scene(scene)
    except InputError as e:
        raise _invalid(e, source if isinstance(scene_arg, str) else None) from None
    return scene


def _invalid(e: InputError, named: str | None) -> InvalidScene:
    loc = ["body", "scene", *e.field.split(".")] if e.field else ["body", "scene"]
    return InvalidScene(loc, f"{named}: {e.message}" if named else e.message)


def run_stations(
    kind: Kind,
    scene: Scene,
    *,
    workers: int = 1,
    progress: Callable[[float, str], None] | None = None,
    timed: bool = False,
    speed_scale: float | None = None,
) -> PlaceResult | CoverResult:
    """The reach study (``place``) or the job of several stations (``cover``) of
    ``scene`` on ``workers`` processes; ``progress(fraction, what)`` as it goes.
    ``timed`` (a job only): every station's plan timed for its controller and its timed
    path checked (:func:`ff3d.stations.timed.time_stations`), at ``speed_scale``.

    Raises:
        InputError: what the engine refuses (no base in the area, none reaching...).
    """
    check_stations_scene(scene)
    if kind == "place":
        from ff3d.stations.place import place

        return place(scene, workers=workers, progress=progress)
    from ff3d.stations.cover import cover

    result = cover(scene, workers=workers, progress=progress)
    if timed:
        from ff3d.stations.timed import time_stations

        if progress is not None:
            progress(1.0, f"timing {result.station_count} station plans")
        time_stations(result, speed_scale=speed_scale)
    return result


def result_bytes(result: PlaceResult | CoverResult) -> bytes:
    """The run's file as JSON bytes: ``ff3d-place/1`` or ``ff3d-cover/1``."""
    from ff3d.export.cover_file import cover_json_bytes, place_json_bytes
    from ff3d.stations.place import PlaceResult

    if isinstance(result, PlaceResult):
        return place_json_bytes(result)
    return cover_json_bytes(result)


def write_figure(result: PlaceResult | CoverResult, path: str | Path) -> None:
    """The run's figure as a PNG: the reach heat map, or the stations and the union coat."""
    from ff3d.export.stations_figure import write_cover_figure, write_place_figure
    from ff3d.stations.place import PlaceResult

    if isinstance(result, PlaceResult):
        write_place_figure(result, path)
    else:
        write_cover_figure(result, path)


def _fmt(v: Any, spec: str = ".3g", unit: str = "") -> str:
    return "-" if v is None else f"{v:{spec}}{unit}"


def summary_rows(result: PlaceResult | CoverResult) -> list[tuple[str, str]]:
    """The numbers a user checks first, as (label, value) rows."""
    from ff3d.stations.place import PlaceResult

    p = result if isinstance(result, PlaceResult) else result.placement
    best = int(p.ranking[0]) if len(p.ranking) else None
    union = float(p.reached.any(axis=0).mean()) if len(p.targets) else 0.0
    rows = [
        ("candidate bases", f"{len(p.candidates)}"),
        ("target points", f"{len(p.targets)}"),
        ("best base reach_frac", _fmt(None if best is None else float(p.reach_frac[best]))),
        ("best base score", _fmt(None if best is None else float(p.score[best]))),
        ("reached by some base", _fmt(union)),
        ("unreached regions", f"{len(p.unreached)}"),
        ("checks/s", f"{p.checks_per_s:.3g} ({p.checks} in {p.study_time_s:.2f} s, {p.workers} workers)"),
    ]  # fmt: skip
    if isinstance(result, PlaceResult):
        return rows
    sc, st, job = result.set_cover, result.coat.statistics, result.job
    got = [p.trajectory.extra.get("timed") for p in result.stations]
    timed = [t for t in got if t is not None]
    if timed and len(timed) == len(got):
        ok = all(t.path_check is not None and t.path_check.ok for t in timed)
        cycles = ", ".join(f"{t.timed.duration_s:.1f}" for t in timed)
        rows.append(("timed cycles", f"{cycles} s ({'timed paths checked clear' if ok else 'a timed path FAILED its check'})"))  # fmt: skip
    return rows + [
        ("stations", f"{result.station_count} ({sc.method})"),
        ("LP bound", f"{sc.lp_bound:.2f} (at least {sc.lower_bound})"),
        ("gap", _fmt(sc.gap, ".1%")),
        ("collisions", f"{result.collisions}"),
        ("within tolerance", _fmt(st.get("within_tolerance_frac"), ".1%")),
        ("mean film", _fmt(st.get("mean_um"), ".1f", " um")),
        ("uncovered", _fmt(st.get("uncovered_m2"), ".3f", " m2")),
        ("total time", _fmt(job.get("total_time_s"), ".0f", " s")),
        ("area rate", _fmt(job.get("m2_per_h"), ".2f", " m2/h")),
        ("compute time", _fmt(result.compute_time_s, ".1f", " s")),
    ]  # fmt: skip


# ---------------------------------------------------------------------------------------
# the API's job


def _child(kind: Kind, scene_arg: Any, workers: int, out: Any, timed: Any = None) -> None:
    """A job's process: run it, sending ``("progress", f, what)`` as it goes, then
    ``("result", status, body)``. Never raises."""
    exit_with_parent()  # a server killed takes its jobs (and their studies' pools) along
    try:
        scene = stations_scene(scene_arg)
        scale = None if timed is None else timed.get("speed_scale")
        result = run_stations(
            kind, scene, workers=workers, progress=lambda f, m: out.put(("progress", f, m)),
            timed=timed is not None, speed_scale=scale,
        )  # fmt: skip
        res = ItemResult(200, result_bytes(result))
    except ApiError as e:
        res = ItemResult.of(e)
    except InputError as e:
        loc = ["body", "scene", *e.field.split(".")] if e.field else ["body", "scene"]
        if isinstance(e, PlanError) and not e.field:
            loc = ["body", "scene", "stations"]
        res = ItemResult.of(InvalidScene(loc, e.message))
    except Exception as e:
        res = ItemResult.bug(f"while running {kind}: {report(e, log)}")
    finally:  # the study's processes down before this one's exit joins them
        study = sys.modules.get("ff3d.stations.study")
        if study is not None:
            study.close_pool()
    out.put(("result", res.status_code, res.body))


class StationsJob(BatchRun):
    """One reach study or job of several stations, as a job of one item (its file).

    Made by :meth:`app.service.jobs.JobStore.create` (``make``); ``request`` is
    ``{"kind": "place" | "cover", "scene": name or document, "workers": n}``. Its status
    says the fraction done (``progress``) and what it is doing (``message``) while it
    runs; cancelling it ends its process."""

    def __init__(
        self, pool: PlanPool, items: Sequence[Any], *, sink: BatchSink | None = None
    ) -> None:
        super().__init__(pool, items, in_flight=1, sink=sink)
        request = dict(items[0])
        self.kind: Kind = request["kind"]
        self._request = request
        self._fraction = 0.0
        self._doing: str | None = None
        self._proc: Any = None

    def status(self) -> dict[str, Any]:
        out = super().status()
        if not self.is_finished and self.state == "running":
            out["progress"] = self._fraction
            out["message"] = self._doing
        return out

    def _feed(self) -> None:
        while not self._cancel.is_set():  # one at a time: wait for the running one
            if _RUNNING.acquire(timeout=_POLL_S):
                try:
                    self._run()
                finally:
                    _RUNNING.release()
                break
        with self._cond:
            self.finished_at = time.time()
            if self.state in ("queued", "running"):
                self.state = "done"
        self._tell("finished")
        self.finished.set_result(self)

    def _run(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        out = ctx.Queue()
        proc = ctx.Process(
            target=_child,
            args=(
                self.kind,
                self._request["scene"],
                self._request["workers"],
                out,
                self._request.get("timed"),
            ),
            name=f"ff3d-{self.kind}-{self.id[:8]}",
            daemon=False,  # a daemon may not start the study's own workers; cancel ends it
        )
        with self._cond:
            if self._cancel.is_set():
                return
            self.state, self.started_at, self._proc = "running", time.time(), proc
            proc.start()
        self._tell("started")
        result = self._follow(proc, out)
        proc.join(timeout=10)
        if result is None:
            if not self._cancel.is_set():
                result = ItemResult.bug(
                    f"the {self.kind} process ended (exit code {proc.exitcode}) without a result"
                )
            else:
                return
        self._done(result)

    def _follow(self, proc: Any, out: Any) -> ItemResult | None:
        """Read the process's messages until its result (None: it ended without one)."""
        while True:
            try:
                msg = out.get(timeout=_POLL_S)
            except queue.Empty:
                if not proc.is_alive():
                    try:  # its last words may be in the pipe still
                        msg = out.get(timeout=1.0)
                    except queue.Empty:
                        return None
                else:
                    continue
            if msg[0] == "progress":
                self._fraction, self._doing = float(msg[1]), str(msg[2])
            else:
                return ItemResult(int(msg[1]), bytes(msg[2]))

    def _done(self, result: ItemResult) -> None:
        if self._sink is not None:
            self._tell("item_done", 0, result)
        with self._cond:
            self.results[0] = result if self._sink is None else ItemResult(result.status_code, b"")
            if result.status_code == 200:
                self.message = None
            self._fraction, self._doing = 1.0, None
        if result.status_code != 200:
            log.info("%s job %s failed: %d", self.kind, self.id, result.status_code)

    def cancel(self, state: Any = "cancelled", message: str | None = None) -> None:
        """Cancel the job: a waiting one does not start, a running one's process ends."""
        with self._cond:
            if self.finished.done():
                return
            self._cancel.set()
            self.state, self.message = state, message
            proc = self._proc
            self._cond.notify_all()
        if proc is not None and proc.is_alive():
            proc.terminate()

    def result_json(self) -> bytes:
        """The job's file (a job without a sink: tests)."""
        r = self.results[0]
        return b"" if r is None else r.body


def stations_job(
    kind: Kind,
    scene_arg: Any,
    workers: int,
    *,
    timed: bool = False,
    speed_scale: float | None = None,
) -> list[dict[str, Any]]:
    """The items of a stations job (:class:`StationsJob`) for the job store; ``timed``:
    ``{"speed_scale": s}`` in its item (a job's stations timed: :func:`run_stations`)."""
    item: dict[str, Any] = {"kind": kind, "scene": scene_arg, "workers": int(workers)}
    if timed:
        item["timed"] = {"speed_scale": speed_scale}
    return [item]


def file_of(kind: Kind, status_code: int, body: bytes) -> bytes:
    """A finished job's item as the file of ``kind``, or its error.

    Raises:
        ValueError: a 200 body that is not a file of ``kind`` (another kind's job).
    """
    if status_code == 200 and not body.startswith(b'{"format":"' + FORMATS[kind].encode()):
        raise ValueError(f"not an {FORMATS[kind]} file")
    return body


__all__ = [
    "FORMATS",
    "MAX_RUNNING",
    "StationsJob",
    "check_stations_scene",
    "file_of",
    "result_bytes",
    "run_stations",
    "stations_job",
    "stations_scene",
    "summary_rows",
    "write_figure",
]
