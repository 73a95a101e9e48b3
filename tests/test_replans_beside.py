"""Re-plans beside the control steps in the core navigator (service/core/nav/planning.py), in
the offline simulation's simulated time: a re-plan that takes ``plan_delay`` seconds is
accepted at a later step, the robot drives on its old path (a re-plan ahead) or brakes (a
recovery's re-plan) meanwhile, and still arrives without contact, every command inside the
dynamic window."""

from __future__ import annotations

from concurrent.futures import Future

import pytest

from service.core import Obstacle, RobotState
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions
from service.core.nav.planning import Delayed, Inline
from service.offline import RunOptions, command_violations, run_simulation
from tests.test_navigator import two_corridors

START, GOAL, BOX = (1.5, 5.5, 0.0), (17.5, 5.5), Obstacle(10.5, 5.5, 0.35)


def replan_events(out) -> list[float]:
    return [e.t for e in out.events if e.kind == "replan"]


@pytest.mark.parametrize("delay", [0.5, 2.0])
def test_a_slow_replan_ahead_is_driven_through(delay: float) -> None:
    options = RunOptions(plan_delay=delay)
    out = run_simulation(two_corridors(), START, GOAL, [BOX], options=options)
    assert out.success and out.collisions == 0, out.message
    assert out.replans >= 1 and not command_violations(out, options)
    assert out.final_plan.smoothed_stats.length > 20.0  # the long corridor
    now = run_simulation(two_corridors(), START, GOAL, [BOX])
    assert replan_events(out)[0] >= replan_events(now)[0] + delay - 1e-9  # accepted later
    # meanwhile the robot drove on: commands kept moving it on the old path
    asked = replan_events(now)[0]
    rows = (out.trajectory[:-1, 0] >= asked) & (out.trajectory[:-1, 0] < asked + delay)
    assert rows.any() and (abs(out.commands[rows, 0]) > 0.0).any()


def test_a_slow_recovery_replan_brakes_until_it_is_accepted() -> None:
    options = RunOptions(nav=NavigatorOptions(replan_interval=None), plan_delay=1.5)
    out = run_simulation(two_corridors(), START, GOAL, [BOX], options=options)
    assert out.success and out.collisions == 0, out.message
    assert out.recoveries >= 1 and out.replans >= 1 and not command_violations(out, options)
    kinds = [e.kind for e in out.events]
    assert kinds.index("blocked") < kinds.index("recovery") < kinds.index("replan")


def test_the_navigator_asks_for_a_plan_and_accepts_it_at_a_later_step() -> None:
    class Held:  # a pool whose jobs finish when the test says so
        def __init__(self) -> None:
            self.jobs: list[tuple] = []

        def submit(self, fn):
            future: Future = Future()
            self.jobs.append((fn, future))
            return future

    pool = Held()
    nav = FusionNavigator(two_corridors(), GOAL, plans=pool)
    state = RobotState(*START, 0.0, 0.0, 0.0)
    first = nav.step(state, [], 0.0)
    assert first.status.state == "following" and not pool.jobs  # the first plan: at once
    assert nav.replan(state, 0.1, ahead=True) and nav.replanning and nav.counts.replans == 0
    assert nav.replan(state, 0.2, ahead=True)  # one under way serves the next request
    assert len(pool.jobs) == 1
    out = nav.step(state, [], 0.3)
    assert nav.replanning and out.command.linear_x > 0.0  # driving on the old plan
    fn, future = pool.jobs.pop()
    future.set_result(fn())
    out = nav.step(state, [], 0.4)
    assert not nav.replanning and nav.counts.replans == 1
    assert [e.kind for e in out.status.events].count("replan") == 1


def test_inline_and_delayed_pools_hand_back_errors() -> None:
    def fail() -> None:
        raise ValueError("no")

    for pool in (Inline(), Delayed(lambda: 0.0, 0.0)):
        assert isinstance(pool.submit(fail).exception(), ValueError)
    clock = [0.0]
    later = Delayed(lambda: clock[0], 1.0).submit(lambda: 3)
    assert not later.done()
    clock[0] = 1.0
    assert later.done() and later.result() == 3
