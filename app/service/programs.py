"""Controller programs for the faces: a timed plan exported to a controller's format
(:func:`ff3d.export.controllers.export_plan`) and packed as one download, what ``POST
/export`` answers and the app's "Download program" sends.

A program of one file is sent as itself (its media type and name); one of several
(KRL's ``.src`` and ``.dat``, a ROS 2 goal and its spray events, a bag's folder) as a
zip of them. A plan without a verified ``timed`` block is refused with what to do
(:func:`timed_problem`), as is everything the export refuses, at the request's field.
:func:`export_item` is the worker's job for ``POST /export``: a plan document exported,
or a plan request planned timed first (:func:`app.service.planning.plan_request`).
"""

from __future__ import annotations

import io
import json
import logging
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from pydantic import BaseModel, ConfigDict, Field

from app.service.errors import ApiError, InvalidInput, Loc
from app.service.planning import ItemResult, plan_request
from app.service.schemas import PlanRequest
from app.service.settings import PlanLimits
from ff3d.errors import InputError, ProfileError, TimingError, report

log = logging.getLogger("ff3d.api")

PLAN_FORMAT = "ff3d-plan/1"
ZIP = "application/zip"
#: A file's media type by its suffix (a controller program is text).
MEDIA_TYPES = {".csv": "text/csv", ".yaml": "application/yaml", ".mcap": "application/octet-stream"}
TEXT = "text/plain"
#: Files larger than this go into a zip as they are (deflating 40 MB costs a second).
DEFLATE_UP_TO = 8 * 1024 * 1024


class ExportRefused(InvalidInput):
    """A plan the export refuses (a failed check without ``force``, no verified timed
    trajectory, a robot that cannot be found or differs, a setting the controller
    refuses, an unknown format)."""

    error_type = "export_refused"


class ExportRequest(BaseModel):
    """``POST /export``: a timed plan (or a plan request, planned timed first) to a format."""

    model_config = ConfigDict(extra="forbid")

    plan: dict[str, Any] | None = Field(
        None,
        description="a timed plan document (`POST /plan` with `timed: true`, or the file "
        "`ff3d plan --timed --out` writes)",
    )
    request: PlanRequest | None = Field(
        None, description="a `POST /plan` body: planned, timed and checked first"
    )
    format: str = Field(description="a format of `GET /export/formats` (rapid, krl, ...)")
    force: bool = Field(
        False,
        description="export a plan that failed its checks, with a warning at the top of "
        "the program listing what failed",
    )
    speed_scale: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        description="every limit of the time law scaled (commissioning: 0.1-0.25); another "
        "than the plan's re-times it on the same checked path; default the plan's "
        "`export.speed_scale`",
    )

    station: int | None = Field(
        None,
        ge=0,
        description="with `plan` a job's file (`ff3d-cover/1`, `POST /cover` with `timed: "
        "true`): the index of the station whose plan to write",
    )

    def as_item(self) -> dict[str, Any]:
        """The request as a worker runs it (plain data).

        Raises:
            InvalidInput: neither or both of ``plan`` and ``request``.
        """
        if (self.plan is None) == (self.request is None):
            which = "both" if self.plan is not None else "neither"
            raise InvalidInput(["body", "plan"], f"give `plan` (a timed plan document) or `request` (a plan request to plan first), not {which}")  # fmt: skip
        return {
            "plan": self.plan,
            "request": None if self.request is None else self.request.as_item(),
            "format": self.format,
            "force": self.force,
            "speed_scale": self.speed_scale,
            "station": self.station,
        }


#: ``POST /export`` request examples (the OpenAPI page's).
EXPORT_EXAMPLES: dict[str, dict[str, Any]] = {
    "plan first": {
        "summary": "A plan request, planned, timed and checked, as a KUKA program",
        "value": {"request": {"scene": "coverage_ceiling"}, "format": "krl"},
    },
    "commissioning": {
        "summary": "An ABB module at a quarter of the speed",
        "value": {
            "request": {"scene": "abb_irb4600_wall"},
            "format": "rapid",
            "speed_scale": 0.25,
        },
    },
}


