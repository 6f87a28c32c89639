"""The disk cache of the base-parameter decomposition (`base_parameters.base_decomposition`):
bit-identical to a fresh pivoted QR, keyed by the stacked regressor's bytes (never stale)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from oft_control import load_robot
from oft_control.regressor.base_parameters import BaseParameterRegressor

from urdf_samples import chain_urdf

FIELDS = ("independent", "dependent", "beta", "rank_gap", "dropped_pivot", "condition_number",
          "parameter_names")


def _same(a: BaseParameterRegressor, b: BaseParameterRegressor) -> None:
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, name
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            assert x == y, name


def test_cached_decomposition_is_the_fresh_one_bit_for_bit(tmp_path, monkeypatch):
    """Figure checked: every field of the decomposition of a 4-joint chain (base indices, β,
    rank gap, pivot, cond(R₁)) equals the fresh one exactly, and the second build runs no QR;
    the base parameters θ = K π agree to the last bit."""
    path = tmp_path / "chain4.urdf"
    path.write_text(chain_urdf(4))
    robot = load_robot(path)
    monkeypatch.setenv("OFT_CACHE_DIR", "")
    fresh = BaseParameterRegressor(robot)
    monkeypatch.setenv("OFT_CACHE_DIR", str(tmp_path / "cache"))
    first = BaseParameterRegressor(robot)
    assert len(list((tmp_path / "cache" / "base_parameters").glob("*.npz"))) == 1

    def no_qr(*args, **kwargs):
        raise AssertionError("the cached decomposition was not used")

    monkeypatch.setattr(scipy.linalg, "qr", no_qr)
    second = BaseParameterRegressor(robot)
    _same(fresh, first)
    _same(fresh, second)
    np.testing.assert_array_equal(fresh.true_parameters(robot), second.true_parameters(robot))


def test_another_arm_or_a_bad_entry_is_decomposed_afresh(tmp_path, monkeypatch):
    """Figure checked: a chain with longer links (another stacked matrix) gets its own entry
    and its own decomposition (β differs); a truncated entry is recomputed, not read."""
    monkeypatch.setenv("OFT_CACHE_DIR", str(tmp_path / "cache"))
    robots = []
    for k, length in enumerate((0.1, 0.3)):
        path = tmp_path / f"chain{k}.urdf"
        path.write_text(chain_urdf(3, length=length))
        robots.append(load_robot(path))
    a, b = (BaseParameterRegressor(r) for r in robots)
    entries = sorted((tmp_path / "cache" / "base_parameters").glob("*.npz"))
    assert len(entries) == 2
    assert a.beta.shape != b.beta.shape or not np.array_equal(a.beta, b.beta)
    for entry in entries:
        entry.write_bytes(entry.read_bytes()[:50])
    again = BaseParameterRegressor(robots[1])
    _same(b, again)
    monkeypatch.setenv("OFT_CACHE_DIR", "")
    _same(b, BaseParameterRegressor(robots[1]))
    with pytest.raises(AssertionError):
        _same(a, b)
