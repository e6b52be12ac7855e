"""What the Export tab sends: the plan JSON and the joints CSV byte for byte as
``ff3d plan --out/--csv`` writes them, the edited scene as a scene file that opens again,
and the paper's figure as a PNG (with the fields-off plan dashed when there is one).

Every export is made in memory (:mod:`ff3d.export.plan_file`'s bytes functions); nothing is
written to disk.

A controller program (:func:`program_download`) is the plan timed by the time law and
its timed path checked exactly between the samples (what ``ff3d plan --timed`` does),
then exported as ``ff3d export`` writes it: one file as itself, several as a zip
(:func:`app.service.programs.pack`). It takes a second or more, so the app runs it on the
session's task worker (:meth:`app.viewer.session.Session.run_task`).
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Any

import yaml

from app.service.programs import Download, pack
from app.viewer.session import PlanResult, Session
from ff3d.errors import InputError
from ff3d.export.figure import plan_figure_png
from ff3d.export.joints_csv import joints_csv_bytes
from ff3d.export.plan_file import plan_json_bytes
from ff3d.scene import Scene, scene_to_dict

EXPORTS = ("Plan JSON", "Joints CSV", "Scene YAML", "Figure PNG")


def scene_yaml_bytes(scene: Scene) -> bytes:
    """The scene as its YAML scene file (what :func:`ff3d.scene.save_scene` writes)."""
    return yaml.safe_dump(scene_to_dict(scene), sort_keys=False).encode("utf-8")


def export_file(kind: str, scene: Scene, result: PlanResult | None) -> tuple[str, bytes]:
    """The file name and bytes of export ``kind`` (one of :data:`EXPORTS`): the scene
    ones of ``scene``, the plan ones of ``result``.

    Raises:
        InputError: a plan export without a plan (it says why there is none).
    """
    if kind == "Scene YAML":
        return f"{scene.name}.yaml", scene_yaml_bytes(scene)
    if kind not in EXPORTS:
        raise ValueError(f"unknown export {kind!r}; exports: {', '.join(EXPORTS)}")
    traj = None if result is None else result.traj
    if result is None or traj is None or traj.n_steps == 0:
        why = result.error if result is not None and result.error else "nothing planned yet"
        raise InputError(f"there is no plan to export ({why})")
    name = traj.scene.name
    if kind == "Plan JSON":
        return f"{name}_plan.json", plan_json_bytes(traj)
    if kind == "Joints CSV":
        return f"{name}_joints.csv", joints_csv_bytes(traj)
    return f"{name}_plan.png", plan_figure_png(traj, compare=result.compare)


#: How long a download waits for the exact check of the plan it exports (s).
CHECK_WAIT_S = 600.0


class TimedDocs:
    """The plan document of the newest plan timed and checked between its samples, kept
    for the next download of another format (one plan: the newest asked for)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._kept: tuple[Any, dict[str, Any]] | None = None

    def get(self, result: PlanResult) -> dict[str, Any]:
        """``result``'s plan as a timed plan document (docs/plan-format.md: its last keys
        ``robot``, ``export`` and ``timed``).

        Raises:
            InputError: there is no plan, or its exact check failed.
        """
        from ff3d.export.plan_file import plan_to_dict
        from ff3d.pipeline.timed import TIMED_KEY, TimedPlan, check_timed_path, time_plan

        traj, prep = result.traj, result.prepared
        if traj is None or prep is None or traj.n_steps < 2:
            raise InputError(f"there is no plan to export ({result.error or 'nothing planned yet'})")  # fmt: skip
        if result.verify_state == "failed":
            raise InputError(f"the plan's exact check failed ({result.verify_message}): there is nothing verified to export")  # fmt: skip
        with self._lock:
            if self._kept is not None and self._kept[0] is traj:
                return self._kept[1]
        timed = TimedPlan(time_plan(traj), check_timed_path(traj, prep))
        doc = plan_to_dict(dataclasses.replace(traj, extra={**traj.extra, TIMED_KEY: timed}), coat_map=False)  # fmt: skip
        with self._lock:
            self._kept = (traj, doc)
        return doc


def program_download(session: Session, fmt: str, docs: TimedDocs) -> tuple[Download, PlanResult]:
    """The newest plan as a program of format ``fmt``, once it is exactly checked: timed,
    its path checked between the samples, exported; and the result it is of.

    Raises:
        InputError: no plan, a failed check, or the export's refusal (a collision, a
            limit, a setting the controller refuses: the message says which).
    """
    from ff3d.export.controllers import export_plan
    from ff3d.export.writers import get_format

    folder = get_format(fmt).folder  # an unknown name says so before any work
    try:
        result = session.wait(session.generation, what="verify", timeout=CHECK_WAIT_S)
    except TimeoutError:
        raise InputError(
            f"the plan's exact check has not finished in {CHECK_WAIT_S:.0f} s: "
            "download it once the work line says Ready"
        ) from None
    doc = docs.get(result)
    r = export_plan(doc, fmt)
    return pack(r.files, folder, r.summary()), result