class FormatInfo(BaseModel):
    name: str = Field(description="what `format` takes")
    description: str
    suffixes: list[str] = Field(description='the files\' suffixes (`""`: a folder)')
    files: str = Field(description="`one` file, `several` (sent as a zip) or a `folder` (zip)")
    media_type: str = Field(description="what `POST /export` answers with")
    every_sample: bool = Field(description="every timed sample (ROS, CSV), or the kept targets")
    loads_with: str = Field(description="how the output is loaded on the robot")


class FormatList(BaseModel):
    formats: list[FormatInfo]


def format_table() -> list[FormatInfo]:
    """Every export format (``GET /export/formats``, the app's dropdown), in the order
    :func:`ff3d.export.writers.formats` lists them."""
    from ff3d.export.writers import formats

    out = []
    for f in formats().values():
        files = "folder" if f.folder else "one" if len(f.suffixes) == 1 else "several"
        media = ZIP if files != "one" else MEDIA_TYPES.get(f.suffixes[0], TEXT)
        out.append(FormatInfo(name=f.name, description=f.description, suffixes=list(f.suffixes),
                              files=files, media_type=media, every_sample=f.all_samples,
                              loads_with=f.loads_with))  # fmt: skip
    return out


@dataclass(frozen=True)
class Download:
    """One program as a browser or a client receives it: its file name, media type and
    bytes, and the export's numbers (:meth:`ff3d.export.controllers.ExportResult.summary`)."""

    filename: str
    media_type: str
    data: bytes
    summary: dict[str, Any]

    def headers(self) -> tuple[tuple[str, str], ...]:
        """``Content-Disposition`` (its name) and ``X-FF3D-Export`` (the numbers, JSON)."""
        keep = ("format", "files", "targets", "samples", "max_deviation_m", "duration_s", "retimed", "forced")  # fmt: skip
        numbers = json.dumps({k: self.summary.get(k) for k in keep}, separators=(",", ":"))
        return (
            ("Content-Disposition", f'attachment; filename="{self.filename}"'),
            ("X-FF3D-Export", numbers),
        )


def pack(files: Mapping[str, bytes], folder: bool, summary: dict[str, Any]) -> Download:
    """One file as itself; several as a zip (a folder's files inside a folder of the
    program's name)."""
    names = list(files)
    if len(names) == 1 and not folder:
        name = names[0]
        return Download(name, MEDIA_TYPES.get(Path(name).suffix, TEXT), files[name], summary)
    stem = _stem(names)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in sorted(names):
            data = files[name]
            how = zipfile.ZIP_DEFLATED if len(data) <= DEFLATE_UP_TO else zipfile.ZIP_STORED
            z.writestr(f"{stem}/{name}" if folder else name, data, compress_type=how)
    return Download(f"{stem}.zip", ZIP, buf.getvalue(), summary)


def _stem(names: Sequence[str]) -> str:
    """The program's name in its files' names (``NAME.src``, ``NAME.spray.yaml``, a
    bag's ``NAME.mcap`` beside ``metadata.yaml``)."""
    own = [n for n in names if n != "metadata.yaml"] or list(names)
    return min(own, key=len).split(".", 1)[0]


def timed_problem(doc: Mapping[str, Any]) -> str | None:
    """Why a plan document cannot be exported without ``force`` for want of its time law
    (no ``timed`` block, or one whose path was never checked), or None."""
    timed = doc.get("timed")
    if not isinstance(timed, Mapping):
        return "the plan has no timed trajectory (it was planned without the time law)"
    if timed.get("verification") is None:
        return "the plan's timed trajectory was not checked exactly between its samples"
    return None


def export_loc(e: InputError, loc: Loc) -> Loc:
    """Where in the request an export's refusal points: the ``format``, the
    ``speed_scale``, a field of the plan (``robot.digest``, ``export.spray_output``,
    ``timed``) or the plan as a whole (a failed check)."""
    f = e.field
    if f in ("format", "speed_scale"):
        return ["body", f]
    if isinstance(e, TimingError):
        return [*loc, "timed"]
    if isinstance(e, ProfileError):
        return [*loc, "robot"]
    if f:
        return [*loc, *f.replace("[", ".").replace("]", "").split(".")]
    return list(loc)


