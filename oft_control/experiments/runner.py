"""Running experiments: parallel (local processes or a Dask cluster), resumable, with an index,
a comparison table and comparison figures.

Layout of an experiment folder::

    <output>/
        experiment.toml          the file as given (for the record)
        runs/<index>-<label>/    one results folder per run (`save_result` format, atomic)
        index.csv                every run's configuration and metrics
        comparison.md            the comparison table (Markdown)
        *.png                    comparison figures (`viz.comparison`)
        experiment.json          the definition and its identity (name, file name)
        .oft-lock                held (flock) by the process writing the folder

A folder belongs to one experiment (`experiment_folder`: its name and file name; another is
refused unless forced) and one process at a time (a second is refused, naming the first).

Resuming: a run whose folder is a complete result whose stored run digest equals the run's
(the digest covers the document, the robot's files and the package version) and whose
summary agrees with its ``result.npz`` is skipped; every other run is (re)done. The index
and the table list the runs of the current definition only, with figures recomputed from
``result.npz``; other folders in runs/ (e.g. of a relabelled controller) are left alone. Results are
written by the coordinating process only, each through `save_result` (temporary folder +
rename), so a killed experiment never leaves a folder that looks complete; hidden
``.partial`` folders of a killed run are removed (under the lock: never another's).
Local workers end when the coordinating process dies (`worker_lifetime`).
Runs are deterministic, so an interrupted-and-resumed experiment equals an uninterrupted one.

Parallelism: ``workers > 1`` uses local processes; ``scheduler="tcp://host:8786"`` submits
the runs to an existing Dask ``distributed`` scheduler (results come back by value: the
workers need oft_control installed, not a shared file system), after `dask_client.connect`
has checked it answers like one and has a worker (stated deadlines).
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import json
import logging
import multiprocessing
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, OftError
from ..progress import Progress
from ..results import atomic
from ..results.metrics import (
    DURATION,
    FINAL_ERROR,
    FINAL_WINDOW_S,
    METRICS,
    PEAK_TORQUE_APPLIED,
    SATURATED_TIME,
    SETTLING_TIME,
    STATUS,
    TORQUE_LIMIT,
    index_cells,
)
from ..results.sim_result import SimResult
from ..results.storage import is_result_folder, recover_results, save_result
from ..simulation.engine_run import simulate_on
from .build import build_experiment_run, validate_runs
from .folder import ExperimentLock, check_owner, identity
from .result_check import checked_summary
from .spec import ExperimentSpec, RunConfig, expand_runs, load_experiment
from .workers import bind_to_parent

log = logging.getLogger(__name__)

RUN_COLUMNS = ("run_index", "run_id", "label", "controller", "point", "sample", "seed")
"""The run's identity, first in ``index.csv`` (one column per sweep key follows)."""
CONFIG_COLUMNS = ("payload_mass_kg", "parameter_error_pct", "sample_rate_hz",
                  "encoder_counts_per_rev", "noise_std_rad", "model_scale")
"""The run's perturbation and sensor, after the figures."""
INDEX_COLUMNS = RUN_COLUMNS + tuple(m.key for m in METRICS if m.index) + CONFIG_COLUMNS
"""Fixed columns of ``index.csv`` (one column per sweep key follows ``seed``)."""


VALIDATION_NOTICE_RUNS = 100
"""Above this many runs to do, a line on stderr says they are being checked (it takes time)."""


@dataclass
class ExperimentReport:
    """What `run_experiment` did: folder, counts, and the rows of the index."""

    folder: Path
    total: int
    executed: int
    skipped: int
    failed: list[tuple[str, str]] = field(default_factory=list)
    rows: list[dict] = field(default_factory=list)
    table: str = ""
    wall_time_s: float = 0.0


def execute_run(run: RunConfig, source: str = "<experiment>") -> SimResult:
    """Build and simulate one run (what a worker process or a Dask worker executes)."""
    built = build_experiment_run(run, source)
    config = {"experiment_run": {**run.to_dict(), "digest": run.digest(), "source": source},
              "experiment_info": built.info}
    regressor = getattr(built.controller, "regressor", built.regressor)
    return simulate_on(built.plant, built.controller, built.options, engine=built.engine,
                       regressor=regressor, config=config)


def run_folder(folder: Path, run: RunConfig) -> Path:
    """The results folder of a run inside an experiment folder."""
    return Path(folder) / "runs" / run.run_id


def is_finished(folder: Path, run: RunConfig) -> bool:
    """True when the run's folder holds a complete result of exactly this run (its stored
    run digest equals the run's; the figures are not checked: see `finished_summary`)."""
    path = run_folder(folder, run)
    if not is_result_folder(path):
        return False
    try:
        summary = json.loads((path / "summary.json").read_text())
        return summary["config"]["experiment_run"]["digest"] == run.digest()
    except (OSError, ValueError, KeyError, TypeError):
        return False


