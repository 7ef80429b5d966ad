"""The docs/ pages cover what is registered: every env id and every ``--algo`` name (no Sphinx needed)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from envs.registration import MPE2_SCENARIOS, ODOR_SOURCE_SCENARIOS, defense_attack_ids, warehouse_ids
from sb3_marl.registry import ALGOS

DOCS = Path(__file__).resolve().parents[1] / "docs"
ENV_PAGES = {
    "defense_attack.md": list(defense_attack_ids()),
    "warehouse.md": list(warehouse_ids()),
    "odor_source.md": list(ODOR_SOURCE_SCENARIOS),
    "mpe2.md": [f"mpe2/{name}" for name in MPE2_SCENARIOS],
}


def code_spans(path: Path) -> set[str]:
    """:return: the inline code spans of a Markdown page"""
    return set(re.findall(r"`([^`\n]+)`", path.read_text()))


@pytest.mark.parametrize("page", sorted(ENV_PAGES))
def test_every_registered_env_id_is_on_its_page(page: str) -> None:
    missing = [env_id for env_id in ENV_PAGES[page] if env_id not in code_spans(DOCS / "envs" / page)]
    assert not missing, f"docs/envs/{page} does not list {missing}"


def test_every_algo_has_a_page() -> None:
    mentioned = set().union(*(code_spans(page) for page in (DOCS / "algorithms").glob("*.md")))
    missing = sorted(set(ALGOS) - mentioned)
    assert not missing, f"no page of docs/algorithms/ names --algo {missing}"


def test_every_page_is_in_a_toctree() -> None:
    index = (DOCS / "index.md").read_text()
    listed = set(re.findall(r"^([a-z0-9_]+(?:/[a-z0-9_]+)?)$", index, re.M))
    pages = {str(page.relative_to(DOCS).with_suffix("")) for page in DOCS.rglob("*.md")} - {"index"}
    assert pages <= listed, f"pages missing from the toctrees of docs/index.md: {sorted(pages - listed)}"


def test_the_docs_do_not_name_modules_inside_experiments() -> None:
    # The studies are reached through their CLI, `python -m sb3_marl.experiments <study>`.
    for page in DOCS.rglob("*.md"):
        assert not re.search(r"sb3_marl[./]experiments[./]", page.read_text()), page