def export_document(
    doc: Any,
    fmt: str,
    *,
    force: bool = False,
    speed_scale: float | None = None,
    loc: Loc | None = None,
    hint: str = "plan it with `timed: true` (POST /plan), or send the plan request as `request`",
) -> Download:
    """A plan document exported to ``fmt`` and packed (:func:`pack`).

    Raises:
        ExportRefused: at ``loc`` (default ``["body", "plan"]``) or the field it is
            about; a plan without a verified timed trajectory says ``hint``.
    """
    from ff3d.export.controllers import export_plan
    from ff3d.export.writers import get_format

    where: Loc = ["body", "plan"] if loc is None else list(loc)
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ExportRefused([*where, "format"], f"expected a {PLAN_FORMAT!r} plan, got {got!r}")
    try:
        folder = get_format(fmt).folder
        problem = timed_problem(doc)
        if problem is not None and not force:
            raise ExportRefused([*where, "timed"], f"{problem}: {hint} (or export with force, with a warning in the program)")  # fmt: skip
        result = export_plan(doc, fmt, force=force, speed_scale=speed_scale)
    except InputError as e:
        plain = e.field and not isinstance(e, (ProfileError, TimingError))  # the loc names it
        raise ExportRefused(export_loc(e, where), e.message if plain else str(e)) from None
    return pack(result.files, folder, result.summary())


def _station_plan(doc: Any, station: int | None) -> tuple[Any, Loc]:
    """The plan to export of a request's ``plan``: itself, or a job's station's, and where
    in the request it is."""
    from ff3d.errors import ExportError
    from ff3d.export.controllers import COVER_FORMAT, load_plan

    is_job = isinstance(doc, dict) and doc.get("format") == COVER_FORMAT
    if not is_job and station is None:
        return doc, ["body", "plan"]
    try:
        one, _ = load_plan(doc, station=station)
    except ExportError as e:
        where = ["body", "station"] if e.field == "station" else ["body", "plan", *filter(None, [e.field])]  # fmt: skip
        raise ExportRefused(where, e.message) from None
    return one, ["body", "plan", "stations", station or 0, "plan"]


class ProgramResult(NamedTuple):
    """An export's answer: its file's bytes, media type and headers (its name, the numbers)."""

    status_code: int
    body: bytes
    media_type: str
    headers: tuple[tuple[str, str], ...]


def export_item(request: Mapping[str, Any], limits: PlanLimits) -> ProgramResult | ItemResult:
    """``POST /export`` in a worker (:meth:`ExportRequest.as_item`): the program, or the
    request's mistake as a 4xx at its field (an :class:`ItemResult`). Never raises (a bug
    is a 500)."""
    try:
        item = request.get("request")
        loc: Loc = ["body", "plan"]
        if item is not None:
            scale = request.get("speed_scale") or item.get("speed_scale")
            try:
                traj = plan_request({**item, "timed": True, "speed_scale": scale}, limits)
            except ApiError as e:  # a plan request's field, inside this request
                e.loc = ["body", "request", *e.loc[1:]]
                raise
            from ff3d.export.plan_file import plan_to_dict

            doc, loc = plan_to_dict(traj, coat_map=False), ["body", "request"]
        else:
            doc, loc = _station_plan(request.get("plan"), request.get("station"))
        d = export_document(
            doc,
            str(request["format"]),
            force=bool(request.get("force", False)),
            speed_scale=request.get("speed_scale"),
            loc=loc,
        )
        return ProgramResult(200, d.data, d.media_type, d.headers())
    except ApiError as e:
        return ItemResult.of(e)
    except Exception as e:
        return ItemResult.bug(f"while exporting: {report(e, log)}")


__all__ = [
    "EXPORT_EXAMPLES",
    "Download",
    "ExportRefused",
    "ExportRequest",
    "FormatInfo",
    "FormatList",
    "ProgramResult",
    "export_document",
    "export_item",
    "export_loc",
    "format_table",
    "pack",
    "timed_problem",
]
