"""Fail-safe control (issue 14) in the core and offline: a stale obstacle stream brakes and holds
the robot, fresh reports resume it, a lost stream fails the navigation; the explicit no-sensor
mode; the collision guard's and the rotation shim's takeovers are counted and reported."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from service import offline_report
from service.core import GridMap, InvalidOptions, Obstacle, RobotState
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions
from service.core.nav.sensing import Freshness
from service.offline import RunOptions, command_violations, run_simulation
from service.sim import Dropout
from tests.test_navigator import RecordingController, walled

DT = 0.1
DECEL = 1.0  # DWAOptions().max_decel [m/s^2]


class Drive:
    """A navigator with the recording controller on an open 20 m x 10 m room, and a unicycle
    that executes its commands exactly."""

    def __init__(self, speed: float = 0.5, theta: float = 0.0, **nav: object) -> None:
        self.fake = RecordingController(speed)
        self.nav = FusionNavigator(GridMap(walled(20, 10), 1.0), (17.5, 5.5), controller=self.fake,
                                   nav_options=NavigatorOptions(**nav))
        self.state = RobotState(2.5, 5.5, theta)
        self.t = 0.0
        self.steps: list = []

    def step(self, sensed_at: float | None, obstacles=()):
        s = self.state
        out = self.nav.step(s, list(obstacles), self.t, sensed_at)
        v, w = out.command.linear_x, out.command.angular_z
        self.t = round(self.t + DT, 9)
        self.state = RobotState(s.x + v * math.cos(s.theta) * DT, s.y + v * math.sin(s.theta) * DT,
                                s.theta + w * DT, v, w, self.t)
        self.steps.append(out)
        return out


def kinds(steps) -> list[str]:
    return [e.kind for s in steps for e in s.status.events]


def test_stale_reports_brake_and_hold_the_robot_and_fresh_ones_resume_it() -> None:
    d = Drive()
    while d.t < 2.0:  # fresh reports
        out = d.step(d.t)
    assert out.status.state == "following" and d.state.v == pytest.approx(0.5)
    frozen = d.t
    calls = len(d.fake.seen)
    while d.t < frozen + 0.55:  # ages up to sensor_timeout: it drives on the last report
        out = d.step(frozen)
        assert out.status.state == "following" and out.command.linear_x > 0.0
    stale = d.step(frozen)  # now older than sensor_timeout
    assert stale.status.state == "paused" and stale.status.reason == "SENSOR_STALE"
    assert stale.status.sensing is Freshness.STALE
    assert [e.kind for e in stale.status.events] == ["sensor_stale"]
    assert stale.command.linear_x == pytest.approx(0.5 - DECEL * DT)  # the hardest braking
    held = [d.step(frozen) for _ in range(20)]
    assert all(s.status.state == "paused" for s in held)
    assert held[-1].command.linear_x == 0.0 and d.state.v == 0.0  # stopped and holding
    driven = len(d.fake.seen) - calls
    assert driven == 6  # the controller only drove within the timeout
    resumed = d.step(d.t)  # fresh again
    assert resumed.status.state == "following" and resumed.status.reason is None
    assert [e.kind for e in resumed.status.events] == ["sensor_fresh"]
    assert resumed.command.linear_x > 0.0
    stale_seconds = resumed.status.interventions.sensor_stale_seconds
    assert stale_seconds == pytest.approx(d.t - DT - (frozen + 0.5), abs=1e-6)
    for _ in range(10):
        out = d.step(d.t)
    assert out.status.state == "following" and d.state.v > 0.3
    assert d.nav.counts.recoveries == 0  # the hold did not count as being stuck


def test_a_stream_that_stays_away_fails_with_sensor_lost_after_the_robot_stopped() -> None:
    d = Drive(sensor_lost_timeout=2.0)
    while d.t < 1.0:
        d.step(d.t)
    frozen = d.t
    while not d.nav.done:
        out = d.step(frozen)
    assert out.status.state == "failed" and out.status.reason == "SENSOR_LOST"
    assert out.status.events[-1].kind == "failed"
    assert d.t - DT - frozen == pytest.approx(2.0 + DT, abs=1e-6)  # at the first step past it
    assert d.steps[-2].command.linear_x == 0.0 and out.command.linear_x == 0.0


def test_a_robot_that_never_reports_is_held_after_sensor_timeout_then_lost() -> None:
    d = Drive(sensor_lost_timeout=1.5)
    first = d.step(None)
    assert first.status.state == "following" and first.command.linear_x > 0.0
    while d.steps[-1].status.state == "following":
        d.step(None)
    assert d.t - DT == pytest.approx(0.6, abs=1e-6)  # the first step after sensor_timeout
    assert d.steps[-1].status.reason == "SENSOR_STALE"
    while not d.nav.done:
        d.step(None)
    assert d.steps[-1].status.reason == "SENSOR_LOST"


def test_a_navigation_started_on_a_long_dead_stream_fails_at_once() -> None:
    d = Drive()
    d.t = 100.0
    out = d.step(90.0)
    assert out.status.state == "failed" and out.status.reason == "SENSOR_LOST"
    assert out.command.linear_x == 0.0


def test_no_sensor_mode_drives_on_the_map_alone_with_a_warning() -> None:
    d = Drive(sensing="none")
    seen = Obstacle(9.0, 5.0, 0.1)
    for _ in range(30):
        out = d.step(None)
    assert out.status.state == "following" and out.status.sensing is Freshness.NONE
    assert "no obstacle sensor" in out.status.warning
    assert d.state.v == pytest.approx(0.5)
    d.step(d.t - 2.0, [seen])  # an old report is not driven on, and does not stop the robot
    assert d.fake.seen[-1] == [] and d.steps[-1].command.linear_x > 0.0
    d.step(d.t, [seen])  # a fresh one is used
    assert d.fake.seen[-1] == [seen]
    assert d.steps[-1].status.interventions.sensor_stale_seconds == 0.0


def test_sensing_options_are_validated() -> None:
    for field, kwargs in (("sensing", {"sensing": "lidar"}),
                          ("sensor_timeout", {"sensor_timeout": 0.0}),
                          ("sensor_lost_timeout", {"sensor_timeout": 2.0,
                                                   "sensor_lost_timeout": 1.0})):
        with pytest.raises(InvalidOptions) as err:
            NavigatorOptions(**kwargs)
        assert err.value.field == field


def test_the_collision_guard_replaces_commands_counts_them_and_reports_rate_limited() -> None:
    d = Drive(replan_interval=None)  # no re-plan around it: the guard alone holds the robot
    ahead = Obstacle(4.2, 5.5, 0.3)  # not on the map; the fake controller drives at it
    while d.t < 5.0:  # the guard steps in from t = 2.5 s on
        out = d.step(d.t, [ahead])
    assert out.status.state == "following"
    guard = out.status.interventions.guard
    events = kinds(d.steps).count("guard")
    assert d.nav.counts.guard_interventions == guard
    assert guard > events >= 2  # every replaced command counted, at most one event a second
    assert events <= math.ceil(2.5 / NavigatorOptions().event_interval)
    gap = math.hypot(d.state.x - ahead.x, d.state.y - ahead.y) - ahead.radius
    assert gap >= 0.2  # the guard held the footprint off the obstacle
    assert "times since the last event" in [e for s in d.steps for e in s.status.events
                                            if e.kind == "guard"][-1].message


def test_the_rotation_shim_takeover_is_counted_and_reported() -> None:
    d = Drive(theta=math.pi)  # facing away from the path
    while d.t < 3.0:
        out = d.step(d.t)
    assert out.status.interventions.rotations == 1
    assert kinds(d.steps).count("rotate") == 1
    assert abs(math.remainder(d.state.theta, math.tau)) < NavigatorOptions().align_tolerance


# ------------------------------------------------------------------ offline, simulated time
ROOM = GridMap(walled(20, 10), 1.0)


def test_offline_dropout_holds_the_robot_then_it_arrives() -> None:
    dropout = Dropout(4.0, 3.0)
    out = run_simulation(ROOM, (2.5, 5.5, 0.0), (17.5, 5.5),
                         options=RunOptions(sensor_dropouts=(dropout,), max_time=120.0))
    assert out.success, out.message
    assert [e.kind for e in out.events if e.kind.startswith("sensor")] == ["sensor_stale",
                                                                           "sensor_fresh"]
    t = out.trajectory[:, 0]
    held = (t > dropout.start + 0.5 + DT + 0.5 / DECEL + 1e-6) & (t < dropout.start + 3.0)
    assert held.any() and np.all(out.trajectory[held, 4] == 0.0)  # stopped while stale
    # stale from the last report before the dropout + sensor_timeout to the first one after it
    assert out.interventions.sensor_stale_seconds == pytest.approx(3.0 + DT - 0.5, abs=1.5 * DT)
    report = offline_report.simulation_report(out, (17.5, 5.5), None)
    assert report.navigation.sensor_stale_seconds == out.interventions.sensor_stale_seconds
    assert command_violations(out) == []


def test_offline_dropout_longer_than_the_lost_timeout_fails_with_sensor_lost() -> None:
    out = run_simulation(ROOM, (2.5, 5.5, 0.0), (17.5, 5.5),
                         options=RunOptions(sensor_dropouts=(Dropout(4.0, 10.0),), max_time=60))
    assert not out.success and out.reason == "SENSOR_LOST"
    assert out.travel_time == pytest.approx(4.0 + 5.0, abs=2 * DT)
    assert out.trajectory[-1, 4] == 0.0 and out.collisions == 0


def crossing_run(sensing: str):
    """A robot whose obstacle stream drops out while an obstacle crosses its way ahead."""
    crosser = Obstacle(5.2, 9.0, 0.3, 0.0, -0.5)
    nav = NavigatorOptions(sensing=sensing, sensor_lost_timeout=20.0)
    return run_simulation(ROOM, (2.5, 5.5, 0.0), (17.5, 5.5), [crosser],
                          options=RunOptions(nav=nav, sensor_dropouts=(Dropout(3.0, 10.0),),
                                             max_time=120.0))


def test_a_moving_obstacle_approaching_a_robot_on_a_stale_stream_does_not_hit_it() -> None:
    held = crossing_run("required")
    assert held.collisions == 0 and held.min_clearance > 0.0
    assert held.success, held.message
    blind = crossing_run("none")  # the same run without the rule: driven blind into it
    assert blind.collisions == 1 and blind.reason == "COLLISION"


def test_cli_simulate_injects_dropouts_and_reports_the_interventions(tmp_path, capsys) -> None:
    from service.cli import main
    from service.core.mapfiles import save_map

    path = tmp_path / "room.yaml"
    save_map(ROOM, path)
    args = ["simulate", str(path), "--start", "2.5,5.5,0", "--goal", "17.5,5.5", "--json",
            "--max-time", "120"]
    code = main([*args, "--sensor-dropout", "4:2", "--sensor-dropout", "10:1.5"])
    nav = json.loads(capsys.readouterr().out)["navigation"]
    assert code == 0 and nav["state"] == "succeeded"
    assert nav["sensor_stale_seconds"] == pytest.approx(2 + 1.5 + 2 * (DT - 0.5), abs=2 * DT)
    assert {"guard_interventions", "rotations", "recoveries"} <= set(nav)
    assert [e["kind"] for e in nav["events"]].count("sensor_stale") == 2
    for bad in ("4", "a:1", "4:0", "-1:2"):
        assert main([*args, f"--sensor-dropout={bad}"]) == 2
        assert " sensor-dropout:" in capsys.readouterr().err
