"""The run settings, defined once: `RunSpec`, whose fields are the entries of the table.

Each field of `RunSpec` is one `RunSetting` (its dataclass metadata): the value's kind and
default, unit, the ``oft run``/``oft tune`` flag and help, the experiment file's
``[section] key``, the commands that offer it, its bound and choices, and whether it is a
`SimulationOptions` field. Everything else is generated from this table:

- the flags of ``oft run`` and ``oft tune`` (`cli.args.add_setting_arguments`) and the
  `RunSpec` of the parsed flags (`cli.args.run_spec_from_args`);
- the experiment file's keys of ``[robot]``, ``[simulation]``, ``[trajectory]`` and
  ``[[controllers]]`` (`experiments.sections`), their checks and the `RunSpec` of a run
  (`experiments.sections.run_spec_values`);
- the `SimulationOptions` of a run (`experiments.run_spec.simulation_options`, the one
  builder);
- the resume fingerprint of ``oft tune`` (`RunSpec.to_dict`, every field).

A setting whose flags or keys are a group of their own (the sensor, the plant, the robot's
torque limits, package folders and locked joints, gains, the trajectory's name/file/waypoints)
names that group (`RunSetting.group`): the group's own code reads and writes it.

Pure Python (no numpy): the command line builds its parser from this module.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

from ..controllers.preset_files import bundled_preset_names
from ..controllers.registry import CONTROLLER_NAMES
from ..model.plant_spec import PlantSpec

if TYPE_CHECKING:
    from ..simulation.sensor import SensorModel

KINDS = ("str", "float", "int", "floats", "choice", "group")
"""Value kinds: a string, a number, a whole number, a list of numbers, one of `choices`, or a
value its `group` reads and writes."""
BOUNDS = {"> 0": lambda x: x > 0, "≥ 0": lambda x: x >= 0, "≥ 1": lambda x: x >= 1}
"""The bounds a number may have (checked on flags and on experiment keys alike)."""
COMMANDS = ("run", "tune")
"""The commands whose flags come from the table."""
GROUPS = ("robot", "sensor", "plant", "gains", "trajectory")
"""Groups of flags/keys with their own reader: `cli.args` option groups (robot, sensor, plant,
``--gain``) and experiment sections (``[sensor]``, ``[plant]``, ``[trajectory]`` name, file,
waypoints, ``[[controllers]]`` gains)."""
SAME = object()
"""`RunSetting.toml_default`: the experiment key's default is the setting's."""


@dataclass(frozen=True)
class RunSetting:
    """One run setting: a field of `RunSpec`.

    Attributes:
        name: the `RunSpec` field (and the `SimulationOptions` field when `options`).
        kind: one of `KINDS`.
        default: the `RunSpec` default.
        help: the flag's help (the CLI's words; `help_by_command` overrides it per command).
        unit: unit of the value (s, rad, N·m, …; '' for none).
        flag: the flag's spelling (``--log-every``), None: no flag.
        metavar: the flag's value placeholder.
        commands: the commands that offer the flag (`COMMANDS`).
        positional: the commands where it is a positional argument instead.
        defaults_by_command: another default on some command (``oft tune``'s 6 s runs).
        toml: ``section.key`` of experiment files (``controllers.KEY``: a
            ``[[controllers]]`` key), None: not an experiment key.
        toml_default: the key's default when not given (`SAME`: `default`).
        bound: a bound of a number (`BOUNDS`), None: any finite value.
        choices: the valid values of a ``choice`` (or a function returning them).
        options: a `SimulationOptions` field of the same name.
        group: the group that reads and writes it (`GROUPS`), for kind ``group``.
        toml_kind: the experiment key's value kind (`experiments.sections`) when it is not
            the one of `kind` (a group's key).
        flag_doc, toml_doc: where a group's flags and keys are, for the table of
            docs/running.md (`markdown_rows`).
        path: a file path: relative to the experiment file that names it
            (`inputs.resolve_relative_paths`).
    """

    name: str
    kind: str
    default: Any
    help: str = ""
    unit: str = ""
    flag: str | None = None
    metavar: str | None = None
    commands: tuple[str, ...] = ()
    positional: tuple[str, ...] = ()
    defaults_by_command: dict[str, Any] = field(default_factory=dict)
    help_by_command: dict[str, str] = field(default_factory=dict)
    toml: str | None = None
    toml_default: Any = SAME
    bound: str | None = None
    choices: tuple[str, ...] | Callable[[], Any] | None = None
    options: bool = False
    group: str | None = None
    toml_kind: str | None = None
    flag_doc: str | None = None
    toml_doc: str | None = None
    path: bool = False

    @property
    def dest(self) -> str:
        """The argparse destination (the field name)."""
        return self.name

    @property
    def section(self) -> str | None:
        """The experiment file's section of `toml`."""
        return None if self.toml is None else self.toml.split(".")[0]

    @property
    def key(self) -> str | None:
        """The experiment file's key of `toml`."""
        return None if self.toml is None else self.toml.split(".", 1)[1]

    def default_for(self, command: str | None) -> Any:
        """The default on `command` (``None``: the `RunSpec` default)."""
        return self.defaults_by_command.get(command or "", self.default)

    def help_for(self, command: str) -> str:
        """The flag's help on `command`."""
        return self.help_by_command.get(command, self.help)

    def valid_choices(self) -> list[str]:
        """The valid values of a ``choice``."""
        choices = self.choices() if callable(self.choices) else self.choices
        return list(choices or ())

    def problem(self, value: Any) -> str | None:
        """What is wrong with a given value (None: nothing), as ``expected …``; types are the
        reader's job, this checks bounds and choices."""
        if value is None:
            return None
        if self.kind == "choice" and value not in self.valid_choices():
            return f"expected one of {self.valid_choices()}"
        if self.bound is not None and isinstance(value, (int, float)) \
                and not (math.isfinite(value) and BOUNDS[self.bound](value)):
            whole = "a whole number" if self.kind == "int" else "a number"
            unit = f" ({self.unit})" if self.unit else ""
            return f"expected {whole} {self.bound}{unit}"
        return None


def setting(kind: str, default: Any = None, **entry: Any) -> Any:
    """A `RunSpec` field holding its `RunSetting` (see the module docstring)."""
    factory = entry.pop("default_factory", None)
    meta = {"entry": entry | {"kind": kind, "default": default}}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def _default_sensor() -> SensorModel:
    from ..simulation.sensor import SensorModel
    return SensorModel()


_HOME = "the 'home' trajectory"


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run (each field is one `RunSetting`: its flag, experiment
    key, unit and default; docs/running.md and docs/experiments.md list them).

    Attributes:
        robot: bundled name, example-robot-data name or URDF path.
        trajectory: ``T1``/``T2``/``T3`` (two-link arm), ``home`` (any arm: two sines per
            joint around the home posture), or the path of a ``.csv``/``.toml`` trajectory
            file (`trajectory_file`); None: T1 on the two-link arm, home otherwise.
        preset: gain preset: ``recommended``, ``seed`` or ``high_gamma`` on the two-link arm; any other arm
            has ``recommended`` only (gains sized per joint from the torque margin, capped by
            inertia: `margin_sized_gains`).
        controller: a registered controller name (`controllers.CONTROLLER_CLASSES`).
        theta0_scale: θ̂(0) = scale · θ (0 allowed); for the fixed model, its θ = scale · θ.
        q0_offset: q(0) − q_d(0), rad, per joint (None: start on the trajectory).
        duration: simulated time, s.
        dt: RK4 step, s.
        torque_limit: τ_max per joint, N·m (None: the URDF's effort limits), or
            ``{joint: τ_max}`` for the joints that lack one (or to override them).
        home: home posture of the ``home`` trajectory, rad per joint (None: the robot's).
        amplitude: amplitude of the ``home`` trajectory, rad (None: 0.2).
        waypoints: ((t, (q_1, …, q_n)), …), s and rad: a trajectory through these waypoints
            (with `trajectory` None), fitted like a trajectory file's waypoints.
        smoothing: knot spacing of a trajectory file's or the waypoints' least-squares fit, s
            (0 interpolates every sample; None: 0.1 s for a CSV, 0 for waypoints).
        gains: overrides of single gains of the controller by name (its `gains_class`
            fields), e.g. ``{"k_stiffness": [20, 20, 10, 5, 5, 2]}`` (applied after the
            preset or sizing; baselines derive their defaults from the OFT gains).
        sensor: how the controller sees the arm (`SensorModel`; default continuous time).
        plant: what the arm really is (`PlantSpec`: engine, friction, armature, actuator lag,
            another URDF); default the model itself.
        adapt_friction: friction columns of the adaptive law's regressor, terms joined by
            ``+`` from ``viscous``, ``coulomb``, ``rotor_inertia`` (None: the paper's law);
            their Γ is sized from the torque margins and their θ̂(0) is 0, or the
            friction entries of `theta0_file`.
        coulomb_smoothing: ε of the Coulomb column tanh(q̇_d/ε), rad/s.
        sizing_omega: ω of the margin sizing's inertia cap K_i ≤ M_ii ω²/(B_i + σ), rad/s
            (None: `GainSizing`'s 80); margin-sized gains only (not the two-link presets,
            a preset file or ``gains``).
        preset_file: a preset file (`controllers.preset_files`) whose gains replace the
            preset's; ``oft run`` warns when it was tuned for something else.
        package_dirs: folders searched first for ``package://`` meshes (ROS packages).
        lock_joints: ``{joint: value}`` (rad or m) of joints locked out of the model, e.g. a
            gripper (not a controlled joint; its mass becomes payload of its parent link).
        theta0_file: a θ̂(0) file (JSON with ``parameter_names`` and ``theta`` of the
            controller's regressor, e.g. written by ``oft identify``); it replaces
            theta0_scale · θ (for the fixed model: its θ).
        error_bound: a tracking error above this stops the run as diverged, rad.
        log_every: keep every k-th RK4 step in the result (the last step is always kept).
        backend: ``auto``, ``numba`` (the compiled loop) or ``numpy`` (the reference loop).
    """

    robot: str = setting(
        "str", "two_link", flag="--robot", metavar="NAME_OR_URDF", commands=COMMANDS,
        positional=("tune",), toml="robot.name",
        help="bundled or example-robot-data name (`oft robots`) or a .urdf path "
             "(default two_link)", help_by_command={"tune": "robot name or .urdf path"})
    trajectory: str | None = setting(
        "str", None, flag="--trajectory", metavar="NAME_OR_FILE",
        toml_doc="[trajectory] name, file",
        commands=COMMANDS,
        help="desired trajectory: T1–T3 (two-link arm), home (two sines per joint around the "
             "home posture; default T1 on two_link, home otherwise), or a .csv (t, q_<joint>…) "
             "or .toml (waypoints) file: docs/trajectories.md",
        help_by_command={"tune": "desired trajectory: T1–T3, home, or a .csv/.toml trajectory "
                                 "file (docs/trajectories.md; default T1 on two_link, home "
                                 "otherwise)"})
    preset: str = setting(
        "choice", "recommended", choices=bundled_preset_names, flag="--preset",
        commands=("run",), toml="controllers.preset", toml_default=None,
        help="gain preset of the two-link arm (default recommended)")
    controller: str = setting(
        "choice", "adaptive_oft", choices=tuple(CONTROLLER_NAMES), flag="--controller",
        toml_doc="[[controllers]] name",
        commands=("run",),
        help="controller (default adaptive_oft; baselines take gains derived from the OFT "
             "gains)")
    theta0_scale: float = setting(
        "float", 0.8, bound="≥ 0", flag="--theta0-scale", metavar="X", commands=COMMANDS,
        defaults_by_command={"tune": 0.0}, toml="simulation.theta0_scale",
        help="initial estimate θ̂(0) = X·θ (default 0.8; 0 allowed)",
        help_by_command={"tune": "initial estimate θ̂(0) = X·θ (default 0: no prior "
                                 "knowledge)"})
    q0_offset: tuple[float, ...] | None = setting(
        "floats", None, unit="rad", flag="--q0-offset", metavar="A,B", commands=("run",),
        toml="simulation.q0_offset", options=True,
        help="initial position offset q(0) − q_d(0), rad; write --q0-offset=-0.1,0.2")
    duration: float = setting(
        "float", 20.0, unit="s", bound="> 0", flag="--duration", metavar="S",
        commands=COMMANDS, defaults_by_command={"tune": 6.0}, toml="simulation.duration",
        options=True, help="simulated time, s (default 20)",
        help_by_command={"tune": "simulated time of each run, s (default 6; settling needs "
                                 "the final 2 s below 1e-3 rad)"})
    dt: float = setting(
        "float", 1e-3, unit="s", bound="> 0", flag="--dt", metavar="S", commands=COMMANDS,
        toml="simulation.dt", options=True, help="RK4 step, s (default 0.001)")
    torque_limit: tuple[float, ...] | dict | None = setting(
        "group", None, group="robot", flag="--torque-limit", commands=COMMANDS,
        toml="robot.torque_limit", unit="N·m",
        toml_kind="floats_or_numbers")
    home: tuple[float, ...] | None = setting(
        "floats", None, unit="rad", flag="--home", metavar="Q1,Q2,…", commands=("run",),
        toml="trajectory.home",
        help=f"home posture of {_HOME}, rad, one per joint")
    amplitude: float | None = setting(
        "float", None, unit="rad", bound="> 0", flag="--amplitude", metavar="RAD",
        commands=("run",), toml="trajectory.amplitude",
        help=f"amplitude of {_HOME}, rad (default 0.2)")
    waypoints: tuple | None = setting("group", None, group="trajectory",
                                      toml_doc="[[trajectory.waypoints]] t, q")
    smoothing: float | None = setting(
        "float", None, unit="s", bound="≥ 0", flag="--smoothing", metavar="S",
        commands=COMMANDS, toml="trajectory.smoothing",
        help="knot spacing of a trajectory file's least-squares fit, s (default 0.1 for a CSV; "
             "0 interpolates every sample)")
    gains: dict | None = setting("group", None, group="gains", flag="--gain",
                                 commands=("run",), toml_doc="[[controllers]] gains, gain_scale")
    sensor: SensorModel = setting("group", None, group="sensor", commands=COMMANDS,
                                  options=True, default_factory=_default_sensor,
                                  flag_doc="`--sample-rate`, … (sensor options)",
                                  toml_doc="[sensor]")
    plant: PlantSpec = setting("group", PlantSpec(), group="plant", commands=COMMANDS,
                               flag_doc="`--plant`, `--friction`, … (plant options)",
                               toml_doc="[plant]")
    adapt_friction: str | None = setting(
        "group", None, group="plant", flag="--adapt-friction", commands=COMMANDS,
        toml="controllers.adapt_friction", toml_kind="str")
    coulomb_smoothing: float = setting(
        "float", 0.01, unit="rad/s", bound="> 0", toml="controllers.coulomb_smoothing")
    sizing_omega: float | None = setting(
        "float", None, unit="rad/s", bound="> 0", flag="--sizing-omega", metavar="RAD_S",
        commands=("run",), toml="controllers.sizing_omega",
        help="ω of the margin-sized gains' inertia cap K_i ≤ M_ii ω²/(B_i + σ), rad/s "
             "(default 80; not for the two-link presets or a preset file): lower is gentler "
             "feedback, e.g. the second pass of an identification")
    preset_file: str | None = setting(
        "str", None, flag="--preset-file", metavar="FILE", commands=("run",),
        toml="controllers.preset_file", path=True,
        help="gains from a preset file (e.g. written by oft tune); warns when it was tuned for "
             "another robot, trajectory, limit, θ̂(0) or sensor")
    package_dirs: tuple[str, ...] = setting("group", (), group="robot", flag="--package-dir",
                                            commands=COMMANDS, toml="robot.package_dirs",
                                            toml_kind="strs")
    lock_joints: dict | None = setting("group", None, group="robot", flag="--lock-joint",
                                       commands=COMMANDS, toml="robot.lock_joints",
                                       toml_kind="numbers")
    theta0_file: str | None = setting(
        "str", None, flag="--theta0-file", metavar="FILE", commands=("run",),
        toml="simulation.theta0_file", path=True,
        help="θ̂(0) (for oft_fixed_model: its θ) from a JSON file of the controller's "
             "parameters, e.g. written by oft identify; replaces --theta0-scale")
    error_bound: float = setting(
        "float", math.pi, unit="rad", bound="> 0", toml="simulation.error_bound", options=True)
    log_every: int = setting(
        "int", 1, bound="≥ 1", flag="--log-every", metavar="K", commands=("run",),
        toml="simulation.log_every", options=True,
        help="keep every K-th RK4 step in the result (default 1; the last step is always "
             "kept): a smaller result.npz; the RMS error and peak torques of the summary are "
             "then those of the kept steps")
    backend: str = setting(
        "choice", "auto", choices=("auto", "numba", "numpy"), flag="--backend",
        commands=("run",), toml="simulation.backend", options=True,
        help="simulation loop: auto (compiled when the controller has a kernel), numba (the "
             "compiled loop; refused for a controller without one) or numpy (the reference "
             "loop) (default auto)")

    def to_dict(self) -> dict:
        """JSON-ready copy (every field: the resume fingerprint of ``oft tune`` is made of
        it)."""
        import numpy as np

        def plain(v):
            if isinstance(v, tuple) and all(isinstance(x, str) for x in v):
                return list(v)                      # package_dirs
            if isinstance(v, (tuple, list)) and any(isinstance(x, (tuple, list)) for x in v):
                return [plain(x) for x in v]          # waypoints: (t, (q_1, …)) pairs
            if isinstance(v, (tuple, np.ndarray)):
                return np.asarray(v, dtype=float).tolist()
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            if hasattr(v, "to_dict"):               # SensorModel, PlantSpec
                return v.to_dict()
            return v
        return {k: plain(getattr(self, k)) for k in self.__dataclass_fields__}


RUN_SETTINGS: dict[str, RunSetting] = {f.name: RunSetting(name=f.name, **f.metadata["entry"])
                                       for f in fields(RunSpec)}
"""Every run setting by name, in `RunSpec` order."""


def command_settings(command: str) -> list[RunSetting]:
    """The settings whose flag `command` offers (``run``, ``tune``), in `RunSpec` order."""
    return [s for s in RUN_SETTINGS.values() if command in s.commands]


def section_settings(section: str) -> list[RunSetting]:
    """The settings that are keys of an experiment file's `section`."""
    return [s for s in RUN_SETTINGS.values() if s.section == section]


def path_settings() -> list[RunSetting]:
    """The settings that are file paths given as experiment keys."""
    return [s for s in RUN_SETTINGS.values() if s.path and s.toml is not None]


def options_settings() -> list[RunSetting]:
    """The settings that are `SimulationOptions` fields."""
    return [s for s in RUN_SETTINGS.values() if s.options]


def markdown_rows() -> list[str]:
    """The rows of the run settings' table in docs/running.md: setting, its ``oft run`` and
    ``oft tune`` flag, its experiment key, its unit."""
    def flag(s: RunSetting, command: str) -> str:
        if command in s.positional:
            return f"{s.metavar} (positional)"
        if command not in s.commands:
            return ""
        return s.flag_doc or f"`{s.flag}`"

    def key(s: RunSetting) -> str:
        if s.toml_doc:
            return f"`{s.toml_doc}`"
        if s.toml is None:
            return ""
        return f"`[[controllers]] {s.key}`" if s.section == "controllers" \
            else f"`[{s.section}] {s.key}`"
    return [f"| `{s.name}` | {flag(s, 'run')} | {flag(s, 'tune')} | {key(s)} | {s.unit} |"
            for s in RUN_SETTINGS.values()]
