"""The docs hold: the README stays short, every relative link resolves, and every marked
results table equals what docs/tables.py builds from the committed JSON."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
MAX_README_LINES = 250
LINK = re.compile(r"\]\((?!https?://|#|mailto:)([^)\s#]+)")


def _tables():
    spec = importlib.util.spec_from_file_location("docs_tables", REPO / "docs" / "tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_is_short():
    n = len((REPO / "README.md").read_text().splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines (at most {MAX_README_LINES}: results go in docs/)"


def test_every_relative_link_in_the_readme_and_docs_resolves():
    pages = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    broken = [f"{page.relative_to(REPO)}: {target}" for page in pages
              for target in LINK.findall(page.read_text())
              if not (page.parent / target).exists()]
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_every_results_table_equals_its_json():
    tables = _tables()
    pages = sorted((REPO / "docs").glob("*.md"))
    marked = [p.name for p in pages if tables.MARKER.search(p.read_text())]
    assert marked, "no page holds a marked results table"
    stale = [p.name for p in pages if tables.render(p.read_text()) != p.read_text()]
    assert not stale, f"tables that differ from their JSON (run python docs/tables.py): {stale}"


def test_a_number_edited_by_hand_is_caught():
    tables = _tables()
    page = (REPO / "docs" / "tabletop.md").read_text()
    m = tables.MARKER.search(page)
    body = m["body"]
    edited = page.replace(body, body.replace("4.00 (0.00)", "4.01 (0.00)", 1))
    assert edited != page and tables.render(edited) == page
