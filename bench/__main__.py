"""Run every benchmark in one process and print their tables: ``python -m bench [NAME ...]``."""

from __future__ import annotations

import importlib
import sys

BENCHES = ("planners", "dwa", "paper", "http", "zenoh")


def main(argv: list[str]) -> int:
    names = argv or list(BENCHES)
    unknown = sorted(set(names) - set(BENCHES))
    if unknown:
        print(f"unknown benchmark(s): {', '.join(unknown)}; choose from {', '.join(BENCHES)}")
        return 2
    missed = []
    for name in names:
        print(f"\n=== bench.{name} ===", flush=True)
        if importlib.import_module(f"bench.{name}").main() is False:  # a target was missed
            missed.append(name)
    if missed:
        print(f"\nNOT MET: targets missed in {', '.join(missed)}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
