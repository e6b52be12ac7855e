"""The long-plan speed-ups of the ROS formats write what the plain way writes: the goal's
numbers (ff3d.export.numtext) are each value to 1e-9, never in exponent form; the bag's
big messages, serialized and written at once, are byte for byte the bag rosbags writes
one message object at a time (also across its 1 MiB chunks)."""

from __future__ import annotations

import re
from decimal import ROUND_HALF_EVEN, Decimal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore

from ff3d.errors import ExportError
from ff3d.export import controllers, rosbag2
from ff3d.export.numtext import decimal_field, integer_field, rows_text, vector_field
from ff3d.export.ros2 import duration, durations
from ff3d.export.writers import get_format
from ff3d.kinematics.profile import joint_limits


def _texts(field: np.ndarray) -> list[str]:
    return rows_text([field, "\n"], len(field)).decode().split("\n")[:-1]


def test_decimals_are_each_value_rounded_positionally() -> None:
    rng = np.random.default_rng(7)
    x = rng.normal(size=20_000) * 10.0 ** rng.integers(-12, 6, 20_000)
    x = np.concatenate([x, [0.0, -0.0, 1.0, -1.0, 0.5e-9, -0.5e-9, 1.5e-9, 2.5e-9, -4e-10,
                            0.1, 123456789.5, 999999999.9999999]])  # fmt: skip
    texts = _texts(decimal_field(x[:, None])[:, 0])
    for v, text in zip(x, texts):
        assert re.fullmatch(r"-?(0|[1-9]\d*)\.\d+", text), (
            text
        )  # never 1e-05: YAML 1.1 reads a string
        assert text.endswith(".0") or not text.endswith("0"), text
        want = Decimal(float(np.rint(v * 1e9))) / Decimal(10**9)  # the rounded value...
        want = want.quantize(Decimal("1e-9"), rounding=ROUND_HALF_EVEN)
        assert Decimal(text) == want or Decimal(text) == -want == 0, (v, text)
    assert texts[-12:-6] == ["0.0", "0.0", "1.0", "-1.0", "0.0", "0.0"]  # -0.5e-9 -> 0.0
    assert texts[-6:-4] == ["0.000000002", "0.000000002"]  # half to even at the last place
    assert yaml.safe_load("[" + ", ".join(texts[:500]) + "]") == pytest.approx(x[:500], abs=5e-10)


def test_integers_vectors_and_refusals() -> None:
    assert (
        rows_text(["<", integer_field(np.array([0, 7, 10, 200000001]), ">")], 4)
        == b"<0><7><10><200000001>"
    )
    v = np.array([[1.5, -0.25, 0.0], [3.0, 2e-7, -1e-10]])
    assert rows_text(["[", vector_field(v), ";"], 2) == b"[1.5, -0.25, 0.0];[3.0, 0.0000002, 0.0];"
    with pytest.raises(ExportError, match="nan"):
        decimal_field(np.array([1.0, np.nan]))
    with pytest.raises(ExportError, match=r"2000000000\.0"):
        decimal_field(np.array([2e9]))
    t = np.array([0.0, 0.2000000005, 1.9999999996, 12.5, 3.0000000015])
    sec, ns = durations(t)
    assert list(zip(sec.tolist(), ns.tolist())) == [duration(x) for x in t]


@pytest.fixture(scope="module")
def bag_program(coverage_doc: dict[str, Any]):  # type: ignore[no-untyped-def]
    robot, profile = controllers.plan_robot(coverage_doc, ())
    limits = joint_limits(robot.velocity_limits, profile, names=robot.joint_names)
    td, _ = controllers.plan_timed_trajectory(coverage_doc, limits)
    fmt = get_format("rosbag2")
    spec = controllers.export_spec(coverage_doc)
    return controllers.build_program(coverage_doc, fmt, robot, profile, td, spec)


def _bag_bytes(folder: Path) -> dict[str, bytes]:
    return {f.name.replace(folder.name, "BAG"): f.read_bytes().replace(folder.name.encode(), b"BAG") for f in folder.iterdir()}  # fmt: skip


def test_the_trajectory_message_is_rosbags_own_serialization(bag_program) -> None:  # type: ignore[no-untyped-def]
    ts = get_typestore(rosbag2.STORE)
    want = bytes(ts.serialize_cdr(rosbag2.trajectory_message(ts, bag_program), rosbag2.TRAJECTORY))
    got = rosbag2.trajectory_cdr(ts, bag_program)
    assert got == want and len(got) > 100 * bag_program.timed.n_steps
    back = ts.deserialize_cdr(got, rosbag2.TRAJECTORY)
    assert len(back.points) == bag_program.timed.n_steps
    np.testing.assert_array_equal(back.points[-1].positions, bag_program.timed.joints[-1])


def test_the_bag_written_at_once_is_the_bag_written_message_by_message(
    bag_program, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    rosbag2.write_bag(bag_program, tmp_path / "fast")
    rosbag2.write_bag(bag_program, tmp_path / "slow", bulk=False)
    fast, slow = _bag_bytes(tmp_path / "fast"), _bag_bytes(tmp_path / "slow")
    assert set(fast) == {"metadata.yaml", "BAG.mcap"} and fast == slow


def test_many_messages_fill_chunks_as_rosbags_does(tmp_path: Path) -> None:
    """3000 messages of 1000 bytes: three chunks of rosbags' 1 MiB, the same bytes."""
    ts = get_typestore(rosbag2.STORE)
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 256, size=(3000, 1000), dtype=np.uint8)
    t_ns = np.cumsum(rng.integers(1, 10**7, size=3000)).astype(np.int64)
    for name, bulk in (("fast", True), ("slow", False)):
        with Writer(tmp_path / name, version=8, storage_plugin=StoragePlugin.MCAP) as w:
            c = w.add_connection("/raw", "std_msgs/msg/Bool", typestore=ts)
            w.write(c, 5, bytes(ts.serialize_cdr(ts.types["std_msgs/msg/Bool"](data=True), "std_msgs/msg/Bool")))  # fmt: skip
            if bulk:
                rosbag2.write_many(w, c, t_ns, frames)
            else:
                for t, f in zip(t_ns.tolist(), frames):
                    w.write(c, t, f.tobytes())
    fast, slow = _bag_bytes(tmp_path / "fast"), _bag_bytes(tmp_path / "slow")
    assert fast == slow and len(fast["BAG.mcap"]) > 3_000_000
