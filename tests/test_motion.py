"""The navigator's own commands stay inside the dynamic window, as ``np.clip`` put them."""

from __future__ import annotations

import itertools

import numpy as np

from service.core.dwa import DWAOptions
from service.core.dwa.window import reachable
from service.core.nav.motion import brake, ramp
from service.core.types import RobotState

DWA = DWAOptions()


def test_ramp_clips_as_np_clip_did() -> None:
    values = (-1.0, -0.3, -0.0, 0.0, 0.02, 0.4, 2.0, float("nan"))
    for v0, w0, v, w in itertools.product(values[:-1], values[:-1], values, values):
        state = RobotState(0.0, 0.0, 0.0, v0, w0)
        got = ramp(state, v, w, DWA)
        v_lo, v_hi = reachable(v0, DWA.max_accel, DWA.max_decel, DWA.dt)
        w_lo, w_hi = reachable(w0, DWA.max_yaw_accel, DWA.max_yaw_decel, DWA.dt)
        want = (float(np.clip(v, v_lo, v_hi)), float(np.clip(w, w_lo, w_hi)))
        for a, b in zip((got.linear_x, got.angular_z), want, strict=True):
            assert repr(a) == repr(b)  # the sign of a zero and NaN as well
    stop = brake(RobotState(0.0, 0.0, 0.0, 0.5, -0.2), DWA)
    assert 0.0 <= stop.linear_x < 0.5 and -0.2 < stop.angular_z <= 0.0
