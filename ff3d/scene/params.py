"""The tunable parameters of a scene, one declaration each.

Every parameter a user tunes (in a scene file, the browser app's widgets, a REST
override, a sweep) is one :class:`Param` row in :data:`PARAMS`: where it lives in the
scene (``planner.speed_mps``, ``stream.length_m``, ``fields[].kf``), its label, its SI
unit (and the unit the app shows it in), its valid range, the app widget's range and
step, and the paper's equation. The scene reader validates by these rows, the scene
writer writes by them, the app builds its widgets and applies their edits by them, and
the REST API builds its override model from them: adding a parameter is one row here
(and the field in :mod:`ff3d.scene.model` that holds it).

One name per quantity: the dotted path is the dataclass attribute path and the key in
scene files (``ff3d-scene/2``) and REST overrides alike. The names of ``ff3d-scene/1``
(``speed``, ``length``...) are kept in :attr:`Param.v1_key` to read old files.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

from ff3d.errors import SceneError, shown
from ff3d.scene.model import (
    MAX_STEPS,
    FieldConfig,
    PlannerConfig,
    Scene,
    SprayConfig,
    StreamConfig,
)

Group = Literal["planner", "stream", "fields", "spray"]
Kind = Literal["float", "int", "bool", "choice"]

_CONFIG: dict[str, type] = {
    "planner": PlannerConfig,
    "stream": StreamConfig,
    "fields": FieldConfig,
    "spray": SprayConfig,
}


def to_float(value: int | float) -> float:
    """``float(value)``; an integer beyond float64's range (``10**400``, which ``float``
    refuses with an OverflowError) is an infinity of its sign, so that the range checks
    refuse it as not finite."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


