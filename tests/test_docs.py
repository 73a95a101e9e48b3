"""Docs in step with the code: the error table is the enum's, help texts and OpenAPI
descriptions are plain text, every --help shows the defaults, the documented navigation states
are the implemented ones."""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

from schemas import ErrorCode
from schemas.robot import NavState
from service.api.control import create_robot_app
from service.api.openapi_text import markdown
from service.cli import build_parser
from service.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
RST = re.compile(r"``|:(?:class|func|meth|attr|mod|data|exc|obj):`")


def docs_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("docs_script", ROOT / "scripts" / "docs.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_error_table_is_generated_from_the_enum() -> None:
    script = docs_script()
    text = (ROOT / "docs" / "errors.md").read_text()
    assert text == script.render(text), "docs/errors.md is out of date: run make docs"
    rows = re.findall(r"^\| `([A-Z_]+)` \| (\d{3}) \|", text, flags=re.MULTILINE)
    assert [code for code, _ in rows] == [code.value for code in ErrorCode]
    assert "docs/errors.md" in (ROOT / "README.md").read_text()


def test_a_stale_error_table_is_detected() -> None:
    script = docs_script()
    row = "| `START_OCCUPIED` | 422 | Start occupied | x |"
    stale = f"intro\n{script.BEGIN}\n{row}\n{script.END}\n"
    fresh = script.render(stale)
    assert fresh != stale and fresh.startswith("intro\n")
    assert len(re.findall(r"^\| `", fresh, flags=re.MULTILINE)) == len(ErrorCode)


def commands(parser: argparse.ArgumentParser, name: str = "fusionnav"
             ) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, command in action.choices.items():
                yield from commands(command, f"{name} {sub}")


@pytest.mark.parametrize("name", [name for name, _ in commands(build_parser())])
def test_every_help_is_plain_text_and_shows_the_defaults(name: str) -> None:
    parser = dict(commands(build_parser()))[name]
    text = parser.format_help()
    assert not RST.search(text), text
    formatter = parser._get_formatter()
    for action in parser._actions:
        if (not action.option_strings or action.required or action.default is False
                or isinstance(action, argparse._HelpAction)):
            continue
        shown = formatter._get_help_string(action) or ""
        assert "default" in shown.lower(), f"{name} {action.option_strings[0]}: {shown!r}"


def test_defaults_are_shown_once() -> None:
    plan = dict(commands(build_parser()))["fusionnav plan"].format_help()
    assert "(default: jps)" in plan and "(default: 5)" in plan
    sim = dict(commands(build_parser()))["fusionnav sim"].format_help()
    assert "(default: the controller's, 0.2)" in sim and "(default: 3.0)" not in sim


def test_openapi_descriptions_are_plain_text() -> None:
    doc = create_robot_app(Settings(store="memory")).openapi()
    texts = []

    def collect(node: object) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                (texts.append(value) if key in ("description", "summary")
                 and isinstance(value, str) else collect(value))
        elif isinstance(node, list):
            for item in node:
                collect(item)

    collect(doc)
    assert len(texts) > 50
    assert [t for t in texts if RST.search(t)] == []
    assert "`OccupancyGrid`" in json.dumps(doc["paths"]["/v1/maps"]["post"]["description"])


def test_rst_becomes_markdown_code() -> None:
    assert markdown("a :class:`~schemas.OccupancyGrid` and ``data``") == \
        "a `OccupancyGrid` and `data`"
    assert markdown(":func:`service.core.plan` (``x``, ``y``)") == "`plan` (`x`, `y`)"


def test_the_documented_navigation_states_are_the_implemented_ones() -> None:
    text = (ROOT / "docs" / "deployment.md").read_text()
    table = re.findall(r"^\| `([a-z]+)` \|", text, flags=re.MULTILINE)
    assert sorted(table) == sorted(state.value for state in NavState)
    assert "planning -> following" not in text
