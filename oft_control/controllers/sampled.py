"""Controllers whose state is a *discrete-time* memory, set at sample instants.

A finite difference v̂_k = (q_k − q_{k−1})/T_s needs the previous sample q_{k−1}. No ordinary
differential equation reproduces it exactly for every integrator, so such a controller
implements `post_sample`, which the sampled-data simulator calls at each sample instant t_k
after the held torque has been computed:

    τ_k, _  = evaluate(ref(t_k), y_k, z)        # held (zero-order hold) until t_{k+1}
    z      ← post_sample(ref(t_k), y_k, z)      # store the memory (here: y_k)

and then integrates the ż of `evaluate` over the period with y_k held. A discrete-state
controller returns a ż that is exactly 0 once its memory equals the held reading, so z stays
at the stored value until the next instant. In continuous-time simulation `post_sample` is not
called, and the same ż is the law's continuous-time analogue (documented by each controller).

`post_sample` is the name of the simulator's hook (`Controller.post_sample` on the sampled-data
simulator); this class makes it abstract and marks the controller as discrete.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from .base import Controller, ReferenceSample


class DiscreteStateController(Controller):
    """A controller with a discrete-time memory and a nominal sample period T_s (s)."""

    discrete_state = True
    sample_period: float

    @abstractmethod
    def post_sample(self, ref: ReferenceSample, q_meas: np.ndarray,
                    z: np.ndarray) -> np.ndarray:
        """The state after the sample at t_k (reference, held reading q_meas in rad, state z)."""
