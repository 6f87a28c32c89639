"""Atomic save/load of a results folder (``result.npz`` without pickles, ``summary.json``,
figures, ``manifest.json``), verified on load.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np

from ..errors import ResultError
from . import atomic
from .metrics import SETTLE_TOLERANCE_RAD, compute_metrics  # noqa: F401  (re-exported)
from .sim_result import _ARRAYS, SimResult

RESULT_MARKER = "oft_control.result"
"""The ``format`` value in ``summary.json`` that identifies a results folder."""
FORMAT_VERSION = 2
"""2: ``manifest.json`` and ``result_npz_sha256``. Version 1 folders (no digests) cannot be
verified: `load_result` refuses them; a re-run may replace them (`LEGACY_FILES`)."""
MANIFEST = "manifest.json"
"""The list of files oft_control wrote into a results folder, with their SHA-256."""
MANIFEST_MARKER = "oft_control.manifest"
LEGACY_FILES = frozenset({"result.npz", "summary.json", "tracking.png", "tracking_error.png",
                          "parameters.png", "torques.png"})
"""What a version-1 folder (no manifest) may hold and still be replaced."""
MAX_LOAD_BYTES = 2 * 1024 ** 3
"""Most memory `load_result` allocates for the arrays of one result.npz, bytes (2 GiB)."""

def _json_safe(value):
    """`value` with every NaN/±Infinity float replaced by None (JSON has no such numbers)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _json_bytes(document: dict) -> bytes:
    return (json.dumps(_json_safe(document), indent=2, allow_nan=False) + "\n").encode("utf-8")


def is_result_folder(path: Path) -> bool:
    """True if `path` holds a complete oft_control result (a ``summary.json`` with our marker)."""
    summary = Path(path) / "summary.json"
    try:
        return json.loads(summary.read_text()).get("format") == RESULT_MARKER
    except (OSError, ValueError, AttributeError):
        return False


def read_manifest(folder: Path) -> dict | None:
    """``{file name: {"sha256", "bytes"}}`` of the files oft_control wrote into `folder`
    (None: no valid ``manifest.json``)."""
    try:
        doc = json.loads((Path(folder) / MANIFEST).read_text())
        files = doc["files"] if doc.get("format") == MANIFEST_MARKER else None
    except (OSError, ValueError, AttributeError, KeyError, TypeError):
        return None
    if not isinstance(files, dict) or not all(
            isinstance(k, str) and "/" not in k and isinstance(v, dict) for k, v in files.items()):
        return None
    return files


def _owned_files(folder: Path) -> set[str] | None:
    """Names in `folder` that oft_control wrote (None: `folder` is not a result)."""
    files = read_manifest(folder)
    if files is not None:
        return set(files) | {MANIFEST}
    return set(LEGACY_FILES) if is_result_folder(folder) else None


def _is_our_result(folder: Path) -> bool:
    return read_manifest(folder) is not None or is_result_folder(folder)


def recover_results(parent: Path) -> None:
    """Repair every result folder in `parent` that a killed `save_result` left in a swap, and
    delete its stale temporary folders (see `atomic.recover`; e.g. an experiment's ``runs/``)."""
    atomic.sweep(Path(parent), _is_our_result)


def claim_result_folder(path: Path) -> Path:
    """Create `path` (or ``path-2``, ``path-3``… if taken) exclusively and return it, empty.

    ``os.mkdir`` fails on an existing name, so two runs that chose the same name in the same
    second (e.g. by `experiments.run_spec.fresh_result_dir`) still get two folders.
    """
    path = Path(path)
    return atomic.create_unique_folder(path.parent, path.name)


