"""The simulated robot (exact arcs, acceleration limits, latency, noise, collisions) and the range
sensor (exact ray casting, field of view, range)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.core import GridMap, InvalidOptions, Obstacle, Twist
from service.sim import DiffDriveSim, RangeSensor, SensorOptions, SimOptions
from service.sim.robot import approach_profile

INSTANT = dict(max_accel=1e9, max_decel=1e9, max_yaw_accel=1e9, max_yaw_decel=1e9,
               max_speed=2.0, max_yaw_rate=10.0)


def empty(width: int = 20, height: int = 20, resolution: float = 1.0) -> GridMap:
    return GridMap(np.zeros((height, width), dtype=np.int8), resolution)


def one_cell(cx: int, cy: int, size: int = 20) -> GridMap:
    data = np.zeros((size, size), dtype=np.int8)
    data[cy, cx] = 100
    return GridMap(data, 1.0)


def drive(sim: DiffDriveSim, command: Twist, seconds: float, dt: float = 0.1) -> float:
    """Run ``command`` for ``seconds``; the smallest footprint clearance on the way [m]."""
    return min(sim.step(command, dt).clearance for _ in range(round(seconds / dt)))


# ------------------------------------------------------------------ motion
@pytest.mark.parametrize("v, w", [(0.5, 0.8), (0.3, -1.7), (0.4, 0.0), (0.0, 1.0), (-0.2, 0.5)])
def test_arc_integration_matches_the_closed_form(v: float, w: float) -> None:
    x0, y0, th0, t = 5.0, 6.0, 0.7, 3.0
    sim = DiffDriveSim(empty(), (x0, y0, th0), options=SimOptions(**INSTANT, radius=0.1,
                                                                   max_reverse_speed=1.0))
    drive(sim, Twist(v, w), t)
    s = sim.state
    if w == 0.0:
        ex, ey = x0 + v * t * math.cos(th0), y0 + v * t * math.sin(th0)
    else:
        ex = x0 + v / w * (math.sin(th0 + w * t) - math.sin(th0))
        ey = y0 - v / w * (math.cos(th0 + w * t) - math.cos(th0))
    assert s.x == pytest.approx(ex, abs=1e-9)
    assert s.y == pytest.approx(ey, abs=1e-9)
    assert math.remainder(s.theta - (th0 + w * t), math.tau) == pytest.approx(0.0, abs=1e-9)
    assert sim.odometer == pytest.approx(abs(v) * t, abs=1e-9)


def test_arcs_are_exact_at_any_step_size_unlike_euler() -> None:
    v, w = 0.5, 1.0  # a circle of radius 0.5 m; after half a turn at (10, 11)
    sim = DiffDriveSim(empty(), (10.0, 10.0, 0.0), options=SimOptions(**INSTANT, radius=0.1,
                                                                       sim_dt=0.5))
    drive(sim, Twist(v, w), math.pi / w, dt=math.pi / w / 4)
    assert (sim.state.x, sim.state.y) == (pytest.approx(10.0), pytest.approx(11.0))
    x = y = th = 0.0
    h = math.pi / w / 8  # Euler at the same step count lands far off
    for _ in range(8):
        x, y, th = x + v * h * math.cos(th), y + v * h * math.sin(th), th + w * h
    assert math.hypot(x, y - 1.0) > 0.05


def test_acceleration_limits_shape_the_velocities() -> None:
    opts = SimOptions(max_accel=0.5, max_decel=1.0, max_yaw_accel=2.0, max_yaw_decel=4.0,
                      radius=0.1)
    sim = DiffDriveSim(empty(), (2.0, 10.0, 0.0), options=opts)
    sim.step(Twist(0.5, 1.0), 0.1)
    assert sim.state.v == pytest.approx(0.05)
    assert sim.state.omega == pytest.approx(0.2)
    drive(sim, Twist(0.5, 1.0), 1.0)
    assert sim.state.v == pytest.approx(0.5)
    assert sim.state.omega == pytest.approx(1.0)
    sim.step(Twist(0.0, -1.0), 0.1)
    assert sim.state.v == pytest.approx(0.4)  # braking at 1 m/s^2
    assert sim.state.omega == pytest.approx(0.6)  # |omega| shrinks at 4 rad/s^2
    sim.step(Twist(0.0, -1.0), 0.3)
    # omega reached 0 after 0.15 s, then grows the other way at 2 rad/s^2 for 0.15 s
    assert sim.state.omega == pytest.approx(-0.3)
    assert sim.state.v == pytest.approx(0.1)


def test_commands_beyond_the_hardware_limits_are_clipped() -> None:
    opts = SimOptions(**{**INSTANT, "max_speed": 0.5, "max_yaw_rate": 1.0}, radius=0.1,
                      max_reverse_speed=0.1)
    sim = DiffDriveSim(empty(), (10.0, 10.0, 0.0), options=opts)
    sim.step(Twist(3.0, -5.0), 0.1)
    assert (sim.state.v, sim.state.omega) == (pytest.approx(0.5), pytest.approx(-1.0))
    sim.step(Twist(-3.0, 0.0), 0.1)
    assert sim.state.v == pytest.approx(-0.1)


def test_approach_profile_crosses_zero_at_the_braking_rate() -> None:
    t = np.array([0.05, 0.1, 0.2])
    v = approach_profile(0.1, -0.3, 0.5, 1.0, t)
    np.testing.assert_allclose(v, [0.05, 0.0, -0.05], atol=1e-12)


def test_latency_delays_the_command() -> None:
    opts = SimOptions(**INSTANT, radius=0.1, latency=0.25)
    sim = DiffDriveSim(empty(), (2.0, 10.0, 0.0), options=opts)
    sim.step(Twist(0.4, 0.0), 0.1)
    sim.step(Twist(0.4, 0.0), 0.1)
    assert sim.state.x == pytest.approx(2.0)
    sim.step(Twist(0.4, 0.0), 0.1)  # the first command acts from t = 0.25 s
    assert sim.state.x == pytest.approx(2.0 + 0.4 * 0.05, abs=1e-9)


def test_noise_is_seeded() -> None:
    def final(seed: int) -> tuple[float, float]:
        opts = SimOptions(radius=0.1, linear_noise_std=0.05, angular_noise_std=0.1, seed=seed)
        sim = DiffDriveSim(empty(), (5.0, 10.0, 0.0), options=opts)
        drive(sim, Twist(0.3, 0.2), 3.0)
        return sim.state.x, sim.state.y

    assert final(1) == final(1)
    assert final(1) != final(2)


# ------------------------------------------------------------- collisions
def test_collision_with_a_square_corner_is_detected_and_stops_the_robot() -> None:
    grid = one_cell(10, 10)  # the square [10, 11] x [10, 11]
    r = 0.25
    sim = DiffDriveSim(grid, (8.0, 8.0, math.pi / 4), options=SimOptions(**INSTANT, radius=r))
    drive(sim, Twist(0.5, 0.0), 8.0)
    c = sim.collision
    assert c is not None and c.what == "map"
    assert c.point == pytest.approx((10.0, 10.0), abs=1e-9)  # the corner, not a face
    # stopped at the last free pose, just short of the contact
    gap = math.hypot(sim.state.x - 10.0, sim.state.y - 10.0) - r
    assert 0.0 < gap <= 0.5 * 0.01 * math.sqrt(2) + 1e-9
    assert (sim.state.v, sim.state.omega) == (0.0, 0.0)
    x = sim.state.x
    drive(sim, Twist(0.5, 0.0), 1.0)
    assert sim.state.x == x


def test_passing_a_corner_closer_than_the_cell_centre_circle_is_no_collision() -> None:
    grid = one_cell(10, 10)
    r = 0.25
    # drive along y = 10 - r - 1 cm: 1 cm clear of the square's bottom-left corner and face
    sim = DiffDriveSim(grid, (5.0, 10.0 - r - 0.01, 0.0), options=SimOptions(**INSTANT, radius=r))
    clearance = drive(sim, Twist(0.5, 0.0), 16.0)
    assert sim.collision is None
    assert sim.state.x > 12.0
    assert clearance == pytest.approx(0.01, abs=1e-9)
    # the centre passes 0.76 m from the cell centre, less than r + half a cell (0.75 m) is not
    # reached, but a robot 2 cm lower against the face is inside: the geometry is the square's
    lower = DiffDriveSim(grid, (10.5, 10.0 - r + 0.01, 0.0), options=SimOptions(radius=r))
    assert lower.collision is not None


def test_map_boundary_counts_as_a_wall() -> None:
    sim = DiffDriveSim(empty(5, 5), (2.5, 2.5, 0.0), options=SimOptions(**INSTANT, radius=0.2))
    drive(sim, Twist(0.5, 0.0), 10.0)
    assert sim.collision is not None and sim.collision.what == "map"
    assert sim.collision.point[0] == pytest.approx(5.0)
    assert sim.state.x < 5.0 - 0.2


def test_a_moving_obstacle_hitting_the_robot_is_a_collision() -> None:
    ob = Obstacle(2.0, 10.0, 0.3, vx=1.0)
    sim = DiffDriveSim(empty(), (5.0, 10.0, 0.0), [ob], options=SimOptions(radius=0.2))
    drive(sim, Twist(), 3.0)
    c = sim.collision
    assert c is not None and c.what == "obstacle" and c.index == 0
    assert c.t == pytest.approx(2.5, abs=0.011)  # centres 3 m apart, closing at 1 m/s, gap 0.5
    assert c.point[0] == pytest.approx(4.8, abs=0.011)


def test_start_inside_an_obstacle_is_reported_at_once() -> None:
    sim = DiffDriveSim(one_cell(3, 3), (3.5, 3.5, 0.0), options=SimOptions(radius=0.2))
    assert sim.collision is not None and sim.collision.t == 0.0


def test_bad_sim_options_name_the_field() -> None:
    with pytest.raises(InvalidOptions) as err:
        SimOptions(max_accel=0.0)
    assert err.value.field == "max_accel"


# ----------------------------------------------------------------- sensor
def test_rays_hit_cell_faces_and_circles_at_exact_distances() -> None:
    grid = one_cell(10, 5)
    sensor = RangeSensor(SensorOptions(max_range=10.0, n_beams=8))  # every 45 degrees
    scan = sensor.scan(grid, (6.5, 5.5, 0.0), [Obstacle(6.5, 2.0, 0.5)])
    by_angle = dict(zip(np.round(np.degrees(scan.angles)).astype(int) % 360, scan.ranges,
                        strict=True))
    assert by_angle[0] == pytest.approx(3.5)  # the face x = 10
    assert by_angle[270] == pytest.approx(3.0)  # the circle's top at y = 2.5
    assert math.isinf(by_angle[180])  # nothing to the left inside the map, and none beyond
    np.testing.assert_allclose(np.hypot(*(scan.points - (6.5, 5.5)).T), [3.0, 3.5])


def test_oblique_ray_distance_and_corner_hit() -> None:
    grid = one_cell(10, 10)
    sensor = RangeSensor(SensorOptions(max_range=10.0, fov=1e-9, n_beams=1))
    angle = math.atan2(1.0, 3.0)
    scan = sensor.scan(grid, (7.0, 9.5, angle), [])
    assert scan.ranges[0] == pytest.approx(3.0 / math.cos(angle))  # face x = 10 at y = 10.5
    scan = sensor.scan(grid, (7.0, 7.0, math.pi / 4), [])
    assert scan.ranges[0] == pytest.approx(3.0 * math.sqrt(2))  # exactly the corner
    below = math.pi / 4 - 0.01  # passes below the corner, then enters through the bottom face
    scan = sensor.scan(grid, (7.0, 7.0, below), [])
    assert scan.ranges[0] == pytest.approx(3.0 / math.sin(below))
    scan = sensor.scan(grid, (7.0, 7.0, math.atan2(2.99, 4.0)), [])
    assert math.isinf(scan.ranges[0])  # passes below the whole cell


def test_field_of_view_and_range_limits() -> None:
    grid = one_cell(10, 5)
    front = RangeSensor(SensorOptions(max_range=10.0, fov=math.radians(90), n_beams=31))
    ahead = front.scan(grid, (6.5, 5.5, 0.0), [Obstacle(3.0, 5.5, 0.5)])
    assert np.all(np.abs(ahead.angles) <= math.radians(45) + 1e-12)
    assert len(ahead.points) > 0 and np.all(ahead.points[:, 0] >= 10.0 - 1e-9)  # not the one behind
    short = RangeSensor(SensorOptions(max_range=3.0, n_beams=36))
    scan = short.scan(grid, (6.5, 5.5, 0.0), [Obstacle(6.5, 8.0, 0.5)])
    assert np.all(scan.ranges[np.isfinite(scan.ranges)] <= 3.0)
    assert np.all(np.hypot(*(scan.points - (6.5, 5.5)).T) <= 3.0 + 1e-9)
    assert not np.any(scan.points[:, 0] >= 10.0)  # the cell 3.5 m away is out of range
    assert np.any(scan.points[:, 1] > 7.0)  # the circle 2 m away is seen


def test_returns_are_circles_closing_the_gap_between_beams() -> None:
    sensor = RangeSensor(SensorOptions(max_range=10.0, n_beams=90))
    scan = sensor.scan(one_cell(10, 5), (6.5, 5.5, 0.0), [])
    r = np.hypot(*(scan.points - (6.5, 5.5)).T)
    np.testing.assert_allclose(scan.radii, r * math.sin(math.radians(2.0)))
    obs = scan.obstacles()
    assert len(obs) == len(scan.points) and obs[0].radius == pytest.approx(scan.radii[0])


def test_fine_grid_and_origin() -> None:
    data = np.zeros((40, 40), dtype=np.int8)
    data[:, 30] = 100  # the wall x in [origin + 1.5, origin + 1.55)
    grid = GridMap(data, 0.05, (-1.0, 2.0, 0.0))
    scan = RangeSensor(SensorOptions(max_range=5.0, fov=1e-9, n_beams=1)).scan(
        grid, (-0.2, 3.0, 0.0), [])
    assert scan.ranges[0] == pytest.approx(0.7)


def test_bad_sensor_options_name_the_field() -> None:
    for field, kwargs in (("max_range", {"max_range": 0.0}), ("fov", {"fov": 7.0}),
                          ("n_beams", {"n_beams": 0})):
        with pytest.raises(InvalidOptions) as err:
            SensorOptions(**kwargs)
        assert err.value.field == field
