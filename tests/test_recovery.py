"""Recovery behaviours (:mod:`service.core.nav.recovery`) one by one, their escalating order,
a dead end in a 1 m corridor that the robot turns around in, and a goal made unreachable by what
the robot senses, which fails with ``NO_VALID_PATH`` in bounded time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.core import GridMap, Obstacle, RobotState
from service.core.dwa import DWAOptions
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions
from service.core.nav.recovery import (
    BackUp,
    ClearMemory,
    Recovery,
    Replan,
    Spin,
    Wait,
    sequence,
)
from service.offline import RunOptions, command_violations, run_simulation
from tests.test_navigator import two_corridors, walled

DT = 0.1


class Host:
    """A stand-in navigator recording what the behaviours ask of it."""

    def __init__(self, heading: float = 0.0, rear_clear: bool = True) -> None:
        self.dwa_options = DWAOptions()
        self.options = NavigatorOptions(wait_time=1.0)
        self.heading = heading
        self.clear = rear_clear
        self.replans = 0
        self.cleared = 0
        self.done = False
        self.replanning = False  # its re-plans are accepted at once

    def rear_clear(self, state, sensed) -> bool:
        return self.clear

    def replan(self, state, now) -> bool:
        self.replans += 1
        return True

    def clear_memory(self, now) -> None:
        self.cleared += 1

    def path_heading(self, state) -> float:
        return self.heading


def run(behaviour, host: Host, state: RobotState, limit: int = 200):
    """Tick ``behaviour`` on a unicycle executing its commands; the commands and the end state."""
    behaviour.begin(host, state, 0.0)
    commands = []
    for k in range(limit):
        command = behaviour.tick(host, state, [], k * DT)
        if command is None:
            return commands, state
        commands.append(command)
        v, w = command.linear_x, command.angular_z
        state = RobotState(state.x + v * math.cos(state.theta) * DT,
                           state.y + v * math.sin(state.theta) * DT, state.theta + w * DT, v, w)
    pytest.fail(f"{behaviour.name} did not finish")


def test_back_up_reverses_the_backoff_distance_inside_the_window() -> None:
    host = Host()
    commands, end = run(BackUp(), host, RobotState(5.0, 5.0, 0.0))
    assert all(c.linear_x < 0 and c.angular_z == 0 for c in commands)
    assert 5.0 - end.x == pytest.approx(host.options.backoff_distance, abs=0.011)
    assert commands[0].linear_x >= -host.dwa_options.max_accel * DT - 1e-12  # ramped


def test_back_up_stops_at_once_when_the_space_behind_is_not_clear() -> None:
    commands, end = run(BackUp(), Host(rear_clear=False), RobotState(5.0, 5.0, 0.0))
    assert commands == [] and end.x == 5.0


def test_wait_brakes_and_holds_for_the_wait_time() -> None:
    host = Host()
    commands, end = run(Wait(), host, RobotState(5.0, 5.0, 0.0, 0.3, 0.0))
    assert len(commands) == round(host.options.wait_time / DT)
    assert commands[0].linear_x == pytest.approx(0.3 - host.dwa_options.max_decel * DT)
    assert [round(c.linear_x, 9) for c in commands[:3]] == [0.2, 0.1, 0.0]  # hardest braking
    assert all(c.linear_x == 0.0 for c in commands[3:]) and end.v == 0.0


def test_clear_memory_and_replan_act_at_once() -> None:
    host = Host()
    assert run(ClearMemory(), host, RobotState(5.0, 5.0, 0.0)) == ([], RobotState(5.0, 5.0, 0.0))
    assert run(Replan(), host, RobotState(5.0, 5.0, 0.0))[0] == []
    assert (host.cleared, host.replans) == (1, 1)


def test_spin_turns_in_place_to_the_path_heading() -> None:
    host = Host(heading=math.pi)
    commands, end = run(Spin(), host, RobotState(5.0, 5.0, 0.0))
    assert all(c.linear_x == 0.0 for c in commands) and (end.x, end.y) == (5.0, 5.0)
    assert abs(math.remainder(end.theta - math.pi, math.tau)) <= host.options.align_tolerance


def test_a_navigator_clears_its_memory_on_request() -> None:
    nav = FusionNavigator(GridMap(walled(10, 10), 1.0), (7.5, 2.5))
    nav.step(RobotState(2.5, 2.5, 0.0), [Obstacle(5.0, 2.6, 0.05)], 0.0)
    assert len(nav.memory) == 1
    nav.clear_memory(0.1)
    assert len(nav.memory) == 0 and nav.status.events[-1].kind == "recovery"


def test_recoveries_escalate_and_run_in_sequence() -> None:
    names = [[b.name for b in sequence(k)] for k in (1, 2, 3, 4)]
    assert names[0] == ["back up", "re-plan", "spin"]
    assert names[1] == ["wait", "re-plan", "spin"]
    assert names[2] == ["back up", "clear memory", "re-plan", "spin"]
    assert names[3] == names[0]
    host = Host(heading=1.0)
    recovery, state, t = Recovery(sequence(3)), RobotState(5.0, 5.0, 0.0), 0.0
    while (command := recovery.tick(host, state, [], t)) is not None:
        v, w = command.linear_x, command.angular_z
        state = RobotState(state.x + v * math.cos(state.theta) * DT,
                           state.y + v * math.sin(state.theta) * DT, state.theta + w * DT, v, w)
        t += DT
    assert (host.cleared, host.replans) == (1, 1)
    assert state.x < 5.0 and abs(state.theta - 1.0) <= host.options.align_tolerance


# ------------------------------------------------------------------ whole runs, simulated
@pytest.mark.parametrize("replan_interval", [None, 1.0])
def test_a_robot_in_a_dead_end_of_a_1m_corridor_turns_around_and_arrives(replan_interval) -> None:
    """Without re-planning ahead the robot drives up to the obstacle and recovers; with it
    (the default) it re-plans as soon as it sees the way blocked; either way it turns around."""
    grid = two_corridors()
    options = RunOptions(nav=NavigatorOptions(replan_interval=replan_interval))
    out = run_simulation(grid, (6.5, 5.5, 0.0), (17.5, 5.5), [Obstacle(10.5, 5.5, 0.35)],
                         options=options)
    assert out.success, out.message
    assert out.collisions == 0 and out.min_clearance > 0.0
    assert out.replans >= 1
    assert (out.recoveries >= 1) if replan_interval is None else (out.recoveries == 0)
    in_corridor = (out.trajectory[:, 2] > 5.0) & (out.trajectory[:, 2] < 6.0)
    headings = np.abs(np.remainder(out.trajectory[in_corridor, 3] + math.pi, math.tau) - math.pi)
    assert headings.max() > 0.9 * math.pi  # it turned around in the corridor
    assert out.trajectory[:, 2].max() > 8.5  # and took the other corridor
    assert command_violations(out) == []


def test_a_goal_made_unreachable_by_sensed_obstacles_fails_with_no_valid_path() -> None:
    grid = two_corridors()
    blocked = [Obstacle(10.5, 5.5, 0.35), Obstacle(10.5, 9.5, 0.35)]
    out = run_simulation(grid, (1.5, 5.5, 0.0), (17.5, 5.5), blocked)
    assert not out.success and out.reason == "NO_VALID_PATH", out.message
    assert "sensed obstacle" in out.message
    assert out.travel_time < 180.0 and out.collisions == 0
    assert command_violations(out) == []


def test_the_known_obstacle_optimum_goes_around_the_obstacles_or_is_infinite() -> None:
    from service.offline import known_optimum

    grid = two_corridors()
    free = known_optimum(grid, (1.5, 5.5), (17.5, 5.5), [])
    around = known_optimum(grid, (1.5, 5.5), (17.5, 5.5), [Obstacle(10.5, 5.5, 0.35)])
    assert free == pytest.approx(16.0, abs=0.05)
    assert around > 20.0  # through the long corridor
    blocked = [Obstacle(10.5, 5.5, 0.35), Obstacle(10.5, 9.5, 0.35)]
    assert known_optimum(grid, (1.5, 5.5), (17.5, 5.5), blocked) == math.inf
