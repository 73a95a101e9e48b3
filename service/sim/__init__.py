"""The simulated robot: a differential-drive base with exact arc integration, acceleration limits,
collision detection, and a planar range sensor."""

from .dropout import Dropout, silent
from .movers import Mover, pacer, random_walker, through
from .robot import Collision, Contact, DiffDriveSim, SimOptions, SimStep
from .sensor import RangeSensor, Scan, SensorOptions

__all__ = ["Collision", "Contact", "DiffDriveSim", "Dropout", "Mover", "RangeSensor", "Scan",
           "SensorOptions", "SimOptions", "SimStep", "pacer", "random_walker", "silent", "through"]
