"""The critics of ``E = alpha PHead + beta Dist + gamma Vel + delta PathAlign`` (paper 3.3).

Each critic scores every sample in ``[0, 1]`` (higher is better); the controller normalises
each critic's scores over the admissible samples by their sum (the DWA literature's
``normal(i) = score(i) / sum_j score(j)``, all zero when the sum is not positive:
:func:`~.kernels.add_normalised`) and adds them with the critics' weights.

Readings of the paper chosen here:
* PHead: the angle between the trajectory's end heading and the bearing from its end point to
  the current key point (PythonRobotics' reading), scored ``1 - |angle| / pi``. A trajectory
  that passes within ``switching_radius`` of the key point is judged where it comes nearest to
  it instead (else a trajectory running through a key point 1 m ahead would be judged from
  beyond it, looking back), its angle weighted by that distance over ``switching_radius``
  (running through the key point scores 1).
* Dist: the mean of two parts in [0, 1]: the fraction of the horizon the trajectory stays
  clear of the band ``robot_radius + safety_margin`` (Fox et al.'s free distance along the
  arc: a later contact beats an earlier one, so arcs that dodge win even when every sample
  ends in the band), and its smallest clearance beyond that band, capped at ``clearance_cap``
  and divided by it (so far obstacles do not matter). A robot that an escape from a mover
  left standing in the band (beside a wall: :meth:`~.controller.DWAController.relieve_band`)
  is charged for coming nearer, not for being there: for the trajectories that end no nearer
  than they start (within the lookup's error) the band is then the clearance of where it
  stands less that error (:attr:`CriticBatch.relief`; one closing in keeps the full band, so
  that no creeping closer step by step is free). Else standing, at the band's edge, scores
  0.5 and every motion away along the wall, a centimetre inside it by the lookup's pessimism,
  0: a standstill.
* Vel: forward speed ``v / max_speed`` (reversing scores 0).
* PathAlign (added, keeps to the global path's contour): the distance of the trajectory's end
  point to the tracked segment (from the previous key point, or the point where the robot got
  clear sight, to the current key point), scored ``1 - min(d, cap) / cap``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from .kernels import clearance_scores, heading_finish, heading_points, path_scores
from .options import DWAOptions
from .rollout import Rollouts
from .step import CLEARANCE, HEADING, PATH_ALIGN, VELOCITY


@dataclass(frozen=True, slots=True)
class CriticBatch:
    """What the critics see: the rollouts, the conservative clearance [m] of every rollout point
    ``(n, T)``, the local goal (current key point) and the tracked segment ``anchor -> goal`` (world
    ``(2,)`` arrays), the options, and ``relief``: ``None``, or the lowered band [m] and the
    error [m] (how much lower a point's conservative clearance may be without its coming
    nearer) for the trajectories that do not close in (:func:`band`)."""

    rollouts: Rollouts
    clearance: np.ndarray
    goal: np.ndarray
    anchor: np.ndarray
    options: DWAOptions
    relief: tuple[float, float] | None = None


def band(options: DWAOptions, here: float, error: float) -> float:
    """The Dist critic's band [m] for a robot whose own conservative clearance is ``here`` [m]:
    ``robot_radius + safety_margin``, or, when ``here`` is less than that plus ``error`` [m]
    (how much lower the bound may be a few centimetres on), ``here - error``: no nearer than it
    stands. It may lie below ``robot_radius``: an escape may park the robot nearer than that
    plus the lookup's pessimism, and a band floored there held it as before; it only scores
    (a rollout point nearer than ``robot_radius`` by the bound still limits ``Va``)."""
    full = options.robot_radius + options.safety_margin
    return min(full, here - error)


class Critic(Protocol):
    @property
    def name(self) -> str: ...

    @property
    def weight(self) -> float: ...

    def score(self, batch: CriticBatch) -> np.ndarray: ...


@dataclass(frozen=True, slots=True)
class WeightedCritic:
    """A critic of :func:`default_critics`: its ``weight``, its ``name`` (a class constant) and
    ``score`` (each subclass's own)."""

    weight: float
    name: ClassVar[str]

    def score(self, batch: CriticBatch) -> np.ndarray:
        raise NotImplementedError


class HeadingCritic(WeightedCritic):
    __slots__ = ()
    name = "heading"

    def score(self, batch: CriticBatch) -> np.ndarray:
        r = batch.rollouts
        k, dy, dx, weight = heading_points(r.x, r.y, float(batch.goal[0]),
                                           float(batch.goal[1]), batch.options.switching_radius)
        return heading_finish(np.arctan2(dy, dx), k, weight, r.w, r.t, r.theta0)


class ClearanceCritic(WeightedCritic):
    __slots__ = ()
    name = "clearance"

    def score(self, batch: CriticBatch) -> np.ndarray:
        o, c = batch.options, batch.clearance
        full = o.robot_radius + o.safety_margin
        scores = clearance_scores(c, full, o.clearance_cap)
        if batch.relief is not None and batch.relief[0] < full:  # rows that do not close in
            lowered, error = batch.relief
            along = np.flatnonzero(c[:, -1] >= c[:, 0] - error)
            scores[along] = clearance_scores(c[along], lowered, o.clearance_cap)
        return scores


class VelocityCritic(WeightedCritic):
    __slots__ = ()
    name = "velocity"

    def score(self, batch: CriticBatch) -> np.ndarray:
        # (np.clip's values; it takes some microseconds longer on these few hundred samples)
        return np.asarray(np.minimum(np.maximum(batch.rollouts.v / batch.options.max_speed,
                                                0.0), 1.0))


class PathAlignCritic(WeightedCritic):
    __slots__ = ()
    name = "path_align"

    def score(self, batch: CriticBatch) -> np.ndarray:
        a, g = batch.anchor, batch.goal
        return path_scores(batch.rollouts.x, batch.rollouts.y, float(a[0]), float(a[1]),
                           float(g[0]), float(g[1]), batch.options.path_distance_cap)


def default_critics(options: DWAOptions) -> tuple[Critic, ...]:
    """The four critics with the weights of ``options`` (zero-weight critics left out)."""
    critics: tuple[Critic, ...] = (
        HeadingCritic(options.heading_weight), ClearanceCritic(options.clearance_weight),
        VelocityCritic(options.velocity_weight), PathAlignCritic(options.path_weight))
    return tuple(c for c in critics if c.weight > 0)


def fused_codes(critics: Sequence[Critic]) -> np.ndarray | None:
    """The codes of ``critics`` for :func:`~.step.score_pick` when each is one of the four
    above (its very class: a subclass may score otherwise), else ``None`` (the controller then
    asks each critic's :meth:`~Critic.score`)."""
    codes: dict[type, int] = {HeadingCritic: HEADING, ClearanceCritic: CLEARANCE,
                              VelocityCritic: VELOCITY, PathAlignCritic: PATH_ALIGN}
    kinds = [codes.get(type(c)) for c in critics]
    return None if None in kinds else np.array(kinds, dtype=np.int64)
