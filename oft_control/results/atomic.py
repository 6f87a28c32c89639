"""Atomic writes of files and folders, and recovery of writes a killed process left behind.

A file or folder is written under a hidden temporary sibling and renamed into place, so no
reader ever sees it half written. Temporary names are ``.<NAME>.partial-<TAG>-<PID>-<RAND>``
and a replaced folder is moved aside as ``.<NAME>.old-<TAG>-<PID>-<RAND>`` while its successor
is renamed in: <NAME> is the target's name cut to `NAME_CHARS` characters (so a 250-character
target still has a legal temporary name), <TAG> a hash of the full name (so cut names never
mix up two targets) and <PID> the writing process. A temporary folder holds the marker file
`PARTIAL_MARKER`.

`recover` undoes what a kill (SIGKILL, SIGTERM, a crash) between those steps left: it puts an
``.old-`` folder back when its target is missing, and deletes stale ``.partial-``/``.old-``
entries — only those with this name pattern, our marker or a manifest inside, and a PID
that no longer runs.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import os
import re
import secrets
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

from ..errors import OftError, ResultError

NAME_CHARS = 64
"""Characters of a target's name kept in its temporary names."""
PARTIAL_MARKER = ".oft-partial"
"""File inside every temporary folder: it is ours (it holds the writer's PID)."""
NAME_MAX = 255
"""Longest file name, bytes, where the file system does not say (Linux, macOS, Windows)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _tag(name: str) -> str:
    return hashlib.sha256(name.encode("utf-8", "surrogateescape")).hexdigest()[:8]


def _cut(name: str) -> str:
    """`name` cut to `NAME_CHARS` characters and at most 2 × `NAME_CHARS` UTF-8 bytes."""
    cut = name[:NAME_CHARS]
    while len(cut.encode("utf-8", "surrogateescape")) > 2 * NAME_CHARS:
        cut = cut[:-1]
    return cut


def _prefix(name: str, kind: str) -> str:
    """``.<NAME cut>.<kind>-<TAG>-``: the start of every temporary name of target `name`."""
    return f".{_cut(name)}.{kind}-{_tag(name)}-"


def hidden_name(name: str, kind: str) -> str:
    """A fresh temporary name (`kind` ``partial`` or ``old``) for target `name`."""
    return f"{_prefix(name, kind)}{os.getpid()}-{secrets.token_hex(4)}"


def pid_alive(pid: int) -> bool:
    """True if process `pid` exists on this machine (ours counts as alive)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):     # e.g. another user's process: alive
        return True
    return True


def _stale(path: Path, target_name: str, kind: str) -> bool:
    """`path` is a temporary entry of `target_name` whose writer is dead."""
    prefix = _prefix(target_name, kind)
    m = re.fullmatch(r"(\d+)-[0-9a-f]{8}", path.name[len(prefix):]) \
        if path.name.startswith(prefix) else None
    return m is not None and not pid_alive(int(m.group(1)))


def check_name(path: Path, error: type[OftError] = ResultError) -> Path:
    """Raise `error` if `path`'s last component is longer than the file system allows."""
    path = Path(path)
    limit = NAME_MAX
    with contextlib.suppress(OSError, ValueError):
        parent = next(p for p in path.parents if p.is_dir())
        limit = os.pathconf(parent, "PC_NAME_MAX")
    size = len(path.name.encode("utf-8", "surrogateescape"))
    if size > limit:
        raise error(f"output name {path.name[:40]!r}… is {size} bytes long; the file system "
                    f"allows at most {limit} bytes per name: choose a shorter name")
    return path


def probe_writable(folder: Path, error: type[OftError] = ResultError,
                   needed_for: Path | None = None) -> None:
    """Raise `error` unless something can be created in `folder` (or its nearest existing
    ancestor, when `folder` does not exist yet); `needed_for` is the output named in the
    message. Leaves nothing behind."""
    folder = Path(folder)
    needed_for = folder if needed_for is None else Path(needed_for)
    here = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if here is None or not here.is_dir():
        raise error(f"cannot create {str(needed_for)!r}: {str(here)!r} is not a folder")
    probe = here / hidden_name("probe", "partial")
    try:
        os.mkdir(probe)
        os.rmdir(probe)
    except OSError as exc:
        raise error(f"cannot write into {str(here)!r} (needed for {str(needed_for)!r}): "
                    f"{exc.strerror or exc}") from None


