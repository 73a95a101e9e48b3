"""The Dynamic Window Approach controller (paper section 3) following key points (section 4).

One control step:

1. Advance the local goal along the key points (:mod:`.tracking`).
2. The dynamic window ``Vm ∩ Vd`` (:mod:`.window`); on the last key point its upper speed is
   capped by ``sqrt(2 goal_decel d_goal)`` (never below the braking speed) to arrive smoothly.
3. Roll out ``v_samples x w_samples`` pairs over the horizon at once (:mod:`.rollout`).
4. Obstacle distance of every rollout point: the static lower bound and the sensed (moving)
   circles (:mod:`.costmap`; circles farther than ``robot_radius + safety_margin +
   clearance_cap`` are culled, exactly, per ``omega`` column and time), less half the distance
   between consecutive points (the 1-Lipschitz bound between them), so the clearance is
   conservative along the whole arc.
5. ``Va``: the collision time ``t_c`` is the time of the last point before the first one nearer
   than ``robot_radius`` (``inf`` for collision-free rollouts). A sample is admissible when it
   can stop before: ``|v| <= sqrt(2 dist_v v_b)`` with the arc length ``dist_v = |v| t_c`` and
   ``|omega| <= sqrt(2 dist_w omega_b)`` with the turned angle ``dist_w = |omega| t_c`` (the
   paper's formula with ``dist`` read per axis so that the units agree); where the bound
   of a point before the time every sample can stop is below ``robot_radius``, it is
   refined to the exact distance (:meth:`DWAController._refine`: the near-wall trap).
   Stopping does not
   avoid an obstacle that moves (a circle with a velocity, e.g. a tracked mover): a sample whose
   rollout comes nearer than ``robot_radius`` to one, where it will be then, is not admissible
   at all (with none admissible the robot brakes, and the navigator's evasion takes over).
6. Score the admissible samples with the critics (:mod:`.critics`); the highest ``E`` wins, the
   first in sample order (``v`` then ``omega`` ascending) on ties. With no admissible sample
   the command is the maximal braking inside the window and ``last.n_admissible == 0``.

Per step the numeric work is one numba kernel call (:func:`~.step.command`) on arrays the
controller allocates once (:class:`~.step.StepBuffers`): the arcs with the static bound and its
near-wall test, the sensed circles, the half steps and ``Va``, the critics' scores of the
admissible samples, their normalisation and the pick; beside a wall two, the refinement
between them. A sample the static bound alone rules out is never scored nor given the sensed
circles (they only lower the bound: it stays out; with none admissible, the braking sample's
clearance is completed). A critic other than the four default ones is asked for its scores
itself (:meth:`Critic.score`). The key-point tracking is one kernel call too
(:func:`~.kernels.advance_key_point`). The diagnostics (:attr:`DWAController.last`) are
copies: the buffers belong to the next step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..grid import GridMap
from ..types import Obstacle, RobotState, Twist
from .costmap import StaticClearance, obstacle_array
from .critics import Critic, CriticBatch, band, default_critics, fused_codes
from .kernels import choose
from .options import DWAOptions
from .rollout import Rollouts, horizon_times
from .step import ASKED, CLEARANCE, REFINE, StepBuffers, admissible_pick, command
from .tracking import KeyPointTracker
from .window import DynamicWindow, dynamic_window, sample_velocities


@dataclass(frozen=True)
class DWADiagnostics:
    """What one :meth:`DWAController.compute_command` did.

    window: ``(v_lo, v_hi, w_lo, w_hi)`` of ``Vm ∩ Vd`` [m/s, rad/s] (before the goal cap);
    sampled_window: the window actually sampled (goal cap applied); n_samples, n_admissible;
    samples: the sampled ``(v, omega)`` pairs ``(n, 2)``; admissible: their ``Va`` mask ``(n,)``;
    command: chosen ``(v, omega)``; trajectory: its rollout ``(T, 3)`` of ``x, y, theta``;
    scores: raw critic scores in [0, 1] of the chosen sample (empty when braking);
    min_clearance: smallest clearance [m] of the chosen trajectory, conservative (a lower bound,
    less half a rollout step) up to ``robot_radius + safety_margin + clearance_cap``; farther
    sensed obstacles are not measured, so beyond that it only says "at least that much" (the
    map edge counts as an obstacle); key_index, local_goal: the key point tracked.
    """

    window: tuple[float, float, float, float]
    sampled_window: tuple[float, float, float, float]
    n_samples: int
    n_admissible: int
    samples: np.ndarray
    admissible: np.ndarray
    command: tuple[float, float]
    trajectory: np.ndarray
    scores: dict[str, float]
    min_clearance: float
    key_index: int
    local_goal: tuple[float, float]


_DEFAULT_OPTIONS = DWAOptions()
REFINE_SLACK = 1e-3  # [m] how much nearer than the robot stands a refined rollout point may be
ASIDE_LOOKAHEAD = 0.6  # [m] the local goal past the robot while keeping aside


def _finite_state(state: RobotState) -> None:
    if not (math.isfinite(state.x) and math.isfinite(state.y) and math.isfinite(state.theta)
            and math.isfinite(state.v) and math.isfinite(state.omega)):
        for name in ("x", "y", "theta", "v", "omega"):
            value = getattr(state, name)
            if not math.isfinite(value):
                raise ValueError(f"state.{name} must be finite, got {value!r}")


class DWAController:
    """Implements :class:`service.core.interfaces.Controller` with the Dynamic Window Approach."""

    def __init__(self, grid: GridMap, options: DWAOptions = _DEFAULT_OPTIONS,
                 critics: Sequence[Critic] | None = None, *,
                 static: StaticClearance | None = None) -> None:
        self.options = options
        self.critics = tuple(default_critics(options) if critics is None else critics)
        self._weights = np.array([c.weight for c in self.critics], dtype=float)
        codes = fused_codes(self.critics)  # the critics the kernel scores (none: asked)
        self._fused = np.empty(0, dtype=np.int64) if codes is None else codes
        self._clearance_row = list(self._fused).index(CLEARANCE) if CLEARANCE in self._fused \
            else -1
        self._buffers = StepBuffers.of(options, len(self.critics))
        self._times = horizon_times(options)
        stop = max(options.max_speed / options.max_decel,
                   options.max_yaw_rate / options.max_yaw_decel) / 2.0  # [s] t_c all can stop
        self._refined = min(len(self._times), math.ceil(stop / options.sim_step) + 1)
        self.set_grid(grid, static)
        self._tracker: KeyPointTracker | None = None
        self._relief = False
        self._aside = 0.0
        self._speed_limit: float | None = None
        self.last: DWADiagnostics | None = None

    # ----------------------------------------------------------- inputs
    def set_grid(self, grid: GridMap, static: StaticClearance | None = None) -> None:
        """Use a new static map (e.g. after a replan with sensed obstacles baked in);
        ``static``: its lookup already built (``StaticClearance(grid,
        options.lookup_resolution)``, e.g. shared by the controllers of many robots)."""
        if static is not None and (static.grid is not grid or static.lookup_resolution
                                   != self.options.lookup_resolution):
            raise ValueError("static must be the StaticClearance of grid at the options' "
                             "lookup_resolution")
        self.grid = grid
        self._static = static or StaticClearance(grid, self.options.lookup_resolution)

    def new_path(self, path: np.ndarray) -> None:
        """Follow new world key points ``(N, 2)``, start..goal; tracking restarts at the first
        one and moves to the first key point ahead on the next command."""
        p = np.array(path, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
            raise ValueError(f"path must be an (N, 2) array of world points, got shape {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError("path must contain finite coordinates only")
        self._tracker = KeyPointTracker(p)
        self.last = None

    def relieve_band(self) -> None:
        """The robot was put in the band on purpose (an escape from a mover parked it beside a
        wall): until it stands clear of the band again, the Dist critic charges it for coming
        nearer, not for being there (:mod:`.critics`). Never set otherwise, so a robot that
        DWA itself brought near an obstacle keeps the full band."""
        self._relief = True

    def keep_aside(self, offset: float) -> None:
        """Follow the tracked segment shifted ``offset`` [m] to its left (negative: right) until
        told otherwise (0: on the path); the heading and path-alignment critics see the shifted
        local goal and segment, the key-point tracking and the goal cap the path itself."""
        self._aside = float(offset)

    def limit_speed(self, limit: float | None) -> None:
        """Sample no faster than ``limit`` [m/s] (never below the window's braking speed) until
        told otherwise (``None``: no limit): the navigator's yield to a crossing mover."""
        self._speed_limit = None if limit is None else float(limit)

    @property
    def segment(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The tracked segment ``(anchor, goal)`` (world ``(2,)``), ``None`` before any path."""
        return None if self._tracker is None else (self._tracker.anchor, self._tracker.goal)

    @property
    def band_relieved(self) -> bool:
        """Whether :meth:`relieve_band` still holds (until the robot stands clear of the band)."""
        return self._relief

    @property
    def current_index(self) -> int:
        """Index of the key point that is the local goal now (0 before any path)."""
        return 0 if self._tracker is None else self._tracker.index

    @property
    def path(self) -> np.ndarray | None:
        return None if self._tracker is None else self._tracker.path

    # ----------------------------------------------------------- control
    def compute_command(self, state: RobotState, obstacles: Sequence[Obstacle]) -> Twist:
        """One velocity command for ``state`` given the sensed ``obstacles``."""
        if self._tracker is None:
            raise RuntimeError("compute_command called before new_path")
        _finite_state(state)
        o = self.options
        tracker = self._tracker
        obs = obstacle_array(obstacles)
        position = np.array([state.x, state.y])
        tracker.advance(position, o.switching_radius, self._static, obs,
                        o.robot_radius + o.safety_margin)

        window = dynamic_window(state.v, state.omega, o)
        sampled = self._goal_capped(window, position, tracker)
        goal, anchor = self._shifted(tracker, position)
        relief = self._band_relief(position, obs)
        best = self._step(state, sampled, obs, goal, anchor, relief)
        b = self._buffers
        n_adm = int(b.out[0])
        scores: dict[str, float] = {}
        if n_adm:
            raw = b.raw
            scores = {c.name: float(raw[i, best]) for i, c in enumerate(self.critics)}
        cmd = (float(b.samples[best, 0]), float(b.samples[best, 1]))
        self.last = DWADiagnostics(
            window=window.as_tuple(), sampled_window=sampled.as_tuple(),
            n_samples=b.admissible.size, n_admissible=n_adm, samples=b.samples.copy(),
            admissible=b.admissible.copy(), command=cmd, trajectory=b.track.copy(),
            scores=scores, min_clearance=float(b.out[1]), key_index=tracker.index,
            local_goal=(float(tracker.goal[0]), float(tracker.goal[1])))
        return Twist(linear_x=cmd[0], angular_z=cmd[1])

    # ----------------------------------------------------------- steps
    def _goal_capped(self, window: DynamicWindow, position: np.ndarray,
                     tracker: KeyPointTracker) -> DynamicWindow:
        """``window`` with its upper speed capped on the last key point and by
        :meth:`limit_speed` (never below its lower speed)."""
        cap = math.inf if self._speed_limit is None else self._speed_limit
        if tracker.on_last:
            goal = tracker.goal
            cap = min(cap, math.sqrt(2.0 * self.options.goal_decel
                                     * float(np.hypot(goal[0] - position[0],
                                                      goal[1] - position[1]))))
        if cap >= window.v_hi:
            return window
        return DynamicWindow(window.v_lo, max(min(window.v_hi, cap), window.v_lo), window.w_lo,
                             window.w_hi)

    def _shifted(self, tracker: KeyPointTracker,
                 position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The local goal and the anchor, shifted by :meth:`keep_aside`'s offset; the goal then
        ``ASIDE_LOOKAHEAD`` along the segment past the robot (no farther than the local goal),
        so that the heading critic turns the robot to the shifted line in good time."""
        goal, anchor = tracker.goal, tracker.anchor
        if self._aside == 0.0:
            return goal, anchor
        d = goal - anchor
        length = float(np.hypot(*d))
        if length < 1e-9:
            return goal, anchor
        u = d / length
        shift = self._aside * np.array([-u[1], u[0]])
        ahead = min(float((position - anchor) @ u) + ASIDE_LOOKAHEAD, length)
        return anchor + ahead * u + shift, anchor + shift

    def _step(self, state: RobotState, window: DynamicWindow, obs: np.ndarray,
              goal: np.ndarray, anchor: np.ndarray, relief: tuple[float, float] | None) -> int:
        """The samples of ``window`` rolled out from ``state``, the conservative clearance of
        every rollout point (see module doc), ``Va``, the critics' scores towards ``goal`` on
        the segment from ``anchor`` (the Dist critic's band lowered by ``relief``:
        :meth:`_band_relief`) and the chosen sample, in one kernel call
        (:func:`~.step.command`), into the buffers; the near-wall trap refined between its
        two halves where the static bound finds points (:meth:`_refine`), and critics other
        than the default ones asked for their scores (:meth:`_asked`). Returns the chosen
        sample; ``out`` holds how many are admissible and its smallest clearance.

        Sensed obstacles farther than ``robot_radius + safety_margin + clearance_cap`` from a
        point are left out there: beyond that, clearance changes neither ``Va`` nor any
        score."""
        o = self.options
        b = self._buffers = self._buffers.with_circles(obs.shape[0])
        vs, ws = sample_velocities(window, o)
        full = o.robot_radius + o.safety_margin
        lowered, error = (full, 0.0) if relief is None else relief
        x0, y0, theta0 = float(state.x), float(state.y), float(state.theta)
        pick = (obs, b.kept, vs, self._times, b.units, x0, y0, theta0, full + o.clearance_cap,
                b.points, b.samples, b.active, o.robot_radius, o.sim_step, o.max_decel,
                o.max_yaw_decel, b.admissible, self._fused, self._weights, b.raw,
                self._clearance_row, b.k, b.heading, float(goal[0]), float(goal[1]),
                o.switching_radius, full, lowered, error, o.clearance_cap, o.max_speed,
                float(anchor[0]), float(anchor[1]), o.path_distance_cap, *window.braking(),
                b.track, b.out)
        values, stride, height, ox, oy, res = self._static.lookup_args
        best = int(command(ws, values, stride, height, ox, oy, res, self._refined, b.cells,
                           self._static.blocks, b.bounds, b.skipped, *pick))
        if best == REFINE:
            self._refine(state)
            best = int(admissible_pick(*pick))
        if best == ASKED:
            best = self._asked(vs, ws, theta0, window, goal, anchor, relief)
        return best

    def _asked(self, vs: np.ndarray, ws: np.ndarray, theta0: float, window: DynamicWindow,
               goal: np.ndarray, anchor: np.ndarray, relief: tuple[float, float] | None
               ) -> int:
        """The chosen sample when the critics are not the default ones: each asked for its
        scores (:meth:`~.critics.Critic.score`) into the ``raw`` buffer, each normalised over
        the admissible samples, weighted and summed (:mod:`.critics`), the first highest; with
        none admissible the maximal braking. Its trajectory and smallest clearance into the
        buffers, as :func:`~.step.admissible_pick` writes them."""
        o, b = self.options, self._buffers
        rolls = Rollouts(vs=vs, ws=ws, t=self._times, ux=b.units[2], uy=b.units[3], v=b.v,
                         w=b.w, x=b.x, y=b.y, theta0=theta0)
        if b.out[0]:
            batch = CriticBatch(rolls, b.clearance, goal, anchor, o, relief)
            for i, c in enumerate(self.critics):
                b.raw[i] = c.score(batch)
            best = int(choose(b.raw, self._weights, b.admissible))
        else:  # maximal braking; always a sample (see window._axis), and the goal cap keeps it
            v_brake, w_brake = window.braking()
            best = int(np.flatnonzero((rolls.v == v_brake) & (rolls.w == w_brake))[0])
        b.track[:] = rolls.trajectory(best)
        b.out[1] = b.clearance[best].min()
        return best

    def _refine(self, state: RobotState) -> None:
        """The near-wall trap: raise, in place, the static bound of the first rollout points
        (those before the time from which every sample can stop, ``self._refined``) to the
        exact distance (:meth:`StaticClearance.exact_at`) where the bound is below
        ``robot_radius`` plus the half step :func:`~.kernels.settle` takes off, and the exact
        distance is no less than the robot's own less ``REFINE_SLACK``.

        A contact among the first points is one no sample can stop before (``Va``), and the
        bound's pessimism (up to 4 cm) alone made a robot standing 0.22 m from a wall see every
        motion, along the wall and turning in place too, as such a contact: only standing was
        admissible (where an escape, or DWA with its band relieved, had parked it). A refined
        point is still a contact when its exact distance less the half step is below
        ``robot_radius``, so no motion that reaches the wall is let through; a motion that
        comes nearer than the robot stands keeps the bound (it gets no nearer to a wall than
        the bound let it, but for the slack: heading a little towards the wall, it may drive
        off along it). Farther points keep the bound too. Only beside a wall does this find
        points to refine (at most ``self._refined`` a sample)."""
        o, b = self.options, self._buffers
        head = b.clearance[:, :self._refined]
        near = head < o.robot_radius + 0.5 * o.sim_step * np.abs(b.v)[:, None]
        reach = o.robot_radius + o.safety_margin
        here = float(self._static.exact_at(np.array([state.x]), np.array([state.y]), reach)[0])
        exact = self._static.exact_at(b.x[:, :self._refined][near],
                                      b.y[:, :self._refined][near], reach)
        head[near] = np.where(exact >= here - REFINE_SLACK, np.maximum(head[near], exact),
                              head[near])

    def _band_relief(self, position: np.ndarray, obs: np.ndarray) -> tuple[float, float] | None:
        """``(band, error)`` for the Dist critic while :meth:`relieve_band` holds (it ends
        once the robot stands clear of the band); ``error`` [m]: how much lower the
        conservative clearance of a rollout point may be than the robot's own without its
        coming nearer, the lookup's pessimism and half a rollout step at full speed."""
        if not self._relief:
            return None
        o = self.options
        error = self._static.pessimism + 0.5 * o.sim_step * o.max_speed
        here = float(self._static.at(position[:1], position[1:])[0])
        still = obs[np.all(obs[:, 3:5] == 0.0, axis=1)]  # a mover does not lower the band
        if len(still):
            gaps = np.hypot(still[:, 0] - position[0], still[:, 1] - position[1]) - still[:, 2]
            here = min(here, float(gaps.min()))
        lowered = band(o, here, error)
        if lowered >= o.robot_radius + o.safety_margin:
            self._relief = False
            return None
        return lowered, error
