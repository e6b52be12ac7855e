"""A ROS 2 bag (mcap storage, written by ``rosbags``: no ROS install needed):
``/joint_states`` (``sensor_msgs/msg/JointState``, one message per timed sample, header
stamps and bag times = the trajectory's time), ``/spray`` (``std_msgs/msg/Bool`` at every
switch) and ``/joint_trajectory`` (``trajectory_msgs/msg/JointTrajectory``: the whole
trajectory, once, at time 0). ``ros2 bag info``, ``ros2 bag play`` and Foxglove open it.
"""

from __future__ import annotations

import struct
import tempfile
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore

from ff3d.export.program import Program
from ff3d.export.registry import Format, register
from ff3d.export.ros2 import duration, durations, spray_events

STORE = Stores.ROS2_HUMBLE
FRAME = "base_link"
TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
#: Marks a probe message carries where the values go (found again in its bytes).
_MARK_Q, _MARK_V, _MARK_A = 1.2345678901234567e300, -2.3456789012345678e299, 3.4567890123456789e298
_MARK_SEC, _MARK_NS = 0x1A2B3C4D, 0x0E1F2A3B


def _stamp(ts, t: float):  # type: ignore[no-untyped-def]
    sec, ns = duration(t)
    return ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns)


def trajectory_message(ts, p: Program, points: int | None = None, marks: bool = False):  # type: ignore[no-untyped-def]
    """The ``JointTrajectory`` of every timed sample as rosbags' message (its first
    ``points`` samples; ``marks``: each value a mark, for :func:`trajectory_cdr`)."""
    td = p.timed
    Point = ts.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    Duration = ts.types["builtin_interfaces/msg/Duration"]
    n = td.joints.shape[1]
    k_max = td.n_steps if points is None else points
    mark = np.arange(1, n + 1, dtype=np.float64)

    def point(k: int):  # type: ignore[no-untyped-def]
        if marks:
            return Point(
                positions=mark * _MARK_Q,
                velocities=mark * _MARK_V,
                accelerations=mark * _MARK_A,
                effort=np.zeros(0),
                time_from_start=Duration(sec=_MARK_SEC, nanosec=_MARK_NS),
            )
        return Point(positions=td.joints[k], velocities=td.velocities[k],
                     accelerations=td.accelerations[k], effort=np.zeros(0),
                     time_from_start=Duration(*duration(float(td.time[k]))))  # fmt: skip

    Header = ts.types["std_msgs/msg/Header"]
    return ts.types[TRAJECTORY](
        header=Header(stamp=_stamp(ts, 0.0), frame_id=FRAME),
        joint_names=list(p.joint_names),
        points=[point(k) for k in range(k_max)],
    )


def _find(buf: bytes, values: np.ndarray | bytes) -> int:
    at = buf.find(values if isinstance(values, bytes) else values.astype("<f8").tobytes())
    if at < 0:  # pragma: no cover - a layout rosbags no longer writes
        raise RuntimeError(f"a marked value not found in its CDR bytes {buf[:64]!r}...")
    return at


def _fill(template: bytes, rows: int, fields: list[tuple[int, np.ndarray]]) -> np.ndarray:
    """(rows, len(template)) uint8: ``template`` in every row, each field's (rows, w)
    bytes at its offset."""
    out = np.frombuffer(template, dtype=np.uint8)[None, :].repeat(rows, axis=0)
    for at, data in fields:
        out[:, at : at + data.shape[1]] = data
    return out


