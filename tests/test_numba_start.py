"""numba's first compiled call without all of scipy.linalg (`oft_control._numba_start`): a run
of the compiled loop leaves scipy.linalg unimported, numba still sees its BLAS (a compiled
matrix product is right), and scipy.linalg imported afterwards works and shares the module."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

PROBE = textwrap.dedent("""
    import sys
    import numpy as np
    from oft_control.experiments.run_spec import RunSpec, run

    result = run(RunSpec(duration=0.2, backend="numba"))
    assert result.status == "ok", result.status
    assert "scipy.linalg" not in sys.modules, "scipy.linalg was imported by the run"
    blas = sys.modules["scipy.linalg.cython_blas"]
    import numba.np.arraymath
    assert numba.np.arraymath._HAVE_BLAS
    from numba import njit

    @njit
    def product(a, b):
        return a @ b

    a = np.arange(9.0).reshape(3, 3)
    assert np.array_equal(product(a, a.T), a @ a.T)
    import scipy.linalg
    import scipy.linalg.cython_blas
    assert scipy.linalg.cython_blas is blas          # the attribute, as a plain import sets it
    from scipy.linalg import cython_blas
    assert cython_blas is blas
    assert abs(scipy.linalg.expm(np.zeros((2, 2)))[0, 0] - 1.0) < 1e-15
    print("ok", result.status)
""")


def _run(code: str) -> str:
    """Run `code` in a fresh process whose kernels are numba's JIT (not the ahead-of-time
    module, which needs no numba at all); its stdout."""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, env=os.environ | {"OFT_AHEAD_OF_TIME": "0"})
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_a_compiled_run_leaves_scipy_linalg_unimported_and_blas_working():
    """The two-link run of 0.2 s on the compiled loop on numba's JIT (its URDF's verdict cached by a first
    process, as after any run: a first check of a URDF reads it with yourdfpy, which imports
    scipy): no scipy.linalg; numba's `_HAVE_BLAS` and a compiled 3 × 3 product equal
    numpy's; scipy.linalg imported later has the same cython_blas module (as its attribute too)
    and expm(0) = I."""
    _run("from oft_control.experiments.run_spec import RunSpec, run\n"
         "run(RunSpec(duration=0.2, backend='numba'))")
    assert _run(PROBE).startswith("ok ")


def test_nothing_is_done_when_scipy_linalg_is_there_already():
    """With scipy.linalg imported first, `load_cython_blas` leaves the import to numba."""
    out = _run("import scipy.linalg\nfrom oft_control._numba_start import load_cython_blas\n"
               "print(load_cython_blas())")
    assert out.strip() == "False"
