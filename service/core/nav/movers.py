"""Moving obstacles in the navigator: the tracker of the sensed returns and the evasive choice.

Tracking (:class:`MoverWatch`). The returns the map does not have go to a
:class:`~service.core.tracking.Tracker`, once per report (a report repeated over several
control periods is tracked once, at its own time). A return within ``radius + cluster_gap`` of a
moving track (at the report's time) is a moving return: it is not remembered (the memory is for
what stands), and the returns remembered for a track before it was known to move are forgotten.
The controller and the guard see each moving track as one circle of the track's radius plus
``mover_margin`` [m] (a person may turn towards the robot; a wider berth than to a wall) at its
position predicted to the step's time, with its estimated velocity (so DWA scores every rollout
point against where the mover will be then, :mod:`service.core.dwa.costmap`); the static
returns they see as before, at rest (a velocity in the report is the tracker's measurement, not
the controller's truth).

Giving way (:func:`aside`). A mover coming head-on along the path makes DWA follow the path
shifted to the right of the mover's line (the left when the right lacks room), from when its
track first shows the motion, so that the robot turns aside while the mover is still far.
A mover crossing the path that gets to the robot's way first makes DWA sample no faster than
the speed that lets it pass in front (:func:`yield_speed`): the robot slows down on its
heading rather than turning ahead of the crosser.

Evading (:func:`escape`). Standing still is no safe state when a mover's predicted sweep runs
through the robot: the mover does not avoid it. The navigator's last layer checks where the
command leads (one period, then the hardest braking, then standing until ``evade_horizon``
[s]); when a mover's predicted circle comes within ``robot_radius + margin`` of that (for a
command that stands or turns in place, the circle grown to the disc the mover can reach by a
bounded change of its velocity, :func:`reach`), it looks for an escape among a few motions
(forwards on arcs, turning away either side, backing up at ``reverse`` [m/s]), each held
over the horizon or for ``ESCAPE_HOLDS`` [s] and then braked to
rest (a side step that stops in a refuge beside the mover's way: in a corridor no arc held for
the whole horizon misses both the walls and a mover coming head-on), ramped at the acceleration
limits: clear of the map, the remembered and the static sensed returns, and of every mover's
predicted circle by ``robot_radius + margin``, over ``ESCAPE_REACH`` evade horizons (so that
it ends in a refuge rather than backing away from something faster). The clearest escape (the
largest least clearance to the movers, capped at ``ESCAPE_ROOM`` to spare; ties: the shortest
hold, then the one heading most towards the path) replaces the command; it is chosen anew at
every step (a receding horizon), and the navigator resumes following once standing is safe
again (re-planning from the refuge); without one it brakes and reports which track it cannot
escape. A forward command that, held, keeps as clear as the clearest escape
(:func:`drives_clear`) is no reason to evade: the robot drives on (passing in front of a
crossing mover, it backed up into the mover's way to a shorter escape).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from ..dwa import DWAOptions
from ..grid import GridMap
from ..tracking import Tracker, TrackerOptions, Tracks
from ..types import RobotState, Twist
from .memory import ObstacleMemory, Returns

EVADE_STEP = 0.1  # [s] between the points of an escape's prediction
ESCAPE_HOLDS = tuple(0.25 * k for k in range(1, 12))  # [s] an escape's drive before braking
ESCAPE_REACH = 2.0  # an escape is checked over this many evade horizons (ending in a refuge)
ESCAPE_ROOM = 0.1  # [m] clearance to the movers beyond which escapes rank by their hold
ESCAPE_BATCH = 12  # the best ranked escapes checked against the map first (:func:`escape`)
HEAD_ON_REACH = 6.0  # [m] how far ahead a mover coming head-on makes the robot keep aside
ASIDE_FRACTIONS = np.linspace(1.0, 0.7, 7)  # of ``need``: how far beside a mover's line, tried
REACH_TIME = 1.0  # [s] how long a mover's reachable disc grows (:func:`reach`)
HEAD_ON_SPEED = 0.2  # [m/s] the least closing speed along the path of a mover coming head-on
FOLLOW_SPEED = 0.1  # [m/s] the least speed along the path of a mover going the robot's way
DRIFT_SPEED = 0.1  # [m/s] the least speed across the path of a mover passed behind
HEAD_ON_DRIFT = 0.5  # of its closing speed: the least drift of a head-on mover passed behind
CROSS_SHIFT = 0.5  # of ``need``: the largest shift to pass a crossing mover in front
MEET_TIME = 6.0  # [s] how far ahead a head-on mover's drift is predicted (:func:`aside`)
YIELD_SPEEDS = np.linspace(0.0, 1.0, 21)  # of ``max_speed``: the speeds :func:`yield_speed` tries
YIELD_TIME = 12.0  # [s] the longest a crosser's passage is predicted (:func:`yield_speed`)


class MoverWatch:
    """Tracks one navigation's sensed returns (module docstring)."""

    def __init__(self, options: TrackerOptions | None = None, margin: float = 0.0) -> None:
        self.tracker = Tracker(options)
        self.margin = margin
        self.forgotten = 0  # remembered returns forgotten because their track turned moving
        self._report_at: float | None = None
        # the tracks and time predicted to, every track's circles, the moving ones'
        self._cache: tuple[Tracks, float, np.ndarray, np.ndarray] | None = None

    @property
    def tracks(self) -> Tracks:
        return self.tracker.tracks

    def sense(self, returns: np.ndarray, probe: np.ndarray, report_at: float | None,
              now: float, memory: ObstacleMemory) -> tuple[Returns, np.ndarray]:
        """Track the unknown ``returns`` ``(N, 5)`` of the report sensed at ``report_at`` [s]
        (``None``: no usable report), remember the static ones (``probe``: their probe points)
        and return what the controller sees (static returns at rest, then the moving tracks
        predicted to ``now``) with the same as circles ``(K, 5)`` for the guard."""
        updated = report_at is not None and report_at != self._report_at and \
            (self._report_at is None or report_at > self._report_at)
        if updated and report_at is not None:
            self._report_at = report_at
            tracks = self.tracker.update(returns, report_at)
            self.forgotten += memory.forget_tracks(tracks.id[tracks.moving])
        tracks = self.tracks
        moving, circles = _view(returns, tracks.position, tracks.radius, tracks.moving,
                                self.tracker.options.cluster_gap, self.circles(now))
        if updated:
            track = tracks.id[tracks.track_of] if len(tracks) else np.full(len(returns), -1)
            memory.remember(probe[~moving], returns[~moving, 2], now, track[~moving])
        return Returns(circles), circles

    def circles(self, now: float) -> np.ndarray:
        """The moving tracks as circles ``(K, 5)`` predicted to ``now`` [s], grown by the
        margin (read-only: made once per step for the step's several readers)."""
        return self._predicted(now, True)

    def oncoming(self, now: float) -> np.ndarray:
        """Every track, moving or not yet known to, as circles ``(K, 5)`` predicted to ``now``
        [s] and grown by the margin, for :func:`aside` (it only shifts the line DWA scores;
        read-only)."""
        return self._predicted(now, False)

    def _predicted(self, now: float, moving_only: bool) -> np.ndarray:
        """Every track and the moving ones, predicted once per step (tracks and time)."""
        tracks = self.tracks
        cached = self._cache
        if cached is None or cached[0] is not tracks or cached[1] != now:
            every, moving = tracks.circles_at(now, self.margin) if len(tracks) else \
                (np.zeros((0, 5)), np.zeros((0, 5)))
            every.flags.writeable = moving.flags.writeable = False
            cached = self._cache = (tracks, now, every, moving)
        return cached[3] if moving_only else cached[2]