def finished_summary(folder: Path, run: RunConfig) -> dict | None:
    """The run's summary with its figures recomputed from ``result.npz`` when the run is
    finished; None when it is not (or its files disagree: logged, and the run is redone)."""
    if not is_finished(folder, run):
        return None
    try:
        return checked_summary(run_folder(folder, run))
    except (OftError, OSError, ValueError) as exc:
        log.warning("run %s is redone: %s", run.run_id, exc)
        return None


def default_output(spec: ExperimentSpec) -> Path:
    """``[experiment] output`` or ``results/<name>``."""
    return Path(spec.experiment.output or Path("results") / spec.experiment.name)


def _outcomes(todo: list[RunConfig], source: str, workers: int, scheduler: str | None):
    """Yield (run, SimResult or the exception it raised) as runs finish.

    Serial (one worker, no scheduler) runs execute in this process's main thread, so Ctrl-C
    stops at once; ``workers > 1`` uses spawned local processes; a scheduler address uses Dask.
    """
    if scheduler is None and workers <= 1:
        for run in todo:
            try:
                yield run, execute_run(run, source)
            except _RUN_ERRORS as exc:
                yield run, exc
        return
    submit: Callable[..., Any]          # a concurrent or a Dask future
    if scheduler is not None:
        from .dask_client import completed as dask_completed
        from .dask_client import connect
        client = connect(scheduler)      # deadlines: connection, handshake, first worker
        submit, close = lambda *a: client.submit(*a, pure=False), client.close
        completed = lambda fs: dask_completed(client, fs)  # noqa: E731 (stops without workers)
    else:
        pool = cf.ProcessPoolExecutor(max_workers=workers,
                                      mp_context=multiprocessing.get_context("spawn"),
                                      initializer=bind_to_parent, initargs=(os.getpid(),))
        submit, completed = pool.submit, cf.as_completed
        close = lambda: pool.shutdown(wait=False, cancel_futures=True)  # noqa: E731
    try:
        futures = {submit(execute_run, run, source): run for run in todo}
        for fut in completed(list(futures)):
            try:
                yield futures[fut], fut.result()
            except _RUN_ERRORS as exc:
                yield futures[fut], exc
    except BaseException:                  # interrupted (Ctrl-C, SIGTERM): stop the workers
        if scheduler is None:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
        raise
    finally:
        close()


_RUN_ERRORS = (OftError, MemoryError)
"""Errors of a single run that are reported (and the run retried next time), not raised: the
library's own, and running out of memory; a programming error stops the experiment with its
traceback. (A worker process that dies, e.g. killed for its memory, fails the runs it held
and the pool's remaining ones.)"""


def run_experiment(experiment: str | Path | ExperimentSpec, output: str | Path | None = None,
                   workers: int | None = None, scheduler: str | None = None,
                   only: list[int] | None = None, figures: bool = True,
                   progress: bool | None = None, force: bool = False) -> ExperimentReport:
    """Run (or resume) an experiment and write its folder, index, table and figures.

    Args:
        experiment: an experiment file or an `ExperimentSpec`.
        output: the experiment folder (default: ``[experiment] output`` or results/<name>).
        workers: local processes (default: the file's ``workers``); ignored with a scheduler.
        scheduler: address of a Dask ``distributed`` scheduler, e.g. ``tcp://10.0.0.5:8786``.
        only: run only these run indices (any run can be re-run alone).
        figures: write the comparison figures (matplotlib).
        progress: report progress on stderr (default: yes; a tqdm bar on a terminal, a line
            at most every 10 s otherwise; False: silent).
        force: adopt a folder of another experiment (`experiment_folder.check_owner`).

    The folder is locked while runs are written (`experiment_folder.ExperimentLock`): a
    second process on the same folder is refused at once.
    """
    start = time.perf_counter()
    spec = experiment if isinstance(experiment, ExperimentSpec) else load_experiment(experiment)
    runs = expand_runs(spec)
    if only is not None:
        valid = {r.index for r in runs}
        bad = sorted(set(only) - valid)
        if bad:
            raise ConfigError(f"run index {bad[0]} does not exist; valid: 0…{len(runs) - 1}")
        selected = [r for r in runs if r.index in set(only)]
    else:
        selected = runs
    folder = Path(output) if output is not None else default_output(spec)
    check_owner(folder, spec, force)       # before validating: refuse a wrong folder at once
    if scheduler is not None:              # a silent or foreign service: before any file
        from .dask_client import probe_scheduler
        probe_scheduler(scheduler)
    todo = [r for r in selected if not is_finished(folder, r)]
    if progress is not False and len(todo) > VALIDATION_NOTICE_RUNS:
        print(f"experiment: checking {len(todo):,} runs before the first starts", file=sys.stderr,
              flush=True)
    validate_runs(spec, todo)              # every error before any run starts (finished runs
    try:                                   # were checked when they ran)
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the experiment folder {str(folder)!r}: {exc}") from None
    with ExperimentLock(folder):
        check_owner(folder, spec, force)   # again: another process may have written it
        return _run_locked(spec, folder, runs, selected, workers, scheduler, figures,
                           progress, start)


