"""The online rows: the latency of `OnlineController.step` (reading → sat(τ)) per arm and
reference mode, and the compiled law alone."""

from __future__ import annotations

import time

import numpy as np

from .single import ROBOTS

ONLINE_MODES = ("online", "online + prepare()", "precomputed")
"""Rows of `bench_online`: the reference evaluated inside `step`, evaluated by `prepare()`
after τ is sent (timed apart), and read from a table built beforehand."""


def bench_online(robots=ROBOTS, ticks: int = 100_000, pass_s: float = 10.0) -> list[dict]:
    """Latency of `OnlineController.step` (reading → sat(τ)) per arm and reference mode:
    median, p99 and max over `ticks` ticks at 1 kHz (65536-count encoder), in passes of
    `pass_s` s (reset between passes; the precomputed table covers one pass). The readings
    are q_d(t_j) + 1 mrad: no plant runs inside the timed loop. Also the compiled law alone
    (`kernels.sample._sample_step`) and `prepare()` (the reference of one tick)."""
    from ..experiments.online import OnlineController
    from ..experiments.run_spec import RunSpec
    from ..simulation import SensorModel

    sensor = SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=65536)
    per_pass = int(round(pass_s * 1000))
    rows = []
    for name in robots:
        spec = RunSpec(robot=name, duration=pass_s, sensor=sensor)
        for mode in ONLINE_MODES:
            c = OnlineController.from_spec(
                spec, reference="precomputed" if mode == "precomputed" else "online")
            readings = c.trajectory.evaluate(np.arange(per_pass) * 1e-3).q + 1e-3
            prepare = mode == "online + prepare()"
            lat, prep = _online_ticks(c, readings, ticks, prepare)
            rows.append({"robot": name, "n": c.n, "p": c.p, "mode": mode, "ticks": int(lat.size),
                         "median_us": float(np.median(lat)),
                         "p99_us": float(np.percentile(lat, 99)), "max_us": float(lat.max()),
                         "prepare_median_us": float(np.median(prep)) if prepare else None,
                         "prepare_p99_us": float(np.percentile(prep, 99)) if prepare else None,
                         "law_us": _law_cost_us(c, readings[0])})
    return rows


def _online_ticks(c, readings: np.ndarray, ticks: int, prepare: bool):
    """(step latencies, prepare() times) in µs over `ticks` ticks."""
    lat = np.empty(ticks)
    prep = np.empty(ticks if prepare else 0)
    clock, step, per_pass = time.perf_counter_ns, c.step, len(readings)
    i = 0
    while i < ticks:
        c.reset(0.0, readings[0])
        for j in range(min(per_pass, ticks - i)):
            q, t = readings[j], j * 1e-3
            a = clock()
            step(t, q)
            b = clock()
            lat[i] = b - a
            if prepare:
                c.prepare()
                prep[i] = clock() - b
            i += 1
    return lat / 1e3, prep / 1e3


def _law_cost_us(c, q: np.ndarray, calls: int = 20000) -> float:
    """Median µs of the compiled per-sample law alone (`kernels.sample._sample_step`, one call)."""
    snap = c.snapshot()
    c.reset(0.0, q)
    c.step(0.0, q)
    fn, ci, f, ob, oo = c._step, c._ci, c._f, c._ob, c._oo
    clock = time.perf_counter_ns
    times = np.empty(calls)
    for j in range(calls):
        a = clock()
        fn(ci, f, 1, j, 0, q, ob, oo)
        times[j] = clock() - a
    c.restore(snap)
    return float(np.median(times)) / 1e3


def format_online(rows: list[dict]) -> str:
    """The online rows as Markdown."""
    out = ["OnlineController.step latency, reading → sat(τ), 1 kHz (µs; `prepare()` timed "
           "apart):", "",
           "| robot | n | p | reference | ticks | median | p99 | max | prepare() median, p99 "
           "| compiled law alone |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        prep = (f"{r['prepare_median_us']:.1f}, {r['prepare_p99_us']:.1f}"
                if r["prepare_median_us"] is not None else "–")
        out.append(f"| {r['robot']} | {r['n']} | {r['p']} | {r['mode']} | {r['ticks']} | "
                   f"{r['median_us']:.1f} | {r['p99_us']:.1f} | {r['max_us']:.0f} | {prep} | "
                   f"{r['law_us']:.1f} |")
    return "\n".join(out)