def check_output_folder(folder: Path, overwrite: bool = False) -> Path:
    """The absolute `folder` if a result may be written there, else `ResultError`.

    Allowed: a new folder (its nearest existing ancestor writable), an empty folder, or, with
    `overwrite`, an earlier result that holds nothing but the files its ``manifest.json``
    lists (a version-1 result without manifest: nothing but `LEGACY_FILES`). Without
    `overwrite` an earlier result is refused, naming it. First repairs what a killed earlier
    save of `folder` left (`atomic.recover`).
    """
    folder = Path(os.path.abspath(folder))
    atomic.check_name(folder)
    if any(p.exists() and not p.is_dir() for p in folder.parents):
        raise ResultError(f"output {str(folder)!r} cannot be created: a parent is a file")
    atomic.recover(folder, _is_our_result)
    if folder.is_symlink():
        raise ResultError(f"output {str(folder)!r} is a symbolic link; give the folder it "
                          f"points to, or a new output folder")
    if folder.exists():
        if not folder.is_dir():
            raise ResultError(f"output {str(folder)!r} exists and is a file; choose a new "
                              f"output folder (only earlier result folders are overwritten)")
        try:
            names = sorted(p.name for p in folder.iterdir())
        except OSError as exc:
            raise ResultError(f"cannot read output {str(folder)!r}: {exc.strerror}") from None
        owned = _owned_files(folder) if names else set()
        if owned is None:
            raise ResultError(f"output {str(folder)!r} exists and is a folder that is not an "
                              f"oft_control result; choose a new output folder (only earlier "
                              f"result folders are overwritten)")
        foreign = [n for n in names if n not in owned or (folder / n).is_symlink()
                   or not (folder / n).is_file()]
        if foreign:
            shown = ", ".join(foreign[:8]) + (f" and {len(foreign) - 8} more"
                                              if len(foreign) > 8 else "")
            raise ResultError(f"output {str(folder)!r} looks like an earlier result but also holds "
                              f"what oft_control did not write: {shown}; move those out or "
                              f"choose another output folder (a result is replaced only when "
                              f"it holds nothing else)")
        if names and not overwrite:
            raise ResultError(f"output {str(folder)!r} holds an earlier oft_control result "
                              f"({describe_result(folder)}); pass --overwrite "
                              f"(save_result(..., overwrite=True)) to replace it, or choose "
                              f"another output folder", value=str(folder))
    atomic.probe_writable(folder.parent, needed_for=folder)
    return folder


def describe_result(folder: Path) -> str:
    """A short description of the result in `folder`: its robot, duration and files."""
    parts = []
    try:
        summary = json.loads((Path(folder) / "summary.json").read_text())
        spec = (summary.get("config") or {}).get("run_spec") or {}
        robot = spec.get("robot") or (summary.get("config") or {}).get("robot", {}).get("name")
        if robot:
            parts.append(f"robot {robot}")
        if isinstance(summary.get("duration_s"), (int, float)):
            parts.append(f"{summary['duration_s']:g} s")
    except (OSError, ValueError, AttributeError, TypeError):
        pass
    try:
        files = sorted(p.name for p in Path(folder).iterdir())
    except OSError:
        files = []
    figures = [f for f in files if f.endswith(".png")]
    parts.append(f"{len(files)} files" + (f", {len(figures)} figures" if figures else ""))
    return ", ".join(parts)


def folder_state(folder: Path) -> tuple | None:
    """What `folder` holds now, to tell whether anyone changed it: None when it is missing,
    else its inode and (name, type, size, mtime ns) of every entry."""
    folder = Path(folder)
    try:
        st = folder.lstat()
        entries = []
        for p in sorted(folder.iterdir()):
            e = p.lstat()
            entries.append((p.name, e.st_mode, e.st_size, e.st_mtime_ns, e.st_ino))
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ResultError(f"cannot read output {str(folder)!r}: {exc.strerror or exc}") from None
    return (st.st_ino, st.st_mode, tuple(entries))


