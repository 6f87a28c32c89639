"""The folder of an `oft tune` study: who may write it, and a journal that replays.

* **One process at a time.** `hold` takes an exclusive ``flock`` on ``<study>/.oft-lock``
  (the experiment folders' lock, `experiments.folder.ExperimentLock`) for the whole search and
  the writing of its outputs; a second ``oft tune`` on the same study refuses at once, naming
  the first one's PID. The kernel drops the lock when its holder dies, however it dies, so a
  SIGKILLed tune never leaves a lock that blocks a resume.
* **Optuna's own journal lock is not used.** Its symlink lock (``journal.log.lock``) outlives
  a SIGKILL, and with a relative path its target never resolves (every later append retried
  forever). Under our lock no other process appends, so the journal is opened with a lock
  that is always free (`_HeldLock`), by its absolute path; a ``journal.log.lock`` left by an
  earlier version is removed (a dead holder's: ours is the only live one).
* **Only oft's journal is appended to.** A study folder oft created holds `MARKER`; a
  ``journal.log`` without it is used only if it is an Optuna journal whose first entry creates
  the study ``oft-tune`` (one written before the marker existed); anything else is refused.
* **A damaged journal is repaired or refused.** A last line cut short (a SIGKILL or a full
  disk mid-append; NUL bytes included) is removed before anything is appended, and the cut
  is logged; a complete line that is not a journal entry (garbage, random bytes, a hand
  edit) stops with the line number, before anything is appended.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
from pathlib import Path

from ..errors import ConfigError
from ..experiments.folder import ExperimentLock

log = logging.getLogger(__name__)

JOURNAL_FILE = "journal.log"
MARKER = "oft-study.json"
"""File in every study folder oft created: ``{"format": MARKER_FORMAT, …}``."""
MARKER_FORMAT = "oft_control.tune-study"
STUDY_NAME = "oft-tune"
MAX_JOURNAL_BYTES = 1 << 30
"""Largest journal read, bytes (a 900-trial study's is a few MB)."""
_HELD: dict[str, int] = {}
"""Study folders this process holds (absolute path: depth), so `hold` nests."""


class StudyLock(ExperimentLock):
    """`ExperimentLock` on a study folder, with the study's messages."""

    BUSY = ("study folder {folder!r} is in use by another oft tune (PID {pid}); wait for it "
            "to finish, or give this search another --out or --study-dir")
    UNWRITABLE = ("study folder {folder!r} cannot be written ({reason}): a study appends "
                  "every trial to its journal; resume it from a writable copy of the folder "
                  "(--study-dir COPY)")


def absolute(folder: str | Path) -> Path:
    """The study folder as an absolute path (so no lock or journal path is relative)."""
    return Path(os.path.abspath(Path(folder).expanduser()))


@contextlib.contextmanager
def hold(folder: str | Path):
    """Create `folder` if needed and hold its lock (nested holds in one process are free)."""
    folder = absolute(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"study folder {str(folder)!r} exists and is not a folder")
    key = str(folder)
    if _HELD.get(key):
        _HELD[key] += 1
        try:
            yield folder
        finally:
            _HELD[key] -= 1
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"study folder {str(folder)!r} cannot be created: "
                          f"{exc.strerror or exc}") from None
    with StudyLock(folder):
        _HELD[key] = 1
        try:
            yield folder
        finally:
            del _HELD[key]


def holds(folder: str | Path) -> bool:
    """True while this process holds `folder`'s lock."""
    return bool(_HELD.get(str(absolute(folder))))


class _HeldLock:
    """Optuna's journal lock interface, always free: the study folder's flock (`hold`)
    already excludes every other writer."""

    def acquire(self) -> bool:
        """Nothing to wait for."""
        return True

    def release(self) -> None:
        """Nothing to release."""


def _is_ours(folder: Path) -> bool:
    from ..toml_input import read_regular_file

    marker = folder / MARKER
    if not os.path.lexists(marker):
        return False
    try:
        data = json.loads(read_regular_file(marker, "study marker", 1 << 16))
    except (ConfigError, ValueError):
        data = None
    if not isinstance(data, dict) or data.get("format") != MARKER_FORMAT:
        raise ConfigError(f"{MARKER} is not oft's study marker: this folder is not an oft "
                          f"tune study; choose another --study-dir", where=str(folder))
    return True


