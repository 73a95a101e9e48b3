"""The DWA's fused kernels against the numpy code they replaced (kept here as the reference):
the same values bit for bit, and so the same command from the controller."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from service.core import GridMap, Obstacle, RobotState
from service.core.dwa import DWAController, DWAOptions
from service.core.dwa.costmap import StaticClearance
from service.core.dwa.critics import Critic, CriticBatch, default_critics
from service.core.dwa.kernels import (
    add_normalised,
    any_near,
    best_admissible,
    choose,
    circles_clear,
    circles_in_reach,
    lower_to_circles_kept,
    pairwise_sum,
)
from service.core.dwa.rollout import Rollouts, horizon_times, rollout
from service.core.dwa.step import ASKED
from service.core.dwa.window import DynamicWindow, _axis, dynamic_window, sample_velocities


def first_below(a: np.ndarray, threshold: float) -> np.ndarray:
    """Per row of ``a`` the index of its first value below ``threshold`` (``T`` if none)."""
    below = a < threshold
    return np.where(below.any(axis=1), below.argmax(axis=1), a.shape[1])


def nearest(x: np.ndarray, y: np.ndarray, gx: float, gy: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``x``, ``y`` ``(n, T)``: the index of the first point nearest to ``(gx, gy)``
    and its squared distance."""
    d = (gx - x) * (gx - x) + (gy - y) * (gy - y)
    index = d.argmin(axis=1)
    return index, d[np.arange(d.shape[0]), index]


def row_min(a: np.ndarray) -> np.ndarray:
    return np.asarray(a.min(axis=1))


