"""Results folders: metrics definitions, round trip without pickles, atomic writes, overwrite rules."""

import json

import numpy as np
import pytest

from oft_control.errors import ResultError
from oft_control.results import SimResult, compute_metrics, load_result, save_result


def _result(err_profile):
    t = np.linspace(0, 10, 1001)
    n = 2
    qd = np.zeros((t.size, n))
    q = qd - err_profile(t)[:, None] * np.array([1.0, 0.5])
    tau = np.column_stack([np.full(t.size, 100.0), np.where(t > 9, 20.0, 5.0)])
    lim = np.array([150.0, 15.0])
    return SimResult(t=t, q=q, v=np.zeros_like(q), q_desired=qd, qd_desired=qd.copy(),
                     tau_cmd=tau, tau_applied=np.clip(tau, -lim, lim),
                     theta_hat=np.ones((t.size, 5)), filter_output=np.zeros((t.size, n)),
                     controller_state=np.zeros((t.size, 7)), theta_true=np.arange(5.0),
                     torque_limit=lim, joint_names=["a", "b"], config={"x": 1})


def test_metrics_definitions():
    """settle = last time |q̃| ≥ 1e-3 (here 3.0 s); final = max |q̃| over the last 2 s; clipped 10 %."""
    r = _result(lambda t: np.where(t <= 3.0, 1e-2, 1e-4))
    m = compute_metrics(r)
    assert m["settling_time_s"] == pytest.approx(3.0)
    assert m["final_error_rad"] == pytest.approx(1e-4)
    assert m["max_error_after_5s_rad"] == pytest.approx(1e-4)
    assert m["saturated_fraction"] == pytest.approx(100 / 1001)
    assert m["peak_torque_applied_Nm"] == [100.0, 15.0]
    assert m["peak_torque_cmd_Nm"] == [100.0, 20.0]


def test_never_settled_is_none():
    """An error still ≥ 1e-3 rad at the end gives settling_time_s = None."""
    assert compute_metrics(_result(lambda t: 0 * t + 2e-3))["settling_time_s"] is None


def test_round_trip(tmp_path):
    """save → load returns equal arrays and metadata; the npz holds no object arrays."""
    r = _result(lambda t: 1e-3 * np.exp(-t))
    save_result(r, tmp_path / "run")
    back = load_result(tmp_path / "run")
    for name in ("t", "q", "tau_cmd", "theta_hat", "controller_state", "torque_limit"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name))
    assert back.joint_names == ["a", "b"] and back.config == {"x": 1}
    with np.load(tmp_path / "run" / "result.npz", allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)
    keys = json.loads((tmp_path / "run" / "summary.json").read_text())
    for k in ("final_error_rad", "settling_time_s", "max_error_after_5s_rad", "peak_torque_cmd_Nm",
              "peak_torque_applied_Nm", "torque_limit_Nm", "saturated_fraction", "theta_true",
              "theta_hat_final", "status"):
        assert k in keys


def test_crash_while_writing_leaves_nothing(tmp_path):
    """A failure inside the write (here in the figures step) leaves no folder and no temp folder."""
    def broken(result, folder):
        (folder / "half.png").write_text("x")
        raise RuntimeError("disk full")
    with pytest.raises(RuntimeError):
        save_result(_result(lambda t: t), tmp_path / "run", figures=broken)
    assert list(tmp_path.iterdir()) == []


def test_overwrite_rules(tmp_path):
    """An earlier result is replaced; a folder with other files or a file is refused, untouched."""
    save_result(_result(lambda t: t), tmp_path / "run")
    save_result(_result(lambda t: 2 * t), tmp_path / "run")
    assert load_result(tmp_path / "run").q[-1, 0] == pytest.approx(-20.0)
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    with pytest.raises(ResultError, match="not an oft_control result"):
        save_result(_result(lambda t: t), other)
    assert (other / "thesis.tex").read_text() == "precious"
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ResultError, match="is a file"):
        save_result(_result(lambda t: t), tmp_path / "afile")


def test_load_missing_or_corrupt(tmp_path):
    """A missing folder, a folder without summary.json, or a truncated npz give a ResultError."""
    with pytest.raises(ResultError, match="does not exist"):
        load_result(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ResultError, match="not an oft_control result"):
        load_result(tmp_path / "empty")
    save_result(_result(lambda t: t), tmp_path / "run")
    data = (tmp_path / "run" / "result.npz").read_bytes()
    (tmp_path / "run" / "result.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ResultError, match="corrupt"):
        load_result(tmp_path / "run")
