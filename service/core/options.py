"""Options of the global planners (frozen, with units)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar

from .errors import InvalidOptions

DIRECTION_MODES = (8, 5, 3)


def check_number(owner: object, name: str, *, positive: bool, upper: float = math.inf,
                 integer: bool = False) -> None:
    """Raise :class:`InvalidOptions` naming ``name`` unless ``owner.name`` is a finite number
    (an ``int`` when ``integer``; never a bool), ``> 0`` when ``positive`` else ``>= 0``, and
    ``<= upper``: the one check of every options class."""
    value = getattr(owner, name)
    ok = (not isinstance(value, bool) and isinstance(value, int if integer else (int, float))
          and math.isfinite(value) and (value > 0 if positive else value >= 0)
          and value <= upper)
    if not ok:
        kind = "an integer" if integer else "a finite number"
        bound = f" and <= {upper:g}" if math.isfinite(upper) else ""
        raise InvalidOptions(f"{name} must be {kind} {'> 0' if positive else '>= 0'}{bound}, "
                             f"got {value!r}", field=name, value=value)


Names = Iterable[str] | Mapping[str, float]
"""Option names, or option names with the upper bound of each."""


def check_numbers(owner: object, *, positive: Names = (), non_negative: Names = (),
                  counts: Names = ()) -> None:
    """:func:`check_number` on every name: ``positive`` ones ``> 0``, ``non_negative`` ones
    ``>= 0``, ``counts`` integers ``> 0``; a mapping gives each name its upper bound. The one
    validation helper of the options classes' ``__post_init__``."""
    for names, is_positive, integer in ((positive, True, False), (non_negative, False, False),
                                        (counts, True, True)):
        bounds = names if isinstance(names, Mapping) else dict.fromkeys(names, math.inf)
        for name, upper in bounds.items():
            check_number(owner, name, positive=is_positive, upper=upper, integer=integer)


class Checked:
    """Base of an options dataclass whose only checks are :func:`check_numbers` on the names it
    declares (``POSITIVE``, ``NON_NEGATIVE``, ``COUNTS``), run after ``__init__``; a class with
    more checks calls :func:`check_numbers` in its own ``__post_init__``."""

    __slots__ = ()
    POSITIVE: ClassVar[Names] = ()
    NON_NEGATIVE: ClassVar[Names] = ()
    COUNTS: ClassVar[Names] = ()

    def __post_init__(self) -> None:
        check_numbers(self, positive=self.POSITIVE, non_negative=self.NON_NEGATIVE,
                      counts=self.COUNTS)


@dataclass(frozen=True)
class PlannerOptions:
    """Options shared by the planners.

    robot_radius: robot footprint radius [m].
    safety_margin: extra distance kept from obstacles [m]; the inflation radius (and the safe
        distance of key-point and Floyd segments) is ``robot_radius + safety_margin``.
    direction_mode: improved A* only: expand the 5 directions within 90 degrees of the bearing to
        the goal (paper's default), 3 within 45 degrees, or all 8.
    heuristic_factor: improved A* only: ``k`` in the adaptive weight ``w(n) = 1 + k r(n) / R``
        (``r``: distance from n to the goal, ``R``: start-goal distance). 0 gives plain A*.
    fallback: improved A* only: when the pruned search exhausts, re-open the pruned directions.
    weight: jps only: heuristic weight w >= 1 (F = G + w H, no re-opening): the raw path costs
        at most w times the optimum; 1 is exact. The default 1.2 is the benchmark's choice: on
        random maps it expands several times fewer nodes, and the smoothed path stays shorter
        than classic A* + key points + Floyd (``python -m bench planners``).
    key_points: run key-point selection (paper 2.3) on the raw path.
    floyd: run Floyd shortening (paper 2.5) on the key points.
    exact_safe_distance: a key-point or Floyd shortcut must also keep the inflation radius
        from every obstacle square, measured exactly; off, only its line of sight on the
        inflated grid is checked (the paper's grid reading), which on grids coarser than twice
        the inflation radius lets a shortcut graze an obstacle corner.
    any_angle: jps only: after Floyd, pull every bend tight towards its neighbours' chord as far
        as the exact free and safe-distance tests allow (:mod:`service.core.anyangle`).
    time_budget: search time budget [s]; ``None`` means no limit.
    """

    robot_radius: float = 0.0
    safety_margin: float = 0.0
    direction_mode: int = 5
    heuristic_factor: float = 1.0
    fallback: bool = True
    weight: float = 1.2
    key_points: bool = True
    floyd: bool = True
    exact_safe_distance: bool = True
    any_angle: bool = True
    time_budget: float | None = None

    def __post_init__(self) -> None:
        check_numbers(self, non_negative=("robot_radius", "safety_margin", "heuristic_factor"),
                      positive=("weight",))
        if self.weight < 1.0:
            raise InvalidOptions(f"weight must be >= 1, got {self.weight!r}", field="weight",
                                 value=self.weight)
        if self.direction_mode not in DIRECTION_MODES:
            raise InvalidOptions(f"direction_mode must be one of {DIRECTION_MODES}, got "
                                 f"{self.direction_mode!r}", field="direction_mode",
                                 value=self.direction_mode)
        if self.time_budget is not None:
            check_number(self, "time_budget", positive=True)

    @property
    def inflation_radius(self) -> float:
        """``robot_radius + safety_margin`` [m]."""
        return self.robot_radius + self.safety_margin

    @classmethod
    def from_kwargs(cls, **options: Any) -> PlannerOptions:
        """Build from keyword options, rejecting unknown names."""
        unknown = sorted(set(options) - {f.name for f in fields(cls)})
        if unknown:
            raise InvalidOptions(f"unknown planner option(s): {', '.join(unknown)}",
                                 field=unknown[0], value=None)
        return cls(**options)