def _run_locked(spec: ExperimentSpec, folder: Path, runs: list[RunConfig],
                selected: list[RunConfig], workers: int | None, scheduler: str | None,
                figures: bool, progress: bool | None, start: float) -> ExperimentReport:
    """`run_experiment` once the folder is locked."""
    _write_atomic(folder / "experiment.json",
                  json.dumps({"format": "oft_control.experiment", "source": spec.source,
                              "identity": identity(spec), "document": spec.raw},
                             indent=2, default=str) + "\n")
    (folder / "runs").mkdir(exist_ok=True)
    if Path(spec.source).is_file():
        _copy_atomic(Path(spec.source), folder / "experiment.toml")
    recover_results(folder / "runs")     # a run killed mid-save: its earlier result back
    summaries = {r.run_id: finished_summary(folder, r) for r in runs}
    todo = [r for r in selected if summaries[r.run_id] is None]
    validate_runs(spec, [r for r in todo if is_finished(folder, r)])   # redone: files disagree
    report = ExperimentReport(folder=folder, total=len(selected), executed=0,
                              skipped=len(selected) - len(todo))
    bar = Progress(len(todo), progress)
    workers = spec.experiment.workers if workers is None else workers
    try:
        for run, outcome in _outcomes(todo, spec.source, workers, scheduler):
            if isinstance(outcome, BaseException):
                log.error("run %s failed: %s", run.run_id, outcome)
                report.failed.append((run.run_id, str(outcome) or type(outcome).__name__))
            else:
                save_result(outcome, run_folder(folder, run), overwrite=True)
                summaries[run.run_id] = finished_summary(folder, run)
                report.executed += 1
            bar.step(run.run_id)
    finally:
        bar.close()
    report.rows = write_index(folder, spec, runs, summaries)
    report.table = comparison_table(spec, report.rows)
    _write_atomic(folder / "comparison.md", report.table)
    if figures and report.rows and not _figures_current(folder, report.rows):
        from ..viz.comparison import save_comparison_figures
        save_comparison_figures(folder, report.rows)
        (folder / ".figures").write_text(str(len(report.rows)))
    report.wall_time_s = time.perf_counter() - start
    return report


def _copy_atomic(source: Path, target: Path) -> None:
    atomic.write_file(target, Path(source).read_bytes(), ConfigError)


def _figures_current(folder: Path, rows: list[dict]) -> bool:
    """True when comparison figures exist and are newer than every run's result (no work)."""
    from_runs = max((Path(r["folder"]) / "summary.json").stat().st_mtime for r in rows)
    figs = [p for p in Path(folder).glob("*.png") if not p.name.startswith(".")]
    stamp = Path(folder) / ".figures"
    if not figs or not stamp.exists():
        return False
    return stamp.read_text() == str(len(rows)) and min(p.stat().st_mtime for p in figs) > from_runs


def _write_atomic(path: Path, text: str) -> None:
    atomic.write_file(path, text.encode("utf-8"), ConfigError)


def write_index(folder: Path, spec: ExperimentSpec, runs: list[RunConfig],
                summaries: dict[str, dict | None] | None = None) -> list[dict]:
    """Write ``index.csv`` and return its rows (with the result folder).

    Rows are the finished runs of `runs` (the current definition: other folders in runs/ are
    ignored), with figures recomputed from each ``result.npz`` (`finished_summary`; pass
    `summaries` by run id to reuse them)."""
    rows = []
    keys = list(spec.sweep)
    for run in runs:
        path = run_folder(folder, run)
        s = (summaries[run.run_id] if summaries is not None and run.run_id in summaries
             else finished_summary(folder, run))
        if s is None:
            continue
        info = s["config"].get("experiment_info", {})
        sensor = info.get("sensor", {})
        row = {"run_index": run.index, "run_id": run.run_id, "label": run.label,
               "controller": run.controller, "point": run.point_index, "sample": run.sample,
               "seed": run.seed, **{k: json.dumps(run.point[k]) for k in keys},
               **index_cells(s),
               "payload_mass_kg": info.get("payload_mass_kg"),
               "parameter_error_pct": info.get("parameter_error_pct"),
               "sample_rate_hz": sensor.get("sample_rate_hz"),
               "encoder_counts_per_rev": sensor.get("encoder_counts_per_rev"),
               "noise_std_rad": sensor.get("noise_std_rad"),
               "model_scale": info.get("model_scale"), "folder": str(path), DURATION.key: s.get(DURATION.key)}
        rows.append(row)
    columns = list(RUN_COLUMNS) + keys + list(INDEX_COLUMNS[len(RUN_COLUMNS):])
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    _write_atomic(Path(folder) / "index.csv", buf.getvalue())
    return rows