@njit(cache=True)
def _view(returns: np.ndarray, position: np.ndarray, radius: np.ndarray, moving: np.ndarray,
          gap: float, movers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which ``returns`` ``(N, 5)`` lie on a moving track (within its ``radius`` + ``gap`` of
    its ``position`` at the report's time, the tracks' arrays ``(M,)``, ``(M, 2)``) and what
    the controller sees: the others at rest, then the moving tracks' circles ``movers``
    ``(K, 5)``."""
    n = returns.shape[0]
    on = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        for k in range(position.shape[0]):
            if moving[k] and np.hypot(returns[i, 0] - position[k, 0],
                                      returns[i, 1] - position[k, 1]) - returns[i, 2] \
                    <= radius[k] + gap:
                on[i] = True
                break
    out = np.zeros((n - on.sum() + movers.shape[0], 5))
    row = 0
    for i in range(n):
        if not on[i]:
            out[row, :3] = returns[i, :3]
            row += 1
    out[row:] = movers
    return on, out


def aside(state: RobotState, anchor: np.ndarray, goal: np.ndarray, movers: np.ndarray,
          grid: GridMap, o: DWAOptions, side: float = -1.0,
          moving: np.ndarray | None = None) -> float:
    """The lateral offset [m, to the left of ``anchor -> goal``; negative: right] at which to
    follow the path so as to give way to a mover in the way, 0 when none is.

    Three kinds of movers ``(K, 5)`` ahead of the robot within ``HEAD_ON_REACH`` are in the way:

    * one coming head-on (closing along the segment at ``HEAD_ON_SPEED`` or more, more along
      than across it) whose line, where the robot (at ``max_speed``) comes level with it (its
      drift predicted until then, at most ``MEET_TIME``), passes nearer the robot's than
      ``need`` = its radius + ``robot_radius + 2 safety_margin``;
    * one going the robot's way at ``FOLLOW_SPEED`` or more and drifting across at
      ``DRIFT_SPEED`` or more whose line passes that near now: a walker the robot would
      shadow (running beside its sweep scores clearer than crossing its wake: walkers scan
      seed 2 followed one 2.5 m off the path for 6 s, README);
    * one crossing (drifting across at ``DRIFT_SPEED`` or more, faster than along) whose line
      where the robot comes level with it passes that near the robot's or the path's, when
      passing in front of it (on the side it drifts to) needs a shift of at most
      ``CROSS_SHIFT need``: the robot then veers that little early, rather than meeting the
      mover's sweep late (a larger shift, or passing behind, which needs the robot to slow
      down rather than to steer, is left to DWA and the escapes).

    The robot then keeps ``need`` beside that line: in front of a crossing mover; behind any
    other (the side it drifts from) when it drifts at ``DRIFT_SPEED`` or more, and a head-on one
    at half its closing speed or more as well (``HEAD_ON_DRIFT``; passing on the side it drifts
    to is passing through its way: walkers scan seed 7 kept right of a walker bearing right and
    stood 4 s in an escape), else to the right (like people do); the other side where the first
    lacks room. So DWA turns aside while the mover is still far and finds trajectories beside
    its sweep sooner, rather than braking into it (every rollout along the path meets the sweep)
    and leaving the escape to pull over. The navigator passes every track, also one not yet
    known to move (only the scoring changes, not what is admissible; a static track whose
    velocity estimate is briefly high can shift it too, see the README). The room on a side: the
    map's clearance, at least ``robot_radius + safety_margin``, on the shifted line beside the
    robot and halfway to the mover; where ``need`` does not fit, as near to it as fits down to
    0.7 ``need`` (a track's radius grows as more of it is seen: the side taken should not flip
    for a few centimetres); with room on neither side, 0 (the escape takes over). ``side``: the
    side tried first for a mover that does not drift (-1 right, 1 left; the navigator keeps the
    one it took while the mover comes). ``moving``: which movers are known to move (default:
    all); only a head-on one counts before (a static track's velocity estimate, briefly high,
    shifted the line on the static scenes of ``bench navigation`` otherwise).
    """
    if len(movers) == 0:
        return 0.0
    known = np.ones(len(movers), dtype=np.bool_) if moving is None else \
        np.asarray(moving, dtype=np.bool_)
    j, along, line, need, side, robot, ux, uy = _aside_frame(
        state.x, state.y, float(anchor[0]), float(anchor[1]), float(goal[0]), float(goal[1]),
        movers, o.max_speed, o.robot_radius, 2.0 * o.safety_margin, known, side)
    if j < 0:
        return 0.0
    u, n = np.array([ux, uy]), np.array([-uy, ux])
    here = np.array([state.x, state.y]) - robot * n
    probes = np.array([here, here + 0.5 * along * u])
    room = o.robot_radius + o.safety_margin
    offsets = line + np.concatenate([side * need * ASIDE_FRACTIONS,
                                     -side * need * ASIDE_FRACTIONS])  # in the order tried
    points = (probes[None, :, :] + offsets[:, None, None] * n).reshape(-1, 2)
    fits = np.flatnonzero(grid.clearance_at(points).reshape(len(offsets), 2).min(axis=1) >= room)
    return float(offsets[fits[0]]) if len(fits) else 0.0


@njit(cache=True)
def _aside_frame(x: float, y: float, ax: float, ay: float, gx: float, gy: float,
                 movers: np.ndarray, max_speed: float, radius: float, margins: float,
                 known: np.ndarray, side: float
                 ) -> tuple[int, float, float, float, float, float, float, float]:
    """:func:`aside`'s movers ``(K, 5)`` in the frame of the segment ``(ax, ay) -> (gx, gy)``
    from the robot at ``(x, y)`` and the choice of :func:`_in_the_way`: the mover's row (``-1``:
    none in the way, also when none is ahead within ``HEAD_ON_REACH`` or the segment is
    shorter than 1e-9 m), its distance along, line, ``need`` and side, the robot's offset and
    the segment's unit vector."""
    dx, dy = gx - ax, gy - ay
    length = math.hypot(dx, dy)
    if length < 1e-9:
        return -1, 0.0, 0.0, 0.0, side, 0.0, 0.0, 0.0
    ux, uy = dx / length, dy / length
    k = movers.shape[0]
    along = np.empty(k)
    ahead = False
    for j in range(k):
        along[j] = (movers[j, 0] - x) * ux + (movers[j, 1] - y) * uy
        ahead = ahead or 0.0 < along[j] < HEAD_ON_REACH
    if not ahead:  # none ahead: none in the way
        return -1, 0.0, 0.0, 0.0, side, 0.0, ux, uy
    lateral, closing, sideways = np.empty(k), np.empty(k), np.empty(k)
    for j in range(k):
        lateral[j] = -(movers[j, 0] - ax) * uy + (movers[j, 1] - ay) * ux
        closing[j] = -(movers[j, 3] * ux + movers[j, 4] * uy)
        sideways[j] = -movers[j, 3] * uy + movers[j, 4] * ux
    robot = -(x - ax) * uy + (y - ay) * ux
    j, line, need, side = _in_the_way(along, lateral, closing, sideways,
                                      np.ascontiguousarray(movers[:, 2]), robot, max_speed,
                                      radius, margins, known, side)
    return j, along[j] if j >= 0 else 0.0, line, need, side, robot, ux, uy


