#!/usr/bin/env python3
"""CPU of each run figure and of each figure worker's share, for a saved result:

    oft run --robot ur5 --no-plots --out results/ur5_fig
    python scripts/bench_figures.py results/ur5_fig [--workers 2]

Prints the CPU seconds of every figure drawn in this process (`viz.plots.save_figures`), then
of every figure drawn by `--workers` figure workers (`viz.figure_workers.FigureWorkers`, the
way `oft run` draws them) and the sum of each worker's share: the largest share is what the
figures stage costs on an idle machine with that many cores, the in-process sum what it costs
on one core. Checks that both ways write the same bytes.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("result", type=Path, help="a results folder written by oft run")
    parser.add_argument("--workers", type=int, default=2, help="figure workers (default 2)")
    args = parser.parse_args()

    from oft_control.results.storage import load_result
    from oft_control.viz import figure_workers, plots

    real = plots.save_figure
    cpu: dict[tuple[int, str], float] = {}
    reports: list[str] = []
    read_fd, write_fd = os.pipe()

    def timed(result, folder, name):
        start = time.process_time()
        out = real(result, folder, name)
        os.write(write_fd, f"{os.getpid()} {name} {time.process_time() - start:.3f}\n".encode())
        return out

    plots.save_figure = timed            # the workers, forked below, inherit it
    result = load_result(args.result)
    with tempfile.TemporaryDirectory() as here, tempfile.TemporaryDirectory() as there:
        plots.save_figures(result, Path(here))
        with figure_workers.FigureWorkers(args.workers) as workers:
            workers.save(result, Path(there))
        os.close(write_fd)
        with os.fdopen(read_fd) as f:
            reports = f.read().split()
        same = all((Path(here) / n).read_bytes() == (Path(there) / n).read_bytes()
                   for n in figure_workers.FIGURE_NAMES)
    me = os.getpid()
    for i in range(0, len(reports), 3):
        cpu[(int(reports[i]), reports[i + 1])] = float(reports[i + 2])
    print(f"{args.result}: in this process")
    for name in figure_workers.FIGURE_NAMES:
        print(f"  {name:20s} {cpu[(me, name)]:.3f} s CPU")
    print(f"  sum                  {sum(v for (p, _), v in cpu.items() if p == me):.3f} s CPU")
    shares: dict[int, list[str]] = defaultdict(list)
    for (pid, name), _ in cpu.items():
        if pid != me:
            shares[pid].append(name)
    print(f"{args.workers} workers ({len(shares)} drew; bytes equal to the above: {same})")
    for k, (pid, names) in enumerate(sorted(shares.items())):
        total = sum(cpu[(pid, n)] for n in names)
        print(f"  worker {k + 1}: {', '.join(names)}: {total:.3f} s CPU")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
