"""The buffer of one controller stepped sample by sample (`sample._sample_step`, the online
controller of `experiments.online`): the layout of `loop._buffer` with one member."""

from __future__ import annotations

import numpy as np

from ...results.metrics import SETTLE_TOLERANCE_RAD
from .layout import (
    ADAPTIVE,
    CHUNK,
    CONFIG,
    HOLD_REF,
    LOG_EVERY,
    NZ,
    O_NOISE,
    O_PAR,
    O_REF,
    O_W,
    SCALARS,
    STEPS,
    WORK_OFFSETS,
    WP,
    WR,
    WW,
    B,
    D,
    M,
    N,
    P,
    member_parameters,
    work_offsets,
)


def sample_buffer(controller, limit, per_sample: int, h: float, qstep: float, delay: int,
                  rows: int, chunk: int = 1):
    """The int array `ci`, the float buffer `f` and views (``ref`` rows, ``work`` row,
    ``noise`` block, reading ``bounds``, tick output ``out``, their offsets ``o_bounds`` and
    ``o_out``) of one controller stepped sample by sample (`_sample_step`): the layout of
    `_buffer` with one member, `rows` held reference rows and no plant or log."""
    reg = controller.regressor
    n, nz, p = reg.num_joints, controller.state_size, reg.num_parameters
    adaptive = bool(controller.kernel_parameters()["adaptive"])
    par = member_parameters(controller, np.asarray(limit, float))
    wofs = work_offsets(n, nz, p, delay)
    ww, wr = int(wofs[-1]), n + (2 if adaptive else 1) * n * p
    sizes = [len(SCALARS), rows * wr, par.size, ww, chunk * n, 2 * n, 2 * n + p + nz]
    offs = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    f = np.zeros(int(offs[-1]))
    f[0:len(SCALARS)] = [h, np.inf, qstep, SETTLE_TOLERANCE_RAD]
    f[offs[2]:offs[3]] = par
    ci = np.zeros(len(CONFIG) + len(wofs), dtype=np.int64)
    ci[WORK_OFFSETS:] = wofs
    ci[[N, P, NZ, B, ADAPTIVE, M, D, LOG_EVERY, STEPS, CHUNK]] = [
        n, p, nz, 1, int(adaptive), per_sample, delay, 1, 0, chunk]
    ci[[O_REF, WR, O_PAR, WP, O_W, WW, O_NOISE]] = [offs[1], wr, offs[2], par.size, offs[3],
                                                    ww, offs[4]]
    ci[HOLD_REF] = 1
    views = {"ref": f[offs[1]:offs[2]].reshape(rows, wr), "work": f[offs[3]:offs[4]],
             "noise": f[offs[4]:offs[5]].reshape(chunk, n), "bounds": f[offs[5]:offs[6]],
             "out": f[offs[6]:offs[7]], "o_bounds": int(offs[5]), "o_out": int(offs[6]),
             "work_offsets": wofs, "adaptive": adaptive}
    return ci, f, views
