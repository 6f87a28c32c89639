"""Who may write an experiment folder: one experiment definition, one process at a time.

* Ownership: ``experiment.json`` records the experiment's name and file name; another
  experiment (a different name or file) is refused, naming what differs. ``force=True``
  adopts the folder: only what oft wrote is replaced (result folders of runs with the same
  id, ``index.csv``, ``comparison.md``, figures); other runs stay in ``runs/`` untouched.
* Locking: `ExperimentLock` holds ``fcntl.flock`` on ``<folder>/.oft-lock`` (which records
  the holder's PID) while runs are written; a second process refuses at once, naming it.
  The kernel releases the lock when the holder dies, however it dies.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
from pathlib import Path

from ..errors import ConfigError
from .spec import ExperimentSpec

LOCK_NAME = ".oft-lock"
"""The lock file inside an experiment folder."""
MARKER = "oft_control.experiment"
"""``format`` of ``experiment.json``."""


def identity(spec: ExperimentSpec) -> dict:
    """What makes two definitions the same experiment: its name and its file's name."""
    return {"name": spec.experiment.name, "file": Path(spec.source).name}


def recorded_identity(folder: Path) -> dict | None:
    """The identity recorded in ``experiment.json`` (None: no experiment there yet)."""
    path = Path(folder) / "experiment.json"
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
        if data.get("format") != MARKER:
            raise ValueError("not an experiment record")
    except (OSError, ValueError, AttributeError) as exc:
        raise ConfigError(f"{path}: unreadable experiment record ({exc}); choose a new output "
                          f"folder") from None
    if "identity" in data:
        return dict(data["identity"])
    document = data.get("document") or {}          # folders of earlier versions
    name = (document.get("experiment") or {}).get("name", "experiment")
    return {"name": name, "file": Path(str(data.get("source", ""))).name}


def check_owner(folder: Path, spec: ExperimentSpec, force: bool = False) -> None:
    """Refuse `folder` when it holds the runs of another experiment (unless `force`)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"output {str(folder)!r} exists and is not a folder")
    if not folder.is_dir():
        return
    recorded = recorded_identity(folder)        # None: no experiment.json there
    if recorded is None:
        if any(p.name != LOCK_NAME for p in folder.iterdir()):
            raise ConfigError(f"output {str(folder)!r} exists and is not an experiment folder; "
                              f"choose a new output folder")
        return
    mine = identity(spec)
    if recorded == mine or force:
        return
    differ = "; ".join(f"{k} {recorded.get(k)!r} there, {mine[k]!r} here"
                       for k in mine if recorded.get(k) != mine[k])
    raise ConfigError(f"output {str(folder)!r} belongs to another experiment ({differ}); choose "
                      f"a new --out folder, or pass --force to adopt it (runs with the same id "
                      f"are replaced, index.csv and comparison.md rewritten)")


class ExperimentLock:
    """An exclusive, non-blocking ``flock`` on an experiment folder (a context manager)."""

    BUSY = ("experiment folder {folder!r} is in use by another oft experiment (PID {pid}); "
            "wait for it to finish or choose another --out folder")
    UNWRITABLE = "cannot create the lock file {path!r}: {reason}"
    """Messages (a subclass locks another kind of folder, e.g. an `oft tune` study)."""

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / LOCK_NAME
        self.fd: int | None = None

    def __enter__(self) -> "ExperimentLock":
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigError(self.UNWRITABLE.format(path=str(self.path), reason=exc.strerror,
                                                     folder=str(self.path.parent))) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise ConfigError(f"cannot lock {str(self.path)!r}: {exc.strerror}") from None
            raise ConfigError(self.BUSY.format(folder=str(self.path.parent), pid=holder)) \
                from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            os.ftruncate(self.fd, 0)
            os.close(self.fd)          # closing releases the lock
            self.fd = None
