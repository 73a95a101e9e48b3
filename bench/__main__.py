"""Run every benchmark in one process and print their tables: ``python -m bench [NAME ...]``.

Each bench's ``main()`` returns its exit status (:mod:`bench.targets`: 1 when a target was not
met; ``None`` counts as 0); this command ends with one summary line and exits with the worst
status, so a missed target fails it.
"""

from __future__ import annotations

import importlib
import inspect
import sys

BENCHES = ("planners", "dwa", "paper", "navigation", "http", "zenoh", "fleet", "fleet-traffic",
           "load", "bombs", "ros2")


def main(argv: list[str]) -> int:
    names = argv or list(BENCHES)
    unknown = sorted(set(names) - set(BENCHES))
    if unknown:
        print(f"unknown benchmark(s): {', '.join(unknown)}; choose from {', '.join(BENCHES)}")
        return 2
    failed = []
    for name in names:
        print(f"\n=== bench.{name} ===", flush=True)
        bench_main = importlib.import_module(f"bench.{name.replace('-', '_')}").main
        # a bench with options of its own gets none here (its defaults), not this command's
        status = bench_main([]) if inspect.signature(bench_main).parameters else bench_main()
        if status:
            failed.append(name)
    if failed:
        print(f"\nNOT MET: targets missed in {', '.join(failed)}")
        return 1
    print(f"\nall measured targets met ({', '.join(names)})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
