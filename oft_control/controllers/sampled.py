"""Controllers whose state is a *discrete-time* state, updated only at sample instants.

A finite difference v̂_k = (q_k − q_{k−1})/T_s needs the previous sample q_{k−1}. No ordinary
differential equation reproduces it exactly for every integrator, so such a controller says
so by deriving from `DiscreteStateController`, and the sampled simulator runs it as:

    at each sample instant t_k (measurement q_k, state z_k):
        τ_k, _  = evaluate(ref(t_k), q_k, z_k)            # held (zero-order hold) until t_{k+1}
        z_{k+1} = sample_update(ref(t_k), q_k, z_k)        # replaces integrating ż over the period

In continuous-time simulation `sample_update` is never called and the ż returned by
`evaluate` is integrated instead: it must be the law's continuous-time analogue (documented by
each controller).
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from .base import Controller, ReferenceSample


class DiscreteStateController(Controller):
    """A controller with a discrete-time state and a nominal sample period T_s (s)."""

    discrete_state = True
    sample_period: float

    @abstractmethod
    def sample_update(self, ref: ReferenceSample, q_meas: np.ndarray,
                      z: np.ndarray) -> np.ndarray:
        """z_{k+1} from the sample at t_k (reference, measured q in rad, state z_k)."""
