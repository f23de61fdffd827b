"""A Griffe extension for the API reference: Sphinx roles in docstrings as inline code.

The docstrings in ``twin/`` name other objects with Sphinx roles, such as
``:class:`~twin.robot.table.CycleTable``` or ``:meth:`finish_cycle```, which
Markdown would print as they are. This extension rewrites each role to inline
code before mkdocstrings renders the docstring: ``~a.b.C`` becomes ``C`` (Sphinx's
short form), ``text <target>`` becomes ``text``, anything else stays whole. No
link is made, so a renamed target never breaks ``mkdocs build --strict``.

Loaded by ``mkdocs.yml`` (mkdocstrings' ``extensions`` option); the docstrings in
``twin/`` are left untouched.
"""

from __future__ import annotations

import re

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|meth|func|mod|data|attr|obj|exc|const|term|ref):`([^`]+)`")


def _as_code(match: re.Match) -> str:
    target = match.group(1).strip()
    titled = re.fullmatch(r"(.+?)\s*<[^>]+>", target)
    if titled:
        target = titled.group(1)
    elif target.startswith("~"):
        target = target[1:].rsplit(".", 1)[-1]
    return f"`{target}`"


def roles_to_code(text: str) -> str:
    """``text`` with every Sphinx role written as inline code."""
    return _ROLE.sub(_as_code, text)


class SphinxRolesAsCode(griffe.Extension):
    """Rewrite Sphinx roles in every loaded docstring (see the module docstring)."""

    def on_object(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = roles_to_code(obj.docstring.value)
