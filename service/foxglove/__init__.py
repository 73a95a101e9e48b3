"""Foxglove, live and recorded: the live feed's frames as Foxglove's own messages, served by a
Foxglove WebSocket server (:class:`FoxgloveLive`) and written to one MCAP file per navigation
session (:class:`Recorder`). Topics and schemas: :mod:`service.foxglove.channels`."""

from .live import FoxgloveLive
from .recorder import Recorder

__all__ = ["FoxgloveLive", "Recorder"]
