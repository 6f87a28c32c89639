"""The whole command a user waits for: ``oft run --no-plots`` timed in a fresh process, with
the stages it prints."""

from __future__ import annotations

import time

from ..errors import ConfigError
from .single import _median

COMMAND_STAGES = ("build", "simulation", "saving")
"""The stages ``oft run`` prints in its "wall time" line (s), in order."""


def bench_command(robot: str, duration: float, reps: int, plant: str | None = None) -> dict:
    """The whole command a user waits for: ``oft run --robot ROBOT --no-plots`` (``--plant
    PLANT --sample-rate 1000`` if given: the plant rows' 1 kHz) in a fresh process, `reps` times; medians of the process's wall time
    and CPU time (user + sys, s) and of the stages it prints, with ``startup_s`` = process
    wall − the printed wall (interpreter start, imports, exit)."""
    import re
    import resource
    import subprocess
    import sys
    import tempfile

    line = re.compile(r"wall time\s+([\d.]+) s for .*\(build ([\d.]+), simulation ([\d.]+), "
                      r"saving ([\d.]+) s\)")
    walls, cpus, rows = [], [], []
    with tempfile.TemporaryDirectory(prefix="oft-bench-") as tmp:
        for k in range(reps):
            argv = [sys.executable, "-m", "oft_control.cli", "run", "--robot", robot,
                    "--duration", f"{duration:g}", "--no-plots", "--out", f"{tmp}/run{k}"]
            argv += ["--plant", plant, "--sample-rate", "1000"] if plant else []
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run(argv, capture_output=True, text=True, cwd=tmp)
            walls.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            found = line.search(proc.stdout)
            if proc.returncode not in (0, 1) or found is None:
                raise ConfigError(f"oft bench: {' '.join(argv[2:])} failed (exit "
                                  f"{proc.returncode}): {proc.stderr.strip()[-300:]}")
            rows.append([float(x) for x in found.groups()])
    printed = [_median([r[0] for r in rows])] + [_median([r[i] for r in rows]) for i in (1, 2, 3)]
    wall = _median(walls)
    return {"command": f"oft run --robot {robot} --no-plots" + (
                f" --plant {plant} --sample-rate 1000" if plant else ""),
            "command_wall_s": wall, "command_cpu_s": _median(cpus), "command_rtf": duration / wall,
            "startup_s": _median([w - r[0] for w, r in zip(walls, rows)]),
            **{f"{name}_s": v for name, v in zip(COMMAND_STAGES, printed[1:])}}


def _command_cells(c: dict | None) -> str:
    """The two whole-command cells of a bench row ("–" when not measured)."""
    if not c:
        return "– | –"
    return (f"{c['command_wall_s']:.2f}, {c['command_cpu_s']:.2f}, {c['command_rtf']:.3g}× | "
            f"{c['startup_s']:.2f}, {c['build_s']:.2f}, {c['simulation_s']:.2f}, "
            f"{c['saving_s']:.2f}")
