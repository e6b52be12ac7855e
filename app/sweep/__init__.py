"""Parameter sweeps: many plans of one or more scenes over a grid or random sample of
any scene keys, on Ray (this machine or a cluster) or a local process pool.

- :mod:`app.sweep.spec`: the sweep file and its validation (errors name the field);
- :mod:`app.sweep.keys`: dotted paths into a scene document (``fields[1].kf``);
- :mod:`app.sweep.sampler`: the plans (grid x seeded random draws);
- :mod:`app.sweep.task`: one plan as a self-contained task, and its row;
- :mod:`app.sweep.backends`: Ray, the local pool, the REST API's pool;
- :mod:`app.sweep.runner`: running a sweep (progress, cancel, retry of a dead worker);
- :mod:`app.sweep.results`: the table (CSV, Parquet), the figure, the best plans;
- :mod:`app.sweep.command`: ``ff3d sweep``.
"""

from app.sweep.spec import Sweep, SweepError, load_sweep, sweep_from_dict

__all__ = ["Sweep", "SweepError", "load_sweep", "sweep_from_dict"]
