"""What each kind of thing in the 3D view is, and its colour: the legend's rows.

A :class:`Kind` names one kind of drawn thing (its key is the layer that holds it, see
:data:`app.viewer.drawing.LAYER_NODES`), says what it is in a few words, and draws its
swatch (a small SVG in the kind's colour and shape) for the legend's toggle button.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.viewer import palette
from app.viewer.palette import RGB, hex_rgb


@dataclass(frozen=True)
class Kind:
    """One legend row: ``key`` (its layer), ``label`` (the button), ``hint`` (what it
    is), ``glyph`` (line, dashes, dot, shell, ring, arrow, robot, dots, cloud, bar,
    sheet, tiles) and colours; ``scans``: a row only scenes with a scanned cloud show."""

    key: str
    label: str
    hint: str
    glyph: str
    colors: tuple[RGB, ...]
    shown: bool = True
    scans: bool = False


KINDS: tuple[Kind, ...] = (
    Kind("stream", "Stream", "the paint jet, from the nozzle to the spot on the surface",
         "line", (palette.STREAM,)),
    Kind("path", "Planned path", "the path the spot follows on the work surface",
         "line", (palette.PATH,)),
    Kind("directions", "Planned stream direction",
         "the stream as planned at each waypoint (into the surface); the fields turn it",
         "arrow", (palette.DIRECTION,)),
    Kind("trail", "Nozzle trail", "where the nozzle has been so far", "line",
         (palette.TRAIL,)),
    Kind("dmin", "D_min shell (Cx = Kp)",
         "a protected link's inner ellipsoid: an obstacle inside it gets the full force Kf; "
         "its colour is the force: green none, yellow Kf/2, red Kf",
         "shell", (palette.FORCE_NONE, palette.FORCE_HALF, palette.FORCE_KF)),
    Kind("dmax", "D_max shell (Cx = Kp + Er)",
         "a protected link's outer ellipsoid: no force from obstacles outside it",
         "ring", (palette.FORCE_NONE, palette.FORCE_HALF, palette.FORCE_KF)),
    Kind("force", "Force arrows",
         "the repulsive force on each protected link (length: |F| / Kf x 25 cm), in the "
         "link's colour in the force chart", "arrow", palette.FIELDS[:3]),
    Kind("mincx", "Nearest obstacle point (min Cx)",
         "for each protected link, the obstacle point with the smallest Cx (eq. 8), in the "
         "link's colour, joined to its focus P1", "dot", palette.FIELDS[:3]),
    Kind("waypoint", "Waypoints",
         "click the work surface to add one; orange: selected; red: out of the arm's reach",
         "dot", (palette.WAYPOINT, palette.SELECTED_WAYPOINT, palette.COLLIDING)),
    Kind("reach", "Reachable area",
         "where on the work surfaces the arm can put the stream along the normal (an IK "
         "sample every 3 cm); off at first: it covers the path", "dots", (palette.REACH_OK,),
         shown=False),
    Kind("coat", "Coat (dry film)",
         "a coverage path's film on its region: red thin, white on target, blue thick, grey "
         "bare; the region outlined, its corners orange; the fields-off coat beside it",
         "bar", palette.COAT_SCALE),
    Kind("stations", "Stations (reach, ghosts)",
         "a reach study's floor tiles (the share of the target a base there reaches: red "
         "none, yellow half, green all; click one to move the robot there) and a job's "
         "stations as translucent robots over its union coat", "tiles", palette.REACH_SCALE),
    Kind("scan", "Scan points",
         "a scanned cloud's points (the obstacle the fields and the exact check take, inflated "
         "by its margin), coloured by height or by distance to the robot (View: Scan colours)",
         "cloud", palette.SCAN_SCALE, scans=True),
    Kind("fitted", "Fitted surface (scan)",
         "the surface fitted to a scanned work surface: clicks, waypoints, regions and the "
         "coat land on it", "sheet", (palette.REACH_OK,), scans=True),
    Kind("ghost", "Robot with fields off",
         "the same path planned without force fields; red links: where it collides",
         "robot", (palette.GHOST, palette.COLLIDING), shown=False),
)  # fmt: skip


def kind(key: str) -> Kind:
    for k in KINDS:
        if k.key == key:
            return k
    raise KeyError(f"no legend kind {key!r}; kinds: {', '.join(k.key for k in KINDS)}")


def _gradient(name: str, c: list[str]) -> str:
    """An SVG linear gradient ``name`` through the colours ``c`` (CSS), evenly spaced."""
    stops = "".join(
        f'<stop offset="{i / max(len(c) - 1, 1):g}" stop-color="{x}"/>' for i, x in enumerate(c)
    )
    return f'<defs><linearGradient id="{name}">{stops}</linearGradient></defs>'


def _glyph(glyph: str, c: list[str]) -> str:
    """The SVG body of one swatch shape in colours ``c`` (CSS)."""
    if glyph == "line":
        return (
            f'<line x1="2" y1="7" x2="20" y2="7" stroke="{c[0]}" stroke-width="3" '
            'stroke-linecap="round"/>'
        )
    if glyph == "dot":
        return "".join(
            f'<circle cx="{5 + 6 * i}" cy="7" r="2.6" fill="{x}"/>' for i, x in enumerate(c[:3])
        )
    if glyph == "cloud":
        spots = ((3, 10), (7, 5), (10, 9), (13, 4), (16, 8), (19, 3))
        return "".join(
            f'<circle cx="{x}" cy="{y}" r="1.9" fill="{c[min(k * len(c) // 6, len(c) - 1)]}"/>'
            for k, (x, y) in enumerate(spots)
        )
    if glyph == "dots":
        return "".join(
            f'<circle cx="{4 + 5 * i}" cy="{4 + 6 * (i % 2)}" r="1.8" fill="{c[0]}"/>'
            for i in range(4)
        )
    if glyph == "arrow":
        return "".join(
            f'<line x1="2" y1="{3 + 4 * i}" x2="15" y2="{3 + 4 * i}" stroke="{x}" '
            f'stroke-width="2"/><polygon points="15,{1 + 4 * i} 20,{3 + 4 * i} 15,{5 + 4 * i}" '
            f'fill="{x}"/>'
            for i, x in enumerate(c[:3])
        )
    if glyph == "shell":
        return (
            _gradient("ff3d-shell", c)
            + '<ellipse cx="11" cy="7" rx="9" ry="5.5" fill="url(#ff3d-shell)" fill-opacity="0.8"/>'
        )
    if glyph == "bar":
        return (
            _gradient("ff3d-coat", c)
            + '<rect x="1" y="3" width="20" height="8" rx="1.5" fill="url(#ff3d-coat)"/>'
        )
    if glyph == "tiles":
        return "".join(
            f'<rect x="{1 + 7 * i}" y="4" width="6" height="6" fill="{x}"/>'
            for i, x in enumerate(c[:3])
        )
    if glyph == "sheet":
        return (
            f'<polygon points="1,11 6,3 21,3 16,11" fill="{c[0]}" fill-opacity="0.55" '
            f'stroke="{c[0]}" stroke-width="1"/>'
        )
    if glyph == "ring":
        return (
            f'<ellipse cx="11" cy="7" rx="9.5" ry="5.8" fill="{c[0]}" fill-opacity="0.25" '
            f'stroke="{c[0]}" stroke-width="1"/>'
        )
    if glyph == "robot":
        return (
            f'<rect x="3" y="2" width="6" height="10" rx="2" fill="{c[0]}" fill-opacity="0.6"/>'
            f'<rect x="10" y="2" width="9" height="5" rx="2" fill="{c[-1]}" fill-opacity="0.8"/>'
        )
    raise ValueError(f"unknown glyph {glyph!r}")


def swatch_svg(k: Kind, shown: bool = True) -> str:
    """The kind's swatch as a 22 x 14 px SVG (faded when the kind is hidden)."""
    body = _glyph(k.glyph, [hex_rgb(x) for x in k.colors])
    return (
        f'<svg width="22" height="14" viewBox="0 0 22 14" style="opacity:{1 if shown else 0.25}" '
        f'xmlns="http://www.w3.org/2000/svg">{body}</svg>'
    )


def legend_label(k: Kind, shown: bool) -> str:
    """The toggle's text: the kind's name, and "hidden" when it is."""
    return k.label if shown else f"{k.label} (hidden)"
