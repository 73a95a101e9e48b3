"""The fleet view's neighbours of every robot where the refresh saw it (one tree query for the
whole map, :meth:`MapFleet._neighbours`) against a brute-force reference over all robots."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.control.fleet import SLACK, MapFleet
from service.core.traffic import Agent


def brute_force(agents: list[Agent], me: Agent, reach: float, horizon: float) -> list[str]:
    """The robots that may come within ``reach`` of ``me`` in ``horizon`` at their speed, but a
    stale one overlapping it."""
    out = []
    for other in agents:
        if other.robot_id == me.robot_id:
            continue
        d = math.hypot(other.x - me.x, other.y - me.y)
        if other.stale and d < other.radius + me.radius:
            continue
        speed = 0.0 if other.stale else abs(other.v)
        if d - other.radius - speed * horizon <= reach:
            out.append(other.robot_id)
    return sorted(out)


def random_agents(rng: np.random.Generator, n: int = 120) -> list[Agent]:
    """``n`` robots on a 30 m x 20 m map, a fifth of them stale."""
    return [Agent(f"a{i:03d}", float(rng.uniform(0, 30)), float(rng.uniform(0, 20)),
                  float(rng.uniform(-3, 3)), float(rng.uniform(-0.5, 1.0)),
                  float(rng.uniform(0.15, 0.4)), stale=bool(rng.random() < 0.2))
            for i in range(n)]


@pytest.mark.parametrize("seed", range(4))
def test_every_robots_neighbours_where_it_stands_match_a_brute_force_reference(
        seed: int) -> None:
    rng = np.random.default_rng(seed)
    agents = random_agents(rng)
    agents.append(Agent("twin", agents[0].x + 0.1, agents[0].y, stale=True))  # overlaps a000
    fleet = MapFleet.of({a.robot_id: a for a in agents})
    for reach, horizon in ((1.0, 0.0), (2.5, 3.0), (6.0, 1.0)):
        for a in agents:
            got = fleet.others(a.robot_id, (a.x, a.y), reach, horizon)
            assert [fleet.ids[i] for i in got] == brute_force(agents, a, reach, horizon)
            assert np.array_equal(fleet.others(a.robot_id, None, reach, horizon), got)


@pytest.mark.parametrize("seed", range(4))
def test_a_robot_that_moved_since_the_refresh_gets_the_brute_force_neighbours_where_it_stands(
        seed: int) -> None:
    rng = np.random.default_rng(seed)
    agents = random_agents(rng)
    fleet = MapFleet.of({a.robot_id: a for a in agents})
    for reach, horizon in ((1.0, 0.0), (2.5, 3.0)):
        for a in agents:  # within SLACK (the neighbours of the refresh) and beyond (the tree)
            for moved in (float(rng.uniform(0, SLACK)), SLACK, float(rng.uniform(SLACK, 3))):
                heading = float(rng.uniform(-math.pi, math.pi))
                at = (a.x + moved * math.cos(heading), a.y + moved * math.sin(heading))
                want = [o.robot_id for o in agents if o.robot_id != a.robot_id and  # there
                        math.hypot(o.x - at[0], o.y - at[1]) - o.radius -
                        (0.0 if o.stale else abs(o.v)) * horizon <= reach and
                        not (o.stale and  # overlapping where the refresh saw it
                             math.hypot(o.x - a.x, o.y - a.y) < o.radius + a.radius)]
                got = fleet.others(a.robot_id, at, reach, horizon)
                assert [fleet.ids[i] for i in got] == want
