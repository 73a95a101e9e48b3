"""The locks agree with pyproject.toml: every requirement (and extra) is pinned to a version in its
range, with hashes, and the dev lock pins what it shares with the runtime lock to the same
version. A dependency added to pyproject.toml without ``make lock`` fails here."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(\[[^\]]*\])?==([^\s;\\]+)", re.M)


def pins(name: str) -> dict[str, set[str]]:
    """``{canonical name: versions}`` of a lock file (one resolution for every Python: a package
    may have one pin per Python version range, each under its environment marker)."""
    found: dict[str, set[str]] = {}
    for m in PIN.finditer((ROOT / name).read_text()):
        found.setdefault(canonicalize_name(m[1]), set()).add(m[3])
    return found


def project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def check_pinned(requirements: list[str], locked: dict[str, set[str]], lock: str) -> None:
    for line in requirements:
        req = Requirement(line)
        name = canonicalize_name(req.name)
        assert name in locked, f"{lock} lacks {req}: run make lock"
        for version in locked[name]:
            assert req.specifier.contains(version, prereleases=True), \
                f"{lock} pins {name}=={version}, outside {req}: run make lock"


def test_runtime_lock_pins_every_dependency() -> None:
    check_pinned(project()["dependencies"], pins("requirements.lock"), "requirements.lock")


@pytest.mark.parametrize("extra", ["dev", "bench"])
def test_dev_lock_pins_every_extra(extra: str) -> None:
    requirements = project()["dependencies"] + project()["optional-dependencies"][extra]
    check_pinned(requirements, pins("requirements-dev.lock"), "requirements-dev.lock")


def test_dev_lock_agrees_with_runtime_lock() -> None:
    runtime, dev = pins("requirements.lock"), pins("requirements-dev.lock")
    differ = {n: (v, dev.get(n)) for n, v in runtime.items() if dev.get(n) != v}
    assert not differ, f"runtime vs dev lock: {differ}"


@pytest.mark.parametrize("lock", ["requirements.lock", "requirements-dev.lock"])
def test_every_pin_has_hashes(lock: str) -> None:
    entries = re.split(r"\n(?=[A-Za-z0-9])", (ROOT / lock).read_text().split("\n", 2)[-1])
    pinned = [e for e in entries if PIN.match(e)]
    assert len(pinned) == sum(map(len, pins(lock).values())) > 10
    for entry in pinned:
        assert "--hash=sha256:" in entry, f"no hash: {entry.splitlines()[0]}"
