"""numba's first compiled call of a process without importing all of scipy.linalg.

When numba readies its CPU target (the first compiled or cache-loaded call of a process), it
checks that a BLAS is there with ``import scipy.linalg.cython_blas``. Importing that submodule
first runs the ``__init__`` of the scipy.linalg package, which imports the whole of
scipy.linalg (≈ 0.3 s of CPU) that no compiled function of oft uses. `load_cython_blas` loads the same extension module
from its file under its full name before that check, so numba's import finds it in
``sys.modules`` and the check passes as before; scipy.linalg itself is imported, as usual, by
the code that uses it (the sampled-loop bound, the identification), and then gets its
``cython_blas`` attribute as if it had imported the submodule itself (`_BindAfterImport`).
When scipy.linalg is imported already, or the module is not where scipy puts it, nothing is
done and numba imports it as it always does.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import sys
from pathlib import Path

_NAME = "scipy.linalg.cython_blas"


def load_cython_blas() -> bool:
    """Put ``scipy.linalg.cython_blas`` into ``sys.modules`` without running
    scipy.linalg's ``__init__``; True when this call loaded it."""
    if _NAME in sys.modules or "scipy.linalg" in sys.modules:
        return False
    spec = importlib.util.find_spec("scipy")
    folders = list(spec.submodule_search_locations or []) if spec is not None else []
    for folder in folders:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = Path(folder) / "linalg" / f"cython_blas{suffix}"
            if path.is_file():
                return _load(path)
    return False


class _BindAfterImport(importlib.abc.MetaPathFinder):
    """Finds scipy.linalg with the standard path finder and, once its package has run, sets
    its ``cython_blas`` attribute to the module loaded here (the import system sets a
    submodule's attribute only when it loads the submodule itself); then leaves
    ``sys.meta_path``."""

    def find_spec(self, name, path=None, target=None):
        if name != "scipy.linalg":
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path, target)
        loader = None if spec is None else spec.loader
        if loader is None:
            return spec
        run = loader.exec_module

        def exec_module(module):
            run(module)
            blas = sys.modules.get(_NAME)
            if blas is not None and not hasattr(module, "cython_blas"):
                module.cython_blas = blas

        loader.exec_module = exec_module
        return spec


def _load(path: Path) -> bool:
    loader = importlib.machinery.ExtensionFileLoader(_NAME, str(path))
    spec = importlib.util.spec_from_file_location(_NAME, str(path), loader=loader)
    if spec is None:
        return False
    try:
        module = importlib.util.module_from_spec(spec)
        sys.modules[_NAME] = module
        loader.exec_module(module)
    except Exception:             # not loadable on its own: numba's import does it the usual way
        sys.modules.pop(_NAME, None)
        return False
    sys.meta_path.insert(0, _BindAfterImport())
    return True
