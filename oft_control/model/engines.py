"""The plant engines as a registry: one `Engine` entry per engine, read by the plant
description, the run builder, experiments, ``oft tune`` and the command line's ``--plant``
choices (pure Python: the command line reads it without numpy).

Two kinds of engine:

* ``integrated``: the simulator's own RK4 integrates the plant's forward dynamics together with
  the controller (``pinocchio``: Pinocchio's ABA); continuous-time or sampled feedback.
* ``stepping``: the engine advances the plant itself over one step with the torque held, and
  the controller is sampled at its step (``mujoco``). Such an engine is a *plant factory*
  ``build(plant, dt) -> stepping plant`` named by `Engine.factory` (``"module:function"``,
  imported when first used), where ``plant`` is the run's `simulation.plant.PinocchioPlant`
  (robot model, friction, armature, actuator lag: what the arm really is) and the stepping
  plant offers

      reset(q, v)            the state (rad, rad/s; Pinocchio's q order)
      step(tau)              advance dt seconds with the applied torque tau (N·m) held
      state() -> (q, v)      fresh arrays of the state now
      config() -> dict       what to record in the result's ``config["plant"]``

  and refuses (`ConfigError`) what it cannot represent. `simulation.loop_stepping` runs the
  sampled closed loop on any such plant, with the compiled controller law.

Adding an engine is one module (its factory and plant) and one `register_engine` call (or one
entry of `ENGINES` for a bundled engine).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError


@dataclass(frozen=True)
class Engine:
    """One plant engine.

    Attributes:
        name: the value of ``--plant`` and ``[plant] engine``.
        summary: one line for ``--help``.
        kind: ``integrated`` (our RK4 on the plant's ABA) or ``stepping`` (the engine steps).
        factory: ``"module:function"`` building a stepping plant (stepping engines only).
        friction_terms: the friction terms it can represent (None: every term).
        actuator_lag: whether it can represent a first-order actuator lag.
        smooths_coulomb: whether its Coulomb friction uses the smoothing ε of tanh(q̇/ε)
            (MuJoCo's frictionloss is a constraint without one).
        body_from_urdf: whether it builds the arm's body from the URDF file alone (MuJoCo
            compiles it), so a body changed in memory (a payload, perturbed inertias) cannot
            be its plant.
    """

    name: str
    summary: str
    kind: str = "stepping"
    factory: str | None = None
    friction_terms: tuple[str, ...] | None = None
    actuator_lag: bool = False
    smooths_coulomb: bool = True
    body_from_urdf: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("integrated", "stepping"):
            raise ConfigError(f"engine {self.name!r}: kind {self.kind!r}; valid: "
                              f"['integrated', 'stepping']", value=self.kind,
                              valid=["integrated", "stepping"])
        if self.kind == "stepping" and (not self.factory or ":" not in self.factory):
            raise ConfigError(f"engine {self.name!r}: a stepping engine needs factory = "
                              f"'module:function' (got {self.factory!r})", value=self.factory)

    @property
    def sampled_only(self) -> bool:
        """True when the controller must be sampled (``--sample-rate``) on this engine."""
        return self.kind == "stepping"

    def refusal(self, *, friction_terms: tuple[str, ...] = (), actuator_lag: bool = False,
                sampled: bool = True, body_changed: bool = False) -> str:
        """Why this engine cannot run such a plant and sensor ('' when it can), naming the
        option to change."""
        if self.sampled_only and not sampled:
            return (f"the {self.name} plant steps itself, so the controller must be sampled: "
                    f"give --sample-rate HZ (e.g. --sample-rate 1000; [sensor] sample_rate_hz "
                    f"in an experiment file), or use --plant pinocchio for continuous time")
        if actuator_lag and not self.actuator_lag:
            able = [e.name for e in ENGINES.values() if e.actuator_lag]
            return (f"the {self.name} plant has no actuator lag: drop --actuator-lag "
                    f"([plant] actuator_time_constant) or use --plant {' or '.join(able)}")
        if body_changed and self.body_from_urdf:
            able = [e.name for e in ENGINES.values() if not e.body_from_urdf]
            return (f"the {self.name} plant is built from the URDF file alone, so it cannot "
                    f"carry a payload or perturbed inertias: set [perturbation] payload_mass_kg "
                    f"and parameter_error_pct to 0, or use [plant] engine = "
                    f"{' or '.join(repr(a) for a in able)}")
        if self.friction_terms is not None:
            bad = [t for t in friction_terms if t not in self.friction_terms]
            if bad:
                return (f"friction terms {bad} cannot be represented on the {self.name} plant "
                        f"(it has {' and '.join(self.friction_terms)} only); change "
                        f"--friction/--friction-model or use another --plant")
        return ""


DEFAULT_ENGINE = "pinocchio"
"""The engine of a plant that names none."""
MUJOCO = "mujoco"
"""The MuJoCo engine's name."""

ENGINES: dict[str, Engine] = {e.name: e for e in (
    Engine(DEFAULT_ENGINE, "our RK4 on Pinocchio's ABA (continuous or sampled feedback)",
           kind="integrated", actuator_lag=True),
    Engine(MUJOCO, "MuJoCo stepping itself, the controller sampled at its step (needs "
                     "--sample-rate)", factory="oft_control.simulation.mujoco_plant:build_plant",
           friction_terms=("viscous", "coulomb"), smooths_coulomb=False, body_from_urdf=True),
)}
"""The registered engines by name (`register_engine` adds one)."""


def register_engine(engine: Engine) -> None:
    """Add (or replace) an engine, e.g. a user's own stepping engine."""
    ENGINES[engine.name] = engine


def engine_named(name: str) -> Engine:
    """The engine called `name`; `ConfigError` listing the valid names otherwise."""
    try:
        return ENGINES[name]
    except (KeyError, TypeError):
        raise ConfigError(f"plant engine {name!r}; valid: {list(ENGINES)}", value=name,
                          valid=list(ENGINES)) from None
