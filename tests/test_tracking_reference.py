"""The tracker (service/core/tracking.py) against recorded outputs of its earlier, per-step numpy
implementation (main before the clustering and the Kalman filter moved into numba kernels): the
same tracks (ids, classes, each return's track: exactly) and estimates (within 1e-9: the kernels
sum in another order), report by report, on three recorded synthetic sequences of ``bench
tracking``'s hall (a 400-beam LiDAR, six movers, four pillars): every return (walls included),
the returns the map does not have, and those with velocities in the report (the movers' own
with noise, one mover's a lie for 3 s). ``tests/data/tracking_reference.npz`` holds the reports
and the outputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from service.core.tracking import Tracker

REFERENCE = Path(__file__).parent / "data" / "tracking_reference.npz"
FIELDS = ("id", "position", "velocity", "speed_std", "radius", "moving", "seen", "track_of")


def split(data: np.lib.npyio.NpzFile, name: str, field: str, counts: np.ndarray) -> list:
    return np.split(data[f"{name}_{field}"], np.cumsum(counts)[:-1])


@pytest.mark.parametrize("name", ["every", "unknown", "velocities"])
def test_tracks_and_estimates_equal_the_recorded_reference(name: str) -> None:
    data = np.load(REFERENCE)
    returns = split(data, name, "returns", data[f"{name}_n"])
    expected = {f: split(data, name, f, data[f"{name}_n" if f == "track_of" else f"{name}_m"])
                for f in FIELDS}
    tracker = Tracker()
    for k, (report, t) in enumerate(zip(returns, data[f"{name}_t"], strict=True)):
        tracks = tracker.update(report, float(t))
        for f in FIELDS:
            got, want = getattr(tracks, f), expected[f][k]
            assert got.shape == want.shape, (k, f)
            if got.dtype.kind in "biu":
                np.testing.assert_array_equal(got, want, err_msg=f"report {k}: {f}")
            else:
                np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12,
                                           err_msg=f"report {k}: {f}")