# --- files ----------------------------------------------------------------------------------

def write_all(fd: int, data: bytes) -> None:
    """Write every byte of `data` to `fd` (the one place file bytes are written)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def write_file(path: Path, data: bytes, error: type[OftError] = ResultError) -> Path:
    """Write `data` to `path` atomically (temporary sibling, fsync, rename; mode 0666 − umask).

    Stale temporary files of `path` left by dead processes are removed first. Any `OSError`
    (disk full, read-only, name too long) is raised as `error` naming `path`; then nothing
    but the old `path` (if any) remains.
    """
    path = check_name(Path(path), error)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale(path.parent, path.name, "partial", lambda p: p.is_file())
        tmp = path.with_name(hidden_name(path.name, "partial"))
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666 & ~_umask())
    except OSError as exc:
        raise error(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    try:
        try:
            write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise error(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
        raise
    return path


# --- folders --------------------------------------------------------------------------------

def create_unique_folder(parent: Path, name: str, error: type[OftError] = ResultError) -> Path:
    """Create and return ``parent/name``, or ``name-2``, ``name-3``… if taken (``os.mkdir``
    is exclusive, so two processes never get the same folder)."""
    parent = Path(parent)
    try:
        parent.mkdir(parents=True, exist_ok=True)
        for k in range(1, 10_000):
            path = parent / (name if k == 1 else f"{name}-{k}")
            try:
                os.mkdir(check_name(path, error))
                return path
            except FileExistsError:
                continue
    except OSError as exc:
        raise error(f"cannot create a folder in {str(parent)!r}: {exc.strerror or exc}") from None
    raise error(f"{str(parent)!r} already holds {name!r} and 9999 numbered variants")


def new_partial_folder(target: Path, error: type[OftError] = ResultError) -> Path:
    """Create the temporary folder in which `target`'s new content is written."""
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(hidden_name(target.name, "partial"))
        os.mkdir(tmp, 0o777 & ~_umask())
        (tmp / PARTIAL_MARKER).write_text(f"{os.getpid()}\n")
    except OSError as exc:
        raise error(f"cannot create the output folder {str(target)!r}: "
                    f"{exc.strerror or exc}") from None
    return tmp


def discard(path: Path) -> None:
    """Delete a temporary folder or file (errors ignored)."""
    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        _remove_folder(path)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


USE_EXCHANGE = sys.platform.startswith("linux")
"""Swap folders with Linux's ``renameat2(RENAME_EXCHANGE)`` (one atomic step) when the file
system supports it; otherwise, or when False, with two renames and `recover`."""


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap the paths `a` and `b`; False if this system cannot."""
    if not USE_EXCHANGE:
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EPERM):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _remove_folder(path: Path) -> None:
    """Delete a (flat) output folder, its marker and manifest last, so that an interrupted
    deletion still leaves a folder `recover` recognises as ours."""
    last = (PARTIAL_MARKER, "manifest.json", "summary.json")
    with contextlib.suppress(OSError):
        for p in sorted(path.iterdir(), key=lambda p: p.name in last):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    p.unlink()
    shutil.rmtree(path, ignore_errors=True)


@contextlib.contextmanager
def locked_parent(target: Path):
    """Hold an exclusive lock (``flock``) on `target`'s parent folder: writers that check a
    target and then move their output onto it do both in one piece, one at a time (no file
    is created for the lock). A no-op where folders cannot be locked (e.g. Windows)."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    try:
        fd = os.open(Path(target).parent, os.O_RDONLY)
    except OSError:
        yield
        return
    try:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)                 # releases the lock


class TargetChanged(OSError):
    """`commit_folder` found the replaced content changed since it was checked (it put it
    back)."""