def _put(path: Path, data: bytes) -> None:
    """Write a new file inside a temporary result folder."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        atomic.write_all(fd, data)
    finally:
        os.close(fd)


def save_result(result: SimResult, folder: Path, figures=None, overwrite: bool = False,
                expected: tuple | None | bool = False) -> Path:
    """Write `result` to `folder` atomically and return the folder.

    Writes ``result.npz``, ``summary.json`` (JSON without NaN/Infinity: a non-finite number
    is written as null), the figures and ``manifest.json`` into a hidden temporary sibling,
    then renames it into place, so a crash never leaves a half-written folder that looks
    complete. An existing `folder` is replaced only if `check_output_folder` allows it (an
    earlier result only with `overwrite`); anything else, and any write error (disk full, …),
    raises `ResultError`. `figures`, if given, is a callable ``figures(result, tmp_folder)``
    that writes plots.

    The folder must still hold what it held when it was checked at the moment the new
    result is moved in (checked under a lock of the parent folder, `atomic.locked_parent`):
    a file someone put there meanwhile, or a result another process saved there, makes the
    save fail with `ResultError`, keeping both and discarding this result. `expected` is a
    `folder_state` taken earlier (e.g. before a long simulation) that the folder must still
    match; False (default): the state when `save_result` starts.
    """
    folder = Path(os.path.abspath(folder))
    if not isinstance(expected, bool) and folder_state(folder) != expected:   # False: no state
        raise ResultError(_changed(folder, expected, folder_state(folder)), value=str(folder))
    folder = check_output_folder(folder, overwrite)
    state = folder_state(folder)
    tmp = atomic.new_partial_folder(folder)
    try:
        arrays = {name: np.asarray(getattr(result, name)) for name in _ARRAYS}
        buf = io.BytesIO()
        # stored, not deflated: float logs deflate by ≈ 16 % only, at ≈ 25× the time of
        # writing them (0.18 vs 0.007 s CPU for a two-link 20 s run)
        np.savez(buf, allow_pickle=True, **arrays)      # numpy's default, named for mypy
        npz = buf.getvalue()
        files = {}                      # name → digest and size of what was written (manifest)

        def put(name: str, data: bytes) -> None:
            _put(tmp / name, data)
            files[name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}

        put("result.npz", npz)
        summary = {"format": RESULT_MARKER, "format_version": FORMAT_VERSION,
                   **result.metrics(), "joint_names": result.joint_names,
                   "result_npz_sha256": files["result.npz"]["sha256"],
                   "config": result.config}
        put("summary.json", _json_bytes(summary))
        if figures is not None:
            figures(result, tmp)
        for p in tmp.iterdir():         # the figures
            if p.name != atomic.PARTIAL_MARKER and p.name not in files and p.is_file():
                data = p.read_bytes()
                files[p.name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
        manifest = {"format": MANIFEST_MARKER, "files": dict(sorted(files.items()))}
        _put(tmp / MANIFEST, _json_bytes(manifest))
        with atomic.locked_parent(folder):
            now = folder_state(folder)
            if now != state:
                raise ResultError(_changed(folder, state, now), value=str(folder))
            try:           # checked once more after it is moved aside: nothing is lost
                atomic.commit_folder(tmp, folder, lambda old: folder_state(old) == state)
            except atomic.TargetChanged:
                raise ResultError(_changed(folder, state, folder_state(folder)),
                                  value=str(folder)) from None
    except OSError as exc:
        atomic.discard(tmp)
        raise ResultError(f"cannot write the result folder {str(folder)!r}: "
                          f"{exc.strerror or exc}") from None
    except BaseException:
        atomic.discard(tmp)
        raise
    return folder


def _changed(folder: Path, before: tuple | None, now: tuple | None) -> str:
    """The message of a save refused because `folder` changed from `before` to `now`."""
    if now is None:
        what = "was removed"
    elif before is None:
        what = ("was created by another process" if not is_result_folder(folder)
                else "now holds a result another process saved there")
    else:
        old = {e[0] for e in before[2]}
        new = sorted({e[0] for e in now[2]} - old)
        what = (f"now also holds {', '.join(new[:5])}" if new
                else "was changed by another process (e.g. another oft run saved there)")
    return (f"output {str(folder)!r} {what} while this run was being written; it was left as "
            f"it is and this run's result was not saved (run again, or choose another "
            f"output folder)")


def _read_headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of every array of `path`, from the .npy headers (no data read)."""
    out = {}
    with zipfile.ZipFile(path) as zf:
        for name in _ARRAYS:
            with zf.open(f"{name}.npy") as fh:
                version = np.lib.format.read_magic(fh)
                read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                        else np.lib.format.read_array_header_2_0)
                shape, _, dtype = read(fh)
            out[name] = (tuple(shape), dtype)
    return out


