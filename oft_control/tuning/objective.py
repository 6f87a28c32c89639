"""How an `oft tune` candidate is scored, and how candidates are simulated in batches.

Score (seconds-like, smaller is better) of a candidate from the metrics of its Monte Carlo
members, judged by the worst member, in tiers (D the duration, s; P = D + 100):

* every member settled (below 1e-3 rad from some time on, and for at least the final 2 s,
  docs/theory.md §9): the worst settling time, s (< D − 2); plus, when the worst final error
  e_f (max over the last 2 s) is above (1 − m)·1e-3 rad with m the error margin,
  (D/4) · (e_f / 1e-3 rad − (1 − m)) / m — up to D/4 s for a candidate that only just
  settles (e_f ≈ 1e-3 rad), which a fresh Monte Carlo draw will likely not (a soft
  preference: a candidate settling 1 s later with its final error well inside scores better).
  e_f here is the larger of the final error and the worst error after 5 s (when D > 5 s): on a
  plant with Coulomb friction the error spikes at every velocity reversal, all through the
  run, and a spike that stays just below 1e-3 rad on the tuning members crosses it on a
  fresh draw with more friction; the term stays ≤ D/4 (a member that settles after 5 s
  gets D/4). An excursion above 1e-3 rad later in the run shows in the settling time itself,
  so tune on the duration the preset will be judged on;
* some member not settled: D + min(e_f / 1e-3 rad, 100) with e_f the worst final error (RMS
  norm over the last 2 s) — always above any settled score, at most P;
* the largest commanded torque of some member in the headroom band (1 − h) τ_max < |τ| ≤ τ_max
  (not clipped, but a fresh Monte Carlo draw may clip: a tuned optimum sits at the edge):
  + P (1 + excess / h), with excess the largest |τ|/τ_max − (1 − h);
* some member clipped (saturated_fraction > 0): + 3 P (1 + worst clipped fraction);
* some member diverged or failed (status not ``ok``, or a NaN error): 100 P.
* refused before simulating (`StabilityCheck`, sampled runs only): a candidate whose
  linearised sampled loop is unstable — g* < 1 (the feedback) or g*_Γ < 1 (with the whole
  adaptive law), docs/theory.md §8 — is not simulated; it scores 100 P as a divergence does,
  its `Score.pruned` says why ("stability bound g* = 0.7 < 1").

Batches: members differ in the plant (drawn inertias, friction, armature), so one
`simulate_batch` runs all candidates of a batch on one member's plant (the trajectory terms
Y_d, Ẏ_d are shared by the batch); a batch of B candidates on M members is M batches of B runs. With workers > 1,
those M batches go to a process pool (spawned once per study, workers end with the parent);
with a Dask scheduler address they go to its workers (`experiments.dask_client`: the probe and
deadlines of ``oft experiment --scheduler``; the setup and members are scattered once), and the
per-member metrics come back in member order, so the study is the one local workers make. On a
stepping engine (MuJoCo) a member runs its candidates one by one (`simulate_on`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from ..errors import ConfigError
from ..model.engines import engine_named
from ..results.metrics import (
    FINAL_ERROR,
    MAX_ERROR_AFTER,
    PEAK_TORQUE_CMD,
    SATURATED_FRACTION,
    SETTLING_TIME,
    TORQUE_LIMIT,
)

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor

    from distributed import Client

    from ..controllers.stability import ArmPostures

SETTLE_THRESHOLD_RAD = 1e-3
"""The error bound of the settling time (docs/theory.md §9), rad."""
TORQUE_HEADROOM = 0.1
"""Default h: commanded torques above (1 − h) τ_max are penalised (see the module docstring)."""
ERROR_MARGIN = 0.3
"""Default m: worst final errors above (1 − m)·1e-3 rad are penalised (module docstring)."""


@dataclass(frozen=True)
class Score:
    """A candidate's worst-case figures over its Monte Carlo members.

    Attributes:
        value: the objective (see the module docstring).
        worst_settling_s: the worst settling time, s (None: some member never settled).
        worst_final_error_rad: the worst final error, rad.
        worst_max_error_after_5s_rad: the worst max error after 5 s, rad (None: D ≤ 5 s).
        peak_torque_Nm: the largest commanded torque per joint over the members, N·m.
        peak_torque_ratio: the largest commanded torque over the limit, |τ|/τ_max.
        worst_saturated_fraction: the largest fraction of time clipped.
        failed: members whose status was not ``ok``.
        stability_factor: the smaller of g* and g*_Γ of the sampled loop (None: not checked,
            e.g. continuous time).
        pruned: why the candidate was refused without a simulation (None: it was simulated).
    """

    value: float
    worst_settling_s: float | None
    worst_final_error_rad: float
    worst_max_error_after_5s_rad: float | None
    peak_torque_Nm: list[float]
    peak_torque_ratio: float
    worst_saturated_fraction: float
    failed: int
    stability_factor: float | None = None
    pruned: str | None = None

    def to_dict(self) -> dict:
        """JSON-ready figures."""
        return dict(self.__dict__)


def score(metrics: list[dict], duration: float, headroom: float = TORQUE_HEADROOM,
          error_margin: float = ERROR_MARGIN) -> Score:
    """The score of one candidate from its members' metrics (`BatchResult.metrics` entries);
    `headroom` h in [0, 1) of the torque band that is penalised, `error_margin` m in [0, 1)
    of the error band below 1e-3 rad that the worst final error should stay out of."""
    if not metrics:
        raise ConfigError("a candidate needs at least one Monte Carlo member")
    if not 0 <= headroom < 1:
        raise ConfigError(f"torque headroom {headroom!r}: expected a fraction in [0, 1)")
    if not 0 <= error_margin < 1:
        raise ConfigError(f"error margin {error_margin!r}: expected a fraction in [0, 1) "
                          f"(0.3: final errors above 0.7e-3 rad are penalised)")
    failed = sum(1 for m in metrics if m["status"] != "ok"
                 or not math.isfinite(m[FINAL_ERROR.key]))
    settle = [m[SETTLING_TIME.key] for m in metrics]
    finals = [m[FINAL_ERROR.key] for m in metrics]
    worst_final = max((f if math.isfinite(f) else math.inf) for f in finals)
    after5 = [m[MAX_ERROR_AFTER.key] for m in metrics]
    worst_after5 = None if any(a is None for a in after5) else max(after5)
    clipped = max(m[SATURATED_FRACTION.key] for m in metrics)
    peak = [max(m[PEAK_TORQUE_CMD.key][j] for m in metrics)
            for j in range(len(metrics[0][PEAK_TORQUE_CMD.key]))]
    ratio = max(p / lim for m in metrics
                for p, lim in zip(m[PEAK_TORQUE_CMD.key], m[TORQUE_LIMIT.key]))
    worst_settle = None if any(s is None for s in settle) else max(settle)
    top = duration + 100.0
    if failed:
        value = 100.0 * top
    else:
        value = (worst_settle if worst_settle is not None
                 else duration + min(worst_final / SETTLE_THRESHOLD_RAD, 100.0))
        late = worst_final if worst_after5 is None else max(worst_final, worst_after5)
        close = min(late / SETTLE_THRESHOLD_RAD - (1.0 - error_margin), error_margin)
        if worst_settle is not None and error_margin > 0 and close > 0:
            value += 0.25 * duration * close / error_margin
        excess = ratio - (1.0 - headroom)
        if clipped > 0:
            value += 3.0 * top * (1.0 + clipped)
        elif headroom > 0 and excess > 0:
            value += top * (1.0 + excess / headroom)
    return Score(float(value), worst_settle, float(worst_final), worst_after5,
                 [float(p) for p in peak], float(ratio), float(clipped), failed)


def refused_score(reason: str, factor: float, duration: float) -> Score:
    """The score of a candidate refused before simulating (see the module docstring)."""
    return Score(100.0 * (duration + 100.0), None, math.inf, None, [], 0.0, 0.0, 0,
                 stability_factor=float(factor), pruned=reason)


class StabilityCheck:
    """The sampled loop's bounds of a candidate's gains on a built run, before simulating
    (docs/theory.md §8, `experiments.sampled_bounds`): g* of the feedback and g*_Γ of the
    loop with the whole adaptive law (`controllers.stability.adaptation_bound`, the model's
    regressor along the run's postures, computed once; the friction columns are not
    covered). Empty in continuous time."""

    def __init__(self, built) -> None:
        self.built = built
        self._postures: ArmPostures | None = None

    def factors(self, gains) -> dict[str, float]:
        """{"g*": …, "g*_Γ": …} of OFT `gains` ({} in continuous time; only g* when the
        feedback alone is unstable)."""
        if self.built.postures is None:
            return {}
        from ..controllers.stability import adaptation_bound
        from ..experiments.sampled_bounds import (
            adaptation_gains_of_model,
            model_adaptation_postures,
            sampled_loop,
            sampled_stability_factor,
        )

        built = self.built
        postures = self._postures
        if postures is None:
            postures = self._postures = model_adaptation_postures(built)
        if postures is None:
            return {}
        loop = sampled_loop(built)
        if loop is None:               # postures are made for sampled runs only
            return {}
        feedback = sampled_stability_factor(built, gains)
        if feedback < 1.0:             # the feedback alone is unstable: g*_Γ would be 0
            return {"g*": feedback}
        model = adaptation_gains_of_model(built, gains)
        return {"g*": feedback, "g*_Γ": adaptation_bound(model, postures, loop).factor}

    def refusal(self, factors: dict[str, float]) -> str | None:
        """Why gains with these `factors` are refused (None: they are not)."""
        bad = [f"{k} = {v:.2g} < 1" for k, v in factors.items() if v < 1.0]
        if not bad:
            return None
        rate = self.built.spec.sensor.sample_rate_hz
        return (f"stability bound {' and '.join(bad)}: the linearised loop sampled at "
                f"{rate:g} Hz is unstable (docs/theory.md §8); not simulated")


_WORKER_STATE: dict = {}


def _init_worker(parent: int, setup, members) -> None:
    from ..experiments.workers import bind_to_parent
    bind_to_parent(parent)
    _WORKER_STATE.update(setup=setup, members=members)


def _member_batch(m: int, gains: list, setup=None, members=None) -> list[dict]:
    """Metrics of every candidate (`gains`: one `OFTGains` each) on member m's plant."""
    from ..controllers import build_controller
    from ..simulation import simulate_batch

    setup = setup if setup is not None else _WORKER_STATE["setup"]
    member = (members if members is not None else _WORKER_STATE["members"])[m]
    controllers = [build_controller("adaptive_oft", replace(setup, oft_gains=g)) for g in gains]
    if engine_named(member.engine).kind == "stepping":      # MuJoCo: one run per candidate
        from ..simulation.engine_run import simulate_on
        metrics = [simulate_on(member.plant, c, member.options,
                               engine=member.engine).metrics()
                   for c in controllers]
    else:
        metrics = simulate_batch(member.plant, controllers, member.options,
                                 keep_log=False).metrics
    return [{k: v for k, v in d.items() if k not in ("theta_true", "theta_hat_final")}
            for d in metrics]


