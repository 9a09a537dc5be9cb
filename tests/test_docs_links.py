"""Every relative link of README.md and of the documentation pages resolves.

A link ``[text](target)`` outside code names a file of the repository (relative to the
page) and, after ``#``, a heading of that page (the anchors GitHub and the MyST build
give: the heading's text in lower case, punctuation dropped, spaces as hyphens). The
Sphinx build checks the links between docs pages too, but not the README's, which
GitHub renders from the repository.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_LINK = re.compile(r"\[[^\]\n]*\]\(([^)\s]+)\)")


def _prose(text: str) -> str:
    """The text without fenced code blocks and inline code."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def _slug(heading: str) -> str:
    text = heading.strip().lower().replace("`", "")
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.S | re.M)
    return {_slug(m.group(2)) for m in re.finditer(r"^(#{1,3}) (.+)$", text, re.M)}


def _links(page: Path) -> list[str]:
    return [t for t in _LINK.findall(_prose(page.read_text(encoding="utf-8")))
            if not re.match(r"[a-z]+:", t)]  # http:, https:, mailto: are not checked here


def test_the_slug_rule():
    assert _slug("The controller in your own loop (`smcde.DiscreteController`)") == \
        "the-controller-in-your-own-loop-smcdediscretecontroller"
    assert _slug("`plant.b` as an expression of the physical parameters") == \
        "plantb-as-an-expression-of-the-physical-parameters"


def test_the_readme_links_to_the_docs_pages():
    targets = {t.split("#")[0] for t in _links(ROOT / "README.md")}
    pages = {f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md") if p.name != "index.md"}
    assert not pages - targets, f"README.md does not link {sorted(pages - targets)}"


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_relative_link_resolves(page):
    broken = []
    for target in _links(page):
        name, _, anchor = target.partition("#")
        path = (page.parent / name).resolve() if name else page
        if not path.exists():
            broken.append(f"{target}: no file {name}")
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(f"{target}: no heading #{anchor} in {path.name}")
    assert not broken, f"{page.name}: " + "; ".join(broken)
