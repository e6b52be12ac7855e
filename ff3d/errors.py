"""The errors that are the user's mistake, as types.

Everything a user can get wrong (a scene file, a field's value, a file name, a URDF, a
mesh, a pose the arm cannot reach) raises an :class:`InputError`. The command line, the
browser app and the REST API decide by that type alone what to show as the user's
error; any other exception is a bug: it is logged with its traceback and the user is
told that an internal error happened (:func:`user_message`, :func:`log_bug`).

``field`` is the dotted path of the bad field when there is one
(``obstacles[2].box.size[1]``), ``source`` the file or request it came from.
"""

from __future__ import annotations

import logging
import reprlib
import traceback
from typing import Any

_SHOWN = reprlib.Repr()
_SHOWN.maxstring = _SHOWN.maxother = _SHOWN.maxlong = 60
_SHOWN.maxlevel, _SHOWN.maxlist, _SHOWN.maxdict = 3, 6, 4


def shown(value: Any) -> str:
    """``repr(value)`` cut to at most about 80 characters, for an error message: a 10 MB
    string, a 400-digit number or a list whose aliases repeat it a billion times is shown
    by its start (``'xxxx...xxx'``, ``[[1, 2, ...], ...]``), never walked whole."""
    return _SHOWN.repr(value)


class InputError(ValueError):
    """Input that cannot be used; the message says what and where.

    Attributes:
        field: dotted path of the bad field (``""`` when the error is about the whole
            input).
        message: what is wrong, without the field and source.
        source: the file or request the input came from, or None.
    """

    def __init__(self, message: str, *, field: str = "", source: str | None = None):
        self.field = field
        self.message = message
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}" if field else f"{where}{message}")


class SceneError(InputError):
    """A scene that cannot be used; ``field`` is the dotted path of the bad field."""

    def __init__(self, field: str, message: str, source: str | None = None):
        super().__init__(message, field=field, source=source)


class PlanError(InputError):
    """A scene that cannot be planned at all (before any step)."""


class MeshError(InputError):
    """A mesh that holds no usable triangles (empty, NaN vertices, bad indices)."""


class CloudError(InputError):
    """A point cloud that cannot be used (unreadable, empty, non-finite, absurdly scaled)."""


class CloudScaleError(CloudError):
    """A cloud whose size or spacing says its unit (``cloud.scale``) is wrong."""


class CloudTooLarge(CloudError):
    """A scan holding more points than its reader was allowed to read."""


class RobotModelError(InputError):
    """A URDF that cannot serve as a serial-chain arm model."""


class ProfileError(InputError):
    """A robot profile (``robots/<name>/profile.yaml``) that cannot be used; ``field`` is
    the bad field (``acceleration_rad_s2[2]``)."""


class TimingError(InputError):
    """A path the time law cannot time (limits that leave no admissible speed)."""


class ExportError(InputError):
    """A plan that cannot be exported as asked (a collision or limit violation without
    ``force``, a robot that cannot be found, a name or I/O number the controller refuses)."""


class DataPathError(InputError):
    """A file name that cannot be served from a data folder."""


class NotFound(DataPathError):
    """The name is well formed and inside its folder, but nothing is there."""


class Escapes(DataPathError):
    """The name is absolute, leaves its folder (``..``, a link) or is not a valid name."""


class IKError(InputError):
    """No usable IK solution. ``reason`` is one of ``ff3d.kinematics.ik.IK_REASONS``' values."""

    reason = "ik"


class InvalidPoseError(IKError):
    """A pose with NaN/inf entries or a rotation that is not orthonormal."""

    reason = "invalid pose"


class UnreachableError(IKError):
    """The wrist centre is outside the arm's workspace; ``distance_m`` says by how much."""

    reason = "out of reach"

    def __init__(self, message: str, distance_m: float):
        super().__init__(message)
        self.distance_m = distance_m


class JointLimitError(IKError):
    """Every solution breaks a joint limit; ``joint`` names the one nearest to fitting."""

    reason = "joint limit"

    def __init__(self, message: str, joint: str, value: float):
        super().__init__(message)
        self.joint = joint
        self.value = value


class SingularError(IKError):
    """Infinitely many solutions and no previous configuration to choose by."""

    reason = "singular"


def is_input_error(e: BaseException) -> bool:
    """True for the user's mistakes, False for bugs."""
    return isinstance(e, InputError)


def user_message(e: BaseException) -> str:
    """What a user is shown for an exception: an input error's own message, or, for a
    bug, a short note that points to the server log (never a traceback)."""
    if isinstance(e, InputError):
        return str(e)
    return f"internal error ({type(e).__name__}: {e}); details are in the log"


def log_bug(e: BaseException, logger: logging.Logger | None = None) -> None:
    """Log an exception that is not the user's mistake, with its traceback."""
    (logger or logging.getLogger("ff3d")).error(
        "internal error: %s", "".join(traceback.format_exception(e))
    )


def report(e: BaseException, logger: logging.Logger | None = None) -> str:
    """:func:`user_message`, after logging a bug with :func:`log_bug` (input errors are
    not logged: they are the user's, and the user sees them)."""
    if not isinstance(e, InputError):
        log_bug(e, logger)
    return user_message(e)


__all__ = [
    "CloudError",
    "CloudScaleError",
    "CloudTooLarge",
    "DataPathError",
    "Escapes",
    "ExportError",
    "IKError",
    "InputError",
    "InvalidPoseError",
    "JointLimitError",
    "MeshError",
    "NotFound",
    "PlanError",
    "ProfileError",
    "RobotModelError",
    "SceneError",
    "SingularError",
    "TimingError",
    "UnreachableError",
    "is_input_error",
    "log_bug",
    "report",
    "shown",
    "user_message",
]
