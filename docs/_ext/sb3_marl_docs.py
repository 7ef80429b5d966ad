"""
Sphinx directives of the sb3-marl documentation.

``env-card``: the card of an env, which is its module's docstring written in Markdown (a PettingZoo-style card),
rendered in place so that the docs never hold a copy of it.

``reference-policies``: the scripted policies of an env class (its ``reference_policies``, the names that
``--policy`` takes), each with the first sentence of its docstring.
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Callable
from typing import Any, ClassVar

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective


class EnvCard(SphinxDirective):
    """
    ``{env-card} envs.defense_attack.defense_attack``: the module docstring of the argument, parsed as the page's
    Markdown. ``:drop-title:`` leaves out its first ``# heading`` line (the page has its own title).
    """

    required_arguments = 1
    option_spec: ClassVar[dict[str, Callable[[str], Any]]] = {"drop-title": directives.flag}

    def run(self) -> list[nodes.Node]:
        name = self.arguments[0]
        module = importlib.import_module(name)
        self.env.note_dependency(str(module.__file__))
        lines = (module.__doc__ or "").strip().splitlines()
        if not lines:
            raise self.error(f"module {name} has no docstring: nothing to show as its card")
        if "drop-title" in self.options and lines[0].startswith("# "):
            lines = lines[1:]
        container = nodes.container(classes=["env-card"])
        self.state.nested_parse(StringList(lines, source=str(module.__file__)), 0, container, match_titles=True)
        return container.children


def _import(path: str) -> Any:
    """:return: the object of ``module:attribute``"""
    module, _, attribute = path.partition(":")
    return getattr(importlib.import_module(module), attribute)


def _summary(function: Any) -> str:
    """:return: the first paragraph of a docstring, or its ``:return:`` text when it starts with fields"""
    doc = inspect.getdoc(function) or ""
    head = doc.split("\n\n")[0]
    if head.startswith(":"):
        found = re.search(r":return:\s*(.*?)(?=\n:|\Z)", doc, re.S)
        head = found.group(1) if found else ""
    head = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", head)  # reST roles as code spans
    return " ".join(head.split())


class ReferencePolicies(SphinxDirective):
    """``{reference-policies} envs.defense_attack:DefenseAttackEnv``: a list of the env class's scripted policies."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        table = dict(getattr(_import(self.arguments[0]), "reference_policies", {}))
        if not table:
            raise self.error(f"{self.arguments[0]} has no reference_policies")
        items = nodes.bullet_list()
        for name, function in table.items():
            text, messages = self.state.inline_text(_summary(function) or "(no docstring)", self.lineno)
            items += nodes.list_item("", nodes.paragraph("", "", nodes.literal(text=name), nodes.Text(": "), *text, *messages))
        return [items]


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("env-card", EnvCard)
    app.add_directive("reference-policies", ReferencePolicies)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
