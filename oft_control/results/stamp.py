"""Files that carry the SHA-256 of their own bytes, so oft recognises exactly what it wrote.

A stamped file holds the text ``oft-sha256:<64 hex digits>`` once; the digits are the SHA-256
of the file with those digits replaced by 64 zeros. `is_unedited` recomputes it: a file oft
wrote and nobody changed matches; a file someone edited (even one byte, even keeping oft's
marker) or one oft never wrote does not. Used for ``oft bench --json`` and the offline HTML
animation, so that oft replaces only its own, untouched files.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

STAMP_PREFIX = b"oft-sha256:"
"""What precedes the digest in a stamped file."""
PLACEHOLDER = b"0" * 64
"""The digest's digits while the digest is computed."""
_STAMP = re.compile(re.escape(STAMP_PREFIX) + rb"([0-9a-f]{64})")
MAX_CHECK_BYTES = 512 * 2 ** 20
"""Largest file `is_unedited` reads, bytes (512 MiB); a larger one is not taken as ours."""


def placeholder_text() -> str:
    """The stamp to put in a document before `stamp` fills it in."""
    return (STAMP_PREFIX + PLACEHOLDER).decode("ascii")


def stamp(data: bytes) -> bytes:
    """`data` (holding `placeholder_text()` exactly once) with the placeholder replaced by the
    SHA-256 of `data`."""
    marker = STAMP_PREFIX + PLACEHOLDER
    if data.count(marker) != 1:
        raise ValueError(f"expected the stamp placeholder once, found it {data.count(marker)} "
                         f"times")
    digest = hashlib.sha256(data).hexdigest().encode("ascii")
    return data.replace(marker, STAMP_PREFIX + digest)


def is_stamped(data: bytes) -> bool:
    """True if `data` carries exactly one stamp and its digest is that of `data`."""
    found = _STAMP.findall(data)
    if len(found) != 1:
        return False
    blank = _STAMP.sub(STAMP_PREFIX + PLACEHOLDER, data)
    return hashlib.sha256(blank).hexdigest().encode("ascii") == found[0]


def is_unedited(path: Path) -> bool:
    """True if `path` is a regular file (not a symbolic link) that oft stamped and nobody
    changed since (see the module docstring)."""
    path = Path(path)
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > MAX_CHECK_BYTES:
            return False
        return is_stamped(path.read_bytes())
    except OSError:
        return False
