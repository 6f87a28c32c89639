"""What an experiment run depends on besides its document: the robot's files and the package.

A run's digest (`experiments.spec.RunConfig.digest`) covers every file a run reads — the
robot's URDF and meshes, the ``[plant] urdf`` and its meshes, the preset files, a trajectory
file (``trajectory_files``) — and the package version, so editing a link mass in any of them,
a mesh, a preset, a trajectory sample, or upgrading oft_control makes earlier results stale
instead of current.

`[robot] name` is a robot name (``two_link``, ``ur5``) or a URDF path. Every relative path in
an experiment file — ``[robot] name``, ``[plant] urdf``, ``preset_file``, in their tables or as
sweep values — means a path relative to that file's folder (`resolve_relative_paths`).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError
from .settings import path_settings


def looks_like_path(name: str) -> bool:
    """True when a `[robot] name` is a file path rather than a robot name."""
    return "/" in name or "\\" in name or name.endswith(".urdf")


def resolve_robot_name(name: str, base: Path) -> str:
    """A relative URDF path made relative to `base` (the experiment file's folder); names
    such as ``ur5`` and absolute paths unchanged."""
    if not looks_like_path(name) or Path(name).expanduser().is_absolute():
        return str(Path(name).expanduser()) if looks_like_path(name) else name
    return str((Path(base) / name).resolve())


def robot_urdf(name: str) -> tuple[Path | None, tuple[Path, ...]]:
    """The URDF a `[robot] name` loads and its package folders (None when unknown)."""
    from ..model import catalog as robot_module

    if name in robot_module.bundled_robot_names():
        return robot_module.URDF_DIR / f"{name}.urdf", ()
    if looks_like_path(name) or Path(name).is_file():
        return (Path(name), ()) if Path(name).is_file() else (None, ())
    try:
        source = robot_module._erd_source(name)
    except (KeyError, OSError, robot_module.RobotLoadError):
        return None, ()
    return Path(source.urdf), (Path(source.package_dir),)


def run_inputs(robot_name: str, package_dirs: tuple[str, ...] = ()) -> dict:
    """The digests of what a run reads: the robot's files (URDF and meshes, searched in
    `package_dirs` first) and the version.

    Raises `ConfigError` when a URDF exists but cannot be read (its digest cannot be taken).
    """
    from ..results.provenance import package_version, robot_files_digest

    urdf, own_dirs = robot_urdf(robot_name)
    dirs = tuple(Path(d) for d in package_dirs) + own_dirs
    try:
        files = robot_files_digest(urdf, dirs) if urdf is not None else None
    except (OSError, ValueError, SyntaxError) as exc:   # lxml's XMLSyntaxError is a SyntaxError
        raise ConfigError(f"robot.name = {robot_name!r}: cannot read {str(urdf)!r} to take its "
                          f"digest: {exc}") from None
    return {"robot_files_digest": files, "package_version": package_version()}


def preset_file_digest(path: str) -> str:
    """SHA-256 of a ``[[controllers]] preset_file`` (its gains decide the run), or ConfigError."""
    return input_file_digest(path, "preset_file", "preset file")


def input_file_digest(path: str, key: str, what: str) -> str:
    """SHA-256 of a file a run reads (`key` names it in errors, `what` says what it is), or
    ConfigError."""
    import hashlib

    from ..toml_input import read_regular_file

    try:
        return hashlib.sha256(read_regular_file(path, what)).hexdigest()
    except ConfigError as exc:
        raise exc.located(f"{key} = {path!r}") from None


def plant_urdf_digest(path: str) -> str | None:
    """The digest of a ``[plant] urdf`` and the meshes it reads (None when it is not a
    regular file: building the run reports that), or ConfigError."""
    from ..results.provenance import robot_files_digest

    if not Path(path).is_file():
        return None
    try:
        return robot_files_digest(Path(path), ())
    except (OSError, ValueError, SyntaxError) as exc:
        raise ConfigError(f"plant.urdf = {path!r} cannot be read to take its digest: "
                          f"{getattr(exc, 'strerror', None) or exc}") from None


def _relative_to(value, base: Path):
    """A relative file path string made absolute against `base`; anything else unchanged."""
    if not isinstance(value, str):
        return value
    path = Path(value).expanduser()
    return str(path if path.is_absolute() else (Path(base) / path).resolve())


def resolve_relative_paths(data: dict, base: Path) -> None:
    """One rule for every file an experiment file names: a relative path is relative to the
    file that names it (`base`, its folder), wherever it appears — ``[robot] name`` (a URDF
    path; names such as ``ur5`` stay names), ``[plant] urdf``, ``[robot] package_dirs``,
    ``[trajectory] file``, the run settings that are files (`settings.path_settings`:
    ``[[controllers]] preset_file``, ``[simulation] theta0_file``), and the same keys given as
    sweep values. Paths are made absolute in `data`, so that a worker in another folder reads
    the same files."""
    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("name"), str):
        robot["name"] = resolve_robot_name(robot["name"], base)
    if isinstance(robot, dict) and isinstance(robot.get("package_dirs"), list):
        robot["package_dirs"] = [_relative_to(d, base) for d in robot["package_dirs"]]
    trajectory = data.get("trajectory")
    if isinstance(trajectory, dict) and isinstance(trajectory.get("file"), str):
        trajectory["file"] = _relative_to(trajectory["file"], base)
    plant = data.get("plant")
    if isinstance(plant, dict) and isinstance(plant.get("urdf"), str):
        plant["urdf"] = _relative_to(plant["urdf"], base)
    for s in path_settings():             # the run settings that are files (theta0_file, …)
        tables = (data.get("controllers") or []) if s.section == "controllers" \
            else [data.get(str(s.section))]
        for table in tables:
            if isinstance(table, dict) and isinstance(table.get(s.key), str):
                table[s.key] = _relative_to(table[s.key], base)
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        return
    paths = {str(s.toml) for s in path_settings() if s.section != "controllers"}
    controller_paths = {s.key for s in path_settings() if s.section == "controllers"}
    for key, values in sweep.items():
        if not isinstance(values, list):
            continue
        parts = str(key).split(".")
        if key == "robot.name":
            sweep[key] = [resolve_robot_name(v, base) if isinstance(v, str) else v
                          for v in values]
        elif key in ("plant.urdf", "trajectory.file") or key in paths or (
                len(parts) == 3 and parts[0] == "controllers" and parts[2] in controller_paths):
            sweep[key] = [_relative_to(v, base) for v in values]