def point_segment_distance(p: np.ndarray, a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The numpy reference of the kernels' segment distance: from points ``p`` ``(m, 2)`` to
    segments ``a -> a + d`` (broadcast ``(m, 2)`` or ``(2,)``)."""
    rx, ry = p[..., 0] - a[..., 0], p[..., 1] - a[..., 1]
    dx, dy = d[..., 0], d[..., 1]
    dd = dx * dx + dy * dy
    s = np.clip((rx * dx + ry * dy) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.asarray(np.sqrt((rx - s * dx) ** 2 + (ry - s * dy) ** 2))


def obstacle_clearance(obs: np.ndarray, rolls: Rollouts, x0: float, y0: float,
                       band: float = np.inf, out: np.ndarray | None = None,
                       moving: bool | None = None) -> np.ndarray:
    """:func:`circles_in_reach` and :func:`lower_to_circles_kept` of the rollouts (``inf``
    where no circle is nearer than ``band``, or ``out`` lowered in place); ``moving``: only the
    circles with a velocity (``True``) or only those without (``False``); ``None``: all."""
    result = np.full((rolls.n, rolls.t.size), np.inf) if out is None else out
    obs = np.ascontiguousarray(obs, dtype=float)
    uu, inv_uu = np.empty_like(rolls.ux), np.empty_like(rolls.ux)
    kept = np.empty(obs.shape[0], dtype=np.bool_)
    circles_in_reach(obs, rolls.vs, rolls.t, rolls.ux, rolls.uy, float(x0), float(y0),
                     float(band), uu, inv_uu, kept)
    if moving is not None:
        kept &= np.any(obs[:, 3:5] != 0.0, axis=1) == moving
    lower_to_circles_kept(obs, kept, rolls.vs, rolls.t, rolls.ux, rolls.uy, float(x0),
                          float(y0), float(band), uu, inv_uu, np.ones(rolls.n, dtype=np.bool_),
                          result)
    return result


def reference_obstacle_clearance(obs: np.ndarray, rolls: Rollouts, x0: float, y0: float,
                                 band: float = np.inf,
                                 out: np.ndarray | None = None) -> np.ndarray:
    """The numpy version of :func:`obstacle_clearance` (two culling stages, then the kept
    (column, obstacle) pairs evaluated at once and reduced per column)."""
    nv, nw, nt = rolls.vs.size, rolls.ws.size, rolls.t.size
    result = np.full((nv * nw, nt), np.inf) if out is None else out
    if obs.shape[0] == 0:
        return result
    best = result.reshape(nv, nw * nt)
    uu = rolls.ux * rolls.ux + rolls.uy * rolls.uy
    speed = max(abs(rolls.vs[0]), abs(rolls.vs[-1]))
    horizon = float(rolls.t[-1])
    sweep = point_segment_distance(np.array([x0, y0]), obs[:, :2], obs[:, 3:5] * horizon)
    obs = obs[sweep - obs[:, 2] <= band + speed * float(np.sqrt(uu.max(initial=0.0)))]
    m = obs.shape[0]
    if m == 0:
        return result
    ux, uy = rolls.ux[:, :, None], rolls.uy[:, :, None]
    qx = (obs[:, 0] - x0 + rolls.t[:, None] * obs[:, 3])[None]
    qy = (obs[:, 1] - y0 + rolls.t[:, None] * obs[:, 4])[None]
    dot = qx * ux + qy * uy
    inv_uu = np.divide(1.0, uu, out=np.zeros_like(uu), where=uu > 0)[:, :, None]
    s = np.minimum(np.maximum(dot * inv_uu, rolls.vs[0]), rolls.vs[-1])
    ex, ey = qx - s * ux, qy - s * uy
    reach = band + obs[:, 2]
    flat = np.flatnonzero(ex * ex + ey * ey <= reach * reach)
    if flat.size == 0:
        return result
    col, ob = np.divmod(flat, m)
    v = rolls.vs[:, None]
    qq = (qx * qx + qy * qy).ravel()[(col % nt) * m + ob]
    d2 = v * v * uu.ravel()[col] - 2.0 * v * dot.ravel()[flat] + qq
    d = np.sqrt(np.maximum(d2, 0.0)) - obs[ob, 2]
    if np.any(col[1:] == col[:-1]):
        starts = np.flatnonzero(np.diff(col, prepend=-1))
        col, d = col[starts], np.minimum.reduceat(d, starts, axis=1)
    best[:, col] = np.minimum(best[:, col], d)
    return result


def reference_clearance(self: DWAController, rolls: Rollouts, obs: np.ndarray,
                        state: RobotState) -> tuple[np.ndarray, np.ndarray | None]:
    """The numpy version of ``DWAController._clearance``."""
    o = self.options
    clearance = self._static.at(rolls.x, rolls.y)
    head = clearance[:, :self._refined]
    near = head < o.robot_radius + 0.5 * o.sim_step * np.abs(rolls.v)[:, None]
    if near.any():  # the near-wall trap (numpy already: the reference calls it, on its buffer)
        self._buffers.clearance[:] = clearance
        self._refine(state)
        clearance = self._buffers.clearance.copy()
    band = o.robot_radius + o.safety_margin + o.clearance_cap
    half_step = (0.5 * o.sim_step) * np.abs(rolls.v)[:, None]
    moving = np.any(obs[:, 3:5] != 0.0, axis=1)
    movers = None
    if moving.any():
        reference_obstacle_clearance(obs[~moving], rolls, state.x, state.y, band, out=clearance)
        movers = reference_obstacle_clearance(obs[moving], rolls, state.x, state.y, band)
        movers -= half_step
        np.minimum(clearance, movers + half_step, out=clearance)
    else:
        reference_obstacle_clearance(obs, rolls, state.x, state.y, band, out=clearance)
    clearance -= half_step
    return clearance, movers


def reference_admissible(self: DWAController, rolls: Rollouts, clearance: np.ndarray,
                         movers: np.ndarray | None) -> np.ndarray:
    """The numpy version of ``DWAController._admissible``."""
    o = self.options
    first_hit = first_below(clearance, o.robot_radius)
    collides = first_hit < clearance.shape[1]
    t_c = first_hit * o.sim_step
    speed, turn = np.abs(rolls.v), np.abs(rolls.w)
    stops = ((speed <= np.sqrt(2.0 * speed * t_c * o.max_decel))
             & (turn <= np.sqrt(2.0 * turn * t_c * o.max_yaw_decel)))
    admissible = np.asarray(~collides | stops)
    if movers is not None:
        admissible &= first_below(movers, o.robot_radius) == movers.shape[1]
    return admissible


def reference_bounds(self: DWAController, rolls: Rollouts, obs: np.ndarray,
                     state: RobotState) -> tuple[np.ndarray, np.ndarray, int]:
    """The numpy version of ``DWAController._bounds``."""
    clearance, movers = reference_clearance(self, rolls, obs, state)
    admissible = reference_admissible(self, rolls, clearance, movers)
    return clearance, admissible, int(admissible.sum())


def reference_choose(scores: np.ndarray, weights: np.ndarray, admissible: np.ndarray) -> int:
    """The numpy version of :func:`choose`: each critic normalised over the admissible
    samples by its sum (zero when that is not positive), weighted and summed, the first best."""
    total = np.zeros(scores.shape[1])
    for row, weight in zip(scores, weights, strict=True):
        part = row[admissible]
        norm = float(part.sum())
        total[admissible] += weight * (part / norm if norm > 0 else np.zeros_like(part))
    total[~admissible] = -np.inf
    return int(np.argmax(total))


def test_choose_equals_the_numpy_reference() -> None:
    rng = np.random.default_rng(8)
    for _ in range(300):
        n = int(rng.integers(1, 60))
        scores = rng.random((4, n)) * (rng.random((4, 1)) < 0.9)  # a critic may tell nothing
        scores[:, rng.random(n) < 0.2] = 0.5  # ties
        admissible = rng.random(n) < 0.6
        admissible[rng.integers(n)] = True
        weights = rng.uniform(0.0, 2.0, 4)
        assert choose(scores, weights, admissible) == reference_choose(scores, weights,
                                                                       admissible)


def reference_with_circles(static: StaticClearance, circles: np.ndarray,
                           reach: float) -> np.ndarray:
    """The numpy version of ``StaticClearance.with_circles``: its flat padded values."""
    values = static._values.copy()
    field = values.reshape(-1, static._stride)
    res, (ox, oy) = static.resolution, static._origin
    h, w = static._height, static._stride - 2
    for x, y, r in np.asarray(circles, dtype=float).reshape(-1, 3):
        ext = r + reach
        c0 = max(math.ceil((x - ext - ox) / res - 0.5), 0)
        c1 = min(math.floor((x + ext - ox) / res - 0.5), w - 1)
        r0 = max(math.ceil((y - ext - oy) / res - 0.5), 0)
        r1 = min(math.floor((y + ext - oy) / res - 0.5), h - 1)
        if c0 > c1 or r0 > r1:
            continue
        cx = ox + (np.arange(c0, c1 + 1) + 0.5) * res - x
        cy = oy + (np.arange(r0, r1 + 1) + 0.5) * res - y
        d = np.maximum(np.hypot(cx[None, :], cy[:, None]) - r, 0.0)
        block = field[r0 + 1:r1 + 2, c0 + 1:c1 + 2]
        np.minimum(block, d, out=block)
    return values


def test_with_circles_equals_the_numpy_reference() -> None:
    rng = np.random.default_rng(3)
    data = np.zeros((60, 80), np.int8)
    data[20:40, 30:34] = 100
    static = StaticClearance(GridMap(data, 0.05, (1.0, -2.0, 0.0)), 0.025)
    for _ in range(50):
        k = int(rng.integers(0, 10))
        circles = np.column_stack([rng.uniform(0.0, 6.0, k), rng.uniform(-3.0, 2.0, k),
                                   rng.uniform(0.0, 0.4, k)])
        reach = float(rng.uniform(0.1, 1.0))
        assert np.array_equal(static.with_circles(circles, reach)._values,
                              reference_with_circles(static, circles, reach))


def reference_scores(batch: CriticBatch) -> dict[str, np.ndarray]:
    """The numpy versions of the four critics' scores."""
    r, o = batch.rollouts, batch.options
    gx, gy = float(batch.goal[0]), float(batch.goal[1])
    nearest_k, dist2 = nearest(r.x, r.y, gx, gy)
    rows = np.arange(r.n)
    scale = o.switching_radius
    passes = dist2 < scale * scale
    k = np.where(passes, nearest_k, r.x.shape[1] - 1)
    bearing = np.arctan2(gy - r.y[rows, k], gx - r.x[rows, k])
    diff = np.mod(bearing - r.theta_at(k) + np.pi, 2.0 * np.pi) - np.pi
    weight = np.where(passes, np.sqrt(dist2) / scale if scale > 0 else 1.0, 1.0)
    band = o.robot_radius + o.safety_margin
    free = first_below(batch.clearance, band)
    capped = np.clip(row_min(batch.clearance) - band, 0.0, o.clearance_cap) / o.clearance_cap
    ends = np.column_stack((r.x[:, -1], r.y[:, -1]))
    d = point_segment_distance(ends, batch.anchor, batch.goal - batch.anchor)
    cap = o.path_distance_cap
    return {"heading": 1.0 - weight * np.abs(diff) / np.pi,
            "clearance": 0.5 * (free / batch.clearance.shape[1] + capped),
            "velocity": np.clip(r.v / o.max_speed, 0.0, 1.0),
            "path_align": 1.0 - np.minimum(d, cap) / cap}


@pytest.mark.parametrize("options", [DWAOptions(), DWAOptions(min_speed=-0.2),
                                     DWAOptions(switching_radius=0.0)])
def test_critics_equal_the_numpy_reference(options: DWAOptions) -> None:
    rng = np.random.default_rng(5)
    critics = default_critics(options)
    for _ in range(300):
        obs, rolls, x0, y0 = random_case(rng, options)
        clearance = obstacle_clearance(obs, rolls, x0, y0) + rng.uniform(0.0, 0.5)
        goal = np.array([x0, y0]) + rng.uniform(-3.0, 3.0, 2)
        anchor = goal if rng.random() < 0.1 else np.array([x0, y0]) + rng.uniform(-3, 3, 2)
        batch = CriticBatch(rolls, clearance, goal, anchor, options)
        want = reference_scores(batch)
        for critic in critics:
            assert np.array_equal(critic.score(batch), want[critic.name]), critic.name


def reference_rollout(x0: float, y0: float, theta0: float, vs: np.ndarray, ws: np.ndarray,
                      t: np.ndarray) -> Rollouts:
    """The numpy version of :func:`rollout`."""
    half = 0.5 * ws[:, None] * t
    sin_h, cos_h = np.sin(half), np.cos(half)
    turning = ws != 0.0
    chord = np.where(turning[:, None], sin_h * (2.0 / np.where(turning, ws, 1.0))[:, None], t)
    c0, s0 = np.cos(theta0), np.sin(theta0)
    ux, uy = chord * (c0 * cos_h - s0 * sin_h), chord * (s0 * cos_h + c0 * sin_h)
    shape = (vs.size * ws.size, t.size)
    x, y = np.multiply.outer(vs, ux).reshape(shape), np.multiply.outer(vs, uy).reshape(shape)
    x += x0
    y += y0
    return Rollouts(vs=vs, ws=ws, t=t, ux=ux, uy=uy, v=np.repeat(vs, ws.size),
                    w=np.tile(ws, vs.size), x=x, y=y, theta0=float(theta0))


@pytest.mark.parametrize("options", [DWAOptions(), DWAOptions(min_speed=-0.2, w_samples=7)])
def test_rollout_equals_the_numpy_reference(options: DWAOptions) -> None:
    rng = np.random.default_rng(2)
    t = horizon_times(options)
    for _ in range(200):
        window = dynamic_window(rng.uniform(-0.2, 0.5), rng.uniform(-1.5, 1.5), options)
        vs, ws = sample_velocities(window, options)
        pose = (*rng.uniform(-20.0, 20.0, 2), rng.uniform(-4.0, 4.0))
        got, want = rollout(*pose, vs, ws, t), reference_rollout(*pose, vs, ws, t)
        for name in ("ux", "uy", "v", "w", "x", "y"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), name
        assert got.theta0 == want.theta0


def random_case(rng: np.random.Generator, options: DWAOptions
                ) -> tuple[np.ndarray, Rollouts, float, float]:
    x0, y0 = rng.uniform(1.0, 9.0, 2)
    v, w = rng.uniform(options.min_speed, options.max_speed), rng.uniform(-1.0, 1.0)
    window = dynamic_window(v, w, options)
    rolls = rollout(x0, y0, rng.uniform(-np.pi, np.pi), *sample_velocities(window, options),
                    horizon_times(options))
    m = int(rng.integers(0, 12))
    obs = np.column_stack((x0 + rng.uniform(-4, 4, m), y0 + rng.uniform(-4, 4, m),
                           rng.uniform(0.0, 0.5, m),
                           rng.uniform(-0.6, 0.6, m) * (rng.random(m) < 0.6),
                           rng.uniform(-0.6, 0.6, m) * (rng.random(m) < 0.6)))
    return obs, rolls, float(x0), float(y0)


@pytest.mark.parametrize("options", [DWAOptions(), DWAOptions(min_speed=-0.2)])
def test_obstacle_clearance_equals_the_numpy_reference(options: DWAOptions) -> None:
    rng = np.random.default_rng(7)
    band = options.robot_radius + options.safety_margin + options.clearance_cap
    for _ in range(300):
        obs, rolls, x0, y0 = random_case(rng, options)
        for b in (band, np.inf):
            assert np.array_equal(obstacle_clearance(obs, rolls, x0, y0, b),
                                  reference_obstacle_clearance(obs, rolls, x0, y0, b))
        start = rng.uniform(0.0, 3.0, (rolls.n, rolls.t.size))
        got, want = start.copy(), start.copy()
        obstacle_clearance(obs, rolls, x0, y0, band, out=got)
        reference_obstacle_clearance(obs, rolls, x0, y0, band, out=want)
        assert np.array_equal(got, want)
        moving = np.any(obs[:, 3:5] != 0.0, axis=1)
        for selected, mask in ((True, moving), (False, ~moving)):
            assert np.array_equal(
                obstacle_clearance(obs, rolls, x0, y0, band, moving=selected),
                reference_obstacle_clearance(obs[mask], rolls, x0, y0, band))


class Asked:
    """A default critic the controller cannot tell from any other: it asks its scores (the
    critics' own path, :meth:`~service.core.dwa.critics.Critic.score`)."""

    def __init__(self, critic: Critic) -> None:
        self.critic, self.name, self.weight = critic, critic.name, critic.weight

    def score(self, batch: CriticBatch) -> np.ndarray:
        return self.critic.score(batch)


def reference_command(ctl: DWAController) -> Callable[..., int]:
    """The controller's kernel call (:func:`~service.core.dwa.step.command`) by the numpy
    references, for ``ctl`` (with critics it asks): the rollouts, the bounds and ``Va`` into its
    buffers, the critics then asked (:data:`ASKED`)."""
    def run(ws: np.ndarray, values: np.ndarray, stride: int, height: int, ox: float, oy: float,
            res: float, refined: int, cells: np.ndarray, blocks: np.ndarray,
            bounds: np.ndarray, skipped: np.ndarray, obs: np.ndarray, kept: np.ndarray,
            vs: np.ndarray, t: np.ndarray, units: np.ndarray, x0: float, y0: float,
            theta0: float, *rest: object) -> int:
        b = ctl._buffers
        rolls = reference_rollout(x0, y0, theta0, vs, ws, t)
        b.units[2], b.units[3], b.samples[:, 0], b.samples[:, 1] = (rolls.ux, rolls.uy, rolls.v,
                                                                    rolls.w)
        b.x[:], b.y[:] = rolls.x, rolls.y
        clearance, admissible, n_adm = reference_bounds(ctl, rolls, obs, RobotState(x0, y0,
                                                                                    theta0))
        b.clearance[:], b.admissible[:], b.out[0] = clearance, admissible, n_adm
        return ASKED
    return run


def test_the_controller_chooses_the_reference_command(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(11)
    data = np.zeros((100, 100), np.int8)
    data[40:60, 45:55] = 100
    grid, options = GridMap(data, 0.1), DWAOptions()
    asked = [Asked(c) for c in default_critics(options)]
    path = np.array([[1.0, 1.0], [9.0, 9.0]])
    checked = skipped = 0
    for _ in range(200):
        x, y = rng.uniform(0.5, 9.5, 2)
        state = RobotState(x, y, rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 0.5),
                           rng.uniform(-1.0, 1.0))
        obstacles = [Obstacle(x + dx, y + dy, 0.2, vx, vy) for dx, dy, vx, vy in
                     rng.uniform(-2.0, 2.0, (int(rng.integers(0, 8)), 4)) * (1, 1, 0.3, 0.3)]
        fused, own, reference = (DWAController(grid, options),
                                 DWAController(grid, options, asked),
                                 DWAController(grid, options, asked))
        for ctl in (fused, own, reference):
            ctl.new_path(path)
        command = fused.compute_command(state, obstacles)
        assert own.compute_command(state, obstacles) == command
        with monkeypatch.context() as patch:
            patch.setattr("service.core.dwa.controller.command", reference_command(reference))
            patch.setattr("service.core.dwa.controller.choose", reference_choose)
            assert reference.compute_command(state, obstacles) == command
        for other in (own, reference):
            assert fused.last is not None and other.last is not None
            assert np.array_equal(fused.last.admissible, other.last.admissible)
            assert fused.last.scores == other.last.scores
            assert fused.last.min_clearance == other.last.min_clearance
        assert fused.last is not None
        checked += fused.last.n_admissible < fused.last.n_samples
        skipped += bool(fused._buffers.skipped.any())  # its static lookup bounded in places
    assert checked > 20  # cases where obstacles made samples inadmissible
    assert skipped > 20


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 127, 128, 129, 255, 400, 1000, 4099])
def test_pairwise_sum_equals_numpys_sum(n: int) -> None:
    rng = np.random.default_rng(n)
    for scale in (1.0, 1e-3, 1e6):
        a = rng.random(n) * scale
        assert pairwise_sum(a) == a.sum()


