"""The architecture, checked from the source: imports point one way (cli → experiments →
simulation → controllers → regressor → model → errors; results, viz and diagnostics on the
side), the command line starts without numpy, and the module table of docs/contributing.md
matches the tree."""

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "oft_control"

LAYERS = {
    "errors": 0, "_lazy": 0, "_version": 0, "_compiled_cache": 0, "_numba_start": 0, "blas_threads": 0,
    "toml_input": 0,
    "model": 1, "trajectory": 1, "trajectory_file": 1,
    "regressor": 2,
    "controllers": 3,
    "results": 4,
    "simulation": 5,
    "viz": 6, "diagnostics": 6, "progress": 6,
    "experiments": 7,
    "tuning": 8, "bench": 8, "identification": 8,
    "cli": 9, "__init__": 9,
}
"""Rank of each top-level module or subpackage: a module may import only ranks ≤ its own
(same rank: only itself, e.g. within a subpackage). viz sits below experiments because the
runner draws comparison figures; nothing of the core (ranks ≤ 5) may import viz."""


def top_of(dotted: str) -> str:
    return dotted.split(".")[1] if dotted.count(".") else "__init__"


def imports_of(path: Path) -> list[tuple[str, int]]:
    """(imported oft_control module, line) of every import in a file, function-level included."""
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    is_pkg = parts[-1] == "__init__"
    here = parts[:-1] if is_pkg else parts[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("oft_control"):
                names = [target] if node.module else [f"{target}.{a.name}" for a in node.names]
                out += [(t, node.lineno) for t in names]
        elif isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.startswith("oft_control")]
    return out


def test_imports_point_one_way():
    """No module imports a higher layer (function-level imports included)."""
    bad = []
    for path in PKG.rglob("*.py"):
        me = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        mine = top_of(me) if not me.endswith("__init__") or me.count(".") > 1 else "__init__"
        for target, line in imports_of(path):
            theirs = top_of(target) if target != "oft_control" else "__init__"
            if theirs not in LAYERS or mine not in LAYERS:
                bad.append(f"{path.relative_to(ROOT)}:{line}: unknown layer {mine} → {theirs}")
            elif LAYERS[theirs] > LAYERS[mine]:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {mine} (layer {LAYERS[mine]}) "
                           f"imports {target} (layer {LAYERS[theirs]})")
    assert bad == []


def test_the_layer_test_catches_an_arrow_that_runs_back_up(tmp_path):
    """The checker itself: a model module importing the simulation is reported."""
    fake = PKG / "model" / "_arrow_probe.py"
    fake.write_text("from ..simulation import simulate\n")
    try:
        found = [t for t, _ in imports_of(fake)]
        assert found == ["oft_control.simulation"]
        assert LAYERS[top_of(found[0])] > LAYERS["model"]
    finally:
        fake.unlink()


