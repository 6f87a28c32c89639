"""Argument types and the option groups that several ``oft`` commands share (sensor, plant),
and SIGTERM handled as Ctrl-C."""

from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path

from ..experiments.settings import RUN_SETTINGS
from ..model.engines import DEFAULT_ENGINE, ENGINES
from ..model.friction_terms import COEFFICIENTS, FRICTION_TERMS, FRICTION_TERMS_TABLE


def float_list(text: str) -> tuple[float, ...]:
    """Parse ``a,b,…`` into floats (argparse type)."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers (e.g. 150,15)") from None
    return values


def _number(text: str, allow_zero: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value >= 0 if allow_zero else value > 0) or value == float("inf"):
        raise argparse.ArgumentTypeError(
            f"{text} must be a finite number {'≥' if allow_zero else '>'} 0")
    return value


def positive_int(text: str) -> int:
    """Parse a whole number ≥ 1 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be ≥ 1")
    return value


def non_negative_int(text: str) -> int:
    """Parse a whole number ≥ 0 (argparse type)."""
    if text.strip().isdigit():
        return int(text)
    raise argparse.ArgumentTypeError(f"{text!r} is not a whole number ≥ 0")


def seed(text: str) -> int:
    """Parse a seed, a whole number in 0 … 2**32 − 1 (argparse type of every ``--seed``)."""
    from ..errors import MAX_SEED

    if text.strip().isdigit() and int(text) <= MAX_SEED:
        return int(text)
    raise argparse.ArgumentTypeError(f"{text!r} is not a seed: expected a whole number in "
                                     f"0 … 2**32 − 1 ({MAX_SEED})")


def bounded_int(limit: int, what: str):
    """An argparse type: a whole number in 1 … `limit` (`what` names the bound's reason)."""
    def parse(text: str) -> int:
        value = positive_int(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"{text} is more than {limit} ({what})")
        return value
    parse.__name__ = "bounded_int"
    return parse


def positive_float(text: str) -> float:
    """Parse a finite float > 0 (argparse type)."""
    return _number(text, allow_zero=False)


def non_negative_float(text: str) -> float:
    """Parse a finite float ≥ 0 (argparse type)."""
    return _number(text, allow_zero=True)


def gain_names() -> tuple[str, ...]:
    """The adaptive OFT's gain names (the fields of `OFTGains`)."""
    from ..controllers.gains import OFTGains
    return tuple(OFTGains.field_sizes())


def gain_override(text: str) -> tuple[str, tuple[float, ...]]:
    """Parse ``name=v1,v2,…`` (argparse type of ``--gain``)."""
    name, sep, values = text.partition("=")
    if not sep or name not in gain_names():
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=V1,V2,… with NAME one of "
                                         f"{', '.join(gain_names())}")
    return name, float_list(values)


def torque_limits(text: str):
    """Parse ``--torque-limit``: ``T1,T2,…`` (one per joint, N·m) → floats, or
    ``NAME=VALUE,NAME=VALUE`` (the joints that lack a limit, or overrides) → {name: N·m}."""
    if "=" not in text:
        return float_list(text)
    out: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = float("nan")
        if not sep or not name.strip() or not 0 < number < float("inf"):
            raise argparse.ArgumentTypeError(
                f"{part!r} in {text!r}: expected NAME=VALUE with a torque limit VALUE > 0 N·m "
                f"(e.g. wrist=5,gripper=2), or one number per joint (e.g. 150,15)")
        if name.strip() in out:
            raise argparse.ArgumentTypeError(f"joint {name.strip()!r} is named twice in {text!r}")
        out[name.strip()] = number
    return out


def lock_joint(text: str) -> tuple[str, float]:
    """Parse ``--lock-joint NAME=VALUE`` (rad or m)."""
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = float("nan")
    if not sep or not name.strip() or not abs(number) < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE with a finite "
                                         f"position VALUE, rad or m (e.g. gripper_joint=0.02)")
    return name.strip(), number


def add_robot_arguments(p, torque_limit: bool = True) -> None:
    """The options of the commands that load a robot: ``--package-dir`` (repeatable),
    ``--lock-joint NAME=VALUE`` (repeatable) and, with `torque_limit`, ``--torque-limit``."""
    p.add_argument("--package-dir", action="append", type=Path, default=[], metavar="DIR",
                   help="folder holding ROS packages for package:// meshes, searched first "
                        "(e.g. a workspace's install/share or src); repeatable")
    p.add_argument("--lock-joint", action="append", type=lock_joint, default=[],
                   metavar="NAME=VALUE",
                   help="lock a joint at VALUE (rad or m), e.g. a gripper: it is no longer a "
                        "controlled joint; repeatable")
    if torque_limit:
        p.add_argument("--torque-limit", type=torque_limits, default=None,
                       metavar="T1,T2,…|NAME=T,…",
                       help="torque limits, N·m: one per joint, or NAME=VALUE for the joints "
                            "without an effort limit in the URDF (or to override some) "
                            "(default: the URDF's effort limits)")


