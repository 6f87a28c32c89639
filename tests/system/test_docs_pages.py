"""The figures the pages print are those their commands print: recorded tables, the speed page
and the API pages are checked against what scripts/record_docs_figures.py makes.

A table after a ``<!-- recorded: NAME -->`` mark must equal, line for line, the table the
command of ``docs/recorded/NAME.json`` printed in full (or, for ``bench``, what the package's
formatter makes of ``docs/recorded/bench.json``, the file ``oft bench --json`` wrote). A
recorded file is current when it was made with this package version, from the same input
files (SHA-256) and the same command, and when its *canary* (the command's first run cut to
2 s, run here in-process) still gives the recorded figures: a code change that moves the
figures moves the canary's too, and the test asks for ``python scripts/record_docs_figures.py
NAME``. Every other table of figures says in a ``<!-- not checked: REASON -->`` mark why it is
not (e.g. measured by hand before this machinery existed).
"""

from __future__ import annotations

import functools
import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RECORDED = ROOT / "docs" / "recorded"
FIGURE = re.compile(r"\d\.\d|\de-\d")
NOT_CHECKED = re.compile(r"^<!--\s*not checked:\s*\S.{9,}-->\s*$")


def _script():
    spec = importlib.util.spec_from_file_location(
        "record_docs_figures", ROOT / "scripts" / "record_docs_figures.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module          # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


REC = _script()
PAGES = REC.PAGES
RECORDS = sorted(p.stem for p in RECORDED.glob("*.json") if p.stem != "bench")


def _name(page: Path) -> str:
    return str(page.relative_to(ROOT))


def mismatches(text: str) -> list[str]:
    """Where the recorded tables of a page's text differ from the recorded files."""
    problems = []
    for i, name, number, table in REC.page_marks(text):
        try:
            want = REC.recorded_tables(name)[number - 1]
        except (FileNotFoundError, IndexError):
            problems.append(f"line {i + 1}: no recorded table {number} of {name!r}")
            continue
        if table != want:
            diff = [f"  page:     {a}\n  recorded: {b}" for a, b in zip(table, want) if a != b]
            problems.append(f"line {i + 1} ({name}): the table differs from the recorded one\n"
                            + "\n".join(diff or [f"  {len(table)} rows, recorded {len(want)}"]))
    return problems


@pytest.mark.parametrize("page", PAGES, ids=_name)
def test_recorded_tables_equal_the_recorded_files(page):
    """Each table after a ``recorded:`` mark equals the recorded one, figure for figure."""
    problems = mismatches(page.read_text())
    assert not problems, (f"{_name(page)}: " + "\n".join(problems)
                          + "\nrewrite the pages with: python scripts/record_docs_figures.py "
                            "--pages-only (or re-record: python scripts/record_docs_figures.py NAME)")


@pytest.mark.parametrize("page", PAGES, ids=_name)
def test_every_table_of_figures_is_checked_or_says_why_not(page):
    """A Markdown table holding figures (1.5, 3e-4) follows a ``recorded:`` mark or a
    ``not checked: REASON`` mark."""
    lines = page.read_text().splitlines()
    fence = False
    unmarked = []
    for i, line in enumerate(lines):
        if line.startswith("```"):
            fence = not fence
        starts = line.startswith("|") and (i == 0 or not lines[i - 1].startswith("|"))
        if fence or not starts:
            continue
        j = i
        while j < len(lines) and lines[j].startswith("|"):
            j += 1
        if not any(FIGURE.search(row) for row in lines[i + 2:j]):
            continue
        k = i - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mark = lines[k] if k >= 0 else ""
        if not (REC.MARK.match(mark) or NOT_CHECKED.match(mark)):
            unmarked.append(i + 1)
    assert not unmarked, (f"{_name(page)}: tables of figures without a 'recorded:' or "
                          f"'not checked: REASON' mark at lines {unmarked}")


def test_a_figure_edited_by_one_digit_fails():
    """Editing one digit of a recorded table in a copy of a page is reported; the page as it
    is passes."""
    page = ROOT / "docs" / "plants.md"
    text = page.read_text()
    assert REC.page_marks(text), "docs/plants.md has no recorded table"
    assert mismatches(text) == []
    i, name, _, table = REC.page_marks(text)[0]
    row = table[2]
    m = re.search(r"\d(?=\.\d+e-\d\d)", row)      # the leading digit of a figure like 2.61e-02
    digit = m.group()
    edited_row = row[:m.start()] + str((int(digit) % 9) + 1) + row[m.end():]
    edited = text.replace(row, edited_row, 1)
    assert edited != text
    problems = mismatches(edited)
    assert len(problems) == 1 and name in problems[0] and edited_row in problems[0]


@pytest.mark.parametrize("name", RECORDS)
def test_recorded_file_states_how_it_was_made(name):
    """The recorded file's command, package version and input digests are those of now."""
    data = json.loads((RECORDED / f"{name}.json").read_text())
    assert name in REC.ENTRIES, f"{name}.json: not an entry of scripts/record_docs_figures.py"
    entry = REC.ENTRIES[name]
    assert data["command"] == entry.command, f"{name}: the command changed; re-record it"
    assert data["oft_control_version"] == REC.package_version(), \
        f"{name}: recorded with oft_control {data['oft_control_version']}; re-record it"
    now = {p: REC.file_digest(ROOT / p) for p in entry.inputs}
    changed = [p for p in now if data["inputs"].get(p) != now[p]]
    assert not changed, f"{name}: {changed} changed since the recording; re-record it"
    assert data["tables"] and all(t[0].startswith("|") for t in data["tables"])


@functools.cache
def canary_now(name: str) -> tuple[tuple[str, str], ...]:
    """The canary figures of entry `name` as this code gives them (computed once)."""
    return tuple(sorted(REC.canary_figures(name).items()))


def stale(name: str, data: dict) -> str | None:
    """Why the recorded `data` of `name` is stale (its canary moved), or None."""
    recorded = tuple(sorted(data["canary"]["figures"].items()))
    now = canary_now(name)
    return None if recorded == now else f"{name}: recorded {dict(recorded)}, now {dict(now)}"


def test_canaries_still_give_the_recorded_figures():
    """The first run of each recorded command, cut to 2 s, gives the recorded figures (4
    significant digits): otherwise the code has changed what the pages show."""
    found = [why for name in RECORDS
             if (why := stale(name, json.loads((RECORDED / f"{name}.json").read_text())))]
    assert not found, ("the code changes recorded figures; re-record with python "
                       "scripts/record_docs_figures.py NAME …:\n" + "\n".join(found))


def test_a_canary_one_digit_off_is_stale():
    """A recorded canary figure one digit off what the code gives now is reported as stale."""
    name = RECORDS[0]
    data = json.loads((RECORDED / f"{name}.json").read_text())
    value = data["canary"]["figures"]["final_error_rad"]          # e.g. 3.917e-02
    digit = value[value.index("e") - 1]
    edited = value[:value.index("e") - 1] + str((int(digit) + 1) % 10) + value[value.index("e"):]
    data["canary"]["figures"]["final_error_rad"] = edited
    assert stale(name, data) is not None and edited in stale(name, data)


def test_the_speed_page_is_generated_from_the_bench_json():
    """docs/speed.md's tables are what the package's formatter makes of docs/recorded/bench.json
    (the figures of ``oft bench --json``), not hand-edited."""
    text = (ROOT / "docs" / "speed.md").read_text()
    marks = [m for m in REC.page_marks(text) if m[1] == "bench"]
    figures = json.loads((RECORDED / "bench.json").read_text())
    assert len(marks) == len(REC.bench_tables(figures)) >= 2
    assert figures["oft_control_version"] == REC.package_version()


def test_the_api_pages_are_generated():
    """docs/api/*.md list every public name of each package (regenerate with
    ``python scripts/record_docs_figures.py --api``)."""
    pages = REC.api_pages()
    stale = [rel for rel, text in pages.items()
             if not (ROOT / "docs" / rel).exists() or (ROOT / "docs" / rel).read_text() != text]
    extra = sorted(str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs" / "api").glob("*.md")
                   if str(p.relative_to(ROOT / "docs")) not in pages)
    assert not stale and not extra, (f"stale API pages {stale}, unknown {extra}: run python "
                                     f"scripts/record_docs_figures.py --api")
