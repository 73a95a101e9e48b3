"""Fail, naming them, when installed packages miss requirements of pyproject.toml.

``make setup`` installs exactly the lock (``requirements-dev.lock``) and the project without its
dependencies, so a requirement added to pyproject.toml (or an extra) but not yet to the lock
would otherwise go unnoticed until an import fails. This checks the project's dependencies and
the extras named on the command line, the extras of those requirements included
(``uvicorn[standard]``); ``pip check`` covers the rest of the tree.

    python scripts/check_install.py dev bench
"""

from __future__ import annotations

import sys
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def unmet(requirement: Requirement, extra: str = "") -> list[str]:
    """The requirements (this one, or those of its extras) the installed packages do not meet."""
    if requirement.marker is not None and not requirement.marker.evaluate({"extra": extra}):
        return []
    try:
        dist = metadata.distribution(requirement.name)
    except metadata.PackageNotFoundError:
        return [f"{requirement} (not installed)"]
    if not requirement.specifier.contains(dist.version, prereleases=True):
        return [f"{requirement} (installed {dist.version})"]
    problems: list[str] = []
    for name in requirement.extras:
        for line in dist.requires or []:
            nested = Requirement(line)
            if nested.marker is not None and "extra" in str(nested.marker):
                problems += unmet(nested, name)
    return problems


def main(extras: list[str]) -> int:
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    lines = list(project["dependencies"])
    for extra in extras:
        lines += project["optional-dependencies"][extra]
    problems = [p for line in dict.fromkeys(lines) for p in unmet(Requirement(line))]
    for problem in problems:
        print(f"check_install: pyproject.toml requires {problem}", file=sys.stderr)
    if problems:
        print("check_install: the lock is stale; regenerate it with `make lock`", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
