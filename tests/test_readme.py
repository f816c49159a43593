"""The README and the docs pages: their measured tables are exactly what the results files say, and the
README stays a short front door whose links lead somewhere."""

import re
from collections import Counter
from pathlib import Path

import pytest

from lgm_lite.tables import PAGES, README, SECTIONS, render_sections

DOCS = README.parent / "docs"
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _slug(heading: str) -> str:
    """The anchor a git host (GitHub's rule) gives a Markdown heading."""
    text = heading.strip().lower().replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)  # no headings inside code blocks
    return {_slug(m.group(1)) for m in re.finditer(r"^#+ (.+)$", text, re.M)}


def test_pages_are_the_readme_and_every_docs_page():
    assert PAGES[0] == README
    assert set(PAGES[1:]) == set(DOCS.glob("*.md"))
    assert {"design.md", "history.md", "world.md", "spotq.md", "commands.md", "masker.md", "guide.md",
            "language.md", "bisk.md"} <= {p.name for p in PAGES[1:]}  # fmt: skip


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_page_tables_match_results_files(page):
    text = page.read_text()
    assert render_sections(text) == text, f"{page.name} is stale: run `python -m lgm_lite tables --update-readme`"


def test_every_section_appears_exactly_once_across_pages():
    counts = Counter()
    for page in PAGES:
        text = page.read_text()
        for name in SECTIONS:
            starts, ends = text.count(f"<!-- {name}:start -->"), text.count(f"<!-- {name}:end -->")
            assert starts == ends, f"{page.name}: section {name} has {starts} starts and {ends} ends"
            counts[name] += starts
    assert {n: c for n, c in counts.items() if c != 1} == {}, "each section must appear exactly once"
    assert "<!-- summary:start -->" in README.read_text()
    assert "<!-- world_bench:start -->" in (DOCS / "world.md").read_text()


def test_readme_is_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; the rest belongs in docs/"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_local_links_lead_to_existing_pages_and_headings(page):
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue  # a web address
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.exists(), f"{page.name} links to {target}, which does not exist"
        if anchor and dest.suffix == ".md":
            assert anchor in _anchors(dest), f"{page.name} links to {target}: no such heading in {dest.name}"


def test_readme_links_to_every_docs_page():
    linked = {(README.parent / t.partition("#")[0]).resolve() for t in LINK.findall(README.read_text())}
    assert {p.resolve() for p in DOCS.glob("*.md")} <= linked


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_pages_cite_nothing_outside_the_repository(page):
    text = page.read_text()
    assert "../shared" not in text, f"{page.name} cites ../shared, outside the repository"
    if page.name != "design.md":
        assert "DESIGN.md" not in text, f"{page.name} cites DESIGN.md; the design is docs/design.md"


def test_readme_quick_start_has_the_two_commands():
    text = README.read_text()
    assert "pip install -r requirements.txt && python -m lgm_lite demo" in text
    assert "\npytest\n" in text