@njit(cache=True)
def _in_the_way(along: np.ndarray, lateral: np.ndarray, closing: np.ndarray,
                sideways: np.ndarray, radii: np.ndarray, robot: float, max_speed: float,
                radius: float, margins: float, known: np.ndarray, side: float
                ) -> tuple[int, float, float, float]:
    """:func:`aside`'s choice of the mover in the way, one loop over the movers (their
    distances ``along`` the segment, ``lateral`` offsets, ``closing`` and ``sideways`` speeds
    and ``radii`` ``(K,)``; the robot's offset ``robot``; ``radius``: the robot's,
    ``margins``: ``2 safety_margin``): the nearest ahead (the first of equals), its line and
    ``need``, and the side to try first (``side`` unless it drifts); ``-1`` when none is in
    the way. The array version's operations per mover (the products along and across the
    segment are :func:`_aside_frame`'s plain sums: numpy's fused ones differ in the last
    bits, tests/test_nav_kernels.py)."""
    best, j_best = math.inf, -1
    line_best, need_best, side_best = 0.0, 0.0, side
    for j in range(along.size):
        a = along[j]
        if not (0.0 < a < HEAD_ON_REACH) or not a < best:
            continue
        c, s = closing[j], sideways[j]
        drift = abs(s)
        need = radii[j] + radius + margins
        head_on = c >= HEAD_ON_SPEED and drift < c
        shadowed = known[j] and -c >= FOLLOW_SPEED and drift >= DRIFT_SPEED
        crossing = known[j] and drift >= DRIFT_SPEED and not head_on and not shadowed \
            and abs(c) < drift
        meet = min(max(a / max(max_speed + c, 1e-9), 0.0), MEET_TIME)
        line = lateral[j] + s * meet if head_on or crossing else lateral[j]
        near = abs(line - robot) < need
        sign = 1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0
        front = line + sign * need - robot
        crossing = crossing and (near or abs(line) < need) and abs(front) <= CROSS_SHIFT * need
        if not (((head_on or shadowed) and near) or crossing):
            continue
        best, j_best, line_best, need_best = a, j, line, need
        side_best = side
        if crossing:
            side_best = math.copysign(1.0, s)  # in front of it
        elif drift >= max(DRIFT_SPEED, HEAD_ON_DRIFT * c):
            side_best = -math.copysign(1.0, s)  # behind it
    return j_best, line_best, need_best, side_best

