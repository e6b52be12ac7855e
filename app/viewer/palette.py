"""Every colour of the app, once: the 3D view, the charts and the panel use these.

RGB as 0-255 integers (what viser's scene nodes take); :func:`hex_rgb` gives the CSS
form the charts (uPlot) and the panel's markdown take. A quantity keeps its colour
everywhere: a protected link's min-Cx point and force arrow in the view are its force
curve's colour in the chart, the nozzle's trail is its speed curve's.
"""

from __future__ import annotations

RGB = tuple[int, int, int]


def hex_rgb(rgb: RGB) -> str:
    """``(40, 120, 255)`` as ``#2878ff``."""
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def mix(a: RGB, b: RGB, amount: float) -> RGB:
    """``a`` moved ``amount`` (0-1) of the way to ``b``."""
    r, g, bl = (round((1 - amount) * x + amount * y) for x, y in zip(a, b))
    return (r, g, bl)


# -- the plan -----------------------------------------------------------------------------
STREAM: RGB = (40, 120, 255)
GUN: RGB = (70, 70, 80)
TRAIL: RGB = (230, 60, 140)  # the nozzle's trail, and its speed chart
PATH: RGB = (30, 170, 90)  # the planned path, and the waypoint markers on it
DIRECTION: RGB = (120, 60, 200)  # the planned stream direction at each waypoint
#: The plan with the fields off: its robot (translucent), nozzle path and stream. A hue
#: nothing else in the view has, so it never reads as the plan itself.
GHOST: RGB = (0, 175, 190)
GHOST_OPACITY = 0.45
#: A body that collides (the fields-off robot's links at their collision times, the
#: body a collision warning jumps to) and the obstacle it hits.
COLLIDING: RGB = (230, 30, 30)
COLLIDING_OBSTACLE_TINT = (1.0, 0.35, 0.3)
FIELD_LINK: RGB = (90, 90, 90)  # a link's P1 to its min-Cx point
#: What a dimmed line (the previous plan while a new one is computed) is mixed towards.
DIM_TO: RGB = (200, 200, 205)
#: The reachable part of a work surface (a cheap IK sample), and its unreachable part.
REACH_OK: RGB = (150, 200, 255)
REACH_NO: RGB = (170, 170, 175)
#: A colour per protected link (cycled): its min-Cx point, its arrow, its force curve.
FIELDS: tuple[RGB, ...] = (
    (40, 120, 255),
    (255, 140, 0),
    (160, 70, 200),
    (0, 170, 170),
    (200, 60, 60),
)
#: An ellipsoid's colour runs from no force through half of Kf to Kf.
FORCE_NONE: RGB = (60, 190, 90)
FORCE_HALF: RGB = (240, 200, 40)
FORCE_KF: RGB = (225, 40, 40)

# -- the scene being edited --------------------------------------------------------------
#: Tints mixed into an obstacle's own colour (0-1 RGB, as scene files give colours).
WORK_SURFACE_TINT = (0.55, 0.78, 1.0)
SELECTED_TINT = (1.0, 0.62, 0.2)
#: A new box, cylinder, sphere or mesh obstacle (0-1 RGB, stored in the scene).
NEW_OBSTACLE = (0.78, 0.55, 0.35)
WAYPOINT: RGB = PATH
SELECTED_WAYPOINT: RGB = (255, 150, 30)
PATH_PREVIEW: RGB = (120, 200, 140)  # straight lines between the waypoints
LIFT: RGB = (110, 115, 125)
#: Scan points coloured by height or distance run along viridis, low to high (its ends and
#: middle here, for the legend's swatch); a scanned work surface's fitted surface is drawn
#: this translucent in its work-surface tint.
SCAN_SCALE: tuple[RGB, ...] = ((68, 1, 84), (33, 145, 140), (253, 231, 37))
FITTED_OPACITY = 0.35

# -- the coat of a coverage path ---------------------------------------------------------
#: The film thickness scale, thin to thick (matplotlib's "RdBu" at 0, 1/4, 1/2, 3/4, 1,
#: as the plan's figure draws it): the target is the middle.
COAT_SCALE: tuple[RGB, ...] = (
    (103, 0, 31),
    (229, 131, 104),
    (246, 247, 247),
    (104, 171, 208),
    (5, 48, 97),
)
COAT_BARE: RGB = (190, 190, 185)  # no paint landed
COAT_REGION: RGB = (25, 25, 30)  # the region's outline
COAT_CORNER: RGB = (255, 150, 30)  # its corners' markers (the selected one's gizmo)

# -- whole structures (several stations) -------------------------------------------------
#: A reach study's heat map, none of the target reached to all of it (matplotlib's
#: "RdYlGn" at 0, 1/2, 1): a floor tile per candidate base.
REACH_SCALE: tuple[RGB, ...] = ((165, 0, 38), (254, 224, 139), (0, 104, 55))

# -- the charts and the panel ------------------------------------------------------------
#: The six joint curves (matplotlib's first six "tab10" colours).
JOINTS: tuple[RGB, ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
)
CLEARANCE: RGB = (44, 160, 44)
#: The exact clearance per body class: arm, gun, stream, stream at its painted surface
#: (the arm's is CLEARANCE; the others matplotlib's "tab10" purple, brown and grey).
CLEARANCE_CLASSES: tuple[RGB, ...] = (CLEARANCE, (148, 103, 189), (140, 86, 75), (127, 127, 127))
#: The playback time on the charts: near-black, which no series uses.
CURSOR: RGB = (33, 37, 41)
ERROR: RGB = (201, 42, 42)  # an error message in the panel
