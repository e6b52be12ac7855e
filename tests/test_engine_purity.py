"""The engine stays importable without any UI or server library."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.slow
def test_ff3d_imports_without_viser_fastapi_pydantic() -> None:
    code = (
        "import sys, importlib, pkgutil, ff3d\n"
        "for m in pkgutil.walk_packages(ff3d.__path__, 'ff3d.'):\n"
        "    importlib.import_module(m.name)\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('viser', 'fastapi', 'pydantic', 'uvicorn', 'starlette'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"ff3d imported {out.stdout.strip()}"