class Evaluator:
    """Simulates candidates on the Monte Carlo members: one batch per member (its plant).

    Use as a context manager when `workers` > 1 (the pool is closed on exit).
    """

    def __init__(self, setup, members: list, duration: float, workers: int = 1,
                 headroom: float = TORQUE_HEADROOM, error_margin: float = ERROR_MARGIN,
                 scheduler: str | None = None, stability: StabilityCheck | None = None
                 ) -> None:
        if isinstance(workers, bool) or int(workers) != workers or workers < 1:
            raise ConfigError(f"workers = {workers!r}: expected a whole number ≥ 1")
        self.setup, self.members, self.duration = setup, members, duration
        self.headroom, self.error_margin = headroom, error_margin
        self.workers = min(int(workers), len(members))
        self.scheduler = scheduler
        self.stability = stability
        self._pool: ProcessPoolExecutor | None = None
        self._client: Client | None = None
        self._remote: list | None = None            # the client's futures of [setup, members]

    def __enter__(self) -> "Evaluator":
        if self.scheduler is not None:
            from ..experiments.dask_client import connect
            self._client = connect(self.scheduler)   # deadlines: connection, handshake, worker
            # setup and members go to the workers once; each batch sends only the gains
            self._remote = self._client.scatter([self.setup, self.members], broadcast=True)
        elif self.workers > 1:
            import concurrent.futures as cf
            import multiprocessing

            os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
            self._pool = cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker, initargs=(os.getpid(), self.setup, self.members))
        return self

    def __exit__(self, *exc) -> None:
        if self._client is not None:
            self._client.close()
            self._client = self._remote = None
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def member_metrics(self, gains: list) -> list[list[dict]]:
        """``metrics[c][m]``: candidate c (an `OFTGains`) on member m."""
        ms = range(len(self.members))
        if self._client is not None:
            from ..experiments.dask_client import completed

            assert self._remote is not None          # scattered with the client (__enter__)
            setup, members = self._remote
            futures = [self._client.submit(_member_batch, m, gains, setup, members, pure=False)
                       for m in ms]
            for _ in completed(self._client, futures):    # stops when no worker is left
                pass
            per_member = [f.result() for f in futures]     # member order: the same study
        elif self._pool is None:
            per_member = [_member_batch(m, gains, self.setup, self.members) for m in ms]
        else:
            per_member = list(self._pool.map(_member_batch, ms, [gains] * len(self.members)))
        return [[per_member[m][c] for m in ms] for c in range(len(gains))]

    def scores(self, gains: list) -> list[Score]:
        """One `Score` per candidate; with a `StabilityCheck`, the candidates beyond the
        sampled loop's bound are refused (`refused_score`) and only the others simulated."""
        checks = [self.stability.factors(g) if self.stability is not None else {}
                  for g in gains]
        reasons = [self.stability.refusal(c) if self.stability is not None else None
                   for c in checks]
        kept = [g for g, r in zip(gains, reasons) if r is None]
        simulated = iter(self.member_metrics(kept) if kept else [])
        out = []
        for c, r in zip(checks, reasons):
            factor = min(c.values()) if c else None
            if r is not None and factor is not None:      # a refusal names a factor
                out.append(refused_score(r, factor, self.duration))
                continue
            s = score(next(simulated), self.duration, self.headroom, self.error_margin)
            out.append(replace(s, stability_factor=factor))
        return out
