"""What an experiment run depends on besides its document: the robot's files and the package.

A run's digest (`experiments.spec.RunConfig.digest`) covers these, so editing a link mass in
the URDF, a mesh, or upgrading oft_control makes earlier results stale instead of current.
The trajectory is named in the document and defined by the package's code (its version).

`[robot] name` is a robot name (``two_link``, ``ur5``) or a URDF path; a relative path in an
experiment file means a path relative to that file's folder (`resolve_robot_name`).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError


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


def run_inputs(robot_name: str) -> dict:
    """The digests of what a run reads: the robot's files (URDF and meshes) and the version.

    Raises `ConfigError` when a URDF exists but cannot be read (its digest cannot be taken).
    """
    from ..results.provenance import package_version, robot_files_digest

    urdf, package_dirs = robot_urdf(robot_name)
    try:
        files = robot_files_digest(urdf, package_dirs) if urdf is not None else None
    except (OSError, ValueError, SyntaxError) as exc:   # lxml's XMLSyntaxError is a SyntaxError
        raise ConfigError(f"robot.name = {robot_name!r}: cannot read {str(urdf)!r} to take its "
                          f"digest: {exc}") from None
    return {"robot_files_digest": files, "package_version": package_version()}


def preset_file_digest(path: str) -> str:
    """SHA-256 of a ``[[controllers]] preset_file`` (its gains decide the run), or ConfigError."""
    import hashlib

    from ..toml_input import read_regular_file

    try:
        return hashlib.sha256(read_regular_file(path, "preset file")).hexdigest()
    except ConfigError as exc:
        raise exc.located(f"preset_file = {path!r}") from None
