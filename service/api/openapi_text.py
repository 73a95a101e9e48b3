"""Plain-text descriptions in the OpenAPI document.

The route and schema descriptions come from docstrings written in reStructuredText for the
Python API (double backquotes, ``:class:`` roles); OpenAPI descriptions are CommonMark. This
rewrites them once when the document is built: a role becomes the code span of its last name
(``:class:`schemas.OccupancyGrid``` -> ```OccupancyGrid```) and a double-backquote literal a
single-backquote one.
"""

from __future__ import annotations

import re
from typing import Any

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj):`~?([^`]+)`")
LITERAL = re.compile(r"``(.+?)``", re.DOTALL)
TEXT_KEYS = ("description", "summary")


def markdown(text: str) -> str:
    """rST roles and literals of ``text`` as CommonMark code spans."""
    text = ROLE.sub(lambda m: f"`{m.group(1).rsplit('.', 1)[-1]}`", text)
    return LITERAL.sub(lambda m: f"`{m.group(1)}`", text)


def markdown_descriptions(doc: Any) -> Any:
    """``doc`` (an OpenAPI document, or any part of it) with every description and summary
    rewritten by :func:`markdown`, in place; returns it."""
    if isinstance(doc, dict):
        for key, value in doc.items():
            if key in TEXT_KEYS and isinstance(value, str):
                doc[key] = markdown(value)
            else:
                markdown_descriptions(value)
    elif isinstance(doc, list):
        for item in doc:
            markdown_descriptions(item)
    return doc