def test_add_normalised_equals_the_numpy_reference() -> None:
    rng = np.random.default_rng(3)
    scores, admissible = rng.random(400), rng.random(400) < 0.7
    for rows in (np.flatnonzero(admissible), np.arange(400)):
        total, reference = rng.random(400), np.zeros(400)
        reference[:] = total
        chosen = scores[rows]
        reference[rows] += 0.7 * (chosen / float(chosen.sum()))
        add_normalised(total, scores, 0.7, rows)
        assert np.array_equal(total, reference)
    total = np.ones(4)
    add_normalised(total, np.zeros(4), 0.7, np.arange(4))  # nothing to tell apart
    assert np.array_equal(total, np.ones(4))


def test_any_near_equals_the_numpy_reference() -> None:
    rng = np.random.default_rng(4)
    v = rng.uniform(-0.2, 0.5, 40)
    for threshold in (0.05, 0.2, 0.3):
        clearance = rng.uniform(threshold, 1.0, (40, 30))
        reference = (clearance[:, :12] < 0.22 + 0.05 * np.abs(v)[:, None]).any()
        assert any_near(clearance, 12, 0.22, 0.05, v) == reference


def test_circles_clear_equals_the_numpy_reference() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        obs = np.column_stack((rng.uniform(-3, 3, (6, 2)), rng.uniform(0, 0.5, 6)))
        a, b = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2) if rng.random() < 0.9 else None
        b = a.copy() if b is None else b
        reference = bool(np.all(point_segment_distance(obs[:, :2], a, b - a) - obs[:, 2] >= 0.3))
        assert circles_clear(obs, a[0], a[1], b[0], b[1], 0.3) == reference


def test_best_admissible_equals_argmax_with_the_rest_at_minus_inf() -> None:
    rng = np.random.default_rng(6)
    for _ in range(200):
        total = rng.integers(0, 5, 40).astype(float)  # ties: the first highest
        admissible = rng.random(40) < 0.5
        admissible[rng.integers(40)] = True
        reference = total.copy()
        reference[~admissible] = -np.inf
        assert best_admissible(total, admissible) == int(np.argmax(reference))


def test_sample_velocities_equal_each_axis_alone() -> None:
    rng = np.random.default_rng(9)
    for _ in range(3000):
        lo = 0.0 if rng.random() < 0.1 else rng.uniform(-1.5, 1.0)
        hi = lo + rng.uniform(0.0, 1.0) * (rng.random() < 0.95)  # a window of one value too
        n = int(rng.integers(1, 30))
        vs, ws = sample_velocities(DynamicWindow(lo, hi, -hi, -lo), DWAOptions(
            v_samples=n, w_samples=n))
        for got, want in ((vs, _axis(lo, hi, n)), (ws, _axis(-hi, -lo, n))):
            assert np.array_equal(got, want) and np.array_equal(np.signbit(got),
                                                                np.signbit(want))
