"""The friction law of `friction.JointFriction` compiled by numba, on flat buffers: one line per
term of `FRICTION_TERMS_TABLE`, each calling the term's own scalar law (`friction_terms`). The
compiled simulation loop calls `friction_torque_flat` inside its kernel; `JointFriction.torque`
(the numpy path) calls `friction_rows`. Importing this module imports numba, which is why it is
apart from `friction` (a run on the compiled loop's ahead-of-time module never needs it)."""

from __future__ import annotations

from numba import njit

from .._compiled_cache import ensure_fresh
from .friction_terms import FRICTION_TERMS, FRICTION_TERMS_TABLE

ensure_fresh()   # numba's cache of this file and of the kernel that calls it: today's source

# One compiled law per term, in table order (the unpacking fails at import when a term is added
# to the table without its line in `friction_torque_flat`).
_viscous_c, _coulomb_c, _stribeck_c, _sigmoid_c = (
    njit(cache=True)(t.law) for t in FRICTION_TERMS_TABLE.values())

_BLOCK = {t.name: sum(1 + len(u.coefficients) for u in list(FRICTION_TERMS_TABLE.values())[:k])
          for k, t in enumerate(FRICTION_TERMS_TABLE.values())}
_VISCOUS, _COULOMB, _STRIBECK, _SIGMOID = (_BLOCK[t] for t in FRICTION_TERMS)


@njit(cache=True)
def friction_torque_flat(par, o_par, n, v, o_v, out, o_out):  # pragma: no cover - compiled
    """τ_f of n joints on flat buffers (callable from other compiled code).

    Parameters at par[o_par : o_par + len(FLAT_FIELDS)·n] (layout `FLAT_FIELDS`), joint
    velocities (rad/s) at v[o_v : o_v + n]; τ_f (N·m) is written to out[o_out : o_out + n].
    par, v and out may be the same float64 buffer (the simulation kernel's one-buffer layout).
    One line per term of `FRICTION_TERMS_TABLE`, each calling the term's own law.
    """
    for j in range(n):
        x = v[o_v + j]
        tau = 0.0
        b = o_par + _VISCOUS * n + j
        if par[b] != 0.0:
            tau += _viscous_c(x, par[b + n])
        b = o_par + _COULOMB * n + j
        if par[b] != 0.0:
            tau += _coulomb_c(x, par[b + n], par[b + 2 * n])
        b = o_par + _STRIBECK * n + j
        if par[b] != 0.0:
            tau += _stribeck_c(x, par[b + n], par[b + 2 * n], par[b + 3 * n], par[b + 4 * n],
                               par[b + 5 * n])
        b = o_par + _SIGMOID * n + j
        if par[b] != 0.0:
            tau += _sigmoid_c(x, par[b + n], par[b + 2 * n], par[b + 3 * n])
        out[o_out + j] = tau


@njit(cache=True)
def friction_torque_numba(params, v, out):  # pragma: no cover - compiled
    """τ_f into out (n,) for velocities v (n,) and the flat parameters (`to_flat`)."""
    friction_torque_flat(params, 0, v.shape[0], v, 0, out, 0)


@njit(cache=True)
def friction_rows(params, v, out):  # pragma: no cover - compiled
    """τ_f of every row of v (m, n) into out (m, n): the numpy path's call of the same law."""
    n = v.shape[1]
    for r in range(v.shape[0]):
        friction_torque_flat(params, 0, n, v[r], 0, out[r], 0)
