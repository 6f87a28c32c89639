"""The compiled kernels built ahead of time, so that a run loads machine code without numba.

numba's JIT compiles the kernels on their first call and caches the machine code (`warm`), but
loading that cache still costs each process numba's import (≈ 0.2 s) and the start of its
compiler (≈ 0.3–0.6 s), more than the two-link arm's whole 20 s loop. The same functions are
therefore also compiled ahead of time by numba's ``pycc`` into one extension module holding
the entry points of `EXPORTS`, built once by ``make`` (``python -m oft_control.simulation.warm``,
≈ 6–10 s, needs a C compiler). It is compiled for the architecture's generic CPU (pycc's
default; a module copied to another machine of the same architecture runs), loads in under a
millisecond and computes what the JIT computes, bit for bit
(`tests/simulation/test_ahead_of_time.py`).

The module's name holds a key: the digest of the compiled sources
(`_compiled_cache.COMPILED_SOURCES`), of this file and of numba's and llvmlite's version files,
with numpy's version. An edited kernel or an upgraded compiler finds no module of its key and
runs on the JIT, as before — never stale machine code. `entry_points` is the one place the loops get their
kernels from; ``OFT_AHEAD_OF_TIME=0`` makes it hand out numba's dispatchers instead.

The module lives next to numba's cache: in ``$NUMBA_CACHE_DIR/oft_control`` when that is set,
else in this folder's ``__pycache__`` (built there when it is writable) or in oft's disk cache
(``~/.cache/oft_control/kernels``). Besides its own, a folder keeps the `KEEP_MODULES` other
modules used last, so checkouts that share one do not evict each other.

The entry points do not check their arguments (a wrong dtype is read as raw memory): the
loops and `OnlineController` hand them C-contiguous float64/int64 buffers of the right length
and check what comes from outside (another engine's state, a user's reading).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.machinery
import importlib.util
import logging
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from ..._compiled_cache import COMPILED_SOURCES, sources_digest
from ...errors import ConfigError, OftError
from ...model.disk_cache import cache_root, mark_used, trim

log = logging.getLogger(__name__)

PREFIX = "oft_kernels_"
"""The module's name is PREFIX + the first 16 hex digits of its key."""
EXT_SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]
"""This interpreter's extension-module ending (Python version, ABI, platform)."""
SWITCH = "OFT_AHEAD_OF_TIME"
"""Environment variable: ``0`` runs the kernels on numba's JIT even when the module is built."""
KEEP_MODULES = 4
"""Modules (of other keys: other checkouts, older sources) a folder keeps, the last used."""


@dataclass(frozen=True)
class Export:
    """One entry point of the module: its name there, the numba function it compiles
    (``module``: a module of this package, ``function``: its name) and the one signature it is
    compiled for (``ci``, ``f`` are the loop's C-contiguous buffers; arrays from outside, such as
    another engine's state, may have any strides)."""

    name: str
    module: str
    function: str
    signature: str

    def jitted(self):
        """numba's dispatcher of the function (importing its module, and numba)."""
        return getattr(importlib.import_module(f"{__package__}.{self.module}"), self.function)


EXPORTS = (
    Export("stage", "steps", "_stage", "i8(i8, i8, i8[::1], f8[::1], f8[:])"),
    Export("step_external", "steps", "_step_external",
           "i8(i8, i8[::1], f8[::1], f8[:], f8[:], f8[:])"),
    Export("sample_step", "sample", "_sample_step", "i8(i8[::1], f8[::1], i8, i8, i8, f8[:], i8, i8)"),
)


@dataclass(frozen=True)
class Kernels:
    """The kernels a loop calls, and where their machine code comes from: ``source`` is
    ``"ahead of time"`` (``module_file``: the extension module) or ``"numba's JIT"``."""

    stage: Callable[..., int]
    step_external: Callable[..., int]
    sample_step: Callable[..., int]
    source: str
    module_file: str | None = None


def key() -> str:
    """SHA-256 of the compiled sources, this file (`EXPORTS`' signatures), numba's and
    llvmlite's version files and numpy's version, as they are on disk now: what the module's
    machine code depends on (≈ 0.3 ms, no numba import)."""
    import numpy as np

    h = hashlib.sha256(sources_digest(Path(__file__).resolve().parents[2], COMPILED_SOURCES)
                       .encode())
    h.update(Path(__file__).read_bytes())
    for package in ("numba", "llvmlite"):
        spec = importlib.util.find_spec(package)
        if spec is None or spec.origin is None:
            raise ConfigError(f"{package} is not installed: the compiled kernels need it "
                              f"(pip install -e .)")
        h.update((Path(spec.origin).parent / "_version.py").read_bytes())
    h.update(np.__version__.encode())
    return h.hexdigest()


PROCESS_KEY = key()
"""The key of the sources this process imported (taken with `layout`, whose constants the
loops' buffers use): a module built later for edited sources is not this process's."""