def yield_speed(state: RobotState, anchor: np.ndarray, goal: np.ndarray, movers: np.ndarray,
                o: DWAOptions) -> float | None:
    """The speed [m/s] to hold along the segment ``anchor -> goal`` so as to let a crossing
    mover get to the robot's way first and pass in front of the robot, or ``None`` (no limit).

    A time-to-conflict rule. Among the moving tracks ``(K, 5)`` ahead within
    ``HEAD_ON_REACH``, a crosser drifts across the segment at ``DRIFT_SPEED`` or more, faster
    than along it, and is not going the robot's way at ``FOLLOW_SPEED`` or more (those
    :func:`aside` passes behind by a shift); it gets there first when its circle comes within
    ``need`` = its radius + ``robot_radius + safety_margin`` of the robot's line (the line
    through the robot along the segment) before the robot, at ``max_speed``, comes level with
    it. Each crosser that gets there first is predicted at constant velocity until its circle
    has left the line by ``need`` (at most ``YIELD_TIME``); the robot drives along the line
    from where it is, ramping at its acceleration limits to each of ``YIELD_SPEEDS`` and
    holding it. When full speed comes within ``robot_radius + safety_margin`` of such a
    crosser and a slower speed does not, the fastest such speed is the limit: the robot keeps
    its heading and lets the crosser clear the line, a speed change rather than the turn away
    DWA takes on its own (its 3 s horizon sees the turn clear, and the crosser then keeps
    coming: walkers velocities seed 6 veered north ahead of a walker crossing northwards and
    stood 3 s in an escape, 1.34x, README). When full speed keeps clear, or no speed does
    (standing is hit too: the escapes' case), ``None``. A crosser the robot gets to first is
    left to :func:`aside` (passing in front) and DWA: limiting the speed for it as well made
    the robot slow down into the way of a mover it would have passed in front of (crossing
    velocities seed 2: 1.34x)."""
    if len(movers) == 0:
        return None
    crossers, leave, ux, uy = _crossers(state.x, state.y, float(anchor[0]), float(anchor[1]),
                                        float(goal[0]), float(goal[1]), movers, o.max_speed,
                                        o.robot_radius + o.safety_margin)
    if not crossers.any():
        return None
    u = np.array([ux, uy])
    c = movers[crossers]
    until = min(float(leave[crossers].max()), YIELD_TIME)
    t = EVADE_STEP * np.arange(0, math.ceil(until / EVADE_STEP) + 1)
    speeds = YIELD_SPEEDS * o.max_speed
    vs = _profile(max(state.v, 0.0), speeds, o.max_accel, o.max_decel, t,
                  np.full(len(speeds), math.inf))
    s = np.hstack([np.zeros((len(speeds), 1)), np.cumsum(0.5 * (vs[:, 1:] + vs[:, :-1])
                                                         * EVADE_STEP, axis=1)])
    x, y = state.x + s * u[0], state.y + s * u[1]
    gap = _mover_gap(t, x, y, c)  # (S, T, K)
    live = t[None, :, None] <= leave[crossers][None, None, :]
    clear = np.asarray(np.where(live, gap >= o.robot_radius + o.safety_margin, True)
                       .all(axis=(1, 2)))
    if clear[-1] or not clear.any():
        return None
    return float(speeds[np.flatnonzero(clear).max()])