def _le(a: np.ndarray, dtype: str) -> np.ndarray:
    """(S, w) the little-endian bytes of each row of ``a``."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a.view(np.uint8).reshape(len(a), -1)


def trajectory_cdr(ts, p: Program) -> bytes:  # type: ignore[no-untyped-def]
    """``JointTrajectory`` of every timed sample, serialized (CDR) as rosbags serializes
    it, without a message object per sample: the bytes of probes of 0 to 3 marked points
    give the header, the first point's layout and that of every later one (CDR aligns
    each array to 8 bytes, so the first point may differ; from the second on, each is
    the same when the second is a multiple of 8 long), and the samples' values are put
    where the marks are."""
    td = p.timed
    S, n = td.joints.shape
    probes = [bytes(ts.serialize_cdr(trajectory_message(ts, p, k, marks=True), TRAJECTORY)) for k in range(4)]  # fmt: skip
    first, second, third = (probes[k][len(probes[k - 1]) :] for k in (1, 2, 3))
    if S < 3 or second != third or len(second) % 8:  # pragma: no cover - short, or an odd layout
        return bytes(ts.serialize_cdr(trajectory_message(ts, p), TRAJECTORY))
    head = bytearray(probes[0])
    head[-4:] = struct.pack("<I", S)  # the points' count, the last field before them
    sec, ns = durations(td.time)
    mark = np.arange(1, n + 1, dtype=np.float64)

    def rows(layout: bytes, k: slice) -> np.ndarray:
        fields = [
            (_find(layout, mark * _MARK_Q), _le(td.joints[k], "<f8")),
            (_find(layout, mark * _MARK_V), _le(td.velocities[k], "<f8")),
            (_find(layout, mark * _MARK_A), _le(td.accelerations[k], "<f8")),
            (_find(layout, struct.pack("<iI", _MARK_SEC, _MARK_NS)), np.hstack([_le(sec[k, None], "<i4"), _le(ns[k, None], "<u4")])),
        ]  # fmt: skip
        return _fill(layout, len(td.time[k]), fields)

    return bytes(head) + rows(first, slice(0, 1)).tobytes() + rows(second, slice(1, S)).tobytes()


def joint_state_frames(ts, p: Program) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(S, L) bytes: each timed sample's ``JointState``, serialized (CDR). Every message
    has the same names and array lengths, so the same layout: one message is serialized
    with marked values, and the stamps, positions and velocities of all of them are put
    where the marks are."""
    td = p.timed
    n = td.joints.shape[1]
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    mark = np.arange(1, n + 1, dtype=np.float64)
    probe = bytes(ts.serialize_cdr(
        JointState(
            header=Header(stamp=Time(sec=_MARK_SEC, nanosec=_MARK_NS), frame_id=FRAME),
            name=list(p.joint_names), position=mark * _MARK_Q, velocity=mark * _MARK_V,
            effort=np.zeros(0),
        ),
        JointState.__msgtype__,
    ))  # fmt: skip
    sec, ns = durations(td.time)
    fields = [
        (_find(probe, struct.pack("<iI", _MARK_SEC, _MARK_NS)), np.hstack([_le(sec[:, None], "<i4"), _le(ns[:, None], "<u4")])),
        (_find(probe, mark * _MARK_Q), _le(td.joints, "<f8")),
        (_find(probe, mark * _MARK_V), _le(td.velocities, "<f8")),
    ]  # fmt: skip
    return _fill(probe, td.n_steps, fields)


#: rosbags' MCAP writer closes a chunk once it holds more than this many bytes.
_CHUNK_BYTES = 2**20