def commit_folder(tmp: Path, target: Path,
                  unchanged: Callable[[Path], bool] | None = None) -> None:
    """Move the finished temporary folder `tmp` onto `target`.

    An empty or missing `target` is replaced in one rename. A non-empty one is swapped with
    `tmp` in one atomic step where the system can (`USE_EXCHANGE`), else renamed to an
    ``.old-`` sibling before `tmp` is renamed in; the old content is then deleted. A kill
    between the two renames is undone by the next `recover` of `target`.

    `unchanged(folder)`, if given, is asked about the replaced content once it has been moved
    aside (so nobody can add to it any more): when it says False, the old content is put back,
    `tmp` keeps the new one, and `TargetChanged` is raised — nothing is deleted.
    """
    tmp, target = Path(tmp), Path(target)
    with contextlib.suppress(FileNotFoundError):
        (tmp / PARTIAL_MARKER).unlink()
    try:
        os.rename(tmp, target)       # target missing, or an empty folder (replaced atomically)
        return
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
    if _exchange(tmp, target):       # tmp now holds the old content, under its .partial- name
        if unchanged is not None and not unchanged(tmp):
            if not _exchange(tmp, target):
                raise OSError(errno.EIO, "cannot swap the earlier content back", str(target))
            raise TargetChanged(errno.EBUSY, "changed while it was being replaced", str(target))
        _remove_folder(tmp)
        return
    old = target.with_name(hidden_name(target.name, "old"))
    os.rename(target, old)
    if unchanged is not None and not unchanged(old):
        os.rename(old, target)
        raise TargetChanged(errno.EBUSY, "changed while it was being replaced", str(target))
    try:
        os.rename(tmp, target)
    except BaseException:
        os.rename(old, target)
        raise
    _remove_folder(old)


def _remove_stale(parent: Path, name: str, kind: str,
                  ours: Callable[[Path], bool] | None = None) -> None:
    with contextlib.suppress(OSError):
        for p in parent.iterdir():
            if _stale(p, name, kind) and (ours is None or ours(p)):
                discard(p)


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


def recover(target: Path, is_ours: Callable[[Path], bool]) -> None:
    """Repair what a killed writer of `target` left (see the module docstring).

    `is_ours(folder)` tells a complete earlier output (e.g. one with our manifest): only such
    ``.old-`` folders are restored or deleted. Also restores the ``.<NAME>.old-<PID>`` folders
    that versions before the manifest (result format 1) left.
    """
    target = Path(target)
    parent = target.parent
    if not parent.is_dir():
        return
    try:
        entries = list(parent.iterdir())
    except OSError:
        return
    legacy = re.compile(re.escape(f".{target.name}.old-") + r"(\d+)")
    olds = []
    for p in entries:
        m = legacy.fullmatch(p.name)
        if (_stale(p, target.name, "old") or (m and not pid_alive(int(m.group(1))))) \
                and p.is_dir() and not p.is_symlink() and is_ours(p):
            olds.append(p)
    olds.sort(key=_mtime, reverse=True)
    if olds and not os.path.lexists(target):
        with contextlib.suppress(OSError):
            os.rename(olds.pop(0), target)
    for p in olds:
        if os.path.lexists(target):
            _remove_folder(p)
    _remove_stale(parent, target.name, "partial",
                  lambda p: p.is_dir() and not p.is_symlink()
                  and ((p / PARTIAL_MARKER).is_file() or is_ours(p)))


_HIDDEN = re.compile(r"\.(?P<name>.+)\.(?P<kind>partial|old)-(?P<tag>[0-9a-f]{8})-"
                     r"(?P<pid>\d+)-[0-9a-f]{8}")


def sweep(parent: Path, is_ours: Callable[[Path], bool]) -> None:
    """`recover` every target in `parent` that a killed writer left temporary entries for.

    For a target whose name was cut in its temporary names and that is missing, the full
    name is unknown: its ``.old-`` folder is left in place (and logged) for a person to rename.
    """
    import logging

    parent = Path(parent)
    try:
        entries = list(parent.iterdir())
    except OSError:
        return
    names = {p.name for p in entries}
    done = set()
    for p in entries:
        m = _HIDDEN.fullmatch(p.name)
        if m is None:
            continue
        name = m.group("name")
        if _tag(name) != m.group("tag"):           # a cut name: find the target it belongs to
            name = next((n for n in names if _cut(n) == name and _tag(n) == m.group("tag")),
                        None)
        if name is None:
            if m.group("kind") == "old" and not pid_alive(int(m.group("pid"))):
                logging.getLogger(__name__).warning(
                    "%s holds an earlier output whose folder is missing; rename it back by hand",
                    p)
            continue
        if name not in done:
            done.add(name)
            recover(parent / name, is_ours)
