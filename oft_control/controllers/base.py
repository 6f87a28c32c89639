"""The controller interface: a controller sees the time and the *measured* joint positions only.

A controller owns a state z (filter states, parameter integrators) that the simulator
integrates together with the plant. Everything that depends only on time (the desired
trajectory, Y_d, Ẏ_d, τ_d) is computed once by `reference(t)` on the simulator's time grid;
`evaluate(ref, q_meas, z)` then maps one reference sample, the measured q and z to the
commanded torque and ż. The plant's velocity is not an argument anywhere, so an output-feedback
controller cannot read it; controllers that need it derive from `OracleController`.

Sampled data (`oft_control.simulation.sensor`): the simulator calls `evaluate` at every RK4 stage as in
continuous time, but with q_meas (and, for oracles, v) held at the last sample reading and, by
default, the reference sample of that instant (`SimulationOptions.hold_reference`); the τ of
the sample instant is held (ZOH) and the ż of every stage integrates z over the period.
A controller whose law is itself discrete (e.g. a finite-difference PD) keeps its memory in z
and says in its docstring how it maps onto this.

Batching: q_meas of shape (B, n) and z of shape (B, state_size) are accepted by the controllers
of this package (a reference sample broadcasts over the batch).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from ..errors import ConfigError
from ..trajectory import MultiSineTrajectory
from .gains import GainSet, OFTGains


@dataclass(frozen=True)
class ReferenceSample:
    """Desired signals at one time (arrays (n,), (n, p)) or on a grid (leading axis T).

    Attributes:
        t: time, s.
        q, qd, qdd, qddd: desired position (rad) and derivatives (rad/s, rad/s², rad/s³).
        regressor: Y_d = Y(q_d, q̇_d, q̈_d), or None when the controller does not use it.
        regressor_rate: Ẏ_d, or None.
        torque: a feedforward τ_d (N·m), or None.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    regressor: np.ndarray | None = None
    regressor_rate: np.ndarray | None = None
    torque: np.ndarray | None = None

    def row(self, i: int | np.ndarray) -> "ReferenceSample":
        """The sample at grid index i (views, no copies), or the samples at an index array i
        (copies, leading axis len(i))."""
        values: dict[str, Any] = {f.name: (None if getattr(self, f.name) is None
                                           else getattr(self, f.name)[i]) for f in fields(self)}
        return ReferenceSample(**values)

    def rows(self) -> list["ReferenceSample"]:
        """All samples of a grid, in order."""
        return [self.row(i) for i in range(len(self.t))]


@dataclass(frozen=True)
class ControllerSetup:
    """What every registered controller is built from (`Controller.from_setup`).

    Attributes:
        regressor: Y and Ẏ of the controller's model (closed form or base parameters).
        trajectory: the desired trajectory q_d(t).
        oft_gains: the OFT gains of this arm (a preset or margin-sized); baselines derive
            their default gains from them (`GainSet.from_oft`).
        theta_model: the model parameters: θ̂(0) of an adaptive law, θ of a fixed model.
        sample_period: T_s of a discrete-time law, s (the sensor's, or the RK4 step).
    """

    regressor: object
    trajectory: MultiSineTrajectory
    oft_gains: OFTGains
    theta_model: np.ndarray
    sample_period: float