def write_many(w: Writer, connection, t_ns: np.ndarray, frames: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    """``w.write(connection, t_ns[k], frames[k])`` for every k, the same bytes in the
    same bag, without rosbags' work per message: the MCAP message records of a chunk's
    worth of messages are made at once and handed to rosbags' own chunk (its index, its
    times and counts kept as its ``write`` keeps them), and rosbags closes each chunk.
    A writer of another kind (not MCAP, messages compressed one by one) is written to
    message by message."""
    storage = w.storage
    if not isinstance(storage, McapWriter) or w.compression_mode == CompressionMode.MESSAGE:
        for t, frame in zip(t_ns.tolist(), frames):  # pragma: no cover - not what we write
            w.write(connection, t, frame.data)
        return
    S, L = frames.shape
    size = 2 + 4 + 8 + 8 + L  # channel id, sequence, log and publish time, the data
    records = np.empty((S, 9 + size), dtype=np.uint8)
    records[:, 0] = 0x05  # a Message record
    records[:, 1:9] = np.frombuffer(struct.pack("<Q", size), dtype=np.uint8)
    records[:, 9:11] = np.frombuffer(struct.pack("<H", connection.id), dtype=np.uint8)
    records[:, 11:15] = 0
    stamps = _le(np.asarray(t_ns, dtype=np.int64)[:, None], "<u8")
    records[:, 15:23] = stamps
    records[:, 23:31] = stamps
    records[:, 31:] = frames
    times = np.asarray(t_ns, dtype=np.int64).tolist()
    k = 0
    while k < S:
        chunk = storage.chunk
        at = chunk.bio.tell()
        m = min(S - k, max(1, (_CHUNK_BYTES - at) // (9 + size) + 1))  # the last one overfills it
        chunk.bio.write(records[k : k + m].data)
        offsets = range(at, at + m * (9 + size), 9 + size)
        chunk.msgs[connection.id].extend(zip(times[k : k + m], offsets))
        lo, hi = min(times[k : k + m]), max(times[k : k + m])
        chunk.message_start_time = min(chunk.message_start_time, lo)
        chunk.message_end_time = max(chunk.message_end_time, hi)
        storage.message_start_time = min(storage.message_start_time, lo)
        storage.message_end_time = max(storage.message_end_time, hi)
        storage.channel_stats[connection.id] += m
        w.counts[connection.id] += m
        w.min_timestamp, w.max_timestamp = min(w.min_timestamp, lo), max(w.max_timestamp, hi)
        if chunk.bio.tell() > _CHUNK_BYTES:
            storage.close_chunk()
        k += m


def write_bag(p: Program, folder: Path, *, bulk: bool = True) -> None:
    """The bag, into a new ``folder`` (``bulk``: the big messages serialized and written
    at once, :func:`trajectory_cdr` and :func:`write_many`; False: one rosbags message
    object and ``write`` each, the same bytes)."""
    ts = get_typestore(STORE)
    td = p.timed
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Bool = ts.types["std_msgs/msg/Bool"]
    frames = joint_state_frames(ts, p)
    t_ns = np.rint(td.time * 1e9).astype(np.int64)
    with Writer(folder, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        js = w.add_connection("/joint_states", JointState.__msgtype__, typestore=ts)
        spray = w.add_connection("/spray", Bool.__msgtype__, typestore=ts)
        traj = w.add_connection("/joint_trajectory", TRAJECTORY, typestore=ts)
        if bulk:
            w.write(traj, 0, trajectory_cdr(ts, p))
        else:
            w.write(traj, 0, ts.serialize_cdr(trajectory_message(ts, p), TRAJECTORY))
        for t, on in spray_events(p):
            w.write(spray, round(t * 1e9), ts.serialize_cdr(Bool(data=on), Bool.__msgtype__))
        if bulk:
            write_many(w, js, t_ns, frames)
        else:
            for k, t in enumerate(t_ns.tolist()):
                w.write(js, t, frames[k].data)


def render(p: Program) -> dict[str, bytes]:
    """The bag's files (``metadata.yaml`` and the mcap), relative to its folder."""
    name = p.program_name("rosbag2", max_len=200)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / name
        write_bag(p, folder)
        return {f.name: f.read_bytes() for f in sorted(folder.iterdir())}


FORMAT = register(
    Format(
        name="rosbag2",
        suffixes=("",),
        description="ROS 2 bag (mcap): /joint_states per timed sample, /spray, /joint_trajectory",
        render=render,
        folder=True,
        all_samples=True,
        loads_with="ros2 bag info FOLDER; ros2 bag play FOLDER; Foxglove: open the .mcap",
    )
)

__all__ = [
    "FORMAT",
    "joint_state_frames",
    "render",
    "trajectory_cdr",
    "trajectory_message",
    "write_bag",
    "write_many",
]
