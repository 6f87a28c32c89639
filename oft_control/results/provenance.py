"""What a result depends on, as digests: the robot's files (URDF and every mesh it reads) and
the package version.

A result records ``config["robot"]["files_digest"]``; an experiment's run digest includes it,
so editing a link mass or a mesh makes earlier results stale instead of silently current, and
`oft animate` can tell that the URDF changed after the run.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

DIGEST_CHARS = 16
"""Hex characters kept of a SHA-256 digest (64 bits: collisions are not a concern here)."""


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex, full length)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def referenced_files(urdf_path: str | Path, package_dirs=()) -> list[Path]:
    """The mesh files a URDF refers to (visual and collision), resolved, sorted, unique.

    A mesh that cannot be found is left out (loading the URDF reports it).
    """
    from lxml import etree

    from ..model.urdf_paths import package_search_dirs, resolve_mesh, ros_package_path

    urdf_path = Path(urdf_path)
    parser = etree.XMLParser(remove_comments=True, resolve_entities=False, no_network=True)
    root = etree.parse(str(urdf_path), parser).getroot()
    search = package_search_dirs(urdf_path, tuple(Path(d) for d in package_dirs))
    declared = tuple(Path(d) for d in package_dirs) + tuple(ros_package_path())
    found = set()
    for mesh in root.iter("mesh"):
        uri = mesh.get("filename")
        if not uri:
            continue
        file, _ = resolve_mesh(uri, urdf_path, search, declared)
        if file is not None:
            found.add(Path(file).resolve())
    return sorted(found)


def robot_files_digest(urdf_path: str | Path | None, package_dirs=()) -> str | None:
    """One digest over the URDF's bytes and the bytes of every mesh it reads (None: no URDF)."""
    if urdf_path is None:
        return None
    h = hashlib.sha256()
    h.update(file_sha256(urdf_path).encode())
    for path in referenced_files(urdf_path, package_dirs):
        h.update(path.name.encode())
        h.update(file_sha256(path).encode())
    return h.hexdigest()[:DIGEST_CHARS]


def package_version() -> str:
    """The installed oft_control version (results of different versions may differ)."""
    from importlib import metadata

    try:
        return metadata.version("oft_control")
    except metadata.PackageNotFoundError:
        from .._version import __version__
        return __version__
