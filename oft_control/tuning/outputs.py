"""The files `oft tune` writes beside each other — the preset ``<out>``, the report
``<out stem>.md``, the figure ``<out stem>_convergence.png`` — as one unit, and only over
files oft wrote.

* **Ownership.** The study folder records, in `RECORD`, the SHA-256 of every output file oft
  wrote for each ``--out`` (by absolute path). A target that exists is replaced only if its
  bytes are exactly the recorded ones; a user's ``notes.md`` beside ``--out notes.toml``, an
  edited preset, or a file of an earlier oft with no record make `check_targets` refuse,
  naming them, before anything is simulated (and again just before writing).
* **One unit.** The three files are first written in full under hidden temporary names
  (``.<name>.partial-…``, fsynced); then the record lists them as pending with their digests;
  then each is renamed into place and the record marks them written. A kill before the record
  leaves the old outputs; a kill after it is finished by the next ``oft tune`` on that
  ``--out`` (`finish_pending`: the pending files are renamed in, so no 40-trial report stays
  beside a 4-trial preset). Each file also names the study state it belongs to (the preset's
  ``[preset] trials``, the report's and the figure's trial count).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from pathlib import Path

from ..errors import ConfigError
from ..results.atomic import hidden_name, write_all, write_file
from ..toml_input import read_regular_file

log = logging.getLogger(__name__)

RECORD = "oft-outputs.json"
"""The record of written outputs, in the study folder."""
RECORD_FORMAT = "oft_control.tune-outputs"
MAX_OUTPUT_BYTES = 1 << 28
"""Largest output file hashed, bytes (a figure is ≈ 30 kB)."""


def targets(out: Path) -> dict[str, Path]:
    """{"preset", "report", "figure"}: the three files of ``--out`` `out`."""
    out = Path(os.path.abspath(out))
    return {"preset": out, "report": out.with_suffix(".md"),
            "figure": out.with_name(out.stem + "_convergence.png")}


def _sha(path: Path) -> str | None:
    """SHA-256 of a regular file's bytes; None when it is missing or not a regular file."""
    if not os.path.lexists(path) or Path(path).is_symlink():
        return None
    try:
        return hashlib.sha256(read_regular_file(path, "output", MAX_OUTPUT_BYTES)).hexdigest()
    except ConfigError:
        return None


def _read_record(study: Path) -> dict:
    path = Path(study) / RECORD
    if not os.path.lexists(path):
        return {"format": RECORD_FORMAT, "outputs": {}}
    try:
        data = json.loads(read_regular_file(path, "output record", 1 << 24))
    except (ConfigError, ValueError):
        data = None
    if not isinstance(data, dict) or data.get("format") != RECORD_FORMAT \
            or not isinstance(data.get("outputs"), dict):
        raise ConfigError(f"{RECORD} is not oft's record of its outputs: this is not an oft "
                          f"tune study folder; choose another --study-dir", where=str(study))
    return data


def _write_record(study: Path, record: dict) -> None:
    write_file(Path(study) / RECORD, (json.dumps(record, indent=1) + "\n").encode(),
               ConfigError)


def _entry(record: dict, out: Path) -> dict:
    entry = record["outputs"].get(str(targets(out)["preset"]))
    return entry if isinstance(entry, dict) else {}


def check_targets(out: Path, study: Path) -> None:
    """Refuse when a target of `out` exists but is not a file oft wrote (its digest is not in
    the study's record), naming every such file."""
    entry = _entry(_read_record(study), out)
    files, pending = entry.get("files", {}), entry.get("pending", {})
    foreign = []
    for path in targets(out).values():
        if not os.path.lexists(path):
            continue
        digest = _sha(path)
        known = {files.get(str(path)), (pending.get(str(path)) or {}).get("sha256")} - {None}
        if digest is None or digest not in known:
            foreign.append(str(path))
    if foreign:
        names = ", ".join(repr(p) for p in foreign)
        raise ConfigError(f"--out {str(out)!r}: {names} {'exists' if len(foreign) == 1 else 'exist'}"
                          f" and oft did not write {'it' if len(foreign) == 1 else 'them'} "
                          f"(or {'it was' if len(foreign) == 1 else 'they were'} changed "
                          f"since): oft tune never replaces a file it did not write; move "
                          f"{'it' if len(foreign) == 1 else 'them'} away or choose another --out",
                          value=foreign)


def finish_pending(out: Path, study: Path) -> None:
    """Complete a unit a killed ``oft tune`` left half renamed (see the module docstring)."""
    record = _read_record(study)
    entry = _entry(record, out)
    pending = entry.get("pending") or {}
    if not pending:
        return
    files = dict(entry.get("files", {}))
    moved = []
    for target, info in pending.items():
        tmp = Path(target).parent / str(info.get("tmp", ""))
        if info.get("tmp") and _sha(tmp) == info.get("sha256"):
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise ConfigError(f"cannot finish writing {target!r} (a kill left it half "
                                  f"written): {exc.strerror or exc}") from None
            moved.append(target)
    for target, info in pending.items():
        digest = _sha(Path(target))
        if digest is not None and digest in (files.get(target), info.get("sha256")):
            files[target] = digest
        else:
            files.pop(target, None)
    record["outputs"][str(targets(out)["preset"])] = {"files": files,
                                                      "trials": entry.get("trials")}
    _write_record(study, record)
    if moved:
        log.warning("finished writing the outputs a killed oft tune left half written: %s",
                    ", ".join(moved))


def _write_hidden(target: Path, data: bytes) -> Path:
    """`data` in a fresh hidden sibling of `target` (fsynced); its path."""
    tmp = target.with_name(hidden_name(target.name, "partial"))
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666 & ~_umask())
    try:
        write_all(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    return tmp


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_unit(out: Path, study: Path, contents: dict[str, bytes], trials: int) -> dict:
    """Write `contents` {"preset"|"report"|"figure": bytes} as one unit (module docstring);
    the caller holds the study folder. Returns {name: path}."""
    paths = targets(out)
    finish_pending(out, study)
    check_targets(out, study)
    record = _read_record(study)
    key = str(paths["preset"])
    files = dict(_entry(record, out).get("files", {}))
    tmps: dict[str, Path] = {}
    try:
        for name, data in contents.items():
            tmps[name] = _write_hidden(paths[name], data)
        pending = {str(paths[n]): {"tmp": tmps[n].name,
                                   "sha256": hashlib.sha256(contents[n]).hexdigest()}
                   for n in contents}
        record["outputs"][key] = {"files": files, "pending": pending, "trials": trials}
        _write_record(study, record)
    except BaseException as exc:
        for tmp in tmps.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(exc, OSError):
            raise ConfigError(f"cannot write the outputs of --out {str(out)!r}: "
                              f"{exc.strerror or exc}") from None
        raise
    try:
        for name in contents:
            os.replace(tmps[name], paths[name])
            files[str(paths[name])] = pending[str(paths[name])]["sha256"]
    except OSError as exc:
        raise ConfigError(f"cannot write {str(paths[name])!r}: {exc.strerror or exc} (the next "
                          f"oft tune on this --out finishes the unit)") from None
    record["outputs"][key] = {"files": files, "trials": trials}
    _write_record(study, record)
    return {name: paths[name] for name in contents}