@njit(cache=True)
def _crossers(x: float, y: float, ax: float, ay: float, gx: float, gy: float,
              movers: np.ndarray, max_speed: float, room: float
              ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """:func:`yield_speed`'s crossers among the movers ``(K, 5)`` that get to the line of the
    robot at ``(x, y)`` along ``(ax, ay) -> (gx, gy)`` first (``room``: ``robot_radius +
    safety_margin``), the time [s] until each one's circle has left the line, and the
    segment's unit vector; none when the segment is shorter than 1e-9 m or no mover is ahead
    within ``HEAD_ON_REACH``."""
    k = movers.shape[0]
    crossers = np.zeros(k, dtype=np.bool_)
    leave = np.zeros(k)
    dx, dy = gx - ax, gy - ay
    length = math.hypot(dx, dy)
    if length < 1e-9:
        return crossers, leave, 0.0, 0.0
    ux, uy = dx / length, dy / length
    for j in range(k):
        rx, ry = movers[j, 0] - x, movers[j, 1] - y
        along = rx * ux + ry * uy
        if not 0.0 < along < HEAD_ON_REACH:
            continue
        closing = -(movers[j, 3] * ux + movers[j, 4] * uy)
        sideways = -movers[j, 3] * uy + movers[j, 4] * ux
        drift = abs(sideways)
        need = movers[j, 2] + room
        sign = 1.0 if sideways > 0.0 else -1.0 if sideways < 0.0 else 0.0
        towards = (-rx * uy + ry * ux) * sign  # to the robot's line, negative while it comes
        rate = max(drift, 1e-9)
        leave[j] = (need - towards) / rate  # [s] until its circle has left the line
        enter = max(-towards - need, 0.0) / rate  # [s] until it comes within need of it
        level = along - closing * enter  # where along the segment it does
        crossers[j] = drift >= DRIFT_SPEED and closing > -FOLLOW_SPEED and \
            abs(closing) < drift and leave[j] > 0.0 and enter * max_speed < level
    return crossers, leave, ux, uy


def escape(state: RobotState, movers: np.ndarray, ids: np.ndarray, grid: GridMap,
           static: np.ndarray, heading: float, o: DWAOptions, margin: float, horizon: float,
           reverse: float) -> tuple[Twist | None, float]:
    """The clearest escape (module docstring) and its least clearance [m] to the movers, or
    ``(None, clearance of standing)`` when none is clear. ``static``: sensed circles ``(N, 3+)``
    at rest; ``heading``: the path's bearing [rad]."""
    need = o.robot_radius + margin
    v, w, hold = _candidates(o, reverse, horizon)
    t, x, y = _trajectories(state, v, w, hold, o, ESCAPE_REACH * horizon)
    gap = _least_gaps(t, x, y, np.ascontiguousarray(movers, dtype=float))
    score = np.minimum(gap, need + ESCAPE_ROOM)
    towards = np.cos(np.remainder(state.theta + w * np.minimum(hold, horizon) - heading
                                  + math.pi, math.tau) - math.pi)
    live = np.flatnonzero(gap >= need)  # the largest score, then the shortest hold, then
    order = live[np.lexsort((live, -towards[live], hold[live], -score[live]))]  # towards
    for batch in (order[:ESCAPE_BATCH], order[ESCAPE_BATCH:]):  # the first clear of the rest
        clear = _clear_of(x[batch], y[batch], grid, static, need)
        if clear.any():
            best = int(batch[np.argmax(clear)])
            return Twist(float(v[best]), float(w[best])), float(gap[best])
    t, x, y = _trajectories(state, np.zeros(1), np.zeros(1), np.full(1, math.inf), o, horizon)
    return None, float(_mover_gap(t, x, y, movers).min())


def drives_clear(state: RobotState, command: Twist, movers: np.ndarray, grid: GridMap,
                 static: np.ndarray, o: DWAOptions, margin: float, horizon: float,
                 accel: float) -> bool:
    """Whether driving on, ``command`` held, is as clear as the clearest escape: of the map and
    ``static`` by ``robot_radius + margin``, of every mover's reachable disc (:func:`reach`,
    ``accel`` [m/s^2]: a walker may turn towards the robot) by ``ESCAPE_ROOM`` more, over
    ``ESCAPE_REACH`` evade horizons. Then the navigator drives on rather than evading: the
    escapes rank the shortest drive first, and a robot passing in front of a crossing mover,
    clear by a metre, backed up into its way when standing there would be hit (crossing
    velocities seed 2: 1.31x, README). Without the discs, a walker that turned towards the
    robot left it no escape a step later."""
    need = o.robot_radius + margin
    v, w, hold = (np.array([c]) for c in (command.linear_x, command.angular_z, math.inf))
    t, x, y = _trajectories(state, v, w, hold, o, ESCAPE_REACH * horizon)
    gap = _mover_gap(t, x, y, movers)[0] - reach(t, accel, REACH_TIME)[:, None]
    if len(movers) and gap.min() < need + ESCAPE_ROOM:
        return False
    return bool(_clear_of(x, y, grid, static, need)[0])


def _clear_of(x: np.ndarray, y: np.ndarray, grid: GridMap, static: np.ndarray,
              need: float) -> np.ndarray:
    """Which of the escapes' centres ``(C, T)`` keep ``need`` [m] clear of the map and of the
    ``static`` circles ``(N, 3+)``. :func:`escape` asks it only for the escapes clear of the
    movers (most are not, and these checks cost the most), the ``ESCAPE_BATCH`` ranked best
    first and the others only when none of those is clear (each point is checked on its own,
    so the choice is the same as checking every escape)."""
    if len(x) == 0:
        return np.zeros(0, dtype=bool)
    points = np.column_stack([x.ravel(), y.ravel()])
    ok = grid.clearance_at(points).reshape(x.shape).min(axis=1) >= need
    if len(static) and ok.any():
        tree = cKDTree(static[:, :2])
        k = min(len(static), 4)
        rows = np.flatnonzero(ok)
        d, i = tree.query(points.reshape(*x.shape, 2)[rows].reshape(-1, 2), k=k,
                          distance_upper_bound=need + float(static[:, 2].max()))
        r = np.append(static[:, 2], 0.0)[i]  # i == len(static): none that near
        ok[rows] = (d - r).reshape(len(rows), -1).min(axis=1) >= need
    return np.asarray(ok)


def _candidates(o: DWAOptions, reverse: float,
                horizon: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Target velocities ``v, omega`` and holds [s] ``(C,)``: forwards at full and half speed
    on five arcs, and backing up at ``reverse`` [m/s] straight and on two arcs, each held for
    every one of ``ESCAPE_HOLDS`` shorter than ``horizon`` and for ever."""
    turns = (-o.max_yaw_rate, -0.5 * o.max_yaw_rate, 0.0, 0.5 * o.max_yaw_rate, o.max_yaw_rate)
    pairs = [(v, w) for v in (o.max_speed, 0.5 * o.max_speed) for w in turns]
    if reverse > 0:
        pairs += [(-reverse, w) for w in turns[::2]]
    holds = [h for h in ESCAPE_HOLDS if h < horizon] + [math.inf]
    v, w, hold = (np.array(c, dtype=float) for c in zip(*[(v, w, h) for v, w in pairs
                                                          for h in holds], strict=True))
    return v, w, hold


def stop_hit(state: RobotState, command: Twist, movers: np.ndarray, ids: np.ndarray,
             o: DWAOptions, margin: float, horizon: float,
             accel: float = 0.0) -> tuple[int, float] | None:
    """The track id and time [s] of the first mover circle ``(K, 5)`` coming within
    ``robot_radius + margin`` of the robot doing ``command`` for one period, braking hardest
    and standing until ``horizon`` [s]; ``None`` when none does. When ``command`` stands or
    turns in place (``linear_x`` 0), each circle is grown to the mover's reachable disc
    (:func:`reach`, ``accel`` [m/s^2]): a robot that stands, or turns in place, where a mover
    can get by turning towards it has no speed left to get away once the track shows the
    turn. A driving command keeps the constant-velocity line (a robot under way still has
    its escapes; grown for every command, or until an escape ends, the discs kept the robot
    evading: 9 seeds a row up to 1.9x and collisions, README). One kernel
    (:func:`_first_hit`)."""
    if len(movers) == 0:
        return None
    j, t = _first_hit(state.x, state.y, state.theta, state.v, state.omega,
                      command.linear_x, command.angular_z, o.dt,
                      np.ascontiguousarray(movers, dtype=float), o.robot_radius + margin,
                      accel, horizon, o.max_accel, o.max_decel, o.max_yaw_accel,
                      o.max_yaw_decel)
    return None if j < 0 else (int(ids[j]), t)


@njit(cache=True)
def _first_hit(x0: float, y0: float, theta0: float, v0: float, w0: float, v: float, w: float,
               period: float, movers: np.ndarray, need: float, accel: float, horizon: float,
               max_accel: float, max_decel: float, max_yaw_accel: float,
               max_yaw_decel: float) -> tuple[int, float]:
    """:func:`stop_hit`'s first mover (its row; ``-1``: none) and time [s]. Only the movers
    that can come within ``need`` (and the reachable disc) of the robot within ``horizon`` at
    all are predicted: the robot driving no faster than the faster of its current and the
    commanded speed (ramping towards a command and braking never exceed it), each mover at its
    own speed, both straight at each other. Then the robot's centres every ``EVADE_STEP``
    (:func:`_ramps`, :func:`_path`: as :func:`_trajectories`) against each mover's circle
    moved at its velocity, time by time, mover by mover (the numpy version's operations)."""
    grown = 0.0
    if v == 0.0:
        g = min(horizon, REACH_TIME)
        grown = 0.5 * accel * (g * g)
    speed = max(abs(v0), abs(v))
    near = np.zeros(movers.shape[0], dtype=np.bool_)
    for j in range(movers.shape[0]):
        gap = np.hypot(movers[j, 0] - x0, movers[j, 1] - y0) - movers[j, 2]
        closing = (speed + np.hypot(movers[j, 3], movers[j, 4])) * horizon
        near[j] = gap - closing < need + grown + 1e-9
    if not near.any():
        return -1, 0.0
    t = EVADE_STEP * np.arange(0, math.ceil(horizon / EVADE_STEP - 1e-9) + 1)
    hold = np.full(1, period)
    vs = _ramps(v0, np.full(1, v), max_accel, max_decel, t, hold)
    ws = _ramps(w0, np.full(1, w), max_yaw_accel, max_yaw_decel, t, hold)
    x, y = _path(x0, y0, theta0, vs, ws, EVADE_STEP)
    for k in range(t.size):
        grow = 0.0
        if v == 0.0:
            g = min(t[k], REACH_TIME)
            grow = 0.5 * accel * (g * g)
        for j in range(movers.shape[0]):
            if not near[j]:
                continue
            mx = movers[j, 0] + movers[j, 3] * t[k]
            my = movers[j, 1] + movers[j, 4] * t[k]
            if np.hypot(x[0, k] - mx, y[0, k] - my) - movers[j, 2] - grow < need:
                return j, t[k]
    return -1, 0.0


def reach(t: np.ndarray, accel: float, until: float) -> np.ndarray:
    """How far [m] a mover can be from its constant-velocity prediction at times ``t`` ``(T,)``
    [s] when its velocity may change at ``accel`` [m/s^2] for ``until`` [s] from now: ``0.5
    accel min(t, until)^2`` (its predicted circle grown to the reachable disc). A course change
    shows in the track only some tenths of a second after it began (the filter must see the new
    motion), so the disc covers a mover turning towards the robot before its track says so;
    it stops growing at ``until``, by when the track shows such a change and the next step
    predicts it (grown without end, every mover within metres would keep the robot evading)."""
    return np.asarray(0.5 * accel * np.minimum(np.asarray(t, dtype=float), until) ** 2)


def _trajectories(state: RobotState, v: np.ndarray, w: np.ndarray, hold: np.ndarray,
                  o: DWAOptions, horizon: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times ``(T,)`` and centres ``(C, T)`` of the robot ramping at its acceleration limits
    towards each ``(v, w)`` ``(C,)``, held for ``hold`` [s] and then braked to rest, until
    ``horizon`` [s] (the speeds and the path by trapezoids: :func:`_path`)."""
    t = EVADE_STEP * np.arange(0, math.ceil(horizon / EVADE_STEP - 1e-9) + 1)
    hold = np.asarray(hold, dtype=float)
    vs = _profile(state.v, v, o.max_accel, o.max_decel, t, hold)
    ws = _profile(state.omega, w, o.max_yaw_accel, o.max_yaw_decel, t, hold)
    x, y = _path(state.x, state.y, state.theta, vs, ws, EVADE_STEP)
    return t, x, y


@njit(cache=True)
def _path(x0: float, y0: float, theta0: float, vs: np.ndarray, ws: np.ndarray,
          h: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres ``(C, T)`` from ``(x0, y0, theta0)`` driving the speeds ``vs`` and yaw rates
    ``ws`` ``(C, T)`` sampled every ``h`` [s]: the heading the trapezoid of the yaw rates, each
    step's length the trapezoid of the speeds along the mean heading of the step (the sums in
    the order of ``np.cumsum``)."""
    c, n = vs.shape
    x = np.empty((c, n))
    y = np.empty((c, n))
    for i in range(c):
        x[i, 0], y[i, 0] = x0, y0
        turned, sx, sy = 0.0, 0.0, 0.0
        before = theta0
        for k in range(1, n):
            turned += 0.5 * (ws[i, k] + ws[i, k - 1]) * h
            theta = theta0 + turned
            step = 0.5 * (vs[i, k] + vs[i, k - 1]) * h
            mid = 0.5 * (theta + before)
            sx += step * math.cos(mid)
            sy += step * math.sin(mid)
            x[i, k], y[i, k] = x0 + sx, y0 + sy
            before = theta
    return x, y


def _profile(c: float, target: np.ndarray, accel: float, decel: float, t: np.ndarray,
             hold: np.ndarray) -> np.ndarray:
    """Velocities ``(C, T)`` at times ``t`` ramping from ``c`` to each ``target`` ``(C,)``
    until its ``hold`` ``(C,)``, then to 0 (:func:`_ramps`)."""
    target = np.ascontiguousarray(target, dtype=float).reshape(-1)
    hold = np.ascontiguousarray(np.broadcast_to(hold, target.shape), dtype=float)
    return np.asarray(_ramps(float(c), target, accel, decel, np.ascontiguousarray(t), hold))


@njit(cache=True)
def _towards(start: float, goal: float, accel: float, decel: float, dt: float) -> float:
    """``start`` moved towards ``goal`` by at most ``rate dt``: ``accel`` when speeding up
    (or holding), ``decel`` when slowing."""
    rate = accel if abs(goal) >= abs(start) else decel
    return start + min(max(goal - start, -rate * dt), rate * dt)


@njit(cache=True)
def _ramps(c: float, target: np.ndarray, accel: float, decel: float, t: np.ndarray,
           hold: np.ndarray) -> np.ndarray:
    """:func:`_profile`'s velocities, per candidate and time."""
    out = np.empty((target.size, t.size))
    for i in range(target.size):
        h = hold[i]
        at_hold = _towards(c, target[i], accel, decel, h if math.isfinite(h) else 0.0)
        for k in range(t.size):
            if t[k] <= h:
                out[i, k] = _towards(c, target[i], accel, decel, min(t[k], h))
            else:
                out[i, k] = _towards(at_hold, 0.0, accel, decel, max(t[k] - h, 0.0))
    return out


@njit(cache=True)
def _least_gaps(t: np.ndarray, x: np.ndarray, y: np.ndarray, movers: np.ndarray) -> np.ndarray:
    """The least of :func:`_mover_gap` per centre row ``(C,)``, without its ``(C, T, K)``
    array."""
    out = np.full(x.shape[0], np.inf)
    for k in range(t.size):
        for j in range(movers.shape[0]):
            mx = movers[j, 0] + movers[j, 3] * t[k]
            my = movers[j, 1] + movers[j, 4] * t[k]
            for i in range(x.shape[0]):
                out[i] = min(out[i], math.hypot(x[i, k] - mx, y[i, k] - my) - movers[j, 2])
    return out


def _mover_gap(t: np.ndarray, x: np.ndarray, y: np.ndarray, movers: np.ndarray) -> np.ndarray:
    """Distance ``(C, T, K)`` [m] from the robot's centres ``(C, T)`` at times ``t`` ``(T,)``
    to each mover's surface, the movers ``(K, 5)`` moved at their velocities."""
    mx = movers[None, None, :, 0] + movers[None, None, :, 3] * t[None, :, None]
    my = movers[None, None, :, 1] + movers[None, None, :, 4] * t[None, :, None]
    return np.asarray(np.hypot(x[..., None] - mx, y[..., None] - my) - movers[None, None, :, 2])
