"""Benchmark targets: one verdict line per target and the exit status of a bench.

A bench collects its checks in a :class:`Targets` and, after its table, returns
:meth:`Targets.report` from its ``main()``: it prints them (:meth:`Targets.print`) and gives
the exit status (:meth:`Targets.exit_code`)::

    targets = Targets()
    targets.check("HTTP plan p50 overhead", overhead_ms, "<=", 3, "ms")
    return targets.report()

Each line starts with its verdict, ``met``, ``NOT MET`` or ``skipped`` (a target that could not
be measured this run, e.g. its peer is not installed: printed, but it does not fail the run)::

    met      HTTP plan p50 overhead: 2.31 ms (target <= 3 ms)
    NOT MET  control periods missed at 50 robots: 5.1% (target < 1%)

``exit_code()`` is 1 when a measured target is not met, else 0; ``python -m bench`` exits with
the worst status of the benches it ran.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass, field

COMPARISONS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le, "<": operator.lt, ">=": operator.ge, ">": operator.gt}
MET, NOT_MET, SKIPPED = "met", "NOT MET", "skipped"
UNITS_WITHOUT_SPACE = ("%", "x")


def quantity(value: float, unit: str = "") -> str:
    """``value`` with three significant digits (no exponent below 1000) and its unit."""
    text = f"{value:.0f}" if abs(value) >= 1000 else f"{value:.3g}"
    if not unit:
        return text
    return f"{text}{'' if unit in UNITS_WITHOUT_SPACE else ' '}{unit}"


@dataclass(frozen=True)
class Target:
    """One target: the measured ``value`` (``None`` or NaN: not measured), compared with
    ``limit`` by ``op`` (``<=``, ``<``, ``>=`` or ``>``); both in ``unit``."""

    name: str
    value: float | None
    op: str
    limit: float
    unit: str = ""

    def __post_init__(self) -> None:
        if self.op not in COMPARISONS:
            raise ValueError(f"op must be one of {', '.join(COMPARISONS)}, not {self.op!r}")

    @property
    def measured(self) -> bool:
        return self.value is not None and math.isfinite(self.value)

    @property
    def met(self) -> bool:
        return self.measured and COMPARISONS[self.op](self.value, self.limit)

    @property
    def verdict(self) -> str:
        return (MET if self.met else NOT_MET) if self.measured else SKIPPED

    def line(self) -> str:
        """``<verdict>  <name>: <value> (target <op> <limit>)``."""
        value = quantity(self.value, self.unit) if self.measured else "not measured"
        return (f"{self.verdict:<8} {self.name}: {value} "
                f"(target {self.op} {quantity(self.limit, self.unit)})")


@dataclass
class Targets:
    """The targets of one bench run, in the order they were checked."""

    items: list[Target] = field(default_factory=list)

    def check(self, name: str, value: float | None, op: str, limit: float,
              unit: str = "") -> Target:
        """Record a target and return it (``.met``, ``.verdict`` for the bench's own table)."""
        target = Target(name, value, op, limit, unit)
        self.items.append(target)
        return target

    def lines(self) -> list[str]:
        return [target.line() for target in self.items]

    def print(self, title: str = "Targets, this run:") -> None:
        print(title)
        for line in self.lines():
            print(f"  {line}")

    @property
    def missed(self) -> list[Target]:
        return [target for target in self.items if target.measured and not target.met]

    def exit_code(self) -> int:
        """1 when a measured target is not met, else 0."""
        return 1 if self.missed else 0

    def report(self, title: str = "Targets, this run:") -> int:
        """:meth:`print` the targets under ``title``; the :meth:`exit_code`."""
        self.print(title)
        return self.exit_code()