def module_name(of_key: str | None = None) -> str:
    """The extension module's file name for a key (default `PROCESS_KEY`)."""
    return f"{PREFIX}{(of_key or PROCESS_KEY)[:16]}{EXT_SUFFIX}"


def places() -> list[Path]:
    """The folders a module may be in, in the order they are searched."""
    custom = os.environ.get("NUMBA_CACHE_DIR")
    if custom:
        return [Path(custom) / "oft_control"]
    found = [Path(__file__).resolve().parent / "__pycache__"]
    root = cache_root()
    return found if root is None else found + [root / "kernels"]


def _writable(folder: Path) -> bool:
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return os.access(folder, os.W_OK)


def build_folder() -> Path | None:
    """The first of `places` that can be written (where `build` puts the module), or None."""
    return next((f for f in places() if _writable(f)), None)


def module_path() -> Path | None:
    """The built module of this process's key (the first found in `places`), or None."""
    return next((p for p in (f / module_name() for f in places()) if p.is_file()), None)


def load() -> ModuleType | None:
    """The module of this process's key, or None when it is not built, switched off or
    unloadable (the last is logged)."""
    if os.environ.get(SWITCH, "1").strip() == "0":
        return None
    path = module_path()
    if path is None:
        return None
    try:
        spec = importlib.util.spec_from_file_location(path.name.split(".")[0], path)
        if spec is None or spec.loader is None:
            raise ImportError("no loader for the file")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        missing = [e.name for e in EXPORTS if not callable(getattr(module, e.name, None))]
        if missing:
            raise ImportError(f"it lacks {missing}")
    except (ImportError, OSError) as exc:
        log.warning("the ahead-of-time kernels %s do not load (%s); running on numba's JIT "
                    "(rebuild: python -m oft_control.simulation.warm)",
                    path, exc)
        return None
    mark_used(path)                     # the last used, for the folder's trim
    return module


def jit_entry_points() -> Kernels:
    """numba's dispatchers of `EXPORTS` (importing numba; compiled or loaded on first call)."""
    return Kernels(**{e.name: e.jitted() for e in EXPORTS}, source="numba's JIT")


@functools.cache
def entry_points() -> Kernels:
    """The kernels of this process: the ahead-of-time module when it is built for its key,
    else numba's JIT (decided once per process)."""
    module = load()
    if module is None:
        return jit_entry_points()
    return Kernels(**{e.name: getattr(module, e.name) for e in EXPORTS},
                   source="ahead of time", module_file=module.__file__)


class KernelBuildError(OftError):
    """The ahead-of-time module could not be built (runs use numba's JIT)."""


def build(folder: Path | None = None) -> Path:
    """Compile `EXPORTS` into the module of the sources on disk, in `folder` (default
    `build_folder`), and return its path (≈ 10 s). It is compiled in a fresh interpreter, so
    that what is compiled is what the key was taken of, and refused when a compiled source
    changed during the compile; it is written to a temporary folder and renamed into place,
    so concurrent builds and runs see a whole module or none."""
    folder = folder or build_folder()
    if folder is None:
        raise KernelBuildError("no writable folder for the ahead-of-time kernels: set "
                               "NUMBA_CACHE_DIR or OFT_CACHE_DIR to one")
    code = ("import sys; from oft_control.simulation.kernels.ahead_of_time import build_here; "
            "print(build_here(sys.argv[1]))")
    proc = subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        last = [x for x in proc.stderr.strip().splitlines() if x.strip()][-3:]
        raise KernelBuildError(f"building the ahead-of-time kernels in {folder} failed: "
                               + " | ".join(last))
    entry_points.cache_clear()
    return Path(proc.stdout.strip().splitlines()[-1])


def build_here(folder: str | Path) -> Path:
    """`build`'s compile, in this (fresh) interpreter: `PROCESS_KEY` was taken when this module
    was imported, before any compiled source; the key is taken again after the compile."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # numba.pycc is "pending deprecation" since 0.57
        from numba.pycc import CC
    folder = Path(folder)
    target = folder / module_name()
    folder.mkdir(parents=True, exist_ok=True)
    name = target.name.split(".")[0]
    with tempfile.TemporaryDirectory(dir=folder, prefix=".oft-build-") as tmp:
        cc = CC(name)
        cc.output_dir, cc.output_file, cc.verbose = tmp, target.name, False
        for e in EXPORTS:
            cc.export(e.name, e.signature)(e.jitted().py_func)
        cc.compile()
        if key() != PROCESS_KEY:
            raise KernelBuildError("a compiled source changed during the build; build again")
        os.replace(Path(tmp) / target.name, target)
    trim(folder, f"{PREFIX}*{EXT_SUFFIX}", keep=target, max_entries=KEEP_MODULES + 1)
    return target
