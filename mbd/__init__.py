"""mbd-multirotor: one control law, simulated, generated, verified.

The Python API (mbd.api), for notebooks and scripts::

    import mbd
    f = mbd.fly("crash_recovery", "tde", overrides={"fpid_tde.m_bar": 0.5}, seed=3)
    f["p_z"], f.unit("p_z"), f.metrics, f.plot(), f.to_dataframe(), f.to_ulog("f.ulg")

``fly``, ``compare``, ``load``, ``scenarios``, ``controllers``, ``use_airframe``, ``Flight`` and ``ModelError`` are
imported on first use, so that ``import mbd.core...`` and the command line stay light.
"""
from __future__ import annotations

import os

# One flight is one thread; parallel work (campaigns) runs in processes. OpenBLAS's worker threads
# only spin after numpy's few small matrix products and took a core from the rollout on this 2-core
# machine. (Takes effect when numpy is imported after mbd; a caller's own setting wins.)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__all__ = ["Flight", "ModelError", "compare", "controllers", "fly", "load", "scenarios", "use_airframe"]


def __getattr__(name: str):
    if name in __all__:
        from mbd import api
        return getattr(api, name)
    raise AttributeError(f"module 'mbd' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
