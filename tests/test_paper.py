"""The paper's experiments (section 5): the scenes, the unknown obstacles, and the fusion reaching
the goal without collision in all nine configurations over several seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.core import plan
from service.core.scenes import (
    PAPER_SCENES,
    SCENE_ROBOT_RADIUS,
    SCENE_SAFETY_MARGIN,
    make_scene,
    paper_cell_to_world,
    place_unknown_obstacles,
)
from service.offline import command_violations, paper_run

SEEDS = (0, 1)
CONFIGS = [(scene, k, seed) for scene in (1, 2, 3) for k in (1, 3, 6) for seed in SEEDS]
INFLATION = {"robot_radius": SCENE_ROBOT_RADIUS, "safety_margin": SCENE_SAFETY_MARGIN}


@pytest.mark.parametrize("spec", PAPER_SCENES, ids=lambda s: f"scene{s.number}")
def test_scenes_follow_the_paper(spec) -> None:
    scene = make_scene(spec.number)
    grid, n = scene.grid, spec.interior
    assert grid.shape == (n + 2, n + 2) and grid.resolution == 1.0
    occ = grid.occupied
    assert occ[0].all() and occ[-1].all() and occ[:, 0].all() and occ[:, -1].all()
    assert int(occ[1:-1, 1:-1].sum()) == round(spec.fraction * n * n)
    # S(n+1, 2) -> T(2, n+1) in the paper's 1-based cells: the interior's corners
    assert scene.start[:2] == paper_cell_to_world(n + 1, 2) == (n + 0.5, 1.5)
    assert scene.goal == paper_cell_to_world(2, n + 1) == (1.5, n + 0.5)
    assert not occ[1, n] and not occ[n, 1]
    astar = plan(grid, scene.start[:2], scene.goal, planner="astar", **INFLATION)
    improved = plan(grid, scene.start[:2], scene.goal, **INFLATION)
    assert astar.length <= 1.12 * math.dist(scene.start[:2], scene.goal)
    assert improved.smoothed_stats.length <= improved.length
    again = make_scene.__wrapped__(spec.number)
    assert again.seed == scene.seed and np.array_equal(again.grid.data, grid.data)


@pytest.mark.parametrize("k", (1, 3, 6))
def test_unknown_obstacles_lie_on_the_path_and_keep_it_open(k: int) -> None:
    scene = make_scene(2)
    path = plan(scene.grid, scene.start[:2], scene.goal, **INFLATION).smoothed
    obs = place_unknown_obstacles(scene.grid, path, k, seed=7, max_offset=0.3, keep_away=1.5)
    assert len(obs) == k
    centres = np.array([(o.x, o.y) for o in obs])
    for c in centres:
        a, b = path[:-1], path[1:]
        s = np.clip(np.einsum("ij,ij->i", c - a, b - a) / np.einsum("ij,ij->i", b - a, b - a),
                    0, 1)
        assert np.min(np.hypot(*(a + s[:, None] * (b - a) - c).T)) <= 0.3 + 1e-9
        assert min(math.dist(c, path[0]), math.dist(c, path[-1])) >= 1.5 + 0.3
        cx, cy = scene.grid.world_to_cell(*c)
        assert not scene.grid.occupied[cy, cx]
    pair = np.hypot(*(centres[:, None] - centres[None]).transpose(2, 0, 1))
    assert np.all(pair[~np.eye(k, dtype=bool)] >= 0.6)
    discs = np.array([(o.x, o.y, o.radius) for o in obs])
    plan(scene.grid.with_discs(discs), scene.start[:2], scene.goal, **INFLATION)  # still a path
    assert place_unknown_obstacles(scene.grid, path, k, seed=7) == obs
    assert place_unknown_obstacles(scene.grid, path, k, seed=8) != obs


IDS = [f"s{s}-k{k}-seed{d}" for s, k, d in CONFIGS]


@pytest.mark.parametrize("scene, k, seed", CONFIGS, ids=IDS)
def test_fusion_reaches_the_goal_in_every_paper_configuration(scene: int, k: int,
                                                              seed: int) -> None:
    run = paper_run(scene, k, seed)
    out = run.outcome
    assert out.success, f"{out.reason}: {out.message}"
    assert out.collisions == 0 and out.min_clearance > 0.0
    assert math.dist(out.trajectory[-1, 1:3], run.scene.goal) <= 0.25
    assert command_violations(out) == []


def test_fusion_copes_with_command_latency_and_actuation_noise() -> None:
    from service.core.nav.options import NavigatorOptions
    from service.offline import PAPER_DWA, RunOptions, sim_options_for

    sim = sim_options_for(PAPER_DWA, NavigatorOptions(), latency=0.1, linear_noise_std=0.02,
                          angular_noise_std=0.05, seed=3)
    out = paper_run(2, 3, 0, options=RunOptions(sim=sim)).outcome
    assert out.success, f"{out.reason}: {out.message}"
    assert out.collisions == 0 and out.min_clearance > 0.0
