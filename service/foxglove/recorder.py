"""MCAP recordings of the navigation sessions (``FUSIONNAV_RECORD_DIR``): a live-feed sink that
writes each session to ``{dir}/{robot_id}/{robot_id}-{UTC start}.mcap`` with the live
server's channels (:mod:`.channels`), at the feed's rate, from the first frame that shows the
session to the first that shows it ended (then the file is closed and complete). The map is
written once, at the start. A robot's new goal starts a new file.

Files are named ``{robot_id}-{YYYYmmddTHHMMSS.fff}Z.mcap``; :meth:`Recorder.path` resolves a
name for download and refuses anything else (no path traversal).
"""

from __future__ import annotations

import logging
import re
import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import foxglove

from schemas.live import RecordingInfo
from schemas.robot import NavState
from service.control.feed import Frame

from .channels import RobotChannels

log = logging.getLogger(__name__)

FINAL = frozenset({NavState.SUCCEEDED, NavState.FAILED, NavState.CANCELLED})
NAME = re.compile(r"^(?P<robot>[A-Za-z0-9_-]{1,64})-\d{8}T\d{6}\.\d{3}Z(-\d+)?\.mcap$")


@dataclass
class _Recording:
    session_id: str
    path: Path
    context: foxglove.Context  # the channels close when it is collected
    writer: foxglove.mcap.MCAPWriter
    channels: RobotChannels


class Recorder:
    """Writes one MCAP file per navigation session under ``directory``."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self._active: dict[str, _Recording] = {}
        self._done: dict[str, str] = {}  # robot -> last session recorded to its end
        self._lock = threading.Lock()
        directory.mkdir(parents=True, exist_ok=True)

    # ------------------------------------------------------------------ sink
    def __call__(self, frame: Frame) -> None:
        ns = round(frame.wire.stamp * 1e9)
        for robot in frame.wire.robots:
            rid, sid = robot.robot_id, robot.session_id
            rec = self._active.get(rid)
            if sid is None or self._done.get(rid) == sid:
                continue
            if rec is not None and rec.session_id != sid:
                self._close(rid)
                rec = None
            if rec is None:
                rec = self._open(rid, sid, frame, ns)
            session = frame.sessions.get(rid)
            rec.channels.log(robot, None if session is None else session.channel.last, ns)
            if robot.state in FINAL:
                self._close(rid)
                self._done[rid] = sid

    def close(self) -> None:
        for rid in list(self._active):
            self._close(rid)

    def _open(self, robot_id: str, session_id: str, frame: Frame, ns: int) -> _Recording:
        folder = self.directory / robot_id
        folder.mkdir(exist_ok=True)
        start = datetime.fromtimestamp(ns / 1e9, UTC).strftime("%Y%m%dT%H%M%S.%f")[:-3]
        path, n = folder / f"{robot_id}-{start}Z.mcap", 1
        while path.exists():  # two sessions within a millisecond
            path, n = folder / f"{robot_id}-{start}Z-{n}.mcap", n + 1
        context = foxglove.Context()
        writer = foxglove.open_mcap(path, context=context)
        rec = _Recording(session_id, path, context, writer, RobotChannels(context, robot_id))
        grid = frame.grid_of(robot_id)
        if grid is not None:
            rec.channels.log_map(grid, ns)
        with self._lock:
            self._active[robot_id] = rec
        log.info("recording robot %s session %s to %s", robot_id, session_id, path)
        return rec

    def _close(self, robot_id: str) -> None:
        with self._lock:
            rec = self._active.pop(robot_id, None)
        if rec is not None:
            rec.writer.close()
            rec.channels.close()

    # ------------------------------------------------------------------ files
    def recordings(self, robot_id: str) -> list[RecordingInfo]:
        """The robot's recordings, oldest first."""
        folder = self.directory / robot_id
        if not folder.is_dir():
            return []
        with self._lock:
            active = self._active.get(robot_id)
            active_path = active.path if active is not None else None
        out = []
        for path in sorted(folder.glob("*.mcap")):
            if not NAME.match(path.name):
                continue
            st = path.stat()
            out.append(RecordingInfo(name=path.name, robot_id=robot_id, size=st.st_size,
                                     modified=datetime.fromtimestamp(st.st_mtime, UTC),
                                     complete=path != active_path))
        return out

    def path(self, robot_id: str, name: str) -> Path | None:
        """The file of recording ``name`` of ``robot_id``; ``None`` when there is none. Raises
        ``ValueError`` for a name that is not a recording's (``..``, ``/``, another robot's)."""
        match = NAME.match(name)
        if match is None or match["robot"] != robot_id:
            raise ValueError(f"{name!r} is not a recording name of robot {robot_id} "
                             f"({robot_id}-YYYYmmddTHHMMSS.fffZ.mcap)")
        path = self.directory / robot_id / name
        return path if path.is_file() else None
