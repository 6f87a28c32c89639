"""The commands and snippets of README.md and of every docs page run as pasted, so no page drifts.

Every fenced ``bash``, ``console`` and ``python`` block of README.md and of the pages in
`PAGES` (docs/*.md, in the order of the site's nav) runs in order, in the
project's venv (the interpreter running pytest; its bin folder first on PATH, like
``source .venv/bin/activate``), in one temporary working folder that links ``examples/``,
``experiments/`` and ``scripts/`` of the repository, so later blocks see the results folders of
earlier ones (of the same page or of a page before it). Marks in an HTML comment right before
a block:

* ``<!-- not run: REASON -->``: the block is skipped (the README says why).
* ``<!-- under test: PREFIX with ARGS -->``: each command that starts with PREFIX runs with ARGS
  appended (a short form of a long run whose figures the page does not show, or shows in a
  table checked against its recorded result; argparse keeps the last value of a repeated
  option).

A block without a mark runs as written, in full. Tables of figures that a long command
printed are checked by tests/system/test_docs_pages.py against docs/recorded/.

In a ``console`` block, lines starting with ``$ `` are commands; every other non-empty line is
printed output that must appear, as a whole line, in the command's stdout (except the machine
dependent ``wall time`` line). Other languages (``xml``, ``text``, …) are not run; a block
without a language is an error, so every block is classified.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
PAGES = [README, *(ROOT / "docs" / name for name in (
    "running.md", "paper.md", "your_arm.md", "trajectories.md", "results.md", "plants.md",
    "identification.md", "tuning.md", "survey.md", "sensors.md", "online.md", "experiments.md",
    "animation.md", "speed.md", "data.md", "theory.md", "contributing.md", "README.md"))]
"""The pages whose blocks run, in the order they run (later pages use earlier results)."""
RUN_LANGUAGES = ("bash", "console", "python")
NOT_RUN = re.compile(r"<!--\s*not run:\s*(?P<reason>\S.*?)\s*-->", re.S)
UNDER_TEST = re.compile(r"<!--\s*under test:\s*(?P<prefix>.+?)\s+with\s+(?P<args>--\S.*?)"
                        r"(?:\s+\((?P<why>.*?)\))?\s*-->", re.S)
FENCE = re.compile(r"^```(?P<lang>[^\n`]*)\n(?P<body>.*?)^```\s*$", re.S | re.M)
VARYING_OUTPUT = ("wall time",)
"""Printed lines that depend on the machine and are not compared."""


@dataclass
class Block:
    """One fenced block of a page and the mark in the comment right before it."""

    line: int
    lang: str
    body: str
    not_run: str | None = None
    short_forms: list[tuple[str, str]] = field(default_factory=list)


def readme_blocks(text: str) -> list[Block]:
    """The fenced blocks of a page in order, with their marks."""
    blocks = []
    for m in FENCE.finditer(text):
        before = text[:m.start()].rstrip()
        comment = before[before.rfind("<!--"):] if before.endswith("-->") else ""
        block = Block(text.count("\n", 0, m.start()) + 1, m.group("lang").strip(),
                      m.group("body"))
        if (nr := NOT_RUN.fullmatch(comment)) is not None:
            block.not_run = nr.group("reason")
        block.short_forms = [(u.group("prefix"), u.group("args"))
                             for u in UNDER_TEST.finditer(comment)]
        blocks.append(block)
    return blocks


def shell_commands(body: str) -> list[str]:
    """The commands of a bash block: continuation lines joined, comments and blank lines out."""
    joined = re.sub(r"\s*\\\n\s*", " ", body)
    commands = []
    for line in joined.splitlines():
        line = re.sub(r"\s+#\s.*$", "", line).strip()    # a trailing "  # comment"
        if line and not line.startswith("#"):
            commands.append(line)
    return commands


def console_steps(body: str) -> list[tuple[str, list[str]]]:
    """(command, printed lines shown) of each ``$ command`` in a console block."""
    steps: list[tuple[str, list[str]]] = []
    for line in body.splitlines():
        if line.startswith("$ "):
            steps.append((line[2:].strip(), []))
        elif line.strip():
            assert steps, f"console output before any '$ ' command: {line!r}"
            steps[-1][1].append(line.rstrip())
    return steps


def short_form(command: str, forms: list[tuple[str, str]]) -> str:
    """`command` with the ARGS of each matching ``under test: PREFIX with ARGS`` appended."""
    for prefix, args in forms:
        if command == prefix or command.startswith(prefix + " "):
            command = f"{command} {args}"
    return command


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A fresh working folder that looks like the repository root to the pages' commands."""
    wd = tmp_path_factory.mktemp("pages")
    for name in ("examples", "experiments", "scripts"):
        (wd / name).symlink_to(ROOT / name)
    return wd


