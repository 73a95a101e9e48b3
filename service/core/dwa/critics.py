"""The critics of ``E = alpha PHead + beta Dist + gamma Vel + delta PathAlign`` (paper 3.3).

Each critic scores every sample in ``[0, 1]`` (higher is better); the controller normalises
each critic's scores over the admissible samples by their sum (the DWA literature's
``normal(i) = score(i) / sum_j score(j)``) and adds them with the critics' weights.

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
  and divided by it (so far obstacles do not matter).
* Vel: forward speed ``v / max_speed`` (reversing scores 0).
* PathAlign (added, keeps to the global path's contour): the distance of the trajectory's end
  point to the tracked segment (from the previous key point, or the point where the robot got
  clear sight, to the current key point), scored ``1 - min(d, cap) / cap``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from .kernels import clearance_scores, heading_finish, heading_points, path_scores
from .options import DWAOptions
from .rollout import Rollouts


@dataclass(frozen=True, slots=True)
class CriticBatch:
    """What the critics see: the rollouts, the conservative clearance [m] of every rollout point
    ``(n, T)``, the local goal (current key point) and the tracked segment ``anchor -> goal`` (world
    ``(2,)`` arrays), and the options."""

    rollouts: Rollouts
    clearance: np.ndarray
    goal: np.ndarray
    anchor: np.ndarray
    options: DWAOptions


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
        o = batch.options
        return clearance_scores(batch.clearance, o.robot_radius + o.safety_margin,
                                o.clearance_cap)


class VelocityCritic(WeightedCritic):
    __slots__ = ()
    name = "velocity"

    def score(self, batch: CriticBatch) -> np.ndarray:
        return np.asarray(np.clip(batch.rollouts.v / batch.options.max_speed, 0.0, 1.0))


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


def normalised(scores: np.ndarray) -> np.ndarray:
    """``scores / sum(scores)``; all zero when the sum is zero (the critic cannot tell)."""
    total = float(scores.sum())
    return scores / total if total > 0 else np.zeros_like(scores)