@dataclass(frozen=True, kw_only=True)
class Param:
    """One tunable parameter.

    Attributes:
        group: ``planner``, ``stream`` or ``fields`` (one value per protected link).
        key: the attribute of the group's config and the key in scene files and REST
            overrides (``speed_mps``).
        label: what the app calls it (``v_p spot speed``).
        unit: its SI unit (``m/s``; ``""`` for a ratio).
        kind: ``float``, ``int``, ``bool`` or ``choice``.
        lo, hi: the valid range (None: unbounded); ``lo_open`` excludes ``lo`` itself.
        choices: the values of a ``choice``.
        required: a scene file must give it (protected links' Kf, Kp, Er).
        equation: where the paper defines it (``eq. 18``).
        doc: one sentence for tooltips and the API schema.
        gui: the app shows a widget for it.
        gui_lo, gui_hi, gui_step: the widget's range and step, in ``display_unit``.
        display_unit, display_scale: the unit the app shows and takes it in, and the
            factor from SI to it (mm/s: 1000).
        v1_key: its key in ``ff3d-scene/1`` files, if it was another.
    """

    group: Group
    key: str
    label: str
    unit: str = ""
    kind: Kind = "float"
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    required: bool = False
    equation: str = ""
    doc: str = ""
    gui: bool = True
    gui_lo: float | None = None
    gui_hi: float | None = None
    gui_step: float | None = None
    display_unit: str | None = None
    display_scale: float = 1.0
    v1_key: str | None = None

    @property
    def path(self) -> str:
        """The dotted scene path: ``planner.speed_mps``, ``fields[].kf``."""
        return (
            f"{self.group}[].{self.key}" if self.group == "fields" else f"{self.group}.{self.key}"
        )

    @property
    def default(self) -> Any:
        """The value a scene gets without it (the config dataclass's default)."""
        for f in dataclasses.fields(_CONFIG[self.group]):
            if f.name == self.key:
                return f.default
        raise AssertionError(f"{self.path}: no such config field")  # the table is wrong

    @property
    def shown_unit(self) -> str:
        return self.unit if self.display_unit is None else self.display_unit

    def to_display(self, value: float) -> float:
        return value * self.display_scale

    def from_display(self, value: float) -> float:
        return value / self.display_scale

    def check(
        self,
        value: Any,
        where: str | None = None,
        source: str | None = None,
        *,
        display: bool = False,
    ) -> Any:
        """``value`` as this parameter's type in SI, or a :class:`SceneError` naming
        ``where`` (default: the path) and what is wrong.

        ``display=True`` takes a number in the display unit (what the app's input shows)
        and words a refusal in it too (``must be > 0 mm/s, got -5 mm/s``); files and the
        API give SI, and their errors say SI (``... m/s``).
        """
        where = where or self.path

        def fail(msg: str) -> None:
            raise SceneError(where, msg, source)

        if self.kind == "bool":
            if not isinstance(value, bool):
                fail(f"expected true or false, got {shown(value)}")
            return bool(value)
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                fail(f"must be one of {', '.join(self.choices)}; got {shown(value)}")
            return str(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(f"expected a number, got {shown(value)}")
        given = to_float(value)
        x = self.from_display(given) if display else given
        scale = self.display_scale if display else 1.0
        unit = f" {self.shown_unit if display else self.unit}".rstrip()

        def q(v: float) -> str:
            return f"{v * scale:g}{unit}"

        if not math.isfinite(x):
            fail(f"must be finite, got {shown(value)}")
        if self.kind == "int" and x != int(x):
            fail(f"expected an integer, got {shown(value)}")
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            fail(f"must be {'>' if self.lo_open else '>='} {q(self.lo)}, got {q(x)}")
        if self.hi is not None and x > self.hi:
            fail(f"must be <= {q(self.hi)}, got {q(x)}")
        return int(x) if self.kind == "int" else x


PARAMS: tuple[Param, ...] = (
    # -- the step loop (the paper's section 4 values are the defaults) ------------------
    Param(
        group="planner", key="speed_mps", label="v_p spot speed", unit="m/s",
        lo=0.0, lo_open=True, hi=10.0, equation="eqs 15-17",
        doc="spot speed along the path",
        gui_lo=1.0, gui_hi=1000.0, gui_step=1.0, display_unit="mm/s", display_scale=1e3,
        v1_key="speed",
    ),
    Param(
        group="planner", key="dt_s", label="dt step", unit="s",
        lo=0.0, lo_open=True, hi=10.0, equation="eq. 18",
        doc="the planner's time step",
        gui_lo=0.005, gui_hi=1.0, gui_step=0.005, v1_key="dt",
    ),
    Param(
        group="planner", key="km", label="Km mass factor", unit="rad/(moment·s²)",
        lo=0.0, lo_open=True, equation="eq. 18",
        doc="the stream's mass factor: rotation per unit moment and step",
        gui_lo=0.01, gui_hi=100.0, gui_step=0.1,
    ),
    Param(
        group="planner", key="ksp", label="Ksp spring", unit="moment/rad",
        lo=0.0, equation="eq. 13",
        doc="the restoring spring: moment per radian off the planned orientation",
        gui_lo=0.0, gui_hi=100.0, gui_step=0.1,
    ),
    Param(
        group="planner", key="moment_mode", label="Moment mode", kind="choice",
        choices=("switch", "sum", "damped"), equation="eq. 14",
        doc="switch: the spring acts only while no force does; sum: always both; damped: "
        "both, and the stream turns with an angular velocity slowed by the damper Kd",
    ),
    Param(
        group="planner", key="kd", label="Kd damper", unit="moment·s/rad",
        lo=0.0, equation="eq. 18, damped",
        doc="the damped mode's damper: moment per rad/s of the stream's angular velocity",
        gui_lo=0.0, gui_hi=200.0, gui_step=0.5,
    ),
    Param(
        group="planner", key="joint_limit_gain", label="Kjl joint-limit field",
        unit="moment", lo=0.0, equation="eq. 7 on a joint",
        doc="the joint-limit field's torque at a joint's limit (0: off, as the paper)",
        gui_lo=0.0, gui_hi=200.0, gui_step=0.5,
    ),
    Param(
        group="planner", key="joint_limit_margin_rad", label="Joint-limit margin",
        unit="rad", lo=0.0, lo_open=True, hi=3.0, equation="eq. 7 on a joint",
        doc="the joint-limit field acts on a joint this close to a limit",
        gui_lo=0.01, gui_hi=1.0, gui_step=0.01,
    ),
    Param(
        group="planner", key="coat_speed", label="Speed for the coat", kind="bool",
        equation="coat: speed control",
        doc="a coverage path's spot speed per step, set so that the film stays on target "
        "where the fields tilt the stream (the plan is re-planned with it)",
    ),
    Param(
        group="planner", key="coat_speed_min", label="Coat speed at least",
        lo=0.05, hi=1.0, equation="coat: speed control",
        doc="the speed control's slowest spot speed, as a fraction of v_p",
        gui_lo=5.0, gui_hi=100.0, gui_step=5.0, display_unit="% of v_p", display_scale=100.0,
    ),
    Param(
        group="planner", key="coat_speed_max", label="Coat speed at most",
        lo=1.0, hi=10.0, equation="coat: speed control",
        doc="the speed control's fastest spot speed, as a fraction of v_p",
        gui_lo=100.0, gui_hi=400.0, gui_step=5.0, display_unit="% of v_p", display_scale=100.0,
    ),
    Param(
        group="planner", key="fields", label="Force fields on", kind="bool",
        doc="false plans with the force fields off, to show what they avoid",
    ),
    Param(
        group="planner", key="max_steps", label="Most steps", kind="int",
        lo=1, hi=MAX_STEPS, doc="refuse paths longer than this many steps", gui=False,
    ),
    # -- the stream link ---------------------------------------------------------------
    Param(
        group="stream", key="length_m", label="Stream length", unit="m",
        lo=0.01, hi=5.0, equation="eq. 20",
        doc="nozzle to spot (a variable stream's nominal length)",
        gui_lo=50.0, gui_hi=2000.0, gui_step=5.0, display_unit="mm", display_scale=1e3,
        v1_key="length",
    ),
    Param(
        group="stream", key="shorten_m", label="Stream may shorten by", unit="m",
        lo=0.0, hi=0.5, equation="eq. 20, variable",
        doc="how much shorter than its nominal length the stream may become (0 and "
        "lengthen 0: a fixed stream)",
        gui_lo=0.0, gui_hi=500.0, gui_step=5.0, display_unit="mm", display_scale=1e3,
    ),
    Param(
        group="stream", key="lengthen_m", label="Stream may lengthen by", unit="m",
        lo=0.0, hi=0.5, equation="eq. 20, variable",
        doc="how much longer than its nominal length the stream may become",
        gui_lo=0.0, gui_hi=500.0, gui_step=5.0, display_unit="mm", display_scale=1e3,
    ),
    Param(
        group="stream", key="length_ksp", label="Ksl length spring", unit="moment",
        lo=0.0, equation="eq. 13 on the length",
        doc="pulls a variable stream back to its nominal length: per unit of stretch "
        "(length / nominal - 1)",
        gui_lo=0.0, gui_hi=1000.0, gui_step=0.5,
    ),
    Param(
        group="stream", key="spot_margin_m", label="Spot margin", unit="m",
        lo=0.0, doc="the stream's second focus stops this far short of the spot",
        gui=False, display_unit="mm", display_scale=1e3, v1_key="spot_margin",
    ),
    # -- each protected link's field ---------------------------------------------------
    Param(
        group="fields", key="kf", label="Kf max force", lo=0.0, lo_open=True,
        required=True, equation="eq. 7",
        doc="the repulsive force at D_min (the planner's force unit)",
        gui_lo=0.01, gui_hi=1000.0, gui_step=0.5,
    ),
    Param(
        group="fields", key="kp", label="Kp D_min ratio", lo=1.0, lo_open=True, hi=10.0,
        required=True, equation="eq. 6", doc="D_min is the ellipsoid Cx = Kp",
        gui_lo=1.001, gui_hi=10.0, gui_step=0.005,
    ),
    Param(
        group="fields", key="er", label="Er shell ratio", lo=0.0, lo_open=True, hi=10.0,
        required=True, equation="eq. 5", doc="D_max is the ellipsoid Cx = Kp + Er",
        gui_lo=0.001, gui_hi=10.0, gui_step=0.005,
    ),
    Param(
        group="fields", key="er_mode", label="Er mode", kind="choice",
        choices=("fixed", "speed"), equation="eq. 5",
        doc="fixed, or speed: Er = max(er_floor, |v(p1)| / v_max)", gui=False,
    ),
    Param(
        group="fields", key="er_floor", label="Er floor", lo=0.0, lo_open=True, hi=10.0,
        equation="eq. 5", doc="lower bound of the speed-scaled Er (eq. 7 divides by Er)",
        gui=False,
    ),
    Param(
        group="fields", key="v_max_mps", label="v_max", unit="m/s", lo=0.0, lo_open=True,
        equation="eq. 5", doc="the link speed at which the speed-scaled Er reaches 1",
        gui=False, v1_key="v_max",
    ),
    Param(
        group="fields", key="transfer", label="Transfer", kind="choice",
        choices=("direct", "perpendicular", "none"), equation="eqs 9-11",
        doc="how the force turns the stream: direct (r x F), perpendicular (the part "
        "along the link dropped), none (observed only)",
        gui=False,
    ),
    # -- the spray gun and the coat it should lay (docs/coverage.md) -------------------
    Param(
        group="spray", key="model", label="Spray model", kind="choice",
        choices=("beta", "gaussian", "elliptic_beta"), equation="coat: the spray models",
        doc="beta: a round spray with the beta profile; gaussian: a truncated Gaussian; "
        "elliptic_beta: a fan (double beta), long along the nozzle's x axis",
    ),
    Param(
        group="spray", key="width_m", label="Spray width", unit="m",
        lo=0.0, lo_open=True, hi=5.0, equation="coat: R = width / 2",
        doc="the spray's diameter (a fan's length) at the nominal standoff, the stream length",
        gui_lo=5.0, gui_hi=1000.0, gui_step=1.0, display_unit="mm", display_scale=1e3,
    ),
    Param(
        group="spray", key="depth_m", label="Fan depth", unit="m",
        lo=0.0, lo_open=True, hi=5.0, equation="coat: elliptic beta, b = depth / 2",
        doc="elliptic_beta: the fan's short diameter at the nominal standoff",
        gui_lo=1.0, gui_hi=1000.0, gui_step=1.0, display_unit="mm", display_scale=1e3,
    ),
    Param(
        group="spray", key="beta", label="Beta exponent", lo=1.0, hi=20.0,
        equation="coat: (1 - r²/R²)^(β-1)",
        doc="the beta profile's exponent (elliptic_beta: along the fan); larger is peakier",
        gui_lo=1.0, gui_hi=10.0, gui_step=0.1,
    ),
    Param(
        group="spray", key="beta2", label="Beta across the fan", lo=1.0, hi=20.0,
        equation="coat: elliptic beta, β2",
        doc="elliptic_beta: the exponent across the fan",
        gui_lo=1.0, gui_hi=10.0, gui_step=0.1,
    ),
    Param(
        group="spray", key="sigma_m", label="Gaussian sigma", unit="m",
        lo=0.0, lo_open=True, hi=5.0, equation="coat: gaussian",
        doc="gaussian: the profile's standard deviation at the nominal standoff",
        gui_lo=1.0, gui_hi=500.0, gui_step=0.5, display_unit="mm", display_scale=1e3,
    ),
    Param(
        group="spray", key="flow_lpm", label="Paint flow", unit="L/min",
        lo=0.0, lo_open=True, hi=100.0, equation="coat: Q = flow · solids · TE",
        doc="wet paint through the gun", gui_lo=0.001, gui_hi=5.0, gui_step=0.001,
    ),
    Param(
        group="spray", key="solids", label="Volume solids", lo=0.0, lo_open=True, hi=1.0,
        equation="coat: Q = flow · solids · TE",
        doc="the paint's volume fraction of solids: dry film per wet volume",
        gui_lo=5.0, gui_hi=100.0, gui_step=1.0, display_unit="%", display_scale=100.0,
    ),
    Param(
        group="spray", key="transfer_efficiency", label="Transfer efficiency",
        lo=0.0, lo_open=True, hi=1.0, equation="coat: Q = flow · solids · TE",
        doc="the fraction of the paint that reaches the surface",
        gui_lo=5.0, gui_hi=100.0, gui_step=1.0, display_unit="%", display_scale=100.0,
    ),
    Param(
        group="spray", key="target_dry_um", label="Target dry film", unit="µm",
        lo=0.0, lo_open=True, hi=100_000.0, equation="coat: within tolerance",
        doc="the dry film thickness wanted",
        gui_lo=1.0, gui_hi=2000.0, gui_step=1.0,
    ),
    Param(
        group="spray", key="tolerance", label="Film tolerance", lo=0.0, lo_open=True,
        hi=1.0, equation="coat: within tolerance",
        doc="the accepted deviation from the target, as a fraction of it (0.2: ±20 %)",
        gui_lo=1.0, gui_hi=100.0, gui_step=1.0, display_unit="%", display_scale=100.0,
    ),
)  # fmt: skip

_BY_PATH = {p.path: p for p in PARAMS}


def param(path: str) -> Param:
    """The row of a dotted path (``planner.speed_mps``, ``fields[].kf``)."""
    try:
        return _BY_PATH[path]
    except KeyError:
        raise SceneError(
            path, f"not a tunable parameter; parameters: {', '.join(_BY_PATH)}"
        ) from None


def group(name: Group) -> tuple[Param, ...]:
    """The rows of one group, in table order."""
    return tuple(p for p in PARAMS if p.group == name)


def get_value(scene: Scene, p: Param, field_name: str | None = None) -> Any:
    """The parameter's value in ``scene`` (``field_name``: which protected link)."""
    return getattr(_config(scene, p, field_name), p.key)


def with_value(
    scene: Scene, p: Param, value: Any, field_name: str | None = None, *, display: bool = False
) -> Scene:
    """``scene`` with the parameter set to ``value`` (checked against its range; the
    error names the field, e.g. ``fields[1].kp``). ``display``: ``value`` is in the
    row's display unit (see :meth:`Param.check`)."""
    if p.group == "fields":
        i = _field_index(scene, field_name)
        v = p.check(value, f"fields[{i}].{p.key}", scene.source, display=display)
        fields = list(scene.fields)
        fields[i] = dataclasses.replace(fields[i], **{p.key: v})
        return scene.replace(fields=tuple(fields))
    v = p.check(value, p.path, scene.source, display=display)
    cfg = getattr(scene, p.group)
    return scene.replace(**{p.group: dataclasses.replace(cfg, **{p.key: v})})


def _field_index(scene: Scene, field_name: str | None) -> int:
    for i, f in enumerate(scene.fields):
        if f.name == field_name:
            return i
    names = ", ".join(f.name for f in scene.fields)
    raise SceneError("fields", f"no protected link {field_name!r}; fields: {names}", scene.source)


def _config(scene: Scene, p: Param, field_name: str | None) -> Any:
    if p.group == "fields":
        return scene.fields[_field_index(scene, field_name)]
    return getattr(scene, p.group)


__all__ = ["PARAMS", "Param", "get_value", "group", "param", "with_value"]