def _load_arrays(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a result.npz, after checking dtypes, ranks and `MAX_LOAD_BYTES`."""
    try:
        headers = _read_headers(path)
    except KeyError as exc:
        raise ResultError(f"{path} is corrupt: it has no array {exc}") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ResultError(f"{path} is missing or corrupt: {exc}") from None
    total = 0
    for name, (shape, dtype) in headers.items():
        if dtype.kind != "f":
            raise ResultError(f"{path} is corrupt: {name} has dtype {dtype}; a result holds "
                              f"real floating-point arrays only")
        rank = 1 if name in ("t", "theta_true", "torque_limit") else 2
        if len(shape) != rank:
            raise ResultError(f"{path} is corrupt: {name} has shape {shape}; expected "
                              f"{rank} dimension(s)")
        total += math.prod(shape) * dtype.itemsize
    if total > MAX_LOAD_BYTES:
        big = max(headers, key=lambda k: math.prod(headers[k][0]) * headers[k][1].itemsize)
        raise ResultError(f"{path} declares {total / 1e9:.1f} GB of arrays ({big}: shape "
                          f"{headers[big][0]} {headers[big][1]}); load_result reads at most "
                          f"{MAX_LOAD_BYTES / 1e9:.1f} GB")
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {name: np.array(npz[name]) for name in _ARRAYS}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ResultError(f"{path} is missing or corrupt: {exc}") from None


def _same(a, b) -> bool:
    """Equal JSON values, numbers to 1e-9 relative (None stands for NaN/Infinity)."""
    a, b = _json_safe(a), _json_safe(b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) \
            and not isinstance(b, bool):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-15)
    return a == b


def _check_summary(folder: Path, summary: dict, result: SimResult) -> None:
    """Raise `ResultError` unless the summary's metrics are those of the arrays."""
    recomputed = result.metrics()
    for key, value in recomputed.items():
        if key in ("status", "message", "wall_time_s"):
            continue
        if key not in summary and summary.get("format_version") == 1:
            continue
        if not _same(summary.get(key), value):
            raise ResultError(
                f"{folder / 'summary.json'} disagrees with {folder / 'result.npz'}: {key} is "
                f"{summary.get(key)!r} in the summary but {_json_safe(value)!r} from the "
                f"arrays; the summary was edited or belongs to another run")


def _summary_field(folder: Path, summary: dict, key: str, valid, what: str, default):
    value = summary.get(key, default)
    if not valid(value):
        raise ResultError(f"{folder / 'summary.json'}: {key} = {value!r} is invalid; "
                          f"expected {what}")
    return value


def load_result(folder: Path) -> SimResult:
    """Read and verify a results folder written by `save_result`.

    Raises `ResultError` when the folder is missing, not a result, corrupt, declares more
    than `MAX_LOAD_BYTES` of arrays, or its files disagree: ``result.npz`` must have the
    SHA-256 that ``summary.json`` records, the summary's metrics must be those computed from
    the arrays, and ``summary.json`` must have the SHA-256 that ``manifest.json`` records
    (so an edited configuration is refused too). Figures are not checked. First repairs what
    a killed save of `folder` left (`atomic.recover`). Use it to verify a folder as well.
    """
    folder = Path(folder)
    atomic.recover(folder, _is_our_result)
    if not folder.is_dir():
        raise ResultError(f"result folder {str(folder)!r} does not exist")
    if not is_result_folder(folder):
        raise ResultError(f"{str(folder)!r} is not an oft_control result folder "
                          f"(summary.json missing, unreadable or without format {RESULT_MARKER!r})")
    summary = json.loads((folder / "summary.json").read_text())
    version = _summary_field(folder, summary, "format_version", lambda v: v in (1, 2),
                             "1 or 2 (this oft_control reads those)", 1)
    if version == 1:
        raise ResultError(f"{str(folder)!r} is a result of the legacy format 1 (oft_control "
                          f"before 0.2: no digests), which cannot be verified and is never "
                          f"read as a current result; re-run it (oft run --out FOLDER "
                          f"--overwrite, or the experiment, replaces it)", value=str(folder))
    npz_path = folder / "result.npz"
    if not npz_path.is_file():
        raise ResultError(f"{npz_path} is missing")
    digest = _summary_field(folder, summary, "result_npz_sha256",
                            lambda v: isinstance(v, str) or (v is None and version == 1),
                            "the SHA-256 of result.npz (64 hex digits)", None)
    if digest is not None:
        from .provenance import file_sha256
        actual = file_sha256(npz_path)
        if actual != digest:
            raise ResultError(f"{npz_path} does not match {folder / 'summary.json'}: its SHA-256 "
                              f"is {actual[:16]}…, the summary records {digest[:16]}…; the "
                              f"folder was edited or mixed up after it was written")
    arrays = _load_arrays(npz_path)
    n = arrays["t"].shape[0]
    for name in _ARRAYS[1:10]:
        if arrays[name].shape[0] != n:
            raise ResultError(f"{folder / 'result.npz'} is corrupt: {name} has "
                              f"{arrays[name].shape[0]} samples, t has {n}")
    if n == 0:
        raise ResultError(f"{npz_path} is corrupt: it has no samples")
    wall = _summary_field(folder, summary, "wall_time_s",
                          lambda v: v is None or (isinstance(v, (int, float))
                                                  and not isinstance(v, bool)),
                          "a number of seconds or null", None)
    status = _summary_field(folder, summary, "status", lambda v: v in ("ok", "diverged"),
                            "'ok' or 'diverged'", "ok")
    message = _summary_field(folder, summary, "message", lambda v: isinstance(v, str),
                             "a string", "")
    names = _summary_field(folder, summary, "joint_names",
                           lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
                           "a list of joint names", [])
    config = _summary_field(folder, summary, "config", lambda v: isinstance(v, dict),
                            "an object", {})
    result = SimResult(**arrays, joint_names=list(names), status=status, message=message,
                       config=config, wall_time_s=float("nan") if wall is None else float(wall))
    _check_summary(folder, summary, result)
    listed = (read_manifest(folder) or {}).get("summary.json", {}).get("sha256")
    if not isinstance(listed, str):
        raise ResultError(f"{folder / MANIFEST} is missing, unreadable or does not list "
                          f"summary.json with its SHA-256; a result is read only as "
                          f"oft_control wrote it", value=str(folder))
    from .provenance import file_sha256
    if file_sha256(folder / "summary.json") != listed:
        raise ResultError(f"{folder / 'summary.json'} was changed after it was written (its "
                          f"SHA-256 differs from the one in {folder / MANIFEST}); a result "
                          f"is read only as oft_control wrote it")
    return result


def write_owned_files(folder: Path, files: dict[str, bytes]) -> list[Path]:
    """Write `files` (name → bytes) into `folder` as oft_control's files, listed with their
    SHA-256 in its ``manifest.json``: a result folder (its manifest gains them) or any other
    folder (created when missing, a manifest started). Used by ``oft plot`` and ``oft export``.

    Nothing is written unless every name may be: a name that exists and is not listed in the
    manifest with its current SHA-256 (a user's file, or one changed since oft wrote it) is
    refused, and so are a ``manifest.json`` that is not oft_control's and a version-1 result
    (no manifest). Each file is written atomically, the manifest last. Raises `ResultError`.
    """
    folder = Path(os.path.abspath(folder))
    reserved = {"result.npz", "summary.json", MANIFEST}
    for name in files:
        if name in reserved or "/" in name or name.startswith("."):
            raise ResultError(f"{name!r} cannot be written as an extra file of {str(folder)!r}")
        atomic.check_name(folder / name)
    if folder.exists() and not folder.is_dir():
        raise ResultError(f"output {str(folder)!r} exists and is not a folder; choose a folder")
    listed: dict = {}
    if (folder / MANIFEST).exists():
        manifest = read_manifest(folder)
        if manifest is None:
            raise ResultError(f"{folder / MANIFEST} exists but was not written by oft_control; "
                              f"choose another output folder (--out)")
        listed = manifest
    elif is_result_folder(folder):
        raise ResultError(f"{str(folder)!r} is a version-1 result (no {MANIFEST}); oft writes "
                          f"no files into it: choose an output folder with --out")
    from .provenance import file_sha256
    refused = []
    for name in files:
        target = folder / name
        if not (target.exists() or target.is_symlink()):
            continue
        entry = listed.get(name) or {}
        if (target.is_symlink() or not target.is_file()
                or file_sha256(target) != entry.get("sha256")):
            refused.append(name)
    if refused:
        raise ResultError(f"{str(folder)!r} already holds {', '.join(refused)}, which "
                          f"oft_control did not write (or which was changed since): nothing was "
                          f"written; move {'them' if len(refused) > 1 else 'it'} out or choose "
                          f"another output folder (--out)")
    atomic.probe_writable(folder, needed_for=folder)
    written = []
    for name, data in files.items():
        written.append(atomic.write_file(folder / name, data))
        listed[name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    manifest = {"format": MANIFEST_MARKER, "files": dict(sorted(listed.items()))}
    atomic.write_file(folder / MANIFEST, _json_bytes(manifest))
    return written
