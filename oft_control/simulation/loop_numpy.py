"""The reference integration loop (numpy): classical RK4 over plant, controller and actuator
state, written as small named steps. The compiled loop (`kernels`) implements the same steps.

One step k (t_k = k·h) of the loop:

1. `control`: in continuous time the controller is evaluated on the exact state; in sampled-data
   mode, at a sample instant the sensor is read (`measure`) and τ is computed and held, between
   instants only ż is evaluated on the held reading (and, with ``hold_reference``, the held
   reference of the instant);
2. `observe`: the metric accumulators and the log see the step's state and torques;
3. `rk4_step`: stages 2–4 (`stage`) and the RK4 combination;
4. `accept`: the divergence check (a single run stops; a diverged batch member is frozen).

Shapes: one member uses (n,) arrays, a batch (B, n) arrays. The applied torque is sat(τ_cmd),
or with an actuator lag the lag state τ_a (docs/theory.md §7).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .options import on_step_every
from .plan import Plan, RawRun
from .sensor import MeasurementNoise, quantize


@dataclass
class State:
    """Plant position q (rad), velocity v (rad/s), controller state z, actuator state w (N·m,
    None without lag); (n,) arrays for one member, (B, n) for a batch."""

    q: np.ndarray
    v: np.ndarray
    z: np.ndarray
    w: np.ndarray | None = None


class NumpyLoop:
    """The loop of one run or batch; `run()` fills `raw`.

    Args:
        plan: grid, reference, sizes (`plan.Plan`).
        ctrl: ``ctrl(i, q_meas, v_meas, z) -> (τ_cmd, ż)`` at grid index i (v_meas is only
            passed on to oracle controllers).
        accel: ``accel(q, v, τ_applied) -> a`` (the plant's ABA, friction included).
        lag: ``lag(τ_sat, w) -> ẇ`` of an actuator lag, or None.
        noise: measurement noise (sampled-data mode), or None.
        post_sample: ``post(i, q_meas, z) -> z`` at sample instants after τ, or None.
        keep_log, streaming: keep the log rows; accumulate the metrics.
    """

    def __init__(self, plan: Plan, ctrl, accel, raw: RawRun, lag=None,
                 noise: MeasurementNoise | None = None, post_sample=None,
                 keep_log: bool = True, streaming: bool = False, on_step=None) -> None:
        self.plan, self.ctrl, self.accel, self.lag, self.raw = plan, ctrl, accel, lag, raw
        self.on_step = on_step                # on_step(t, q) every `on_step_every` steps
        self.on_step_every = on_step_every(plan.h)
        self.noise, self.post_sample = noise, post_sample
        self.keep_log, self.streaming = keep_log, streaming
        if streaming:                         # compiled (numba): imported only when needed
            from ..results.accumulators import accumulate
            self.accumulate = accumulate
        self.limit, self.h, self.m = plan.limit, plan.h, plan.per_sample
        self.hold = bool(self.m) and plan.hold_reference
        self.k_final, self.k_after = plan.final_window_start, plan.after5_start
        self.frozen: dict[int, np.ndarray] = {}
        self.held: tuple = ()                 # (q_meas, v_meas, τ_cmd, sat(τ_cmd)) of the sample

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """sat(τ) = clip(τ, −τ_max, τ_max), N·m."""
        return np.minimum(np.maximum(tau, -self.limit), self.limit)

    # --- 1. measurement and control at the step start -----------------------------------
    def start(self, s: State) -> None:
        """Prepare the delay line and the live-member mask for the initial state."""
        self.single = s.q.ndim == 1
        self.alive = np.ones(1 if self.single else s.q.shape[0], bool)
        self.hist_q = np.empty((self.plan.delay + 1,) + s.q.shape)
        self.hist_v = np.empty_like(self.hist_q)

    def measure(self, j: int, s: State) -> tuple[np.ndarray, np.ndarray]:
        """Reading of sample j: Q(q) + n_j, delayed by whole samples; the held true v too."""
        d = self.plan.delay
        y = quantize(s.q, self.plan.qstep)
        if self.noise is not None and self.plan.noise_std > 0:
            sample = self.noise.sample(j)
            y = y + (sample[0] if self.single else sample)
        self.hist_q[j % (d + 1)], self.hist_v[j % (d + 1)] = y, s.v
        use = (j - d) % (d + 1) if j >= d else 0
        return self.hist_q[use].copy(), self.hist_v[use].copy()

    def control(self, k: int, s: State) -> tuple[np.ndarray, np.ndarray, np.ndarray, State]:
        """(τ_cmd, sat(τ_cmd), ż of stage 1, state) at step k; a post-sample hook may change z."""
        i = 2 * k
        if not self.m:
            tc, zd = self.ctrl(i, s.q, s.v, s.z)
            self.held = (s.q, s.v, tc, self.saturate(tc))
            return tc, self.held[3], zd, s
        if k % self.m == 0:
            qm, vm = self.measure(k // self.m, s)
            tc, zd = self.ctrl(i, qm, vm, s.z)
            self.held = (qm, vm, tc, self.saturate(tc))
            if self.post_sample is not None:
                z = self.post_sample(i, qm, s.z)
                if z is not s.z:
                    s = State(s.q, s.v, np.asarray(z, float), s.w)
                    zd = self.ctrl(i, qm, vm, s.z)[1]
            return tc, self.held[3], zd, s
        qm, vm, tc, sat = self.held
        return tc, sat, self.ctrl(self.grid_index(k, 0), qm, vm, s.z)[1], s

    def grid_index(self, k: int, stage: int) -> int:
        """Grid index of the controller's reference at stage 0…3 of step k."""
        if self.hold:
            return 2 * (k - k % self.m)
        return 2 * k + (0, 1, 1, 2)[stage]

    # --- 2. metrics and log -------------------------------------------------------------
    def applied(self, s: State, sat: np.ndarray) -> np.ndarray:
        """The applied torque τ_a, N·m: the lag state, or sat(τ_cmd)."""
        return sat if s.w is None else s.w

    def observe(self, k: int, s: State, tc: np.ndarray, tau_a: np.ndarray) -> None:
        """Accumulate the metrics (batches) and log every `log_every`-th and the last step."""
        qm = self.held[0] if self.m else s.q
        if self.streaming:
            self.accumulate(self.raw.stream, k, self.plan.ref.q[2 * k], np.atleast_2d(s.q),
                       np.atleast_2d(tc), np.atleast_2d(tau_a), self.limit,
                       self.k_final, self.k_after)
        if self.keep_log and (k % self.plan.log_every == 0 or k == self.plan.steps):
            self.record(k, self.alive, s, tc, tau_a, qm)

    def record(self, k: int, members, s: State, tc, tau_a, qm) -> None:
        """Write log row of step k for `members` (live members share their row count)."""
        raw = self.raw
        if self.single:
            r, members = raw.rows[:1], np.array([0])
            values = [x[None] for x in (s.q, s.v, s.z, tc, tau_a, qm)]
        else:
            r = raw.rows[members]
            values = [x[members] for x in (s.q, s.v, s.z, tc, tau_a, qm)]
        for name, value in zip(("q", "v", "z", "tau_cmd", "tau_applied", "q_meas"), values):
            getattr(raw, name)[r, members] = value
        raw.log_step[r, members] = k
        raw.rows[members] += 1

    # --- 3. RK4 -------------------------------------------------------------------------
    def stage(self, k: int, stage: int, s: State, sat: np.ndarray | None):
        """Derivatives (v, a, ż, ẇ) at stage 1…3 of step k (state `s`); in continuous time the
        controller is evaluated on `s`, in sampled-data mode on the held reading."""
        i = self.grid_index(k, stage)
        if self.m:
            qm, vm, _, sat = self.held
            zd = self.ctrl(i, qm, vm, s.z)[1]
        else:
            tc, zd = self.ctrl(i, s.q, s.v, s.z)
            sat = self.saturate(tc)
        return self.derivatives(s, sat, zd)

    def derivatives(self, s: State, sat: np.ndarray, zd: np.ndarray):
        """(v, a, ż, ẇ) of the closed loop at state `s` with saturated command `sat`."""
        a = self.accel(s.q, s.v, self.applied(s, sat))
        wd = None if s.w is None else self.lag(sat, s.w)
        return s.v, a, zd, wd

    def rk4_step(self, k: int, s: State, first) -> State:
        """One classical RK4 step from `s`, given the stage-1 derivatives `first`."""
        h = self.h
        k1 = first
        k2 = self.stage(k, 1, _advance(s, k1, 0.5 * h), None)
        k3 = self.stage(k, 2, _advance(s, k2, 0.5 * h), None)
        k4 = self.stage(k, 3, _advance(s, k3, h), None)
        return _state(None if x is None else x + (h / 6) * (d1 + 2 * d2 + 2 * d3 + d4)
                      for x, d1, d2, d3, d4 in zip(_fields(s), k1, k2, k3, k4))

    # --- 4. divergence --------------------------------------------------------------------
    def accept(self, k: int, s: State, new: State) -> State | None:
        """`new` if the run goes on, None if it stops; a diverged batch member is frozen."""
        err = np.max(np.abs(self.plan.ref.q[2 * k + 2] - new.q), axis=-1)
        ok = ((err <= self.plan.error_bound) & np.isfinite(new.v).all(axis=-1)
              & np.isfinite(new.z).all(axis=-1))
        bad = self.alive & ~np.atleast_1d(ok)
        if not bad.any():
            return new
        raw = self.raw
        raw.status[bad], raw.last_step[bad] = 1, k + 1
        for b in np.flatnonzero(bad):
            self.frozen[int(b)] = raw.stream[b].copy()
        if self.keep_log:
            blank = np.full_like(new.q, np.nan)
            self.record(k + 1, bad, new, blank, blank, self.held[0] if self.m else new.q)
        self.alive = self.alive & ~bad
        if self.single or not self.alive.any():
            return None
        dead = ~self.alive
        return _state(None if x is None else np.where(dead[:, None], old, x)
                      for x, old in zip(_fields(new), _fields(s)))

    def run(self, s: State) -> RawRun:
        """Integrate from `s` over the plan's steps; fill and return the raw run."""
        self.start(s)
        begin = time.perf_counter()
        with np.errstate(all="ignore"):
            for k in range(self.plan.steps + 1):
                tc, sat, zd1, s = self.control(k, s)
                self.observe(k, s, tc, self.applied(s, sat))
                if self.on_step is not None and k % self.on_step_every == 0:
                    self.on_step(k * self.h, s.q)
                if k == self.plan.steps:
                    break
                new = self.rk4_step(k, s, self.derivatives(s, sat, zd1))
                kept = self.accept(k, s, new)
                if kept is None:
                    break
                s = kept
        for b, values in self.frozen.items():
            self.raw.stream[b] = values
        self.raw.wall_time_s = time.perf_counter() - begin
        self.raw.backend = "numpy"
        return self.raw


def _fields(s: State) -> tuple:
    return (s.q, s.v, s.z, s.w)


def _state(fields: Iterable[Any]) -> State:
    """The `State` of the fields (q, v, z, w) in `_fields` order."""
    return State(*fields)


def _advance(s: State, d, c: float) -> State:
    """The RK4 stage state s + c·d for derivatives d = (v, a, ż, ẇ)."""
    return _state(None if x is None else x + c * dx for x, dx in zip(_fields(s), d))
