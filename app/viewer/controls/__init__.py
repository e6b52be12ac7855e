"""The side panel's controls, one module per folder or tab: each ``build`` makes its
widgets and wires their callbacks in one place (:mod:`app.viewer.wiring`) and returns
a small dataclass of the handles, whose ``sync(scene)`` (where there is one) writes the
scene's values back into them after an edit, an undo or a refused value.

- :mod:`~app.viewer.controls.playback`: play, pause, time, speed, the fields-off ghost;
- :mod:`~app.viewer.controls.scene`: the case picker, scene files, mesh uploads;
- :mod:`~app.viewer.controls.path`: clicks in the view, waypoints and their gizmo, undo;
- :mod:`~app.viewer.controls.obstacles`: the obstacle list, its gizmo, add and delete;
- :mod:`~app.viewer.controls.robot`: the robot on its lift;
- :mod:`~app.viewer.controls.parameters`: the engine's parameter table as inputs;
- :mod:`~app.viewer.controls.stations`: the reach study, its heat map and a job of
  several stations;
- :mod:`~app.viewer.controls.export`: the export buttons.
"""
