"""The simulated robot: a differential-drive base with exact arc integration, acceleration limits,
collision detection, and a planar range sensor."""

from .dropout import Dropout, silent
from .robot import Collision, DiffDriveSim, SimOptions, SimStep
from .sensor import RangeSensor, Scan, SensorOptions

__all__ = ["Collision", "DiffDriveSim", "Dropout", "RangeSensor", "Scan", "SensorOptions",
           "SimOptions", "SimStep", "silent"]
