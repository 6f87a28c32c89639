"""The JSON file of ``oft bench --json``: written atomically and stamped, and refused onto
anything oft did not write."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ConfigError

BENCH_FORMAT = "oft_control.bench"
"""The ``format`` value of the JSON file ``oft bench --json`` writes."""


def check_json_target(path) -> Path:
    """`path` if ``oft bench --json`` may write there, else `ConfigError`: a new file in an
    existing, writable folder, or a bench file oft wrote and nobody edited (its bytes match the
    SHA-256 stamped in it, `results.stamp`). Anything else is the user's and is refused."""
    from ..results import atomic
    from ..results.stamp import is_unedited

    path = atomic.check_name(Path(path), ConfigError)
    if path.is_dir() or not path.parent.is_dir():
        raise ConfigError(f"--json {str(path)!r}: expected a file name in an existing folder",
                          value=str(path))
    if (path.exists() or path.is_symlink()) and not is_unedited(path):
        raise ConfigError(f"--json {str(path)!r} exists and is not a bench file oft_control "
                          f"wrote (or it was edited since); refusing to overwrite it: give a "
                          f"new file name or move that file away", value=str(path))
    atomic.probe_writable(path.parent, ConfigError, needed_for=path)
    return path


def save_json(figures: dict, path) -> None:
    """Write the figures as JSON (atomically, stamped with the file's SHA-256 so that a later
    ``--json`` onto it knows it is oft's own, unedited file; see `check_json_target`)."""
    from ..results import atomic
    from ..results.stamp import placeholder_text, stamp

    path = check_json_target(path)
    document = {"format": BENCH_FORMAT, "digest": placeholder_text(), **figures}
    data = stamp((json.dumps(document, indent=2) + "\n").encode("utf-8"))
    atomic.write_file(path, data, ConfigError)
