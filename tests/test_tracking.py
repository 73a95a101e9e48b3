"""The obstacle tracker on synthetic report sequences: velocity estimates, association through
crossings, expiry, static obstacles staying static (reports at 10 Hz, simulated time)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.core import GridMap, InvalidOptions, Obstacle
from service.core.tracking import Tracker, TrackerOptions, cluster
from service.sim import RangeSensor, SensorOptions

DT = 0.1  # [s] between reports


def arc_returns(centre: tuple[float, float], radius: float, viewer: tuple[float, float] = (0, 0),
                n: int = 9, velocity: tuple[float, float] | None = None) -> np.ndarray:
    """Returns ``(n, 5)`` on the half of a circle that faces ``viewer`` (what a LiDAR there
    sees), each a 2 cm circle, with ``velocity`` (else zero)."""
    cx, cy = centre
    facing = math.atan2(viewer[1] - cy, viewer[0] - cx)
    a = facing + np.linspace(-0.5 * math.pi, 0.5 * math.pi, n)
    out = np.zeros((n, 5))
    out[:, 0], out[:, 1], out[:, 2] = cx + radius * np.cos(a), cy + radius * np.sin(a), 0.02
    if velocity is not None:
        out[:, 3:5] = velocity
    return out


def track_nearest(tracks, point) -> int:
    return int(np.argmin(np.hypot(*(tracks.position - point).T)))


def test_clusters_split_by_gap_and_measure_extent():
    returns = np.vstack([arc_returns((2.0, 0.0), 0.25), arc_returns((2.0, 1.5), 0.25)])
    c = cluster(returns, 0.25)
    assert len(c.centroid) == 2
    assert len(set(c.label[:9])) == 1 and len(set(c.label[9:])) == 1
    assert np.all(c.extent >= 0.25)


@pytest.mark.parametrize("with_velocity", [False, True])
def test_velocity_converges_within_a_second(with_velocity):
    tracker = Tracker()
    v = np.array([0.4, -0.3])
    start = np.array([2.0, 1.0])
    for k in range(11):  # 0 .. 1 s
        p = start + v * k * DT
        reported = tuple(v) if with_velocity else None
        tracks = tracker.update(arc_returns(tuple(p), 0.25, velocity=reported), k * DT)
    assert len(tracks) == 1
    assert np.hypot(*(tracks.velocity[0] - v)) <= 0.1
    assert tracks.moving[0]


def test_reported_velocities_are_measurements_not_truth():
    """A report claiming 0.6 m/s for an obstacle that stands: the positions win, the track is
    static at the end; noisy reported velocities of a mover are averaged below their noise."""
    tracker = Tracker()
    for k in range(30):
        tracks = tracker.update(arc_returns((2.0, 0.0), 0.25, velocity=(0.6, 0.0)), k * DT)
    assert np.hypot(*tracks.velocity[0]) < 0.1
    assert not tracks.moving[0]
    tracker = Tracker()
    rng = np.random.default_rng(3)
    v = np.array([0.3, 0.2])
    errors, noise = [], []
    for k in range(30):
        noisy = v + rng.normal(0.0, 0.15, 2)
        tracks = tracker.update(arc_returns(tuple(v * k * DT + 2.0), 0.25, velocity=tuple(noisy)),
                                k * DT)
        errors.append(np.hypot(*(tracks.velocity[0] - v)))
        noise.append(np.hypot(*(noisy - v)))
    assert np.mean(errors[10:]) < 0.5 * np.mean(noise[10:])
    assert np.mean(errors[10:]) < 0.1


def test_velocity_holds_while_the_view_of_a_mover_changes():
    """A mover at constant velocity seen by a LiDAR driving past it (the simulator's): the arc
    it shows turns from its front to its side to its back, and a pillar hides it for a while;
    once its track is 1 s old, 90 % of the estimates are within 0.1 m/s of its velocity (the
    centre measured from a changing arc wanders; the filter must not follow it)."""
    grid = GridMap(np.zeros((200, 200), np.int8), 0.05)
    sensor = RangeSensor(SensorOptions(n_beams=400, max_range=8.0, range_noise_std=0.01))
    pillar = Obstacle(5.0, 4.0, 0.3)
    v = np.array([0.35, 0.25])
    tracker = Tracker()
    errors, born = [], None
    for k in range(150):
        t = k * DT
        centre = np.array([2.0, 2.0]) + v * t
        pose = (1.0 + 0.4 * t, 6.0 - 0.2 * t, 0.0)
        scan = sensor.scan(grid, pose, [pillar, Obstacle(*centre, 0.25)])
        returns = np.column_stack([scan.points, scan.radii, np.zeros((len(scan.radii), 2))])
        tracks = tracker.update(returns, t)
        if not len(tracks):
            continue
        i = track_nearest(tracks, centre)
        if np.hypot(*(tracks.position[i] - centre)) > 0.3 or tracks.seen[i] != t:
            continue
        born = t if born is None else born
        if t - born >= 1.0:
            errors.append(np.hypot(*(tracks.velocity[i] - v)))
    assert len(errors) >= 50
    assert np.percentile(errors, 90) <= 0.1


def test_two_crossing_movers_keep_their_tracks():
    tracker = Tracker()
    a0, va = np.array([0.0, 2.0]), np.array([0.4, 0.0])
    b0, vb = np.array([2.0, 0.0]), np.array([0.0, 0.4])  # both at (2, 2) at t = 5 s
    viewer = (2.0, -2.0)
    ids = None
    for k in range(101):
        t = k * DT
        pa, pb = a0 + va * t, b0 + vb * t
        tracks = tracker.update(np.vstack([arc_returns(tuple(pa), 0.25, viewer),
                                           arc_returns(tuple(pb), 0.25, viewer)]), t)
        now = (int(tracks.id[track_nearest(tracks, pa)]), int(tracks.id[track_nearest(tracks, pb)]))
        if t < 3.0:
            ids = now
        elif t > 7.0:
            assert now == ids, f"tracks swapped or lost at t = {t:.1f} s"
    ia, ib = track_nearest(tracks, pa), track_nearest(tracks, pb)
    assert np.hypot(*(tracks.velocity[ia] - va)) <= 0.1
    assert np.hypot(*(tracks.velocity[ib] - vb)) <= 0.1


def test_unseen_tracks_expire():
    o = TrackerOptions(expire_after=0.5)
    tracker = Tracker(o)
    for k in range(5):
        tracker.update(arc_returns((2.0, 0.0), 0.25), k * DT)
    first = int(tracker.tracks.id[0])
    for k in range(5, 10):  # gone for 0.4 s: still coasting
        tracks = tracker.update(np.zeros((0, 5)), k * DT)
    assert list(tracks.id) == [first]
    for k in range(10, 12):
        tracks = tracker.update(np.zeros((0, 5)), k * DT)
    assert len(tracks) == 0
    tracks = tracker.update(arc_returns((2.0, 0.0), 0.25), 1.2)
    assert len(tracks) == 1 and int(tracks.id[0]) != first
    assert tracks.track_of.tolist() == [0] * 9


def test_static_obstacles_seen_by_a_moving_lidar_are_never_moving_long():
    """A LiDAR (the simulator's) driving past a box and a pillar at 0.5 m/s, turning on the
    way: no static track is moving for more than 0.5 s in a row."""
    grid = GridMap(np.zeros((200, 200), np.int8), 0.05)
    sensor = RangeSensor(SensorOptions(n_beams=360, max_range=3.0, range_noise_std=0.01))
    pillars = [Obstacle(4.0, 5.9, 0.35), Obstacle(6.0, 4.2, 0.15), Obstacle(7.0, 6.0, 0.5)]
    tracker = Tracker()
    moving_since: dict[int, float] = {}
    longest = 0.0
    for k in range(120):
        t = k * DT
        pose = (2.0 + 0.5 * t, 5.0 + 0.3 * math.sin(0.5 * t), 0.25 * math.cos(0.5 * t))
        scan = sensor.scan(grid, pose, pillars)
        returns = np.column_stack([scan.points, scan.radii, np.zeros((len(scan.radii), 2))])
        tracks = tracker.update(returns, t)
        for i, track in enumerate(tracks.id):
            if tracks.moving[i]:
                longest = max(longest, t - moving_since.setdefault(int(track), t) + DT)
            else:
                moving_since.pop(int(track), None)
    assert longest <= 0.5


def test_a_static_obstacle_re_acquired_elsewhere_is_not_moving():
    """A pillar (10, 2) of radius 0.4 m at the edge of the sensor's reach: a few returns on one
    side, unseen for 0.9 s, then a few on its other side 0.6 m away, sliding round it as the
    view changes, then all of its near half: it never turns moving (its estimate jumped)."""
    tracker = Tracker()
    near = np.array([(9.7, 1.75, 0.02, 0.0, 0.0), (9.72, 1.8, 0.02, 0.0, 0.0)])
    moving = []
    for k in range(40):
        if k < 3:
            returns = near
        elif k < 12:
            returns = np.zeros((0, 5))
        elif k < 17:
            returns = np.array([(10.08 - 0.06 * (k - 12), 2.38, 0.02, 0.0, 0.0),
                                (10.04 - 0.06 * (k - 12), 2.4, 0.02, 0.0, 0.0)])
        else:
            returns = arc_returns((10.0, 2.0), 0.4, viewer=(10.0, 9.0))
        moving.append(bool(tracker.update(returns, k * DT).moving.any()))
    assert not any(moving)


def test_clusters_match_the_pairwise_rule():
    """The grid-hash kernel joins exactly the returns whose circles come within the gap
    (checked against every pair, by a flood fill)."""
    rng = np.random.default_rng(3)
    returns = np.column_stack([rng.uniform(0, 6, (400, 2)), rng.uniform(0.01, 0.06, 400),
                               np.zeros((400, 2))])
    c = cluster(returns, 0.2)
    xy, r = returns[:, :2], returns[:, 2]
    near = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) - r[:, None] - r[None] <= 0.2
    label = np.full(len(xy), -1)
    for seed in range(len(xy)):
        if label[seed] >= 0:
            continue
        label[seed], todo = seed, [seed]
        while todo:
            i = todo.pop()
            for j in np.flatnonzero(near[i] & (label < 0)):
                label[j] = seed
                todo.append(j)
    same = c.label[:, None] == c.label[None]
    assert np.array_equal(same, label[:, None] == label[None])


def test_options_are_checked():
    with pytest.raises(InvalidOptions) as err:
        TrackerOptions(static_speed=0.3, moving_speed=0.2)
    assert err.value.field == "static_speed"
    with pytest.raises(InvalidOptions):
        TrackerOptions(gate=-1.0)


def test_empty_reports_on_no_tracks_only_move_the_time():
    """A tracker that saw nothing (or whose tracks expired) keeps its time with each empty
    report and then tracks a report as a fresh tracker does."""
    report = np.array([[1.0, 2.0, 0.2, 0.3, 0.0], [1.1, 2.0, 0.2, 0.3, 0.0],
                       [4.0, 0.0, 0.1, 0.0, 0.0]])
    idle, fresh = Tracker(), Tracker()
    for k in range(5):
        assert len(idle.update(np.zeros((0, 5)), 0.1 * k)) == 0
        assert idle.tracks.t == 0.1 * k
    got, want = idle.update(report, 0.5), fresh.update(report, 0.5)
    for name in ("id", "position", "velocity", "speed_std", "radius", "moving", "seen",
                 "track_of"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    idle.update(np.zeros((0, 5)), 2.0)  # unseen past expire_after: dropped
    assert len(idle.tracks) == 0 and len(idle.update(np.zeros((0, 5)), 2.1)) == 0
    assert idle.tracks.t == 2.1 and len(idle.tracks.track_of) == 0