def check_journal(folder: Path) -> None:
    """Refuse a journal oft did not write or cannot replay; cut a last line a kill left."""
    from ..toml_input import read_regular_file

    journal = folder / JOURNAL_FILE
    if not os.path.lexists(journal):
        return
    if journal.is_symlink():
        raise ConfigError(f"{JOURNAL_FILE} is a symbolic link: oft appends only to a journal "
                          f"it created; choose another --study-dir", where=str(folder))
    data = read_regular_file(journal, "study journal", MAX_JOURNAL_BYTES)
    whole = data.rfind(b"\n") + 1
    lines = data[:whole].split(b"\n")[:-1]
    entries = []
    for number, line in enumerate(lines, start=1):
        try:
            entry = json.loads(line.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            entry = None
        if not isinstance(entry, dict) or not isinstance(entry.get("op_code"), int):
            raise ConfigError(f"line {number} of {JOURNAL_FILE} is not a study journal entry "
                              f"({line[:40]!r}…): the study cannot be resumed safely; move "
                              f"the folder away to start a new study, or give another "
                              f"--study-dir", where=str(folder))
        entries.append(entry)
    ours = _is_ours(folder) or not data        # an empty file holds nothing to lose
    if not ours and not (entries and entries[0].get("op_code") == 0
                         and entries[0].get("study_name") == STUDY_NAME):
        raise ConfigError(f"holds a {JOURNAL_FILE} that oft did not create (no {MARKER}, and "
                          f"it is not an oft tune journal): oft never appends to it; choose "
                          f"another --study-dir", where=str(folder))
    if whole < len(data):
        log.warning("%s: removing a cut last line of %d bytes (a kill or a full disk during "
                    "an append); the %d whole entries before it are kept", journal,
                    len(data) - whole, len(entries))
        try:
            os.truncate(journal, whole)
        except OSError as exc:
            raise ConfigError(f"cannot repair the cut last line of {JOURNAL_FILE}: "
                              f"{exc.strerror or exc}", where=str(folder)) from None


def storage(folder: Path):
    """The Optuna journal storage of a held study folder (checked, repaired, marked)."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    from ..results.atomic import write_file

    if not holds(folder):
        raise ConfigError(f"study folder {str(folder)!r} is not held by this process")
    folder = absolute(folder)
    check_journal(folder)
    try:
        if not os.path.lexists(folder / JOURNAL_FILE) and not _is_ours(folder):
            write_file(folder / MARKER, json.dumps({"format": MARKER_FORMAT,
                                                    "journal": JOURNAL_FILE}).encode() + b"\n",
                       ConfigError)
        stale = folder / (JOURNAL_FILE + ".lock")
        if stale.is_symlink():                   # Optuna's lock, left by a dead oft tune
            log.warning("%s: removing the journal lock a killed oft tune left", stale)
            stale.unlink()
        # Optuna types lock_obj as its BaseJournalFileLock, an ABC it does not export
        # (optuna.storages.journal._file); _HeldLock has its two methods
        backend = JournalFileBackend(str(folder / JOURNAL_FILE),
                                     lock_obj=_HeldLock())  # type: ignore[arg-type]
    except OSError as exc:
        raise ConfigError(f"study folder {str(folder)!r} cannot be written: "
                          f"{exc.strerror or exc}") from None
    try:
        return JournalStorage(backend)            # replays the journal
    except REPLAY_ERRORS as exc:
        raise replay_error(folder, exc) from None


REPLAY_ERRORS = (KeyError, AttributeError, TypeError, ValueError, IndexError)
"""What Optuna raises on a journal whose lines are JSON but not the entries it wrote."""


def replay_error(folder: Path, exc: Exception) -> ConfigError:
    """The one message for a journal that cannot be replayed."""
    return ConfigError(f"the study journal cannot be replayed ({type(exc).__name__}: {exc}); "
                       f"move the folder away to start a new study, or give another "
                       f"--study-dir", where=str(folder))