def robot_options(args) -> dict:
    """``load_robot``/`RunSpec` keywords of the robot options: package_dirs, lock_joints."""
    locks = dict(getattr(args, "lock_joint", []) or [])
    return {"package_dirs": tuple(str(d) for d in getattr(args, "package_dir", []) or []),
            "lock_joints": locks or None}


def add_sensor_arguments(p) -> None:
    """The sensor options of ``oft run`` and ``oft tune`` (docs/theory.md §8)."""
    p.add_argument("--sample-rate", type=positive_float, default=None, metavar="HZ",
                   help="run the controller sampled at HZ with zero-order hold (default: "
                        "continuous time)")
    p.add_argument("--encoder-counts", type=positive_int, default=None, metavar="N",
                   help="quantize positions to 2π/N rad (needs --sample-rate), e.g. 65536")
    p.add_argument("--noise-std", type=non_negative_float, default=0.0, metavar="RAD",
                   help="additive Gaussian measurement noise, rad (needs --sample-rate)")
    p.add_argument("--delay-samples", type=non_negative_int, default=0, metavar="K",
                   help="measurement delay in whole samples (needs --sample-rate)")


def sensor_from_args(args, seed: int = 0):
    """The `SensorModel` of the sensor options."""
    from ..simulation import SensorModel
    return SensorModel(sample_rate_hz=args.sample_rate, encoder_counts_per_rev=args.encoder_counts,
                       noise_std_rad=args.noise_std, delay_samples=args.delay_samples, seed=seed)


def add_plant_arguments(p) -> None:
    """The plant options (docs/theory.md §7): what the arm really is, and friction adaptation."""
    g = p.add_argument_group("plant (what the arm really is; default: the model itself)")
    g.add_argument("--plant", default=DEFAULT_ENGINE, choices=list(ENGINES),
                   help="engine: " + "; ".join(f"{e.name}: {e.summary}"
                                                for e in ENGINES.values()))
    g.add_argument("--friction", default=None, metavar="PRESET",
                   help="joint friction of the plant: cicese_two_link, panda_sigmoid, or urdf "
                        "(the URDF's <dynamics damping friction>)")
    g.add_argument("--friction-model", default=None, metavar="TERMS",
                   help=f"friction terms joined by '+' ({', '.join(FRICTION_TERMS)}) with their "
                        f"coefficients below")
    for c in COEFFICIENTS.values():
        terms = [t.name for t in FRICTION_TERMS_TABLE.values() if c.name in t.coefficients]
        g.add_argument(c.flag, type=float_list, default=None, dest=f"friction_{c.name}",
                       metavar="V" if c.shared else "V1,V2,…",
                       help=f"{c.description}, {c.unit} "
                            f"(one value for every joint, or one per joint; "
                            f"term {'/'.join(terms)}"
                            f"{f'; default {c.default:g}' if c.default is not None else ''})")
    g.add_argument("--armature", type=float_list, default=None, metavar="J1,J2,…",
                   help="rotor inertia of the plant, kg·m² per joint (unmodelled unless "
                        "--adapt-friction includes rotor_inertia)")
    g.add_argument("--actuator-lag", type=float_list, default=None, metavar="T1,T2,…",
                   help="first-order actuator lag T_a, s per joint")
    g.add_argument("--plant-urdf", default=None, metavar="FILE",
                   help="a plant URDF other than the model's (same joint names)")
    g.add_argument("--adapt-friction", default=None, metavar="TERMS",
                   help="friction-aware adaptive OFT: regressor columns viscous, coulomb, "
                        "rotor_inertia joined by '+' (Γ sized from the torque margins, θ̂_f(0) = 0 "
                        "or a --theta0-file's friction entries)")


def plant_spec_from_args(args):
    """The `PlantSpec` of the plant options."""
    from ..model.plant_spec import PlantSpec

    coefficients = {name: getattr(args, f"friction_{name}") for name in COEFFICIENTS
                    if getattr(args, f"friction_{name}") is not None}
    return PlantSpec(engine=args.plant, friction=args.friction,
                     friction_terms=args.friction_model, friction_coefficients=coefficients,
                     armature=args.armature, actuator_time_constant=args.actuator_lag,
                     urdf=args.plant_urdf)


def _setting_type(setting):
    """The argparse type of a run setting's flag (its kind and bound, `experiments.settings`)."""
    if setting.kind == "floats":
        return float_list
    if setting.kind == "float":
        return {"> 0": positive_float, "≥ 0": non_negative_float}.get(setting.bound, float)
    if setting.kind == "int":
        return {"≥ 1": positive_int, "≥ 0": non_negative_int}.get(setting.bound, int)
    return str


