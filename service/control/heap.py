"""The garbage collector kept off the control path.

A full (generation 2) collection traverses every container object the process holds: in a
service with numba, scipy, pydantic and FastAPI loaded that is a few hundred thousand objects,
and one collection stops every thread, the control loop too, for 50-250 ms on this project's
2-core reference machine: every robot misses a control period at once (``bench zenoh spread``,
50 robots: 1.7-2.8 % of the periods missed, gen-2 pauses up to 247 ms). The objects alive once
the service is up (modules, compiled kernels, schemas) live as long as the process, so they are
moved out of the collector's reach with :func:`gc.freeze`, as long-running Python services do
(CPython's documentation of ``gc.freeze``); later collections traverse only what was made after
(measured: 0.02 % missed, gen-2 pauses up to 49 ms). Done once per process: a frozen object that
later becomes cyclic garbage is never freed, so freezing again and again would leak."""

from __future__ import annotations

import gc


def freeze_heap() -> int:
    """Collect, then freeze every object alive now (once per process: a no-op when something is
    frozen already); returns how many objects are frozen."""
    if gc.get_freeze_count() == 0:
        gc.collect()
        gc.freeze()
    return gc.get_freeze_count()
