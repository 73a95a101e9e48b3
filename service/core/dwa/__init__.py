"""Dynamic Window Approach local controller (paper section 3) tracking the global key points."""

from .controller import DWAController, DWADiagnostics
from .critics import (
    ClearanceCritic,
    Critic,
    CriticBatch,
    HeadingCritic,
    PathAlignCritic,
    VelocityCritic,
)
from .options import DWAOptions, clip_command
from .window import DynamicWindow, dynamic_window

__all__ = [
    "ClearanceCritic",
    "Critic",
    "CriticBatch",
    "DWAController",
    "DWADiagnostics",
    "DWAOptions",
    "DynamicWindow",
    "HeadingCritic",
    "PathAlignCritic",
    "VelocityCritic",
    "clip_command",
    "dynamic_window",
]
