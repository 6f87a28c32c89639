"""Where a URDF's files are: the ``package://`` search folders (the URDF's ancestors,
``--package-dir``, ROS_PACKAGE_PATH, a ``package.xml`` naming the package) and mesh URIs
resolved inside their package (`model.urdf.read_urdf` reads the file)."""

from __future__ import annotations

import os
from pathlib import Path

from .urdf_checks import _fail


def ros_package_path() -> list[Path]:
    """The folders of the ``ROS_PACKAGE_PATH`` environment variable."""
    return [Path(e) for e in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if e]


def package_search_dirs(urdf_path: Path, extra: tuple[Path, ...] = ()) -> list[Path]:
    """Folders searched for ``package://P/...``: `extra`, the URDF's ancestors, ROS_PACKAGE_PATH."""
    dirs = [Path(d) for d in extra]
    dirs += list(Path(urdf_path).resolve().parents)
    dirs += ros_package_path()
    return dirs


def _package_xml_names(file: Path, package: str) -> bool:
    """Whether a folder above `file` (resolved) is a ROS package named `package`: it holds a
    ``package.xml`` whose ``<name>`` is `package` (a colcon ``--symlink-install`` links the
    installed files to that source package)."""
    from lxml import etree

    for folder in file.parents:
        manifest = folder / "package.xml"
        if manifest.is_file():
            try:
                parser = etree.XMLParser(resolve_entities=False, no_network=True)
                name = etree.parse(str(manifest), parser).getroot().findtext("name")
            except (OSError, etree.XMLSyntaxError):
                return False
            return (name or "").strip() == package
    return False


def _inside(file: Path, folder: Path) -> bool:
    """Whether `file`, symbolic links and ``..`` resolved, lies inside `folder` (resolved)."""
    try:
        file.resolve().relative_to(folder.resolve())
    except (ValueError, OSError, RuntimeError):
        return False
    return True


def resolve_mesh(uri: str, urdf_path: Path, search: list[Path],
                 declared: tuple[Path, ...] = ()) -> tuple[Path | None, Path | None]:
    """(file, package dir) for a mesh URI; file is None when it cannot be found.

    ``package://P/rest`` is looked up as ``D/P/rest`` for every search folder D (and as
    ``D/rest`` when D itself is named P); ``file://`` and plain paths are taken relative to
    the URDF's folder. A package URI whose path leaves its package folder ``D/P``
    (``package://P/../../etc/passwd``, P = ``..``) raises `RobotLoadError`, and so does one
    that is a symbolic link to a file outside ``D/P`` unless that file lies inside a
    `declared` folder (``--package-dir``, ROS_PACKAGE_PATH) or inside a ROS package named P
    (a ``package.xml`` naming it: what ``colcon build --symlink-install`` links to).
    """
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].partition("/")
        if package in ("", ".", "..") or "\\" in package or not rest:
            raise _fail(urdf_path, f"mesh URI {uri!r} has no valid package name and file "
                                   f"(expected package://PACKAGE/path/to/mesh)")
        for d in search:
            for folder, file, pkg_dir in ((d / package, d / package / rest, d),
                                          (d, d / rest, d.parent)):
                if folder is d and d.name != package:
                    continue
                if not file.is_file():
                    continue
                lexical = Path(os.path.normpath(file)).is_relative_to(os.path.normpath(folder))
                if not lexical or not (_inside(file, folder) or any(
                        _inside(file, d) for d in declared)
                        or _package_xml_names(file.resolve(), package)):
                    raise _fail(urdf_path, f"mesh URI {uri!r} points outside its package "
                                           f"folder {str(folder)!r} (to {str(file.resolve())!r});"
                                           f" a package:// file must lie inside the package "
                                           f"(a symbolic link may point into a --package-dir "
                                           f"folder or a package whose package.xml names "
                                           f"{package!r})")
                return file, pkg_dir
        return None, None
    name = uri[len("file://"):] if uri.startswith("file://") else uri
    candidate = Path(name) if Path(name).is_absolute() else Path(urdf_path).parent / name
    return (candidate, None) if candidate.is_file() else (None, None)
