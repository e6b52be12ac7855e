"""The reach study: every candidate base against every target point
(:func:`ff3d.stations.reach.reach_candidate_nb`), on all the cores asked for.

:func:`reach_model` lays out once what the kernel needs for a scene (the arm at the
identity base and its IK, the exact check's bodies and obstacles, the manipulability's
scale); :func:`study_candidates` runs candidates in this process; :func:`run_study`
spreads them over a pool of ``workers`` processes (spawned: each loads the compiled
kernels from numba's cache, which this process fills first), calling ``progress`` as
they come back.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import multiprocessing.util
import pickle
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics import numeric_ik
from ff3d.kinematics.ik import IKSolver
from ff3d.processes import exit_with_parent
from ff3d.scene import Scene, SceneGeometry
from ff3d.scene.robot_setup import setup_robot
from ff3d.scene.stations import StationsSpec
from ff3d.stations.reach import (
    BASE_COLLISION,
    MANIPULABILITY_SAMPLES,
    collides_nb,
    max_manipulability_nb,
    new_ik_cache,
    new_state,
    opw_table,
    reach_candidate_nb,
)
from ff3d.verification.bodies import Bodies, Stream, capsule, robot_bodies
from ff3d.verification.check import STREAM_RADIUS_M, body_args, obstacle_args

#: ``progress(fraction done, what)``: how a long study reports (a REST job, a bar).
Progress = Callable[[float, str], None]

#: Candidates per task (a worker's, or this process's).
CHUNK = 4


@dataclass(frozen=True, eq=False)
class ReachModel:
    """What the reach kernel needs for one scene (shapes: S bodies' shapes, O obstacles).

    Attributes:
        ik_args: the arm's IK at the identity base; opw: its constants in one array
            (:func:`ff3d.stations.reach.opw_table`). chain: its ``(Ts_parent_joint, axes,
            joint_of_link)``. body_args, hs: the exact check's shapes (robot, gun, then
            the stream) and their parameters ``(S, 3)``. moving, static: ``(S,)`` which
            shapes move with the joints (and the stream) and which stand with the base.
        obstacle_args: the exact check's obstacles. L: the stream's length, m. stop: its
            body stops this short of the spot, m. T_nozzle_flange: the gun, inverted.
        n_rolls: the rolls of the tool about the stream tried (4 for a round spray, 2 for
            a fan, whose long axis must lie across the passes).
        margin: the robot's clearance, m. reach_margin: the slack a reached pose keeps at
            the edge of the arm's reach, m. joint1: joint 1's point in the base frame.
        reach: the farthest a spot can be from joint 1 (arm, gun and stream), m.
        w_max: the manipulability's scale. lower, upper: the joint limits, rad.
        T_tilt: the scene's base (its roll and pitch are the candidates').
    """

    ik_args: tuple[Any, ...]
    opw: FloatArray
    chain: tuple[Any, ...]
    body_args: tuple[Any, ...]
    hs: FloatArray
    moving: NDArray[np.bool_]
    static: NDArray[np.bool_]
    obstacle_args: tuple[Any, ...]
    L: float
    stop: float
    T_nozzle_flange: FloatArray
    n_rolls: int
    margin: float
    reach_margin: float
    joint1: FloatArray
    reach: float
    w_max: float
    lower: FloatArray
    upper: FloatArray
    Ts_parent_joint: FloatArray
    axes: FloatArray
    joint_of_link: NDArray[np.int64]


def rolls_of(scene: Scene) -> int:
    """How many rolls of the tool about the stream may paint a raster: 4 (every quarter
    turn) for a round spray, 2 (as planned and rolled over) for a fan (``elliptic_beta``,
    whose long axis must lie across the passes)."""
    return 2 if scene.spray.model == "elliptic_beta" else 4


def reach_model(scene: Scene, geometry: SceneGeometry, spec: StationsSpec) -> ReachModel:
    """The reach kernel's arguments for ``scene`` (the arm at the identity base)."""
    robot = setup_robot(scene.robot).with_base_pose(np.eye(4))
    ik = IKSolver(robot)
    names, shapes, link, T_ls = robot_bodies(robot, scene.robot.T_flange_nozzle)
    names.append("stream")
    stream = Stream(np.zeros(0), np.zeros(0), np.zeros(0, bool), np.zeros((0, 4, 4)),
                    capsule(len(names) - 1, 2, STREAM_RADIUS_M, 1.0))  # fmt: skip
    bargs = body_args(Bodies(names, shapes, link, T_ls, stream))
    first_moving = int(np.argmax(robot.joint_of_link >= 0))
    moving = np.array([lk >= first_moving for lk in link] + [True], dtype=np.bool_)
    chain = (robot.Ts_parent_joint, robot.axes, robot.joint_of_link)
    Q = robot.random_configurations(MANIPULABILITY_SAMPLES, np.random.default_rng(0))
    j1, arm = numeric_ik.reach_bound(robot.Ts_parent_joint, robot.axes, robot.joint_of_link)
    tool = float(np.linalg.norm(np.asarray(scene.robot.T_flange_nozzle)[:3, 3]))
    return ReachModel(
        ik_args=ik.kernel_args(), opw=opw_table(ik.kernel_args()), chain=chain,
        body_args=bargs, hs=np.asarray(bargs[1]), moving=moving, static=~moving,
        obstacle_args=obstacle_args(geometry),
        L=float(scene.stream.length_m), stop=float(scene.stream.spot_margin_m),
        T_nozzle_flange=tf.invert(scene.robot.T_flange_nozzle), margin=spec.clearance_m,
        reach_margin=spec.reach_margin_m, n_rolls=rolls_of(scene),
        joint1=np.asarray(j1, dtype=np.float64), reach=arm + tool + float(scene.stream.length_m),
        w_max=float(max_manipulability_nb(chain, np.ascontiguousarray(Q))),
        lower=robot.lower, upper=robot.upper, Ts_parent_joint=robot.Ts_parent_joint,
        axes=robot.axes, joint_of_link=robot.joint_of_link,
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class StudyArrays:
    """Candidates x targets (C x N): ``code`` (:data:`ff3d.stations.reach.REASONS`),
    ``score`` (the pose score, 0 unreached), ``direction`` (the stream direction's index,
    -1), ``q`` (C, N, 6) the solution (float32: C x N x 6 joints is the study's biggest
    array), ``roll`` (C, K) the roll of the tool (of :func:`rolls_of`) each base paints
    each patch with, ``counts`` (3,): IK calls, collision checks, targets past the
    sphere test, and ``cpu_s`` the CPU time the processes spent on it (s; a chunk studied
    twice, :func:`_share_out`, counted twice): beside the wall time, how many cores the
    study got."""

    code: NDArray[np.int8]
    score: FloatArray
    direction: NDArray[np.int8]
    q: NDArray[np.float32]
    roll: NDArray[np.int8]
    counts: NDArray[np.int64]
    cpu_s: float = 0.0


@dataclass(frozen=True, eq=False)
class TargetArrays:
    """The targets as the kernel takes them: ``points`` (N, 3), ``dirs`` (N, D, 3),
    ``across`` (N, 3), ``part`` (N,) each one's patch of ``n_parts``."""

    points: FloatArray
    dirs: FloatArray
    across: FloatArray
    part: NDArray[np.int64]
    n_parts: int


def study_candidates(model: ReachModel, poses: FloatArray, t: TargetArrays) -> StudyArrays:
    """Every target from each base ``poses`` (C, 4, 4), in this process."""
    cpu0 = time.process_time()
    C, N, K = len(poses), len(t.points), t.n_parts
    code = np.zeros((C, N), dtype=np.int8)
    score = np.zeros((C, N))
    direction = np.full((C, N), -1, dtype=np.int8)
    q = np.zeros((C, N, 6), dtype=np.float32)
    roll = np.zeros((C, K), dtype=np.int8)
    counts = np.zeros(3, dtype=np.int64)
    oc, os_, oq, od = np.empty(N, np.int64), np.empty(N), np.empty((N, 6)), np.empty(N, np.int64)
    orl = np.empty(K, np.int64)
    cache = new_ik_cache(N, model.n_rolls)
    for c, T in enumerate(poses):
        T = np.ascontiguousarray(T, dtype=np.float64)
        kin = (T, model.Ts_parent_joint, model.axes, model.joint_of_link)
        if _base_collides(model, kin):
            code[c] = BASE_COLLISION
            continue
        sphere = np.append(tf.transform_points(T, model.joint1), model.reach)
        args = (
            None if model.ik_args[0] == 0 else model.ik_args, model.chain, kin,
            model.body_args, model.hs, model.moving, model.obstacle_args, model.L, model.stop,
            model.T_nozzle_flange, model.margin, model.reach_margin, sphere, model.w_max,
            model.opw,
        )  # fmt: skip
        reach_candidate_nb(
            args, tf.invert(T), t.points, t.dirs, t.across, t.part, K, model.n_rolls, oc, os_,
            oq, od, orl, counts, cache,
        )  # fmt: skip
        code[c], score[c], q[c], direction[c], roll[c] = oc, os_, oq, od, orl
    return StudyArrays(code, score, direction, q, roll, counts, time.process_time() - cpu0)


def _base_collides(model: ReachModel, kin: tuple[Any, ...]) -> bool:
    """The shapes that stand with the base, against the obstacles (once per base)."""
    if not model.static.any():
        return False
    S, O = len(model.hs), len(model.obstacle_args[0])
    state = new_state(S, O, len(model.Ts_parent_joint))
    mid = 0.5 * (model.lower + model.upper)
    z = np.zeros(3)
    return bool(collides_nb(kin, model.body_args, model.hs, model.static, mid, z, z, 0.0,
                            model.obstacle_args, model.margin, state))  # fmt: skip


_WORKER: dict[str, Any] = {}


def _init_worker(model: ReachModel, arrays: TargetArrays) -> None:
    exit_with_parent()  # a study's parent killed (a cancelled job) takes its pool with it
    _WORKER["model"], _WORKER["arrays"] = model, arrays
    # the kernels loaded (from numba's cache) before the first task, not in its time
    study_candidates(model, _FAR[None], arrays)


def _work(first: int, poses: FloatArray) -> tuple[int, StudyArrays]:
    return first, study_candidates(_WORKER["model"], poses, _WORKER["arrays"])


#: A base 1000 km off, which reaches nothing: a warm-up study (the sphere test only) that
#: loads the kernels.
_FAR = tf.make_pose(np.eye(3), (1e6, 1e6, 1e6))


class _Pool:
    """Spawned study processes that stay up between studies of the same model and
    targets (each loaded the model and the compiled kernels once), shut down at exit or
    when a study of another model needs the processes.

    The shutdown is a multiprocessing finalizer, not an ``atexit`` hook: a process that
    multiprocessing started (a server's job) ends through multiprocessing's exit, which
    runs no ``atexit`` hook but joins every child first; the pool's idle processes,
    never told to stop, would keep it (and whoever joins it) waiting forever."""

    def __init__(self) -> None:
        self.key: tuple[str, int] | None = None
        self.executor: ProcessPoolExecutor | None = None
        multiprocessing.util.Finalize(self, self.close, exitpriority=100)

    def get(self, model: ReachModel, arrays: TargetArrays, n: int) -> ProcessPoolExecutor:
        key = (hashlib.sha256(pickle.dumps((model, arrays))).hexdigest(), n)
        if self.executor is None or self.key != key:
            self.close()
            self.executor = ProcessPoolExecutor(
                max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker, initargs=(model, arrays),
            )  # fmt: skip
            self.key = key
        return self.executor

    def close(self) -> None:
        if self.executor is not None:
            self.executor.shutdown(wait=True, cancel_futures=True)
        self.executor, self.key = None, None


_POOL = _Pool()


def close_pool() -> None:
    """Shut the study's processes down now (they stay up between studies otherwise)."""
    _POOL.close()


def run_study(
    scene: Scene,
    model: ReachModel,
    poses: FloatArray,
    arrays: TargetArrays,
    *,
    workers: int = 1,
    progress: Progress | None = None,
) -> tuple[StudyArrays, float]:
    """Every candidate ``poses`` (C, 4, 4) against the targets: the study and its wall
    time (s), on ``workers`` processes: this one and ``workers - 1`` spawned ones
    (:func:`_share_out`)."""
    assert scene.stations is not None
    t0 = time.perf_counter()
    C, N, K = len(poses), len(arrays.points), arrays.n_parts
    code, score = np.zeros((C, N), dtype=np.int8), np.zeros((C, N))
    direction, q = np.full((C, N), -1, dtype=np.int8), np.zeros((C, N, 6), dtype=np.float32)
    roll, counts, cpu = np.zeros((C, K), dtype=np.int8), np.zeros(3, dtype=np.int64), [0.0]
    out = StudyArrays(code, score, direction, q, roll, counts)
    done: set[int] = set()

    def put(first: int, part: StudyArrays) -> None:
        cpu[0] += part.cpu_s
        if first in done:  # studied twice (:func:`_share_out`): the same answers
            return
        done.add(first)
        n = len(part.code)
        out.code[first : first + n], out.score[first : first + n] = part.code, part.score
        out.direction[first : first + n], out.q[first : first + n] = part.direction, part.q
        out.roll[first : first + n] = part.roll
        out.counts[:] += part.counts
        if progress is not None:
            m = min(C, CHUNK * len(done))
            progress(m / max(C, 1), f"{m} of {C} candidate bases studied")

    firsts = list(range(0, C, CHUNK))
    if workers <= 1 or len(firsts) <= 1:
        for first in firsts:
            put(first, study_candidates(model, poses[first : first + CHUNK], arrays))
    else:
        # the kernels compiled (or loaded) here first: the pool's processes then load them
        study_candidates(model, _FAR[None], arrays)
        pool = _POOL.get(model, arrays, workers - 1)
        _share_out(pool, workers - 1, model, poses, arrays, firsts, put, done)
    out = StudyArrays(code, score, direction, q, roll, counts, cpu[0])
    return out, time.perf_counter() - t0


def _share_out(
    pool: ProcessPoolExecutor,
    n: int,
    model: ReachModel,
    poses: FloatArray,
    arrays: TargetArrays,
    firsts: list[int],
    put: Callable[[int, StudyArrays], None],
    done: set[int],
) -> None:
    """The chunks of candidates starting at ``firsts`` shared between this process and
    the pool's ``n``: each process takes the next chunk when it is free (the pool is sent
    at most two per process ahead); this one never waits for the pool while a chunk is
    left, and once none is, studies those the pool has not yet returned itself (a
    process still starting up), taking whichever answer comes first (they are the same)."""
    todo = deque(firsts)
    pending: dict[Future[tuple[int, StudyArrays]], int] = {}

    def collect() -> None:
        for f, first in list(pending.items()):
            if f.done():
                put(*f.result())
            elif first in done:  # this process studied it: not waited for
                f.cancel()
            else:
                continue
            del pending[f]
        while todo and len(pending) < 2 * n:
            first = todo.popleft()
            pending[pool.submit(_work, first, poses[first : first + CHUNK])] = first

    collect()
    while todo or pending:
        left = todo.popleft() if todo else next((k for k in pending.values() if k not in done), None)  # fmt: skip
        if left is None:
            wait(pending, return_when=FIRST_COMPLETED)
        else:
            put(left, study_candidates(model, poses[left : left + CHUNK], arrays))
        collect()


__all__ = [
    "CHUNK",
    "Progress",
    "ReachModel",
    "StudyArrays",
    "TargetArrays",
    "close_pool",
    "reach_model",
    "rolls_of",
    "run_study",
    "study_candidates",
]