def add_setting_arguments(p, command: str) -> None:
    """The flags of the run settings `command` offers (``run``, ``tune``), from the settings
    table (`experiments.settings.RUN_SETTINGS`: spelling, type, bound, choices, default, help);
    the settings of a group (robot, sensor, plant, gains) come with the group's options."""
    from ..experiments.settings import command_settings

    for s in command_settings(command):
        if s.kind == "group":
            continue
        if command in s.positional:
            p.add_argument(s.dest, metavar=s.metavar, help=s.help_for(command))
            continue
        kwargs = ({"choices": s.valid_choices()} if s.kind == "choice"
                  else {"type": _setting_type(s), "metavar": s.metavar})
        p.add_argument(s.flag, dest=s.dest, default=s.default_for(command),
                       help=s.help_for(command), **kwargs)


GROUP_VALUES = {
    "torque_limit": lambda args: args.torque_limit,
    "package_dirs": lambda args: robot_options(args)["package_dirs"],
    "lock_joints": lambda args: robot_options(args)["lock_joints"],
    "gains": lambda args: dict(args.gain) or None,
    "sensor": sensor_from_args,
    "plant": plant_spec_from_args,
    "adapt_friction": lambda args: args.adapt_friction,
}
"""How a command's parsed options give the value of each run setting of a group."""


def run_spec_from_args(args, command: str, **given):
    """The `RunSpec` of `command`'s parsed flags: every run setting it offers (the table's
    flags, and the groups' options by `GROUP_VALUES`), then `given` values."""
    from ..experiments.settings import RunSpec, command_settings

    values = {s.name: (GROUP_VALUES[s.name](args) if s.kind == "group" else getattr(args, s.dest))
              for s in command_settings(command)}
    return RunSpec(**{**values, **given})


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _sigterm_as_interrupt(command, args) -> int:
    """`command(args)` with SIGTERM raising KeyboardInterrupt like Ctrl-C (workers stop,
    a study or experiment resumes on the next start); signals work only in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return command(args)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return command(args)
    finally:
        signal.signal(signal.SIGTERM, previous)



FLAGS_OF_KEYS = (
    ("sample_rate_hz", "--sample-rate"), ("encoder_counts_per_rev", "--encoder-counts"),
    ("encoder quantization", "--encoder-counts"), ("noise_std_rad", "--noise-std"),
    ("and noise need", "--noise-std"), ("delay_samples", "--delay-samples"),
    ("q0_offset", "--q0-offset"), ("theta0_scale", "--theta0-scale"),
    ("torque limit", "--torque-limit"), ("torque_limit", "--torque-limit"),
    ("adapt_friction", "--adapt-friction"), ("actuator lag", "--actuator-lag"),
    ("actuator_time_constant", "--actuator-lag"), ("armature", "--armature"),
    ("friction_terms", "--friction-model"), ("friction model", "--friction-model"),
    ("engine 'pinocchio'", "--plant"), ("MuJoCo plant", "--plant"),
    ("dt = ", "--dt"), ("duration", "--duration"), ("amplitude", "--amplitude"),
    ("home applies", "--home"), ("trajectory '", "--trajectory"), ("preset '", "--preset"),
    ("preset file", "--preset-file"), ("plant URDF", "--plant-urdf"),
    ("needs ['viscous'", "--viscous"), ("'coulomb']", "--coulomb"),
    ("backend", "--backend"),
    *((s.name, s.flag) for s in RUN_SETTINGS.values() if s.flag and "_" in s.name),
)
"""(text a library message uses for a setting, the ``oft`` flag that sets it): the library
names its keys (``sample_rate_hz``, as in Python and experiment files); `flag_hint` adds the
command line's names to a message without rewriting it. The run settings whose names are
identifiers (``log_every``, ``theta0_file``) come from the settings table."""


def flag_hint(message: str, flags) -> str:
    """`` (command line: --a, --b)`` for the settings `message` names whose flag is one of
    `flags` (the command's option strings) and not already in the message; else ''. A gain
    named as ``gain NAME`` or ``gains.NAME`` becomes ``--gain NAME=…``."""
    import re

    found: list[str] = []
    for key, flag in FLAGS_OF_KEYS:
        if key in message and flag in flags and flag not in message and flag not in found:
            found.append(flag)
    if "--gain" in flags:
        for name in gain_names():
            if re.search(rf"\bgains?[ .]{name}\b", message) and f"--gain {name}" not in message:
                found.append(f"--gain {name}=…")
    return f" (command line: {', '.join(found)})" if found else ""
