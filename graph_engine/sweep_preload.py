"""What a sweep worker imports before its first variant: the sweep worker and the node packs of this
installation (its entry points and ``HYPARFLOW_EXTRA_NODES``).

Give it to the workers of a Dask cluster of your own as a preload (``dask worker --preload
graph_engine.sweep_preload``, or ``distributed.worker.preload`` in the Dask configuration): each worker
then imports them as it starts, not in the first sweep it takes part in.

>>> import sys
>>> import graph_engine.sweep_preload
>>> from graph_engine.sweep_schedulers import preload_modules
>>> all(m in sys.modules for m in preload_modules(configured_registry()))
True
"""
from __future__ import annotations

from . import sweep_worker  # noqa: F401
from .sweep_spec import configured_registry

configured_registry()
