"""The whole benchmark (`run_bench`) and its Markdown table."""

from __future__ import annotations

import os

from ..results.metrics import FINAL_ERROR
from .command import _command_cells, bench_command
from .ivp import bench_solve_ivp
from .online import bench_online, format_online
from .plants import bench_plants, format_plants
from .single import ROBOTS, bench_batch, bench_single, make_setup


def format_report(rows: list[dict], batch: dict | None, ivp: dict | None, load: str,
                  kernels: str = "") -> str:
    """The benchmark table as Markdown (`kernels`: where the compiled loop's machine code came
    from, `simulation.kernels.entry_points().source`: ahead of time or numba's JIT)."""
    out = [f"machine: {os.cpu_count()} CPUs, load average at start {load}"
           + (f"; compiled kernels: {kernels}" if kernels else ""), ""]
    dur = rows[0]["duration_s"] if rows else 20.0
    out.append(f"| robot | n | p | backend | wall {dur:g} s run (s) | real-time factor | loop only (s) "
               "| µs / eval | ABA µs/call (share) | kernel µs/eval | Y_d, Ẏ_d precompute (s) "
               "| numpy backend: wall (s), evaluate() µs | final error (rad) "
               "| whole `oft run --no-plots`: wall (s), CPU (s), real-time factor "
               "| its stages: start-up + imports, build, simulation, saving (s) |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        out.append(
            f"| {r['robot']} | {r['n']} | {r['p']} | {r['backend']} | {r['wall_s']:.3f} | "
            f"{r['rtf']:.0f}× | {r['loop_s']:.3f} ({r['rtf_loop']:.0f}×) | {r['us_per_eval']:.2f} | "
            f"{r['aba_us']:.2f} ({100 * r['aba_share']:.0f} %) | {r['kernel_us']:.2f} | "
            f"{r['reference_s']:.3f} | {r['numpy_backend_wall_s']:.2f}, "
            f"{r['numpy_evaluate_us']:.1f} | {r[FINAL_ERROR.key]:.2e} | "
            f"{_command_cells(r.get('whole_command'))} |")
    if batch:
        out += ["", f"batched: {batch['size']} {batch['robot']} runs × {batch['duration_s']:g} s "
                    f"({batch['backend']}, {batch['workers']} process(es) × {batch['threads']} ABA "
                    f"thread(s)): {batch['wall_s']:.1f} s wall "
                    f"(CPU: main {batch['cpu_s']:.1f} s + workers {batch['worker_cpu_s']:.1f} s), {batch['runs_per_s']:.1f} runs/s, "
                    f"{batch['simulated_s_per_wall_s']:.0f} simulated s per wall s; "
                    f"1000 × 20 s projected {batch['projected_1000x20s_s']:.0f} s (linear; worker start-up "
                    f"≈ 1–2 s makes small batches over-estimate it); "
                    f"{batch['ok']} ok, median final error {batch['median_final_error_rad']:.2e} rad"]
    if ivp:
        out += ["", f"solve_ivp reference (RK45, rtol {ivp['rtol']:g}, atol {ivp['atol']:g}, "
                    f"closed-form two-link model, {ivp['duration_s']:g} s): {ivp['ivp_wall_s']:.2f} s "
                    f"({ivp['ivp_rhs_evaluations']} RHS calls, {ivp['ivp_us_per_rhs']:.0f} µs each) vs "
                    f"ours {ivp['ours_wall_s']:.3f} s → **{ivp['ratio']:.0f}× faster**; "
                    f"max |q_ivp − q_ours| = {ivp['max_q_difference_rad']:.1e} rad; error against RK4 "
                    f"at dt/4: ours {ivp['ours_error_rad']:.1e} rad, solve_ivp {ivp['ivp_error_rad']:.1e} rad"]
    return "\n".join(out)


def run_bench(robots=ROBOTS, duration: float = 20.0, dt: float = 1e-3, reps: int = 3,
              batch_size: int = 1000, batch_duration: float = 20.0, threads: int | None = None,
              ivp: bool = True, numpy_duration: float = 2.0, log=print,
              workers: int | None = None, ivp_duration: float | None = None,
              plants: bool = True, batch_robot: str = "two_link",
              online_ticks: int = 100_000, command: bool = True) -> dict:
    """Run the benchmark; returns every figure (and prints progress through `log`); with
    `command`, also the whole ``oft run`` commands (`bench_command`)."""
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    rows = []
    for name in robots:
        log(f"[bench] {name}: building …")
        setup = make_setup(name, duration)
        log(f"[bench] {name}: {reps} × {duration:g} s …")
        rows.append(bench_single(setup, duration, dt, reps, min(numpy_duration, duration)))
        if command:
            log(f"[bench] {name}: {reps} × the whole `oft run --robot {name} --no-plots` …")
            rows[-1]["whole_command"] = bench_command(name, duration, reps)
    batch = None
    if batch_size:
        log(f"[bench] batch of {batch_size} {batch_robot} runs × {batch_duration:g} s …")
        workers = workers or os.cpu_count() or 1
        batch = bench_batch(batch_size, batch_duration, threads or 1, dt, workers, batch_robot)
    ivp_row = None
    if ivp:
        log("[bench] solve_ivp reference …")
        ivp_row = bench_solve_ivp(ivp_duration or duration, dt)
    plant_rows = None
    if plants:
        log("[bench] plants: friction on the Pinocchio plant, the MuJoCo plant …")
        plant_rows = bench_plants(robots, duration, reps, command)
    online_rows = None
    if online_ticks:
        log(f"[bench] OnlineController.step latency, {online_ticks} ticks per row …")
        online_rows = bench_online(robots, online_ticks)
    from ..simulation.kernels import entry_points
    kernels = entry_points().source
    report = format_report(rows, batch, ivp_row, load, kernels)
    if plant_rows:
        report += "\n\nplants (compiled loop; friction: viscous 0.1 N·m·s/rad + Coulomb 0.5 N·m " \
                  "per joint, ε = 0.01 rad/s):\n\n" + format_plants(plant_rows)
    if online_rows:
        report += "\n\n" + format_online(online_rows)
    return {"rows": rows, "batch": batch, "solve_ivp": ivp_row, "plants": plant_rows,
            "online": online_rows, "load_average": load, "kernels": kernels, "report": report}