def test_cli_import_budget():
    """`import oft_control.cli` and building its parser load no numpy, pinocchio or scipy (so
    `oft --help` starts in a blink), and `import oft_control` changes no environment variable."""
    code = ("import os, sys; before = dict(os.environ); import oft_control, oft_control.cli as c; "
            "c.build_parser(); heavy = sorted(m for m in ('numpy', 'pinocchio', 'scipy', "
            "'matplotlib', 'meshcat', 'numba', 'mujoco') if m in sys.modules); "
            "print(heavy, dict(os.environ) == before)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[] True"


def test_readme_module_table_matches_the_tree():
    """Every subpackage and top-level module is in the "How the code is organised" table of
    docs/contributing.md, and every module the table names exists."""
    text = (ROOT / "docs" / "contributing.md").read_text()
    section = text.split("## How the code is organised", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"^\| `([\w/.]+)` \|", section, re.M))
    tree = {p.name + "/" for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    tree |= {p.name for p in PKG.glob("*.py") if not p.name.startswith("_")}
    assert named == tree


def test_cli_description_names_every_subcommand():
    """The `oft --help` description lists exactly the subcommands the parser has."""
    from oft_control import cli
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name in sub.choices:
        assert f"oft {name}" in parser.description, name


def test_every_cited_file_exists():
    """Every repository path cited in a tracked .py/.md/.toml file exists (placeholders such as
    NAME, P/, x/ and paths the tests create are the exceptions)."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    pattern = re.compile(r"(?<![\w/.-])((?:[\w.-]+/)+[\w.-]+\.(?:py|toml|md|png|urdf))")
    placeholders = ("results/", "P/", "x/", "arms/", "src/", "PWD/")
    missing = []
    for name in files:
        if not name.endswith((".py", ".md", ".toml")) or name.startswith("tests/"):
            continue
        text = (ROOT / name).read_text(encoding="utf-8")
        for path in pattern.findall(text):
            if path.startswith(placeholders) or "NAME" in path:
                continue
            if not ((ROOT / path).exists() or (ROOT / name).parent.joinpath(path).exists()):
                missing.append(f"{name}: {path}")
    assert missing == []


def _string_literals(path: Path) -> list[tuple[str, int]]:
    """(value, line) of every str constant in a file that is not a docstring (of a module,
    class or function, or the string right after an assignment)."""
    tree = ast.parse(path.read_text(), str(path))
    docs = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if not isinstance(body, list):
            continue
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) \
                and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant):
            docs.add(id(body[0].value))
        for a, b in zip(body, body[1:]):
            if isinstance(a, (ast.Assign, ast.AnnAssign)) and isinstance(b, ast.Expr) \
                    and isinstance(b.value, ast.Constant):
                docs.add(id(b.value))
    return [(n.value, n.lineno) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs]


def _literal_uses(names, allowed: set[str]) -> list[str]:
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        rel = str(path.relative_to(PKG))
        if rel in allowed:
            continue
        bad += [f"{rel}:{line}: {value!r}" for value, line in _string_literals(path)
                if value in names]
    return bad


def test_engine_names_live_in_the_engine_registry():
    """No engine name is a string literal outside `model/engines.py` and the engines' own
    modules (their factories): dispatch goes through the registry."""
    from oft_control.model.engines import ENGINES
    own = {e.factory.split(":")[0].removeprefix("oft_control.").replace(".", "/") + ".py"
           for e in ENGINES.values() if e.factory}
    assert _literal_uses(set(ENGINES), {"model/engines.py", *own}) == []


def test_friction_term_names_live_in_the_friction_table():
    """No friction-term name is a string literal outside the friction table
    (`model/friction_terms.py`, its presets in `model/friction.py`), the engine registry (what
    an engine can represent), the friction columns of `regressor/friction.py` and of
    `identification/model.py` (named as the coefficients they estimate) and the engines' own
    modules."""
    from oft_control.model.engines import ENGINES
    from oft_control.model.friction_terms import FRICTION_TERMS
    own = {e.factory.split(":")[0].removeprefix("oft_control.").replace(".", "/") + ".py"
           for e in ENGINES.values() if e.factory}
    allowed = {"model/friction_terms.py", "model/friction.py", "model/engines.py",
               "regressor/friction.py", "identification/model.py", *own}
    assert _literal_uses(set(FRICTION_TERMS), allowed) == []


def test_the_literal_rule_sees_a_dispatch_by_name(tmp_path):
    """The checker itself: `if engine == "mujoco"` in code is a literal; the same word in a
    docstring is not."""
    probe = tmp_path / "probe.py"
    probe.write_text('"""mujoco in a docstring"""\nif engine == "mujoco":\n    pass\n')
    assert _string_literals(probe) == [("mujoco", 2)]


LITERAL_FREE_METRICS = ("final_error_rad", "settling_time_s", "max_error_after_5s_rad",
                        "rms_error_rad", "peak_torque_cmd_Nm", "peak_torque_applied_Nm",
                        "saturated_fraction", "saturated_time_s")
"""The metric keys the literal rule covers. The other summary keys (status, message,
duration_s, wall_time_s, theta_true, theta_hat_final, torque_limit_Nm) also name a result's
own fields (`SimResult` attributes, its ``info``, a benchmark's row), so the same word is
legitimately a literal there."""


def test_metric_keys_live_in_the_metric_table():
    """No metric key is a string literal outside `results/metrics.py` (`METRICS`): readers name
    a figure by its entry (``summary[FINAL_ERROR.key]``)."""
    from oft_control.results.metrics import METRICS
    keys = {m.key for m in METRICS}
    assert set(LITERAL_FREE_METRICS) <= keys
    assert _literal_uses(set(LITERAL_FREE_METRICS), {"results/metrics.py"}) == []


def _options_calls(path: Path) -> list[tuple[str, int]]:
    """(enclosing function, line) of every call of ``SimulationOptions(…)`` in a file."""
    out = []

    def visit(node, where: str) -> None:
        for child in ast.iter_child_nodes(node):
            inner = child.name if isinstance(child, ast.FunctionDef) else where
            f = getattr(child, "func", None)
            if isinstance(child, ast.Call) and "SimulationOptions" in (
                    getattr(f, "id", None), getattr(f, "attr", None)):
                out.append((where, child.lineno))
            visit(child, inner)
    visit(ast.parse(path.read_text(), str(path)), "<module>")
    return out


OPTIONS_MAKERS = {"experiments/run_spec.py": {"simulation_options"}}
"""Where `SimulationOptions` are made from a run's spec: the one run builder
(`run_spec.simulation_options`, which `build_run` and the experiments' early checks call)."""
OPTIONS_FROM_CONSTANTS = ("simulation/", "bench/")
"""Where `SimulationOptions` are made without a spec: the simulation package's own defaults
(``options or SimulationOptions()``) and its warm-up compile run, and the benchmarks' fixed
runs (from their constants and arguments)."""


def test_only_the_run_builder_makes_simulation_options_from_a_spec():
    """Outside the simulation package and the benchmarks, `SimulationOptions(…)` is called only
    in `run_spec.simulation_options`: experiments, tuning, the CLI, identification and viz take
    the options of `build_run` (`BuiltRun.options`, a copy with ``dataclasses.replace`` for a
    run's own noise seed or offset), so a new run setting reaches every run at once."""
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        rel = str(path.relative_to(PKG))
        if rel.startswith(OPTIONS_FROM_CONSTANTS):
            continue
        bad += [f"{rel}:{line} in {fn}" for fn, line in _options_calls(path)
                if fn not in OPTIONS_MAKERS.get(rel, set())]
    assert bad == []
    calls = _options_calls(PKG / "experiments" / "run_spec.py")
    assert [fn for fn, _ in calls] == ["simulation_options"]


def test_the_options_rule_sees_a_call_in_a_function(tmp_path):
    """The checker itself: a call inside a method is found with its function's name."""
    probe = tmp_path / "probe.py"
    probe.write_text("class A:\n    def build(self, s):\n"
                     "        return sim.SimulationOptions(duration=s.duration)\n")
    assert _options_calls(probe) == [("build", 3)]


MAX_MODULE_LINES = 500
"""House rule: small modules. A module that grows past this is split by concept (keeping its
import path as a package of the same name, as simulation/kernels/ does)."""


def test_no_module_is_over_500_lines():
    """Every .py file of the package has at most 500 lines (the figure: `MAX_MODULE_LINES`)."""
    long = {str(p.relative_to(PKG)): n for p in sorted(PKG.rglob("*.py"))
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert long == {}