class Controller(ABC):
    """An output-feedback tracking controller for an n-joint arm."""

    name: str = "controller"
    trajectory: MultiSineTrajectory
    gains_class: ClassVar[type[GainSet] | None] = None
    """The `GainSet` class of this controller's gains (its names are the TOML/CLI names)."""

    @classmethod
    def default_gains(cls, setup: ControllerSetup):
        """This controller's gains for an arm: derived from the OFT gains of the setup."""
        if cls.gains_class is None:
            raise ConfigError(f"controller {cls.name!r} has no gains_class to derive its "
                              f"gains from the OFT gains")
        return cls.gains_class.from_oft(setup.oft_gains)

    @classmethod
    def from_setup(cls, setup: ControllerSetup, gains) -> "Controller":
        """Build the controller from a setup and its gains: the default is the signature of
        the regressor-based laws, (regressor, trajectory, gains, model parameters)."""
        build: Callable[..., Controller] = cls      # a subclass's __init__ takes these four
        return build(setup.regressor, setup.trajectory, gains, setup.theta_model)

    @property
    @abstractmethod
    def state_size(self) -> int:
        """Dimension of the controller state z."""

    @property
    def num_joints(self) -> int:
        """Number of joints n."""
        return self.trajectory.num_joints

    def reference(self, t) -> ReferenceSample:
        """Desired signals at time(s) t (s); subclasses add Y_d, Ẏ_d or τ_d."""
        s = self.trajectory.evaluate(t)
        return ReferenceSample(np.asarray(t, float), s.q, s.qd, s.qdd, s.qddd)

    @abstractmethod
    def initial_state(self, ref0: ReferenceSample, q_meas0: np.ndarray) -> np.ndarray:
        """z(0) from the reference at t = 0 and the first measurement."""

    @abstractmethod
    def evaluate(self, ref: ReferenceSample, q_meas: np.ndarray,
                 z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ_cmd in N·m, ż) at one reference sample."""

    def post_sample(self, ref: ReferenceSample, q_meas: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Sampled-data mode only: the state to integrate from after the sample instant.

        Called at each sample instant t_j after τ_j = evaluate(ref_j, y_j, z)[0] has been
        computed (and held); a discrete-time memory such as the previous reading of a
        finite-difference PD is stored here (z ← f(y_j, z)). The default keeps z.
        """
        return z

    def parameter_estimate(self, ref: ReferenceSample, q_meas: np.ndarray,
                           z: np.ndarray) -> np.ndarray | None:
        """θ̂ for adaptive controllers (any leading batch/time axes), None otherwise."""
        return None

    def filter_output(self, ref: ReferenceSample, q_meas: np.ndarray,
                      z: np.ndarray) -> np.ndarray | None:
        """The velocity-filter output ϑ, when the controller has one."""
        return None

    # Convenience forms of the architecture's interface (slow path: evaluates the trajectory).
    def torque(self, t: float, q_meas: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Commanded torque τ (N·m) at time t (s) for measured q (rad) and state z."""
        return self.evaluate(self.reference(t), q_meas, z)[0]

    def state_derivative(self, t: float, q_meas: np.ndarray, z: np.ndarray) -> np.ndarray:
        """ż at time t for measured q and state z."""
        return self.evaluate(self.reference(t), q_meas, z)[1]

    def config(self) -> dict:
        """A JSON-ready description of the controller and its gains."""
        return {"name": self.name}

    # Opt-ins of the simulator's fast paths (the simulation never tests for a class).
    def kernel_parameters(self) -> dict | None:
        """The compiled loop's parameters of this controller, or None (numpy loop only).

        Implemented by the OFT controllers: ``{"vector": [K_ϑ, K_σ, σ, A, B, Γ, ξ, θ_model],
        "adaptive": bool}`` (`simulation.kernels`).
        """
        return None

    @classmethod
    def stack(cls, controllers: list["Controller"]) -> "Controller | None":
        """One controller evaluating every member of a batch at once (arrays with a leading
        batch axis), or None when this type cannot be stacked (then members are evaluated
        one by one). The same object B times is itself."""
        c0 = controllers[0]
        return c0 if all(c is c0 for c in controllers) else None

    def fastest_rate(self) -> float | None:
        """The rate (1/s) of the controller's fastest continuous-time mode, if known: the
        simulator refuses an RK4 step that cannot resolve it."""
        return None


class AdaptiveRegressorController(Controller):
    """Shared part of the adaptive laws with state (filter states n, parameter integrator p):
    the size checks of trajectory, regressor and θ̂(0), and the reference with Y_d and Ẏ_d."""

    def _init_adaptive(self, regressor, trajectory: MultiSineTrajectory, theta_initial) -> None:
        from ..errors import ConfigError
        if trajectory.num_joints != regressor.num_joints:
            raise ConfigError(f"trajectory {trajectory.name!r} has {trajectory.num_joints} joints; "
                              f"the regressor {regressor.num_joints}")
        self.regressor = regressor
        self.trajectory = trajectory
        self.theta_initial = np.asarray(theta_initial, dtype=float)
        if self.theta_initial.shape[-1:] != (regressor.num_parameters,):
            raise ConfigError(f"theta_initial has shape {self.theta_initial.shape}; the regressor "
                              f"has {regressor.num_parameters} parameters")

    @property
    def state_size(self) -> int:
        """n filter states + p parameter-integrator states."""
        return self.num_joints + self.regressor.num_parameters

    def reference(self, t) -> ReferenceSample:
        """q_d and derivatives with Y_d and Ẏ_d (see `Regressor.along_trajectory`)."""
        r = super().reference(t)
        y, yd = self.regressor.along_trajectory(self.trajectory, t)
        return ReferenceSample(r.t, r.q, r.qd, r.qdd, r.qddd, y, yd)


class OracleController(Controller):
    """A controller that needs the plant's true velocity (an upper bound, not output feedback)."""

    needs_velocity = True

    @abstractmethod
    def evaluate_with_velocity(self, ref: ReferenceSample, q_meas: np.ndarray, v: np.ndarray,
                               z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ_cmd, ż) given the true joint velocity v (rad/s)."""

    def evaluate(self, ref, q_meas, z):
        from ..errors import UsageError
        raise UsageError(f"{self.name} is an oracle controller: it needs the true velocity "
                          f"(use evaluate_with_velocity)")


def matvec(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """matrix @ vector over leading axes: (…, n, p) × (…, p) → (…, n).

    Written as a stacked matmul on purpose: a batch (B, p) then runs B times the same inner
    product as one member, so a batch member equals its single run bit for bit.
    """
    return (matrix @ vector[..., None])[..., 0]


def tmatvec(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """matrixᵀ @ vector over leading axes: (…, n, p) × (…, n) → (…, p)."""
    return (vector[..., None, :] @ matrix)[..., 0, :]
