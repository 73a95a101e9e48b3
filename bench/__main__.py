"""Run every benchmark in one process and print their tables: ``python -m bench [NAME ...]``."""

from __future__ import annotations

import importlib
import sys

BENCHES = ("planners", "dwa", "paper", "http", "zenoh", "load")


def main(argv: list[str]) -> int:
    names = argv or list(BENCHES)
    unknown = sorted(set(names) - set(BENCHES))
    if unknown:
        print(f"unknown benchmark(s): {', '.join(unknown)}; choose from {', '.join(BENCHES)}")
        return 2
    status = 0
    for name in names:
        print(f"\n=== bench.{name} ===", flush=True)
        status = max(status, int(importlib.import_module(f"bench.{name}").main() or 0))
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
