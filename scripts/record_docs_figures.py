"""Regenerate the recorded figures of the docs pages (docs/recorded/*.json) and the pages' tables.

    python scripts/record_docs_figures.py                 # every entry (≈ 15–30 min on 2 cores)
    python scripts/record_docs_figures.py friction_ur5    # only the named entries
    python scripts/record_docs_figures.py --pages-only    # rewrite the pages from the JSON files
    python scripts/record_docs_figures.py --list

A page block that is too long for the test run (an experiment, a tune, the benchmark) is
*recorded*: this script runs its command in full, keeps the Markdown table(s) the command
printed in ``docs/recorded/NAME.json`` together with the command, the oft_control version, the
SHA-256 of its input files and of the package's source (``code_digest``), and a *canary*: the
figures of a short form of it (the experiment's run 0, cut to 2 s, run in-process). Then it
rewrites the table that follows each ``<!-- recorded: NAME -->`` mark in README.md and
docs/*.md, so a page shows exactly what the command printed.

tests/system/test_docs_pages.py fails when a page's table differs from the recorded one (a
figure edited by one digit), when the version or an input file changed since the recording,
and when the canary, re-run by the test, no longer prints its recorded table (the code changes
the figures): then run this script again and commit the JSON files with the pages.

The speed page is generated the same way from ``docs/recorded/bench.json`` (the file that
``oft bench --json`` writes) with the package's own formatter (`oft_control.bench`); the
entry ``bench`` re-runs the benchmark.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORDED = ROOT / "docs" / "recorded"
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MARK = re.compile(r"^<!--\s*recorded:\s*(?P<name>[\w.-]+)(?:\s+table\s+(?P<table>\d+))?\s*-->\s*$")


CANARY_DURATION = 2.0
"""Simulated time of a canary run, s."""


@dataclass(frozen=True)
class Entry:
    """A recorded command and the files it reads (``{out}``: a fresh temporary folder).

    Its canary is the first run of `experiment` (an experiment file) cut to
    `CANARY_DURATION`, or without one the default `oft run` cut the same way."""

    command: str
    inputs: tuple[str, ...] = field(default_factory=tuple)
    experiment: str | None = None


def _experiment(name: str, extra_inputs: tuple[str, ...] = ()) -> Entry:
    path = f"experiments/{name}.toml"
    return Entry(f"oft experiment {path} --no-plots --workers 2 --out {{out}}",
                 (path, *extra_inputs), path)


ENTRIES: dict[str, Entry] = {
    "reproduce_paper": Entry("python scripts/reproduce_paper.py", ("scripts/reproduce_paper.py",)),
    "sampled_data_demo": Entry("python scripts/sampled_data_demo.py",
                               ("scripts/sampled_data_demo.py",)),
    "friction_two_link": _experiment("friction_two_link"),
    "friction_two_link_mujoco": _experiment("friction_two_link_mujoco"),
    "friction_panda": _experiment("friction_panda"),
    "friction_ur5": _experiment("friction_ur5"),
    "compare_two_link": _experiment("compare_two_link"),
    "payload_ur5": _experiment("payload_ur5"),
    "monte_carlo_tuned_ur5": _experiment("monte_carlo_tuned_ur5",
                                         ("examples/presets/ur5_16bit.toml",)),
    "monte_carlo_tuned_panda": _experiment("monte_carlo_tuned_panda",
                                           ("examples/presets/panda_16bit.toml",)),
    "monte_carlo_two_link": _experiment("monte_carlo_two_link"),
    "survey_arms": Entry("python scripts/survey_arms.py --workers 2", ("scripts/survey_arms.py",)),
}
BENCH_COMMAND = "oft bench --json {out}/bench.json"


def file_digest(path: Path) -> str:
    """SHA-256 of one file (hex)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def code_digest() -> str:
    """SHA-256 over the package's Python sources and bundled presets, in path order."""
    h = hashlib.sha256()
    pkg = ROOT / "oft_control"
    for path in sorted([*pkg.rglob("*.py"), *pkg.glob("presets/*.toml")]):
        h.update(str(path.relative_to(pkg)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def package_version() -> str:
    """The version of the oft_control this checkout holds."""
    text = (ROOT / "oft_control" / "_version.py").read_text()
    return re.search(r"""__version__\s*=\s*["']([^"']+)""", text).group(1)


def tables(text: str) -> list[list[str]]:
    """The Markdown tables (runs of lines starting with '|') in printed text."""
    found: list[list[str]] = []
    current: list[str] = []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            current.append(line.rstrip())
        elif current:
            found.append(current)
            current = []
    return found


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    env["MPLBACKEND"] = "Agg"
    return env


def run_command(command: str, timeout: float = 7200.0) -> str:
    """Run one command (``{out}`` = a fresh temporary folder) at the repository root; stdout."""
    with tempfile.TemporaryDirectory(prefix="oft-record-") as tmp:
        proc = subprocess.run(["bash", "-c", command.format(out=tmp)], cwd=ROOT, env=_env(),
                              text=True, capture_output=True, timeout=timeout)
    if proc.returncode != 0:
        raise SystemExit(f"record_docs_figures: `{command}` exited {proc.returncode}\n"
                         f"{proc.stdout}\n{proc.stderr}")
    return proc.stdout


def canary_figures(name: str) -> dict[str, str]:
    """The figures of entry `name`'s canary run, printed to 4 significant digits.

    In-process (a few seconds for all entries, after the first compile), so that the test can
    afford it: when these change, the code changes the recorded figures too."""
    import dataclasses

    sys.path.insert(0, str(ROOT))
    from oft_control import RunSpec, run
    from oft_control.experiments.runner import execute_run
    from oft_control.experiments.spec import expand_runs, load_experiment

    entry = ENTRIES[name]
    if entry.experiment is None:
        metrics = run(RunSpec(duration=CANARY_DURATION)).metrics()
    else:
        first = expand_runs(load_experiment(ROOT / entry.experiment))[0]
        document = {**first.document, "simulation": {**first.document.get("simulation", {}),
                                                     "duration": CANARY_DURATION}}
        metrics = execute_run(dataclasses.replace(first, document=document)).metrics()
    out = {"status": str(metrics["status"])}
    for key in ("final_error_rad", "rms_error_rad", "saturated_time_s"):
        out[key] = f"{float(metrics[key]):.3e}"
    out["peak_torque_applied_Nm"] = ", ".join(f"{float(x):.3e}"
                                              for x in metrics["peak_torque_applied_Nm"])
    return out


def record(name: str) -> dict:
    """Run entry `name` in full and its canary; write docs/recorded/NAME.json."""
    entry = ENTRIES[name]
    print(f"record_docs_figures: {name}: {entry.command}", file=sys.stderr, flush=True)
    full = tables(run_command(entry.command))
    if not full:
        raise SystemExit(f"record_docs_figures: {name}: the command printed no table")
    canary = canary_figures(name)
    data = {"name": name, "command": entry.command,
            "canary": {"what": (f"run 0 of {entry.experiment}" if entry.experiment
                                else "the default oft run") + f", {CANARY_DURATION:g} s",
                       "figures": canary},
            "oft_control_version": package_version(), "code_digest": code_digest(),
            "inputs": {p: file_digest(ROOT / p) for p in entry.inputs},
            "recorded_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "tables": full}
    RECORDED.mkdir(exist_ok=True)
    (RECORDED / f"{name}.json").write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n")
    return data


def record_bench() -> None:
    """Run ``oft bench --json`` in full and keep its JSON as docs/recorded/bench.json."""
    print(f"record_docs_figures: bench: {BENCH_COMMAND}", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory(prefix="oft-record-") as tmp:
        subprocess.run(["bash", "-c", BENCH_COMMAND.format(out=tmp)], cwd=ROOT, env=_env(),
                       check=True, stdout=subprocess.DEVNULL)
        figures = json.loads((Path(tmp) / "bench.json").read_text())
    figures["command"] = BENCH_COMMAND.replace(" --json {out}/bench.json", "")
    figures["oft_control_version"] = package_version()
    figures["recorded_utc"] = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    RECORDED.mkdir(exist_ok=True)
    (RECORDED / "bench.json").write_text(json.dumps(figures, indent=1, ensure_ascii=False) + "\n")


def bench_tables(figures: dict) -> list[list[str]]:
    """The speed page's tables from the figures of ``oft bench --json`` (the package's
    formatter, so the page reads as the command prints)."""
    sys.path.insert(0, str(ROOT))
    from oft_control.bench import format_plants, format_report

    found = tables(format_report(figures["rows"], None, None, figures["load_average"]))
    if figures.get("plants"):
        found += tables(format_plants(figures["plants"]))
    machine = figures["report"].splitlines()[0].removeprefix("machine: ")   # CPUs and load
    lines = [f"| machine | {machine} |"]
    for what, key in (("batch", "batch"), ("solve_ivp", "solve_ivp")):
        if figures.get(key):
            text = format_report([], figures[key] if key == "batch" else None,
                                 figures[key] if key == "solve_ivp" else None, "")
            line = next(x for x in text.splitlines()
                        if x.startswith(("batched:", "solve_ivp reference")))
            lines.append(f"| {what} | {line.replace('|', chr(92) + '|')} |")
    found.append(["| measurement | what `oft bench` printed |", "|---|---|", *lines])
    return found


def recorded_tables(name: str) -> list[list[str]]:
    """The tables a page mark ``recorded: NAME`` refers to."""
    if name == "bench":
        return bench_tables(json.loads((RECORDED / "bench.json").read_text()))
    return json.loads((RECORDED / f"{name}.json").read_text())["tables"]


def page_marks(text: str) -> list[tuple[int, str, int, list[str]]]:
    """(line index of the mark, name, table number, the table's lines) of each mark in a page.

    The table is the run of '|' lines right after the mark (a blank line may come between)."""
    lines = text.splitlines()
    found = []
    for i, line in enumerate(lines):
        m = MARK.match(line)
        if m is None:
            continue
        j = i + 1
        while j < len(lines) and not lines[j].strip():
            j += 1
        table = []
        while j < len(lines) and lines[j].startswith("|"):
            table.append(lines[j].rstrip())
            j += 1
        found.append((i, m.group("name"), int(m.group("table") or 1), table))
    return found


def render_page(text: str) -> str:
    """`text` with the table after each ``recorded:`` mark replaced by the recorded one."""
    lines = text.splitlines()
    for i, name, number, table in reversed(page_marks(text)):
        try:
            new = recorded_tables(name)[number - 1]
        except (FileNotFoundError, IndexError):
            print(f"record_docs_figures: no recorded table {number} of {name!r} yet "
                  f"(left as it is)", file=sys.stderr)
            continue
        start = i + 1
        while start < len(lines) and not lines[start].strip():
            start += 1
        if not table:
            lines[i + 1:i + 1] = ["", *new]
        else:
            lines[start:start + len(table)] = new
    return "\n".join(lines) + ("\n" if text.endswith("\n") else "")


def write_pages() -> None:
    """Rewrite the recorded tables of every page from the JSON files."""
    for page in PAGES:
        text = page.read_text()
        new = render_page(text)
        if new != text:
            page.write_text(new)
            print(f"record_docs_figures: rewrote {page.relative_to(ROOT)}", file=sys.stderr)


API_PACKAGES = ("model", "regressor", "controllers", "simulation", "results", "experiments",
                "tuning", "viz.animation")
"""Subpackages with an API page (docs/api/NAME.md): their public names, by the module that
defines each (`_EXPORTS` of a lazy package, or the ``from .x import`` lines)."""
API_MODULES = {"oft_control": ("trajectory", "diagnostics", "errors"),
               "viz": ("viz.plots", "viz.comparison")}
"""Pages that document whole modules rather than a package's exports."""


def public_names(package: str) -> dict[str, str]:
    """{public name: defining module (dotted, under oft_control)} of `package`, read from its
    ``__init__.py`` without importing it."""
    import ast

    path = ROOT / "oft_control" / package.replace(".", "/") / "__init__.py"
    tree = ast.parse(path.read_text())
    names: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_EXPORTS"
                                                for t in node.targets):
            for key, value in zip(node.value.keys, node.value.values):
                if key is not None:
                    names[key.value] = f"{package}.{value.value}"
        elif isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            for alias in node.names:
                names[alias.asname or alias.name] = f"{package}.{node.module}"
    return names


def _title(text: str) -> str:
    return text.replace("_", " ")


def api_pages() -> dict[str, str]:
    """{path under docs/: text} of the API reference pages, generated from the packages."""
    pages = {}
    for package in API_PACKAGES:
        names = public_names(package)
        lines = [f"# oft_control.{package}", "",
                 "<!-- generated by scripts/record_docs_figures.py --api: do not edit -->", "",
                 f"::: oft_control.{package}", "    options:", "      members: false",
                 "      show_root_heading: false", ""]
        for name, module in sorted(names.items(), key=lambda kv: (kv[1], kv[0])):
            if name.isupper():          # constants are named in the module docs
                continue
            lines += [f"::: oft_control.{module}.{name}", ""]
        pages[f"api/{package}.md"] = "\n".join(lines)
    for page, modules in API_MODULES.items():
        lines = [f"# {'oft_control' if page == 'oft_control' else 'oft_control.' + page}", "",
                 "<!-- generated by scripts/record_docs_figures.py --api: do not edit -->", ""]
        if page == "oft_control":
            lines += ["::: oft_control", "    options:", "      members: false",
                      "      show_root_heading: false", ""]
        for module in modules:
            lines += [f"::: oft_control.{module}", "    options:", "      show_root_heading: true",
                      ""]
        pages[f"api/{page}.md"] = "\n".join(lines)
    return pages


def write_api_pages() -> None:
    """Write docs/api/*.md (and remove none that this function did not generate)."""
    for rel, text in api_pages().items():
        path = ROOT / "docs" / rel
        path.parent.mkdir(exist_ok=True)
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
            print(f"record_docs_figures: wrote docs/{rel}", file=sys.stderr)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"entries (default: all): "
                        f"{', '.join([*ENTRIES, 'bench'])}")
    parser.add_argument("--pages-only", action="store_true",
                        help="do not run anything: rewrite the pages from docs/recorded/")
    parser.add_argument("--list", action="store_true", help="print the entries and exit")
    parser.add_argument("--api", action="store_true",
                        help="only (re)generate the API reference pages docs/api/*.md")
    args = parser.parse_args()
    if args.list:
        for name, entry in ENTRIES.items():
            print(f"{name}: {entry.command}")
        print(f"bench: {BENCH_COMMAND}")
        return
    if args.api:
        write_api_pages()
        return
    unknown = sorted(set(args.names) - {*ENTRIES, "bench"})
    if unknown:
        raise SystemExit(f"record_docs_figures: unknown entries {unknown}; valid: "
                         f"{[*ENTRIES, 'bench']}")
    if not args.pages_only:
        for name in args.names or [*ENTRIES, "bench"]:
            record_bench() if name == "bench" else record(name)
    write_api_pages()
    write_pages()


if __name__ == "__main__":
    main()
