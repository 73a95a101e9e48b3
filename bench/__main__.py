"""Run every benchmark in one process and print their tables: ``python -m bench [NAME ...]``,
or one benchmark with its own options: ``python -m bench NAME --option ...`` (for the benches
whose ``main`` takes ``argv``).

Each bench's ``main()`` returns its exit status (:mod:`bench.targets`: 1 when a target was not
met; ``None`` counts as 0); this command ends with one summary line and exits with the worst
status, so a missed target fails it.
"""

from __future__ import annotations

import importlib
import inspect
import sys

BENCHES = ("planners", "dwa", "tracking", "paper", "navigation", "http", "zenoh", "fleet",
           "fleet-traffic", "load", "bombs", "ros2")


def main(argv: list[str]) -> int:
    first_option = next((i for i, a in enumerate(argv) if a.startswith("-")), len(argv))
    names, options = argv[:first_option] or list(BENCHES), argv[first_option:]
    unknown = sorted(set(names) - set(BENCHES))
    if unknown:
        print(f"unknown benchmark(s): {', '.join(unknown)}; choose from {', '.join(BENCHES)}")
        return 2
    if options and len(names) != 1:
        print(f"options ({' '.join(options)}) go to one benchmark: python -m bench NAME ...")
        return 2
    failed = []
    for name in names:
        print(f"\n=== bench.{name} ===", flush=True)
        module = name.replace("-", "_")
        bench_main = importlib.import_module(f"bench.{module}").main
        if "argv" in inspect.signature(bench_main).parameters:
            status = bench_main(options)
        elif options:
            print(f"bench {name} takes no options here; see python -m bench.{module} --help")
            return 2
        else:
            status = bench_main()
        if status:
            failed.append(name)
    if failed:
        print(f"\nNOT MET: targets missed in {', '.join(failed)}")
        return 1
    print(f"\nall measured targets met ({', '.join(names)})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