def venv_env() -> dict[str, str]:
    """The environment of an activated venv whose `oft_control` is this checkout."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(Path(sys.executable).parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    env["MPLBACKEND"] = "Agg"
    return env


def run_shell(command: str, cwd: Path, where: str) -> str:
    """Run one command of a page with bash; fail with its output unless it exits 0."""
    proc = subprocess.run(["bash", "-c", command], cwd=cwd, env=venv_env(), text=True,
                          capture_output=True, timeout=300)
    assert proc.returncode == 0, (f"{where}: `{command}` exited {proc.returncode}\n"
                                  f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}")
    return proc.stdout


BLOCKS = {page: readme_blocks(page.read_text()) for page in PAGES}


def _name(page: Path) -> str:
    return str(page.relative_to(ROOT))


def test_every_page_is_listed():
    """Every docs/*.md page is in PAGES (so its blocks run) and every page in PAGES exists."""
    assert {p for p in PAGES if p.parent == ROOT / "docs"} == set((ROOT / "docs").glob("*.md"))


@pytest.mark.parametrize("page", PAGES, ids=_name)
def test_every_block_is_classified_and_every_skip_has_a_reason(page):
    """No block without a language; marks only on runnable blocks; a skip says why."""
    for b in BLOCKS[page]:
        where = f"{_name(page)}:{b.line}"
        assert b.lang, f"{where}: a fenced block needs a language (bash, console, …)"
        if b.not_run is not None or b.short_forms:
            assert b.lang in RUN_LANGUAGES, f"{where}: a mark on a {b.lang} block"
        if b.not_run is not None:
            assert len(b.not_run) >= 10, f"{where}: 'not run' needs a reason"
        for prefix, _ in b.short_forms:
            cmds = (shell_commands(b.body) if b.lang == "bash"
                    else [c for c, _ in console_steps(b.body)])
            assert any(short_form(c, b.short_forms) != c for c in cmds), \
                f"{where}: 'under test: {prefix} with …' matches no command"


def test_the_urdf_block_is_the_shipped_example():
    """The my_arm URDF of docs/your_arm.md is examples/my_arm/urdf/my_arm.urdf, character for
    character."""
    xml = [b for b in BLOCKS[ROOT / "docs" / "your_arm.md"] if b.lang == "xml"]
    assert len(xml) == 1
    assert xml[0].body == (ROOT / "examples/my_arm/urdf/my_arm.urdf").read_text()


def test_the_readme_is_a_front_door():
    """README.md stays short (≤ 250 lines); the details live in docs/."""
    lines = README.read_text().count("\n")
    assert lines <= 250, f"README.md has {lines} lines; move sections into docs/ pages"


@pytest.mark.parametrize("page", PAGES, ids=_name)
def test_page_runs_as_pasted(workdir, page):
    """Every runnable block of the page, in order; console output lines as shown."""
    for b in BLOCKS[page]:
        if b.lang not in RUN_LANGUAGES or b.not_run is not None:
            continue
        where = f"{_name(page)}:{b.line}"
        if b.lang == "bash":
            for command in shell_commands(b.body):
                run_shell(short_form(command, b.short_forms), workdir, where)
        elif b.lang == "console":
            for command, shown in console_steps(b.body):
                printed = run_shell(short_form(command, b.short_forms), workdir, where)
                lines = {line.rstrip() for line in printed.splitlines()}
                for expected in shown:
                    if expected.startswith(VARYING_OUTPUT):
                        continue
                    assert expected in lines, (f"{where}: `{command}` did not print the line\n"
                                               f"{expected!r}\nit printed:\n{printed}")
        else:
            script = workdir / f"{page.stem}_block_{b.line}.py"
            script.write_text(b.body)
            proc = subprocess.run([sys.executable, script.name], cwd=workdir, env=venv_env(),
                                  text=True, capture_output=True, timeout=300)
            assert proc.returncode == 0, (f"{where}: the Python block failed\n{proc.stdout}\n"
                                          f"{proc.stderr}")
            assert "Traceback" not in proc.stderr, f"{where}: {proc.stderr}"


def test_parsing_of_marks_and_commands():
    """The parser on a small README: skips, short forms, continuations, console output."""
    text = ("<!-- not run: starts a server -->\n```bash\noft animate x\n```\n\n"
            "<!-- under test: oft run with --duration 2 -->\n```bash\n"
            "oft run --a 1 \\\n   --b=2   # note\noft robots\n```\n"
            "```console\n$ oft check y\nresult: PASS\n```\n")
    skip, short, console = readme_blocks(text)
    assert skip.not_run == "starts a server" and not skip.short_forms
    assert short.not_run is None and short.short_forms == [("oft run", "--duration 2")]
    assert [short_form(c, short.short_forms) for c in shell_commands(short.body)] == \
        ["oft run --a 1 --b=2 --duration 2", "oft robots"]
    assert console_steps(console.body) == [("oft check y", ["result: PASS"])]


def test_summary_values_share_one_column_despite_combining_hats():
    """Every value of `oft run`'s summary starts at the same display column, θ̂ rows too."""
    import unicodedata

    from oft_control.cli import format_summary
    from oft_control.experiments.run_spec import RunSpec

    metrics = {"settling_time_s": 1.0, "status": "ok", "message": "", "final_error_rad": 1e-4,
               "max_error_after_5s_rad": None, "peak_torque_cmd_Nm": [1.0, 2.0],
               "peak_torque_applied_Nm": [1.0, 2.0], "torque_limit_Nm": [150.0, 15.0],
               "saturated_time_s": 0.0, "saturated_fraction": 0.0,
               "theta_true": [1.0, 2.0], "theta_hat_final": [1.5, 2.0], "duration_s": 2.0}
    text = format_summary(metrics, RunSpec(), Path("results/x"), 1.0,
                          {"build": 0.1, "simulation": 0.5, "saving": 0.1, "figures": 0.3})
    columns = set()
    for line in text.splitlines():
        visible = [c for c in line if not unicodedata.combining(c)]
        columns.add(re.search(r"\S  +(?=\S)", "".join(visible)).end())
    assert len(columns) == 1, text
    assert "build 0.10, simulation 0.50, saving 0.10, figures 0.30 s" in text
