"""A navigate that does not answer 202 has no side effect (issue: a ``navigate`` answered 500
still drove the robot): no session, no command, no active navigation; one that answers 202 sends
only finite commands inside the robot's limits. The app in-process with its own Zenoh session on
a loopback port, a scripted robot on a second one; ``hypothesis`` draws the requests."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from client.errors import ProblemError
from client.http import PlannerClient
from link.config import ZenohSettings, free_tcp_port, open_session
from schemas.robot import VelocityCommand
from service.convert import occupancy_from_grid
from service.core import GridMap
from service.core.dwa import DWAOptions
from service.settings import Settings
from tests.livekit import wait_for
from tests.test_zenoh_robots_api import ScriptedRobot, app_client

ROBOT = "prop"
DEFAULTS = DWAOptions()
ACTIVE = {"planning", "following", "recovering", "paused", "yielding"}


@pytest.fixture(scope="module")
def rig() -> Iterator[tuple[PlannerClient, str, ScriptedRobot]]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with app_client(Settings(store="memory", zenoh_listen=endpoint)) as api, \
            open_session(ZenohSettings(connect=endpoint)) as session:
        wait_for(lambda: api.ready().ready, 120)
        data = np.zeros((20, 40), dtype=np.int8)
        data[:, 20] = 100
        data[15:, 20] = 0
        map_id = api.upload_map(occupancy_from_grid(GridMap(data, 0.1))).id
        robot = ScriptedRobot(session, ROBOT)
        wait_for(lambda: api.get_robot(ROBOT).odometry is not None)
        try:
            yield api, map_id, robot
        finally:
            robot.close()


def _stop_and_collect(api: PlannerClient, robot: ScriptedRobot, before: int
                      ) -> list[VelocityCommand]:
    """Cancel (a zero command, in order after everything sent before it on the robot's one
    command stream) and return the commands received since ``before``, that zero one last."""
    api.cancel(ROBOT)
    wait_for(lambda: any(c.linear.x == 0 and c.angular.z == 0
                         for c in robot.commands[before:][-1:]), what="the stop command")
    return robot.commands[before:]


BIG = st.sampled_from([1e308, 150.0, 1e6, -1.0, 0.0, 5e-324])
SPEEDS = st.one_of(st.floats(0.05, 5.0), BIG)
CONTROLLER = st.fixed_dictionaries({}, optional={
    "max_speed": SPEEDS,
    "min_speed": st.one_of(st.floats(-5.0, 0.0), BIG, st.just(-1e308)),
    "max_yaw_rate": st.one_of(st.floats(0.1, 10.0), BIG),
    "max_accel": st.one_of(st.floats(0.1, 20.0), BIG),
    "max_decel": st.one_of(st.floats(0.1, 20.0), BIG),
    "max_yaw_accel": st.one_of(st.floats(0.1, 50.0), BIG),
    "predict_time": st.one_of(st.floats(0.2, 10.0), BIG),
    "v_samples": st.integers(-1, 150),
    "w_samples": st.integers(-1, 150),
    "robot_radius": st.one_of(st.floats(0.0, 0.3), BIG),
})


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(controller=CONTROLLER, goal_x=st.sampled_from([3.5, 1.0, 2.05, 9.0]))
def test_any_navigate_is_either_rejected_without_effect_or_bounded(rig, controller, goal_x
                                                                   ) -> None:
    api, map_id, robot = rig
    before = len(robot.commands)
    try:
        api.navigate(ROBOT, (goal_x, 0.5), map_id=map_id, controller=controller)
    except ProblemError as exc:
        assert 400 <= exc.status < 500, exc  # never a 5xx
        navigation = api.get_robot(ROBOT).navigation
        assert navigation is None or navigation.state not in ACTIVE
        sent = _stop_and_collect(api, robot, before)
        assert len(sent) == 1, sent  # only the cancel's zero command
        return
    max_speed = controller.get("max_speed", DEFAULTS.max_speed)
    min_speed = controller.get("min_speed", DEFAULTS.min_speed)
    max_yaw = controller.get("max_yaw_rate", DEFAULTS.max_yaw_rate)
    wait_for(lambda: len(robot.commands) >= before + 3, what="commands")
    for c in _stop_and_collect(api, robot, before):
        assert math.isfinite(c.linear.x) and math.isfinite(c.angular.z), c
        assert min_speed - 1e-9 <= c.linear.x <= max_speed + 1e-9, c
        assert abs(c.angular.z) <= max_yaw + 1e-9, c


@pytest.mark.parametrize("controller", [
    {"max_speed": 150},
    dict.fromkeys(("max_speed", "max_yaw_rate", "max_accel", "max_decel", "max_yaw_accel",
                   "max_yaw_decel"), 1e308),
    {"v_samples": 100, "w_samples": 100, "predict_time": 10},
], ids=["max_speed_150", "every_limit_1e308", "samples_100x100_10s"])
def test_the_attack_runs_reproductions_are_422_and_drive_nothing(rig, controller) -> None:
    api, map_id, robot = rig
    before = len(robot.commands)
    with pytest.raises(ProblemError) as exc:
        api.navigate(ROBOT, (3.5, 0.5), map_id=map_id, controller=controller)
    assert (exc.value.status, exc.value.code) == (422, "VALIDATION_ERROR"), exc.value
    assert exc.value.field is not None and exc.value.field.startswith("controller.")
    navigation = api.get_robot(ROBOT).navigation
    assert navigation is None or navigation.state not in ACTIVE
    assert len(_stop_and_collect(api, robot, before)) == 1


def test_every_command_is_clipped_to_the_declared_limits() -> None:
    from service.core import Twist
    from service.core.dwa import clip_command

    limits = DWAOptions(max_speed=0.4, min_speed=-0.1, max_yaw_rate=1.0)
    assert clip_command(Twist(6.8e306, -6.8e306), limits) == Twist(0.4, -1.0)
    assert clip_command(Twist(-3.0, 0.5), limits) == Twist(-0.1, 0.5)
    assert clip_command(Twist(-3.0, 0.5), limits, max_reverse=0.3) == Twist(-0.3, 0.5)
    assert clip_command(Twist(-3.0, 0.5), limits, max_reverse=0.05) == Twist(-0.1, 0.5)
    assert clip_command(Twist(math.nan, math.inf), limits) == Twist(0.0, 0.0)
    inside = Twist(0.2, 0.3)
    assert clip_command(inside, limits) is inside


def test_wire_bounds_are_the_cores() -> None:
    from schemas.robot import ControllerOptions
    from service.core.dwa import options as core

    fields = ControllerOptions.model_fields

    def upper(name: str) -> float:
        return next(m.le for m in fields[name].metadata if getattr(m, "le", None) is not None)
    assert upper("max_speed") == core.MAX_SPEED == -next(
        m.ge for m in fields["min_speed"].metadata if getattr(m, "ge", None) is not None)
    assert upper("max_yaw_rate") == core.MAX_YAW_RATE
    assert upper("max_accel") == upper("max_decel") == core.MAX_ACCEL
    assert upper("max_yaw_accel") == upper("max_yaw_decel") == core.MAX_YAW_ACCEL
    assert upper("predict_time") == core.MAX_PREDICT_TIME
    assert upper("robot_radius") == upper("safety_margin") == core.MAX_LENGTH
    assert upper("heading_weight") == core.MAX_WEIGHT


def test_a_robot_that_cannot_reverse_says_so_in_its_navigation_options() -> None:
    """The reverse limit the session clips to comes from the request: 0 when the robot sets
    backoff_speed and evade_reverse_speed to 0, the escape's 0.3 m/s by default."""
    from schemas.robot import NavigationOptions
    from service import convert
    from service.core.dwa import DWAOptions
    from service.core.nav.options import reverse_limit

    dwa = DWAOptions(min_speed=0.0)
    never = convert.navigator_options(
        NavigationOptions(backoff_speed=0, evade_reverse_speed=0), "improved_astar")
    assert reverse_limit(dwa, never) == 0.0
    default = convert.navigator_options(NavigationOptions(), "improved_astar")
    assert reverse_limit(dwa, default) == 0.3
