"""The browser app (viser): one shared editing session served to every tab.

``ff3d app`` runs :func:`run_app`; the combined server calls :func:`start_app`.

- :mod:`~app.viewer.run`: serving it (:func:`start_app`, :func:`run_app`);
- :mod:`~app.viewer.app`: :class:`ViewerApp`, the parts composed;
- :mod:`~app.viewer.controls`: the side panel, a module per folder or tab;
- :mod:`~app.viewer.wiring`: the one way a widget or gizmo calls an action;
- :mod:`~app.viewer.actions`: what a user can do;
- :mod:`~app.viewer.session`: the shared scene, its undo history and its planners;
- :mod:`~app.viewer.editing`: pure scene edits and ray picking;
- :mod:`~app.viewer.scene_view`, :mod:`~app.viewer.drawing`: the scene and the plan in
  the 3D view; :mod:`~app.viewer.palette`: their colours;
- :mod:`~app.viewer.plots`: the charts; :mod:`~app.viewer.playback`: the clock;
- :mod:`~app.viewer.status`: the summary and warnings; :mod:`~app.viewer.exports`: the
  export files.
"""

from app.viewer.app import ViewerApp
from app.viewer.run import AppHandle, run_app, start_app
from app.viewer.status import plan_warnings

__all__ = ["AppHandle", "ViewerApp", "plan_warnings", "run_app", "start_app"]
