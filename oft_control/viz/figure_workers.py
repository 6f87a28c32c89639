"""Drawing a run's figures in forked worker processes, started before the run.

Importing matplotlib (≈ 0.4 s CPU) and drawing the four figures (≈ 1.5 s CPU for the two-link
arm, almost all matplotlib's layout and text) is most of what ``oft run`` costs. `FigureWorkers`
forks one worker when the command starts: it imports `viz.plots` (and loads its fonts and
mathtext parser) while the parent builds and simulates the run; handed the result, it forks
the other workers from itself and they draw their shares side by side. The PNG files are
byte-for-byte those of `viz.plots.save_figures` (the same code draws them).

Only where ``os.fork`` is safe and useful: Linux, two or more usable cores, fewer other tasks
running than cores at the start, no other Python thread running (``OFT_FIGURE_WORKERS=N`` sets the
number of workers, 0 none). A figure a worker did not report as written (it failed, or was killed) is
drawn again in the parent, so an error surfaces there as it would without workers.

Nothing heavy is imported at module level: `oft run` forks before numpy is loaded (`oft plot`
forks after reading the result, which works too, only without the head start).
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
SMALL_MULTIPLES_MAX = 12
"""Up to this many parameters, `viz.plots.plot_parameters` draws one panel per parameter
(here, where the figures' costs are weighed without importing matplotlib)."""
MAX_WORKERS = 4
"""One worker per figure at most."""
WORKERS_ENV = "OFT_FIGURE_WORKERS"
"""Environment variable that sets the number of workers (`default_workers`)."""


def usable_cores() -> int:
    """The processors this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def busy_cores() -> float:
    """Other tasks running or runnable on the machine right now (the 4th field of
    ``/proc/loadavg`` less this process); where it cannot be read, the 1-minute load
    average."""
    try:
        with open("/proc/loadavg") as f:
            return max(int(f.read().split()[3].split("/")[0]) - 1, 0)
    except (OSError, IndexError, ValueError):
        try:
            return os.getloadavg()[0]
        except OSError:
            return 0.0


def default_workers() -> int:
    """How many workers `FigureWorkers` forks here: one per usable core up to `MAX_WORKERS`;
    0 (draw in the parent) on one core, off Linux, with other threads running, or when no
    core is free (`busy_cores` ≥ cores: the workers would only add CPU, ≈ 0.2–0.3 s for the
    result's pickling and copy-on-write). ``OFT_FIGURE_WORKERS=N`` in the environment sets
    the number on Linux (0: always draw in the parent)."""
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
    if not sys.platform.startswith("linux") or threading.active_count() > 1:
        return 0                   # fork is unsafe with other threads: whatever was asked
    if forced:
        return count
    cores = usable_cores()
    if cores < 2:
        return 0
    return min(cores, MAX_WORKERS) if busy_cores() < cores else 0


def figure_weights(n: int, p: int) -> dict[str, float]:
    """CPU seconds each figure takes for `n` joints and `p` parameters (a fit of
    ``scripts/bench_figures.py`` on the two-link arm and the UR5): the joint grids grow with
    n, the parameter figure with p up to `SMALL_MULTIPLES_MAX`."""
    small_multiples = 0 < p <= SMALL_MULTIPLES_MAX
    return {"tracking.png": 0.15 + 0.11 * n, "tracking_error.png": 0.6,
            "parameters.png": 0.15 * p if small_multiples else (0.75 if p else 0.1),
            "torques.png": 0.15 * n}


def share_out(names: list[str], workers: int, weights: dict[str, float]) -> list[list[str]]:
    """`names` split into `workers` groups of about equal `weights` (largest first, each to
    the lightest group); every group keeps the figures' order."""
    groups: list[list[str]] = [[] for _ in range(max(workers, 1))]
    load = [0.0] * len(groups)
    for name in sorted(names, key=lambda n: -weights.get(n, 1.0)):
        k = load.index(min(load))
        groups[k].append(name)
        load[k] += weights.get(name, 1.0)
    return [sorted(g, key=names.index) for g in groups if g]


class FigureWorkers:
    """Forked processes that draw a run's figures (a context manager; see the module).

    ``with FigureWorkers() as workers: … workers.save(result, folder)`` writes the figures of
    `FIGURE_NAMES` into `folder`; leaving the block stops a worker never used.

    One process (the leader) is forked at once; it imports the figures' code and waits. Given
    the result it forks the other workers from itself (they share its imports, fonts and the
    result, copy-on-write), draws its own share, collects theirs and reports every figure
    written, so the imports are paid once and the result is sent once."""

    def __init__(self, workers: int | None = None) -> None:
        self.count = max(default_workers() if workers is None else workers, 0)
        """Processes that draw (0: `save` draws in this process; 1: the leader draws all
        four, its import of matplotlib still done during the run)."""
        self._pid, self._jobs, self._done = 0, -1, -1
        if self.count and not hasattr(os, "fork"):
            self.count = 0
        if self.count:
            try:
                self._fork_leader()
            except OSError as exc:      # no more processes: draw in the parent
                log.info("figure workers not started: %s", exc)
                self.count = 0

    def _fork_leader(self) -> None:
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
                status = _lead(jobs_r, done_w)
            except BaseException:   # noqa: B036 (a child must reach os._exit, whatever happens)
                status = 1
            finally:
                os._exit(status)
        os.close(jobs_r)
        os.close(done_w)
        self._pid, self._jobs, self._done = pid, jobs_w, done_r

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def save(self, result, folder: Path) -> list[Path]:
        """Write the figures of `result` into `folder` (as `viz.plots.save_figures`): in the
        workers, then in this process whatever they did not write. Returns the paths in
        `FIGURE_NAMES` order."""
        folder = Path(folder)
        names = list(FIGURE_NAMES)
        written: set[str] = set()
        try:
            if self._pid:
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
        """Hand the leader the result and the shares, then collect the names written."""
        n, p = result.q.shape[1], result.theta_hat.shape[1]
        groups = share_out(names, self.count, figure_weights(n, p))
        try:
            data = pickle.dumps((result, str(folder), groups), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:                # noqa: BLE001 (then the parent draws them)
            log.info("figure workers unused: the result does not pickle (%s)", exc)
            return set()
        jobs, self._jobs = self._jobs, -1
        try:
            with os.fdopen(jobs, "wb") as f:
                f.write(data)
        except OSError as exc:                  # the leader died: the parent draws them all
            log.info("figure worker %d gone: %s", self._pid, exc)
            return set()
        done, self._done = self._done, -1
        with os.fdopen(done, "rb") as f:
            written = {line.decode().strip() for line in f}
        return written & set(names)

    def close(self) -> None:
        """Stop and reap the leader: one never given a result is killed (it only imported
        and waited: no other worker exists yet); one that drew has closed its pipe."""
        pid, self._pid = self._pid, 0
        if not pid:
            return
        if self._jobs >= 0:
            try:
                os.kill(pid, 9)
            except ProcessLookupError:
                pass
        for fd in (self._jobs, self._done):
            if fd >= 0:
                os.close(fd)
        self._jobs = self._done = -1
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass


def _lead(jobs: int, done: int) -> int:
    """The leader's life: import the figures' code, wait for the job, fork one follower per
    further share, draw the first share, collect the followers' names and report them all."""
    from . import plots

    plots.warm_up()
    with os.fdopen(jobs, "rb") as f:
        data = f.read()
    if not data:                        # the parent closed the pipe: nothing to draw
        return 0
    result, folder, groups = pickle.loads(data)
    followers: list[tuple[int, int]] = []
    for group in groups[1:]:
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            status = 1
            try:
                os.close(r)
                for _, fr in followers:
                    os.close(fr)
                status = _draw(plots, result, folder, group, w)
            except BaseException:   # noqa: B036 (a child must reach os._exit, whatever happens)
                status = 1
            finally:
                os._exit(status)
        os.close(w)
        followers.append((pid, r))
    with os.fdopen(done, "wb", buffering=0) as out:
        try:
            _draw(plots, result, folder, groups[0], out.fileno(), close=False)
        finally:                        # what the followers wrote counts even if this failed
            for pid, r in followers:
                with os.fdopen(r, "rb") as f:
                    out.write(f.read())
                os.waitpid(pid, 0)
    return 0


def _draw(plots, result, folder: str, names: list[str], fd: int, close: bool = True) -> int:
    """Draw `names` into `folder`, writing each name to `fd` once its file is complete."""
    try:
        for name in names:
            plots.save_figure(result, Path(folder), name)
            os.write(fd, name.encode() + b"\n")
    finally:
        if close:
            os.close(fd)
    return 0
