"""The API's limits and pool size: :class:`ApiSettings`, each field overridden by its
``FF3D_API_*`` environment variable (:data:`ENV_VARS`), and :class:`PlanLimits`, the part
of them every planning worker enforces on each plan."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass

from app.service.scans import ScanLimits

#: The environment variable of each :class:`ApiSettings` field.
ENV_VARS = {
    "max_steps": "FF3D_API_MAX_STEPS",
    "max_waypoints": "FF3D_API_MAX_WAYPOINTS",
    "max_mesh_faces": "FF3D_API_MAX_MESH_FACES",
    "max_batch": "FF3D_API_MAX_BATCH",
    "max_body_bytes": "FF3D_API_MAX_BODY_BYTES",
    "workers": "FF3D_API_WORKERS",
    "max_jobs": "FF3D_API_MAX_JOBS",
    "queue_per_worker": "FF3D_API_QUEUE_PER_WORKER",
    "max_batches": "FF3D_API_MAX_BATCHES",
    "job_ttl_s": "FF3D_API_JOB_TTL_S",
    "keep_jobs": "FF3D_API_KEEP_JOBS",
    "keep_bytes": "FF3D_API_KEEP_BYTES",
    "max_scan_bytes": "FF3D_API_MAX_SCAN_BYTES",
    "max_scan_points": "FF3D_API_MAX_SCAN_POINTS",
    "max_scan_uploads": "FF3D_API_MAX_SCAN_UPLOADS",
}


@dataclass(frozen=True, kw_only=True)
class PlanLimits:
    """What one plan may ask for (checked in the worker, before planning).

    Attributes:
        max_steps: planner steps per plan (path length / (speed * dt) + 1).
        max_waypoints: path waypoints per plan.
        max_mesh_faces: triangles over all of a scene's obstacle meshes.
    """

    max_steps: int = 20_000
    max_waypoints: int = 1_000
    max_mesh_faces: int = 200_000


@dataclass(frozen=True, kw_only=True)
class ApiSettings:
    """The API's limits and pool size. Each field is overridden by its environment
    variable (:data:`ENV_VARS`) in :meth:`from_env`.

    Attributes:
        max_steps: planner steps per plan (a 1.6 m path at 30 mm/s, dt 0.1 s is 534).
        max_waypoints: path waypoints per plan.
        max_mesh_faces: triangles over all obstacle meshes of one scene.
        max_batch: plans per ``POST /plans`` or ``POST /jobs``.
        max_body_bytes: request body size, bytes (inline meshes count, as base64).
        workers: planning processes (default: every core).
        max_jobs: jobs queued or running at once (``POST /jobs`` beyond: 429).
        queue_per_worker: plans admitted per worker, running or waiting (``POST /plan``
            beyond ``workers * queue_per_worker``: 429 with ``Retry-After``).
        max_batches: ``POST /plans`` answered at once (beyond: 429 with ``Retry-After``).
        job_ttl_s: a finished job's results are kept this long after it finished, s.
        keep_jobs: finished jobs kept at most (the oldest go first).
        keep_bytes: bytes of finished jobs' results kept at most (the oldest go first).
        max_scan_bytes: an uploaded scan (``POST /scans``), bytes.
        max_scan_points: points in an uploaded scan.
        max_scan_uploads: scans uploaded and checked at once (beyond: 429); each check
            reads the whole scan (about 100 bytes of memory per point).
    """

    max_steps: int = PlanLimits.max_steps
    max_waypoints: int = PlanLimits.max_waypoints
    max_mesh_faces: int = PlanLimits.max_mesh_faces
    max_batch: int = 256
    max_body_bytes: int = 16 * 1024 * 1024
    workers: int = dataclasses.field(default_factory=lambda: os.cpu_count() or 1)
    max_jobs: int = 64
    queue_per_worker: int = 8
    max_batches: int = 8
    job_ttl_s: int = 7 * 24 * 3600
    keep_jobs: int = 1000
    keep_bytes: int = 1024**3
    max_scan_bytes: int = 256 * 1024 * 1024
    max_scan_points: int = 10_000_000
    max_scan_uploads: int = 2

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ApiSettings.{f.name} must be a positive integer, got {v!r}")

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: int) -> ApiSettings:
        """Defaults, then the environment variables, then ``overrides``.

        Raises:
            ValueError: naming the variable, for a value that is not a positive integer.
        """
        env = os.environ if environ is None else environ
        kw: dict[str, int] = {}
        for name, var in ENV_VARS.items():
            raw = env.get(var)
            if raw is None or raw.strip() == "":
                continue
            try:
                kw[name] = int(raw.strip().replace("_", ""))
            except ValueError:
                raise ValueError(f"{var}={raw!r}: expected a positive integer") from None
            if kw[name] < 1:
                raise ValueError(f"{var}={raw!r}: expected a positive integer")
        kw.update(overrides)
        return cls(**kw)

    def plan_limits(self) -> PlanLimits:
        return PlanLimits(
            max_steps=self.max_steps,
            max_waypoints=self.max_waypoints,
            max_mesh_faces=self.max_mesh_faces,
        )

    def scan_limits(self) -> ScanLimits:
        return ScanLimits(max_bytes=self.max_scan_bytes, max_points=self.max_scan_points)

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)
