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
later becomes cyclic garbage is never freed, so freezing again and again would leak.

When: at the first navigation a control plane driving its loop starts
(:meth:`~service.control.plane.ControlPlane.start`), its plan and first step made, not when the
loop starts: the kernels a navigation runs are loaded from numba's cache at their first call,
and freezing before that left about 50,000 of numba's objects (its dispatchers' typing,
cffi's parser) for every later full collection to traverse, 15-35 ms of the collecting
thread's CPU each on this project's 2-core machine, a few times a minute (``bench zenoh
spread``, 50 robots); the service's warm-up (:mod:`service.warmup`) runs beside the HTTP
front's start, so its loop started before it ended.

The collections that remain (of the young generations, and of the objects made since the
freeze) are held off the control loop's passes (:func:`collections_held`): a collection stops
every thread, and one that a pass's allocations trigger in the middle of the pass delays the
command of every robot still to be stepped in it (a pile-up pass of 50 robots allocates enough
for several young collections, and a collection of generation 1 or 2 takes tens of ms). Held,
the collection that fell due runs at the first allocation after the pass, between two passes,
where no robot's command waits for it but the next pass's."""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator


def freeze_heap() -> int:
    """Collect, then freeze every object alive now, once per process; returns how many objects
    it froze (0: something was frozen already, nothing done)."""
    if gc.get_freeze_count() != 0:
        return 0
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


@contextlib.contextmanager
def collections_held(hold: bool = True) -> Iterator[None]:
    """No automatic garbage collection while inside (with ``hold``; ``gc.disable``), the one
    due, if any, at the first allocation after (module docstring). Left as it is when
    collection was off on entry (another control loop holding it, or the program's choice): the
    one who turned it off turns it on."""
    held = hold and gc.isenabled()
    if held:
        gc.disable()
    try:
        yield
    finally:
        if held:
            gc.enable()
