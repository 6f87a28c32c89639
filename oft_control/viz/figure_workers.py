"""Drawing a run's figures in forked worker processes, started before the run.

Importing matplotlib (≈ 0.4 s CPU) and drawing the four figures (≈ 1.5 s CPU for the two-link
arm, almost all matplotlib's layout and text) is most of what ``oft run`` costs. `FigureWorkers`
forks the workers when the command starts: each imports `viz.plots` (and loads its fonts and
mathtext parser) while the parent builds and simulates the run, then draws its share of the
figures when the parent hands it the result. The PNG files are byte-for-byte those of
`viz.plots.save_figures` (the same code draws them, in a fresh process).

Only where ``os.fork`` is safe and useful: Linux, two or more usable cores, a 1-minute load
average below their number, no other Python thread running (``OFT_FIGURE_WORKERS=N`` sets the
number of workers, 0 none). A figure a worker did not report as written (it failed, or was killed) is
drawn again in the parent, so an error surfaces there as it would without workers.

Nothing heavy is imported at module level: the fork must happen before numpy is loaded.
"""

from __future__ import annotations

import logging
import os
import pickle
import sys
import threading
from pathlib import Path

from ..errors import ConfigError

log = logging.getLogger(__name__)

FIGURE_NAMES = ("tracking.png", "tracking_error.png", "parameters.png", "torques.png")
"""The run figures, in the order `viz.plots.save_figures` writes them (defined here, where
the parent process reads it without importing matplotlib)."""
MAX_WORKERS = 4
"""One worker per figure at most."""
WORKERS_ENV = "OFT_FIGURE_WORKERS"
"""Environment variable that sets the number of workers (`default_workers`)."""
FIGURE_WEIGHTS = {"parameters.png": 2.2, "tracking_error.png": 1.8, "tracking.png": 1.0,
                  "torques.png": 1.0}
"""Relative CPU cost of each figure (measured on the two-link arm), to share them out."""


def usable_cores() -> int:
    """The processors this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def default_workers() -> int:
    """How many workers `FigureWorkers` forks here: one per usable core up to `MAX_WORKERS`;
    0 (draw in the parent) on one core, off Linux, with other threads running, or when the
    1-minute load average is not below the number of cores (the workers would only take CPU
    from the run: they repeat the imports, ≈ 0.6 s CPU each). ``OFT_FIGURE_WORKERS=N`` in the
    environment sets the number on Linux (0: always draw in the parent)."""
    if not sys.platform.startswith("linux") or threading.active_count() > 1:
        return 0
    forced = os.environ.get(WORKERS_ENV, "").strip()
    if forced:
        try:
            count = int(forced)
        except ValueError:
            raise ConfigError(f"{WORKERS_ENV}={forced!r} is not a whole number; give 0 (draw "
                              f"the figures in the oft process) up to {MAX_WORKERS}, or unset "
                              f"it", value=forced) from None
        if not 0 <= count <= MAX_WORKERS:
            raise ConfigError(f"{WORKERS_ENV}={count} is out of range; give 0 (draw the "
                              f"figures in the oft process) up to {MAX_WORKERS}, or unset it",
                              value=forced)
        return count
    cores = usable_cores()
    if cores < 2:
        return 0
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = 0.0
    return min(cores, MAX_WORKERS) if load < cores else 0


def share_out(names: list[str], workers: int) -> list[list[str]]:
    """`names` split into `workers` groups of about equal `FIGURE_WEIGHTS` (largest first,
    each to the lightest group); every group keeps the figures' order."""
    groups: list[list[str]] = [[] for _ in range(max(workers, 1))]
    load = [0.0] * len(groups)
    for name in sorted(names, key=lambda n: -FIGURE_WEIGHTS.get(n, 1.0)):
        k = load.index(min(load))
        groups[k].append(name)
        load[k] += FIGURE_WEIGHTS.get(name, 1.0)
    return [sorted(g, key=names.index) for g in groups if g]


class _Worker:
    """A forked child: the parent writes one job to `jobs`, reads finished names from `done`."""

    def __init__(self, pid: int, jobs: int, done: int) -> None:
        self.pid, self.jobs, self.done = pid, jobs, done