def group_rows(rows: list[dict]) -> dict[tuple[int, str], list[dict]]:
    """Rows grouped by (grid point, controller label), in first-seen order."""
    groups: dict[tuple[int, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row["point"], row["label"]), []).append(row)
    return groups


def _num(x) -> float:
    return float("nan") if x is None or x == "" else float(x)


def comparison_table(spec: ExperimentSpec, rows: list[dict]) -> str:
    """The Markdown comparison table: one row per (grid point, controller).

    With Monte Carlo samples, errors and times are medians with the worst case in brackets;
    peak torque is the maximum over samples.
    """
    keys = list(spec.sweep)
    mc = spec.monte_carlo.runs > 1
    short = [k.split(".", 2)[-1] if k.startswith("controllers.") else k for k in keys]
    head = (["controller"] + short + (["runs"] if mc else [])
            + ["final error (rad)", "settling time (s)", "peak applied torque (N·m)",
               "torque limit (N·m)", "time clipped (s)", "status"])
    lines = [f"# {spec.experiment.name}", ""]
    if spec.experiment.description:
        lines += [spec.experiment.description.strip(), ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (_, label), group in group_rows(rows).items():
        final = np.array([_num(r[FINAL_ERROR.key]) for r in group])
        settle = [r[SETTLING_TIME.key] for r in group]
        settled = np.array([_num(x) for x in settle if x is not None])
        clip = np.array([_num(r[SATURATED_TIME.key]) for r in group])
        peaks = np.array([[float(v) for v in r[PEAK_TORQUE_APPLIED.key].split(";")]
                          for r in group])
        finite = np.isfinite(peaks).all(axis=1)      # a diverged run logs NaN at its last step
        peak = peaks[finite].max(axis=0) if finite.any() else None
        statuses = sorted({r[STATUS.key] for r in group})

        def stat(values, fmt):
            if not values.size:
                return "—"
            if not mc:
                return fmt.format(values[0])
            return f"{fmt.format(np.median(values))} [{fmt.format(values.max())}]"

        not_settled = len(settle) - settled.size
        too_short = all(_num(r.get(DURATION.key)) < FINAL_WINDOW_S * (1 - 1e-9) for r in group)
        settle_text = (f"n/a (< {FINAL_WINDOW_S:g} s run)" if too_short else "not settled"
                       if not settled.size else stat(settled, "{:.2f}")
                       + (f" ({not_settled} not settled)" if mc and not_settled else ""))
        cells = ([label] + [group[0].get(k, "") for k in keys] + ([str(len(group))] if mc else [])
                 + [stat(final, "{:.2e}"), settle_text,
                    "—" if peak is None else "(" + ", ".join(f"{v:.1f}" for v in peak) + ")",
                    "(" + group[0][TORQUE_LIMIT.key].replace(";", ", ") + ")",
                    stat(clip, "{:.3f}"), "/".join(statuses)])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def script_main(experiment_file: Path, argv: list[str] | None = None) -> None:
    """Command line of the ``scripts/*.py`` experiments: parse --out/--workers/--scheduler, run
    `experiment_file` exactly as ``oft experiment FILE`` does (the file named relative to the
    working folder when it lies below it, else absolute; its relative paths resolved against
    its own folder), print the table."""
    import argparse

    experiment_file = Path(experiment_file).resolve()
    below = experiment_file.is_relative_to(Path.cwd().resolve())
    source = os.path.relpath(experiment_file) if below else str(experiment_file)
    parser = argparse.ArgumentParser(description=f"run the experiment {source}")
    parser.add_argument("--out", default=None, help="experiment folder (default results/<name>)")
    parser.add_argument("--workers", type=int, default=None, help="local processes")
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address")
    args = parser.parse_args(argv)
    spec = load_experiment(source)
    report = run_experiment(spec, output=args.out, workers=args.workers, scheduler=args.scheduler)
    print(report.table)
    print(f"{report.executed} runs done, {report.skipped} skipped; results in {report.folder}")
