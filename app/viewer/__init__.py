"""The browser app (viser): one shared editing session served to every tab.

``ff3d app`` runs :func:`run_app`; the combined server calls :func:`start_app`.
"""

from app.viewer.app import AppHandle, ViewerApp, plan_warnings, run_app, start_app

__all__ = ["AppHandle", "ViewerApp", "plan_warnings", "run_app", "start_app"]