class FigureWorkers:
    """Forked processes that draw a run's figures (a context manager; see the module).

    ``with FigureWorkers() as workers: … workers.save(result, folder)`` writes the figures of
    `FIGURE_NAMES` into `folder`; leaving the block stops workers never used."""

    def __init__(self, workers: int | None = None) -> None:
        self._workers: list[_Worker] = []
        count = default_workers() if workers is None else workers
        for _ in range(count if count >= 2 else 0):
            try:
                self._workers.append(self._fork())
            except OSError as exc:      # no more processes: draw in the parent
                log.info("figure worker not started: %s", exc)
                break

    def _fork(self) -> _Worker:
        jobs_r, jobs_w = os.pipe()
        done_r, done_w = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:                   # the child: never returns into the parent's code
            status = 1
            try:
                os.close(jobs_w)
                os.close(done_r)
                for w in self._workers:      # the other workers' pipes: their EOF is theirs
                    os.close(w.jobs)
                    os.close(w.done)
                status = _serve(jobs_r, done_w)
            except BaseException:   # noqa: B036 (a child must reach os._exit, whatever happens)
                status = 1
            finally:
                os._exit(status)
        os.close(jobs_r)
        os.close(done_w)
        return _Worker(pid, jobs_w, done_r)

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def count(self) -> int:
        """Workers running (0: `save` draws in this process)."""
        return len(self._workers)

    def save(self, result, folder: Path) -> list[Path]:
        """Write the figures of `result` into `folder` (as `viz.plots.save_figures`): in the
        workers, then in this process whatever a worker did not write. Returns the paths in
        `FIGURE_NAMES` order."""
        folder = Path(folder)
        names = list(FIGURE_NAMES)
        written: set[str] = set()
        try:
            if self._workers:
                written = self._run(result, folder, names)
        finally:
            self.close()
        missing = [name for name in names if name not in written]
        if missing:
            from .plots import save_figure

            for name in missing:
                save_figure(result, folder, name)
        return [folder / name for name in names]

    def _run(self, result, folder: Path, names: list[str]) -> set[str]:
        """Hand each worker its figures, then collect the names each reports written."""
        groups = share_out(names, len(self._workers))
        try:
            payload = [pickle.dumps((result, str(folder), g), protocol=pickle.HIGHEST_PROTOCOL)
                       for g in groups]
        except Exception as exc:                # noqa: BLE001 (then the parent draws them)
            log.info("figure workers unused: the result does not pickle (%s)", exc)
            return set()
        busy = []
        for w, data in zip(self._workers, payload):
            try:
                with os.fdopen(os.dup(w.jobs), "wb") as f:
                    f.write(data)
                busy.append(w)
            except OSError as exc:              # a worker that died: the parent draws its share
                log.info("figure worker %d gone: %s", w.pid, exc)
            finally:
                os.close(w.jobs)
                w.jobs = -1
        written: set[str] = set()
        for w in busy:
            with os.fdopen(os.dup(w.done), "rb") as f:
                written.update(line.decode().strip() for line in f)
        return written & set(names)

    def close(self) -> None:
        """Stop and reap the workers: one never given a job is killed (it only imported and
        waited), one that drew has closed its pipe and exits."""
        workers, self._workers = self._workers, []
        for w in workers:
            if w.jobs >= 0:             # never given a job: no need to wait for its imports
                try:
                    os.kill(w.pid, 9)
                except ProcessLookupError:
                    pass
            for fd in (w.jobs, w.done):
                if fd >= 0:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
        for w in workers:
            try:
                os.waitpid(w.pid, 0)
            except ChildProcessError:
                pass


def _serve(jobs: int, done: int) -> int:
    """A worker's life: import the figures' code, wait for a job, draw, report; exit status."""
    from . import plots

    plots.warm_up()
    with os.fdopen(jobs, "rb") as f:
        data = f.read()
    if not data:                        # the parent closed the pipe: nothing to draw
        return 0
    result, folder, names = pickle.loads(data)
    with os.fdopen(done, "wb", buffering=0) as out:
        for name in names:
            plots.save_figure(result, Path(folder), name)
            out.write(name.encode() + b"\n")
    return 0
