"""The live Foxglove WebSocket server (``FUSIONNAV_FOXGLOVE_PORT``): a live-feed sink that
logs every robot's channels (:mod:`.channels`) into its own ``foxglove.Context`` served by
``foxglove.start_server`` (protocol ``foxglove.sdk.v1``). Open it in Foxglove with
"Open connection" -> ``ws://HOST:PORT``."""

from __future__ import annotations

import logging
import threading

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from service.control.feed import Frame

from .channels import RobotChannels

log = logging.getLogger(__name__)


class FoxgloveLive(ServerListener):
    """A Foxglove server on ``host:port`` (0: any free port, see :attr:`port`) fed by the
    live feed: add :meth:`__call__` as a sink."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765) -> None:
        self.context = foxglove.Context()
        self._robots: dict[str, RobotChannels] = {}
        self._maps: dict[str, tuple[str, int]] = {}  # robot -> (session, grid id) sent
        self._wanted: set[str] = set()  # robots whose map a client just subscribed to
        self._lock = threading.Lock()
        self.server = foxglove.start_server(name="fusionnav", host=host, port=port,
                                            context=self.context, server_listener=self)
        log.info("foxglove server on ws://%s:%d", host, self.server.port)

    @property
    def port(self) -> int:
        return self.server.port

    def stop(self) -> None:
        self.server.stop()
        for channels in self._robots.values():
            channels.close()
        self._robots.clear()

    # ------------------------------------------------------------------ server listener
    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """A new subscriber to a map gets it with the next frame (the map is sent only on
        change, not at the feed's rate)."""
        topic = channel.topic
        if topic.endswith("/map"):
            with self._lock:
                self._wanted.add(topic[1:-len("/map")])

    # ------------------------------------------------------------------ sink
    def __call__(self, frame: Frame) -> None:
        ns = round(frame.wire.stamp * 1e9)
        with self._lock:
            wanted, self._wanted = self._wanted, set()
        for robot in frame.wire.robots:
            channels = self._robots.get(robot.robot_id)
            if channels is None:
                channels = self._robots[robot.robot_id] = RobotChannels(self.context,
                                                                        robot.robot_id)
            grid = frame.grid_of(robot.robot_id)
            if grid is not None:
                key = (robot.session_id or "", id(grid))
                if robot.robot_id in wanted or self._maps.get(robot.robot_id) != key:
                    channels.log_map(grid, ns)
                    self._maps[robot.robot_id] = key
            session = frame.sessions.get(robot.robot_id)
            channels.log(robot, None if session is None else session.channel.last, ns)
