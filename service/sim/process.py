"""The simulated diff-drive robot of ``service.sim`` as a real-time robot on the Zenoh link, a
drop-in for a real robot, used by ``fusionnav sim``, the end-to-end tests and the demo: on the
native key space (:class:`SimRobot`, a :class:`RobotLink`) or as a ROS 2 robot behind
zenoh-bridge-ros2dds (:class:`service.sim.ros2.Ros2SimRobot`).

Every ``tick`` [s] of wall-clock time it applies the link's command (a zero command when the
watchdog says stop), advances the simulation by ``tick`` and publishes the odometry; every
``scan_every`` ticks it publishes what its range sensor sees, except during its sensor
``dropouts`` (:class:`~service.sim.Dropout`, timed from the first non-zero command it applies, so
that a dropout falls at the same point of a navigation whenever the navigation is started; the
odometry keeps coming, as when a sensor driver dies on a live robot). When the loop falls behind
by more than a tick (the machine was busy) it skips ahead rather than running the simulation
faster than real time. On the native key space (:class:`SimRobot`), when no fusionnav service's
liveliness token has been seen for ``service_timeout`` s it says so (an event,
``NO_SERVICE: ...``), once until one appears.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from client.robot_link import LinkCommand, RobotLink
from schemas.robot import SensedObstacle
from service.core import Obstacle, RobotState, Twist
from service.sim import Collision, DiffDriveSim, Dropout, RangeSensor, silent
from service.sim.sensor import Scan

DRIVING = "DRIVING"


@dataclass
class SimReport:
    """What a run did: ``ticks`` simulated, ``late`` ticks skipped, the link's ``states`` in
    order of change (``DRIVING`` or the watchdog's stop reason), the ``collision`` if any, and
    ``travelled`` [m]."""

    ticks: int = 0
    late: int = 0
    states: list[str] = field(default_factory=list)
    collision: Collision | None = None
    travelled: float = 0.0


class CommandSource(Protocol):
    """Where a simulated robot takes its command from (its end of the link)."""

    def command(self) -> LinkCommand: ...


class SimLoop:
    """Runs ``sim`` and ``sensor`` on ``link`` in real time until :meth:`run`'s ``stop`` is set;
    a subclass publishes (:meth:`emit`) on its link's key space.

    ``peers`` gives the other robots' footprints now (e.g.
    :meth:`service.sim.peers.PeerWatch.circles`): the sensor sees them and touching one is a
    collision."""

    def __init__(self, link: CommandSource, sim: DiffDriveSim, sensor: RangeSensor, *,
                 tick: float = 0.05, scan_every: int = 2, dropouts: Sequence[Dropout] = (),
                 on_event: Callable[[str], None] | None = None,
                 peers: Callable[[], Sequence[Obstacle]] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not tick > 0:
            raise ValueError(f"tick must be > 0 s, got {tick!r}")
        if scan_every < 1:
            raise ValueError(f"scan_every must be >= 1, got {scan_every!r}")
        self.link = link
        self.sim = sim
        self.sensor = sensor
        self.tick = float(tick)
        self.scan_every = int(scan_every)
        self.dropouts = tuple(dropouts)
        self._moving_since: float | None = None  # sim time of the first non-zero command
        self._silent = False
        self.on_event = on_event or (lambda _message: None)
        self.peers = peers or (lambda: ())
        self.clock = clock
        self.report = SimReport()

    def sensor_pose(self, state: RobotState) -> tuple[float, float, float]:
        """Where the sensor is (x, y [m], heading [rad]) when the robot is at ``state``: its
        centre."""
        return state.x, state.y, state.theta

    def emit(self, state: RobotState, scan: Scan | None) -> None:
        """Publish the robot's ``state`` and, when not ``None``, the sensor's ``scan``."""
        raise NotImplementedError

    def publish(self, peers: Sequence[Obstacle] = ()) -> None:
        """Publish the sensor's view every ``scan_every`` ticks (except in a dropout) and the
        odometry (:meth:`emit`)."""
        s = self.sim.state
        scan = None
        if self.report.ticks % self.scan_every == 0 and not self._sensor_silent():
            scan = self.sensor.scan(self.sim.grid, self.sensor_pose(s),
                                    [*self.sim.obstacles_now(), *peers])
        self.emit(s, scan)

    def step(self) -> None:
        """Apply the link's command for one tick and publish."""
        self.watch()
        cmd = self.link.command()
        report = self.report
        state = cmd.stop_reason or DRIVING
        if not report.states or report.states[-1] != state:
            report.states.append(state)
            self.on_event(f"{state} (command {cmd.seq})")
        if self._moving_since is None and (cmd.linear_x, cmd.angular_z) != (0.0, 0.0):
            self._moving_since = self.sim.time
        before = self.sim.state
        peers = self.peers()
        result = self.sim.step(Twist(cmd.linear_x, cmd.angular_z), self.tick, peers)
        report.travelled += math.hypot(result.state.x - before.x, result.state.y - before.y)
        if result.collision is not None and report.collision is None:
            report.collision = result.collision
            c = result.collision
            self.on_event(f"COLLISION with {c.what} at ({c.x:.2f}, {c.y:.2f}) t={c.t:.2f} s")
        report.ticks += 1
        self.publish(peers)

    def watch(self) -> None:
        """Run at the start of each tick, before the command is read (nothing here)."""

    def _sensor_silent(self) -> bool:
        """Whether a dropout covers now; reports each dropout's start and end as an event."""
        since = self._moving_since
        now = since is not None and silent(self.dropouts, self.sim.time - since)
        if now != self._silent:
            self._silent = now
            s = self.sim.state
            self.on_event(f"SENSOR_DROPOUT {'begins' if now else 'ends'} at ({s.x:.3f}, "
                          f"{s.y:.3f}) v={s.v:.3f}")
        return now

    def run(self, stop: threading.Event) -> SimReport:
        """Step in real time until ``stop`` is set; returns the report."""
        self.publish()
        deadline = self.clock() + self.tick
        while not stop.wait(max(0.0, deadline - self.clock())):
            self.step()
            deadline += self.tick
            behind = self.clock() - deadline
            if behind > self.tick:
                skipped = int(behind // self.tick)
                self.report.late += skipped
                deadline += skipped * self.tick
        return self.report


class SimRobot(SimLoop):
    """The simulated robot on the native key space: its :class:`RobotLink` publishes the scan's
    returns as obstacle circles, then the odometry (last: the service steps when odometry
    arrives, so it finds the fresh scan, and its command comes back while this loop sleeps)."""

    link: RobotLink

    def __init__(self, link: RobotLink, sim: DiffDriveSim, sensor: RangeSensor, *,
                 service_timeout: float = 10.0, **options: Any) -> None:
        super().__init__(link, sim, sensor, **options)
        self.service_timeout = service_timeout
        self._service_seen_at = 0.0  # sim time a service's token was last seen
        self._service_missing = False  # reported missing since

    def watch(self) -> None:
        """Report (an event) when no service's liveliness token has been seen for
        ``service_timeout`` s of simulated time, and when one comes back."""
        services, now = self.link.services, self.sim.time
        if services:
            if self._service_missing:
                self.on_event(f"service {', '.join(sorted(services))} seen")
            self._service_seen_at, self._service_missing = now, False
        elif not self._service_missing and now - self._service_seen_at >= self.service_timeout:
            self._service_missing = True
            self.on_event(f"NO_SERVICE: no fusionnav service seen for {self.service_timeout:g} "
                          f"s: is 'fusionnav serve' running, listening on the endpoint this "
                          f"robot connects to (--connect / its --zenoh-listen)?")

    def emit(self, state: RobotState, scan: Scan | None) -> None:
        if scan is not None:
            self.link.publish_obstacles([SensedObstacle(x=o.x, y=o.y, radius=o.radius)
                                         for o in scan.obstacles()])
        self.link.publish_odometry(state.x, state.y, state.theta, state.v, state.omega)
