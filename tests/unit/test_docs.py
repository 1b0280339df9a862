"""The docs hold: the README stays short, every relative link resolves, every marked results
table equals what docs/tables.py builds from the committed JSON, every number quoted in prose
(docs/tables.py: QUOTES) equals its JSON, and no test count or suite timing sits in the prose."""

from __future__ import annotations

import functools
import importlib.util
import re
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MAX_README_LINES = 250
LINK = re.compile(r"\]\((?!https?://|#|mailto:)([^)\s#]+)")
# "412 passed", "3 failed", "1,024 tests", "passed in 12.3s", "the suite runs in 14 min", "tests take 9 minutes"
COUNTS_AND_TIMINGS = [
    re.compile(r"\b\d[\d,]*\s+(?:passed|failed|skipped|errors?|xfailed|xpassed|deselected|tests?)\b"),
    re.compile(r"\b(?:passed|failed)\s+in\s+\d"),
    re.compile(r"\b(?:tests?|suite)\b[^.\n]{0,40}?\b(?:in|takes?|took)\s+(?:about\s+|~)?\d[\d.]*\s*"
               r"(?:s|sec|seconds?|min|minutes?|h|hours?)\b"),
]


@functools.cache
def _tables():
    spec = importlib.util.spec_from_file_location("docs_tables", REPO / "docs" / "tables.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["docs_tables"] = module
    spec.loader.exec_module(module)
    return module


def _pages() -> list[Path]:
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def test_the_readme_is_short():
    n = len((REPO / "README.md").read_text().splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines (at most {MAX_README_LINES}: results go in docs/)"


def test_every_relative_link_in_the_readme_and_docs_resolves():
    broken = [f"{page.relative_to(REPO)}: {target}" for page in _pages()
              for target in LINK.findall(page.read_text())
              if not (page.parent / target).exists()]
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_every_results_table_equals_its_json():
    tables = _tables()
    unmarked = [rel for rel in tables.RESULTS_PAGES
                if rel != "README.md" and not tables.MARKER.search((REPO / rel).read_text())]
    assert not unmarked, f"results pages with no generated table: {unmarked}"
    stale = tables.table_problems()
    assert not stale, "\n".join(stale)


def test_every_table_function_fills_exactly_one_block():
    tables = _tables()
    names = [m["name"] for page in _pages() for m in tables.MARKER.finditer(page.read_text())]
    unknown = sorted(set(names) - set(tables.TABLES))
    assert not unknown, f"marked tables docs/tables.py does not build: {unknown}"
    unused = sorted(set(tables.TABLES) - set(names))
    twice = sorted({n for n in names if names.count(n) > 1})
    assert not unused and not twice, f"table functions in no page: {unused}; in more than one block: {twice}"


def test_every_results_page_has_its_prose_numbers_checked():
    tables = _tables()
    quoted = {q.page for q in tables.QUOTES}
    assert set(tables.RESULTS_PAGES) <= quoted, f"results pages without quotes: {set(tables.RESULTS_PAGES) - quoted}"
    missing = [q.page for q in tables.QUOTES if not (REPO / q.page).is_file()]
    assert not missing, f"quotes of pages that do not exist: {missing}"


def test_every_number_quoted_in_prose_equals_its_json():
    wrong = _tables().quote_problems(history=False)
    assert not wrong, "\n".join(wrong)


def test_every_number_quoted_from_an_earlier_committed_run_equals_that_file():
    tables = _tables()
    if not tables.history_available():
        pytest.skip("the git history with the earlier result files is not in this clone")
    wrong = tables.quote_problems(history=True)
    assert not wrong, "\n".join(wrong)


def _copy_pages(root: Path) -> None:
    shutil.copy(REPO / "README.md", root / "README.md")
    shutil.copytree(REPO / "docs", root / "docs", ignore=shutil.ignore_patterns("*.py", "__pycache__"))


def test_a_tampered_page_is_reported(tmp_path):
    tables = _tables()
    _copy_pages(tmp_path)
    assert tables.table_problems(tmp_path) == [] and tables.quote_problems(tmp_path, history=False) == []

    stacking = tmp_path / "docs" / "stacking.md"
    text = stacking.read_text()
    assert "| SAC-Q | 0 | 0.9 | 0.82 | 0.90 | 13.6 min |" in text
    stacking.write_text(text.replace("| SAC-Q | 0 | 0.9 | 0.82 | 0.90 | 13.6 min |",
                                     "| SAC-Q | 0 | 0.9 | 0.82 | 0.90 | 13.8 min |"))
    tabletop = tmp_path / "docs" / "tabletop.md"
    text = tabletop.read_text()
    assert "completes 3.90 of 4 on average" in text
    tabletop.write_text(text.replace("completes 3.90 of 4 on average", "completes 3.95 of 4 on average"))

    tables_wrong = tables.table_problems(tmp_path)
    assert tables_wrong == ["docs/stacking.md: table sacq_demos_runs differs from its JSON "
                            "(python docs/tables.py --write)"]
    quotes_wrong = tables.quote_problems(tmp_path, history=False)
    assert len(quotes_wrong) == 1, quotes_wrong
    assert quotes_wrong[0].startswith("docs/tabletop.md: expected ") and "completes 3.90 of 4" in quotes_wrong[0]
    assert "completes 3.95 of 4" in quotes_wrong[0], "the message shows what the page holds instead"


def test_a_number_edited_by_hand_is_rebuilt_by_write():
    tables = _tables()
    page = (REPO / "docs" / "tabletop.md").read_text()
    body = next(m["body"] for m in tables.MARKER.finditer(page) if m["name"] == "any_start_tasks")
    edited = page.replace(body, body.replace("4.00 (0.00)", "4.01 (0.00)", 1))
    assert edited != page and tables.stale_tables(edited) and tables.render(edited) == page


def test_a_quote_whose_file_lacks_the_key_is_reported(tmp_path):
    tables = _tables()
    _copy_pages(tmp_path)
    broken = tables.Quote("docs/stacking.md", "{}", (f"{tables.DEMOS}/results.json#runs/no-such-method",), str)
    saved = list(tables.QUOTES)
    try:
        tables.QUOTES[:] = [broken]
        wrong = tables.quote_problems(tmp_path, history=False)
    finally:
        tables.QUOTES[:] = saved
    assert len(wrong) == 1 and "cannot be read" in wrong[0] and "no-such-method" in wrong[0]


def test_no_test_counts_or_suite_timings_in_the_prose():
    for example in ("412 passed, 3 skipped in 61.2s", "the suite: 1,024 tests", "tests in 12 min",
                    "the suite takes ~40 minutes"):
        assert any(p.search(example) for p in COUNTS_AND_TIMINGS), f"the patterns miss {example!r}"
    found = [f"{page.relative_to(REPO)}:{n}: {line.strip()}" for page in _pages()
             for n, line in enumerate(page.read_text().splitlines(), 1)
             if any(p.search(line) for p in COUNTS_AND_TIMINGS)]
    assert not found, ("test counts or suite timings in the prose (pytest prints them; they change):\n"
                       + "\n".join(found))
