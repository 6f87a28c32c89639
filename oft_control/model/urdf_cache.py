"""A disk cache of URDF verdicts: what `model.urdf.read_urdf` learned from yourdfpy about a file.

yourdfpy (and the trimesh and scipy modules it imports) costs ≈ 1–2 s to import, more than the
whole dynamics of a run. What it checks (XML structure, joint limits, the tree, the URDF-level
inertias) and reports (joint types, the mesh file names) depends on the URDF's bytes only, so
a file that passed once is not parsed by yourdfpy again: its verdict is stored under the
SHA-256 of the bytes, of the validating source files and of the yourdfpy version. Editing the
URDF (one byte) or upgrading oft_control or yourdfpy gives another key, so a verdict is never
stale; only passing verdicts without any URDF-level inertia problem are stored, so every
error message is still produced by the full check. Mesh files are resolved afresh every run
(they live outside the URDF's bytes).

The folder and the atomic writes are `model.disk_cache`'s; an unreadable or malformed entry
counts as absent.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

from .disk_cache import entry_path, write_entry

VERDICT_SOURCES = ("urdf.py", "urdf_checks.py", "urdf_paths.py", "inertia.py", "urdf_cache.py")
"""Files of `oft_control.model` whose code decides a verdict (part of every key)."""
FORMAT = "oft_control.urdf_verdict/1"


@functools.cache
def _code_digest() -> str:
    """SHA-256 of the verdict's source files and the installed yourdfpy version."""
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in VERDICT_SOURCES:
        h.update(name.encode() + b"\0" + (here / name).read_bytes() + b"\0")
    try:
        h.update(version("yourdfpy").encode())
    except PackageNotFoundError:  # pragma: no cover - yourdfpy is a dependency
        pass
    return h.hexdigest()


def verdict_key(data: bytes) -> str:
    """The key of a URDF's verdict: SHA-256 of its bytes and of the validating code."""
    return hashlib.sha256(_code_digest().encode() + b"\0" + data).hexdigest()


def _entry(key: str) -> Path | None:
    return entry_path("urdf", f"{key}.json")


def load_verdict(key: str) -> dict | None:
    """The stored verdict of `key` (``joint_types``, ``meshes``), or None (absent/unreadable)."""
    path = _entry(key)
    if path is None:
        return None
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (isinstance(document, dict) and document.get("format") == FORMAT
            and document.get("key") == key and isinstance(document.get("joint_types"), dict)
            and isinstance(document.get("meshes"), list)
            and all(isinstance(m, list) and len(m) == 3 and all(isinstance(x, str) for x in m)
                    for m in document["meshes"])):
        return None
    return document


def store_verdict(key: str, joint_types: dict[str, str], meshes: list[tuple[str, str, str]]
                  ) -> None:
    """Store a passing verdict: joint types by name and the (link, visual|collision, mesh
    file name) of every mesh, in yourdfpy's order. Never raises (an unwritable cache is
    skipped)."""
    path = _entry(key)
    if path is None:
        return
    document = {"format": FORMAT, "key": key, "joint_types": dict(joint_types),
                "meshes": [list(m) for m in meshes]}
    write_entry(path, json.dumps(document).encode("utf-8"))
