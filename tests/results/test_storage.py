"""Results folders: metrics definitions, round trip without pickles, atomic writes, overwrite
rules, recovery after a killed save, and verified loads."""

import errno
import hashlib
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from oft_control.results import atomic
from oft_control.errors import ResultError
from oft_control.results.storage import MANIFEST, MAX_LOAD_BYTES, check_output_folder, claim_result_folder, compute_metrics, load_result, save_result
from oft_control.results.sim_result import SimResult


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
    """An earlier result is replaced with overwrite=True; a folder with other files or a file
    is refused, untouched."""
    save_result(_result(lambda t: t), tmp_path / "run")
    save_result(_result(lambda t: 2 * t), tmp_path / "run", overwrite=True)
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


# --- data safety: what a save replaces, recovery after a kill, verified loads ---------------

ROOT = Path(__file__).resolve().parents[2]


def _snapshot(folder: Path) -> dict:
    """Every file under `folder` (relative path → bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_folder_with_a_copied_summary_is_refused_byte_for_byte(tmp_path):
    """A project folder holding src/main.py and a copied result summary.json is not replaced."""
    save_result(_result(lambda t: t), tmp_path / "run")
    project = tmp_path / "project"
    (project / "src").mkdir(parents=True)
    (project / "src" / "main.py").write_text("x\n")
    (project / "summary.json").write_bytes((tmp_path / "run" / "summary.json").read_bytes())
    before = _snapshot(project)
    with pytest.raises(ResultError, match="did not write: src"):
        save_result(_result(lambda t: 2 * t), project)
    assert _snapshot(project) == before


def test_notes_added_to_a_result_are_kept_byte_for_byte(tmp_path):
    """A user's notes.txt inside a real result folder: the replacement is refused, naming it."""
    folder = save_result(_result(lambda t: t), tmp_path / "run")
    (folder / "notes.txt").write_text("seen on the rig\n")
    before = _snapshot(folder)
    with pytest.raises(ResultError, match="notes.txt"):
        save_result(_result(lambda t: 2 * t), folder)
    assert _snapshot(folder) == before


def test_manifest_lists_exactly_the_written_files(tmp_path):
    """manifest.json lists result.npz, summary.json and the figure, with their SHA-256."""
    def one_figure(result, folder):
        (folder / "plot.png").write_bytes(b"png")
    folder = save_result(_result(lambda t: t), tmp_path / "run", figures=one_figure)
    files = json.loads((folder / MANIFEST).read_text())["files"]
    assert sorted(files) == ["plot.png", "result.npz", "summary.json"]
    assert files["plot.png"]["sha256"] == hashlib.sha256(b"png").hexdigest()
    assert sorted(p.name for p in folder.iterdir()) == [MANIFEST, "plot.png", "result.npz",
                                                        "summary.json"]


def test_unique_folder_creation_is_exclusive(tmp_path):
    """A name another process already created is never reused: the next one gets ``-2``, ``-3``."""
    (tmp_path / "run-20261214-234000").mkdir()
    a = claim_result_folder(tmp_path / "run-20261214-234000")
    b = claim_result_folder(tmp_path / "run-20261214-234000")
    assert (a.name, b.name) == ("run-20261214-234000-2", "run-20261214-234000-3")


_CHILD = r"""
import os, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from oft_control.results import atomic
from oft_control.results import storage as results
from oft_control.results.sim_result import SimResult
from oft_control.results.storage import save_result
t = np.linspace(0, 1, 11); z = np.zeros((11, 2))
r = SimResult(t=t, q=z + 7.0, v=z, q_desired=z, qd_desired=z, tau_cmd=z, tau_applied=z,
              theta_hat=np.zeros((11, 0)), filter_output=z, controller_state=z,
              theta_true=np.zeros(0), torque_limit=np.ones(2))
mode = sys.argv[3]
if mode == "die_between_renames":
    real = os.rename
    def rename(src, dst):
        if ".partial-" in str(src) and not os.path.exists(dst):
            os._exit(9)          # killed after the old result was moved aside
        real(src, dst)
    atomic.os.rename = rename
    atomic.USE_EXCHANGE = False
    save_result(r, sys.argv[2], overwrite=True)
elif mode == "die_after_exchange":
    def die(path):
        os._exit(9)              # killed after the swap, before the old result is deleted
    atomic._remove_folder = die
    save_result(r, sys.argv[2], overwrite=True)
else:
    def hang(result, folder):
        (folder / "half.png").write_bytes(b"half")
        print("writing", flush=True)
        time.sleep(60)
    save_result(r, sys.argv[2], figures=hang)
"""


def _child(target: Path, mode: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _CHILD, str(ROOT), str(target), mode],
                            stdout=subprocess.PIPE, text=True)


def test_kill_between_the_two_renames_is_recovered(tmp_path):
    """Without an atomic swap, a writer killed after moving the old result aside: the next load
    restores the old result, byte for byte, and leaves nothing hidden."""
    target = save_result(_result(lambda t: t), tmp_path / "run")
    before = _snapshot(target)
    proc = _child(target, "die_between_renames")
    assert proc.wait(120) == 9
    assert not target.exists()                               # the state the kill left
    assert any(".old-" in p.name for p in tmp_path.iterdir())
    back = load_result(target)
    assert back.q[-1, 0] == pytest.approx(-10.0)             # the old result, not the new one
    assert _snapshot(target) == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]   # nothing hidden left


@pytest.mark.skipif(not atomic.USE_EXCHANGE, reason="renameat2 is Linux-only")
def test_kill_after_the_atomic_swap_leaves_the_new_result(tmp_path):
    """With renameat2(RENAME_EXCHANGE) the target is never missing: killed right after the
    swap, the target is the new result (q = 7) and the next load deletes the old copy."""
    target = save_result(_result(lambda t: t), tmp_path / "run")
    proc = _child(target, "die_after_exchange")
    assert proc.wait(120) == 9
    assert len(list(tmp_path.iterdir())) == 2                # run + the old one, hidden
    assert load_result(target).q[-1, 0] == 7.0
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGHUP])
def test_partial_folder_of_a_killed_save_is_removed_by_the_next(tmp_path, sig):
    """SIGKILL/SIGTERM/SIGHUP mid-save leave a .partial- folder; the next save removes it, and
    only it: a look-alike without our marker and a live writer's folder stay."""
    target = tmp_path / "run"
    proc = _child(target, "hang")
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(sig)
    proc.wait(30)
    partial = [p for p in tmp_path.iterdir() if ".partial-" in p.name]
    assert len(partial) == 1 and (partial[0] / atomic.PARTIAL_MARKER).is_file()
    lookalike = tmp_path / partial[0].name.replace(partial[0].name[-8:], "0" * 8)
    lookalike.mkdir()
    (lookalike / "mine.txt").write_text("keep")
    live = tmp_path / atomic.hidden_name("run", "partial")      # this process: alive
    live.mkdir()
    (live / atomic.PARTIAL_MARKER).write_text(str(os.getpid()))
    save_result(_result(lambda t: t), target)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted(["run", lookalike.name, live.name])
    assert (lookalike / "mine.txt").read_text() == "keep"


def test_old_folder_of_an_earlier_version_is_restored(tmp_path):
    """oft_control ≤ 0.x named the moved-aside result ``.run.old-PID``: with the target missing
    and that PID dead, the next save puts it back and then replaces it as a result."""
    target = save_result(_result(lambda t: t), tmp_path / "run")
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    os.rename(target, tmp_path / f".run.old-{int(proc.stdout)}")
    check_output_folder(target, overwrite=True)
    assert load_result(target).q[-1, 0] == pytest.approx(-10.0)
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_sweep_repairs_every_result_in_a_folder(tmp_path):
    """A runs/ folder after killed writers (dead PID): a result moved aside is put back, a
    moved-aside copy of a present result and a marked partial are deleted, a user's folder stays."""
    from oft_control.results.storage import recover_results

    dead = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True).stdout)
    a = save_result(_result(lambda t: t), tmp_path / "a")
    b = save_result(_result(lambda t: 2 * t), tmp_path / ("b" * 200))
    a_bytes = _snapshot(a)
    moved = tmp_path / atomic.hidden_name("a", "old").replace(f"-{os.getpid()}-", f"-{dead}-")
    os.rename(a, moved)
    copy = tmp_path / atomic.hidden_name(b.name, "old").replace(f"-{os.getpid()}-", f"-{dead}-")
    shutil.copytree(b, copy)
    partial = tmp_path / atomic.hidden_name(b.name, "partial").replace(f"-{os.getpid()}-",
                                                                       f"-{dead}-")
    partial.mkdir()
    (partial / atomic.PARTIAL_MARKER).write_text(str(dead))
    (tmp_path / "mine").mkdir()
    recover_results(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["a", b.name, "mine"])
    assert _snapshot(a) == a_bytes


def test_disk_full_is_a_result_error_and_keeps_the_old_result(tmp_path, monkeypatch):
    """ENOSPC while writing: ResultError naming the folder; the earlier result stays as it was."""
    target = save_result(_result(lambda t: t), tmp_path / "run")
    before = _snapshot(target)

    def full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(atomic, "write_all", full)
    with pytest.raises(ResultError, match=r"run'.*No space left on device"):
        save_result(_result(lambda t: 2 * t), target, overwrite=True)
    assert _snapshot(target) == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_name_length_limits(tmp_path):
    """A 256-byte name is refused up front; a 250-byte one (temporary name > 255) is written."""
    with pytest.raises(ResultError, match="256 bytes long.*at most 255"):
        save_result(_result(lambda t: t), tmp_path / ("a" * 256))
    folder = save_result(_result(lambda t: t), tmp_path / ("b" * 250))
    assert load_result(folder).q.shape == (1001, 2)


def test_unwritable_output_is_refused_before_anything(tmp_path):
    """An output under /proc cannot be created: a ResultError naming it, at check time."""
    with pytest.raises(ResultError, match="/proc"):
        check_output_folder(Path("/proc/x"))


def test_summary_has_no_nan_and_loads_back(tmp_path):
    """NaN wall time and an all-NaN torque column are written as null (strict JSON) and read back as NaN."""
    r = _result(lambda t: t)
    r.tau_cmd[:, 1] = np.nan
    folder = save_result(r, tmp_path / "run")

    def refuse(token):
        raise AssertionError(f"non-standard JSON constant {token}")
    summary = json.loads((folder / "summary.json").read_text(), parse_constant=refuse)
    assert summary["wall_time_s"] is None and summary["peak_torque_cmd_Nm"] == [100.0, None]
    assert np.isnan(load_result(folder).wall_time_s)


def _rewrite_summary(folder: Path, **changes) -> None:
    path = folder / "summary.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))


@pytest.mark.parametrize("changes, message", [
    ({"final_error_rad": 1e-9}, "final_error_rad is 1e-09 in the summary but 2.0 from the arrays"),
    ({"wall_time_s": "fast"}, "wall_time_s = 'fast' is invalid; expected a number"),
    ({"status": "great"}, "status = 'great' is invalid"),
    ({"result_npz_sha256": "0" * 64}, "does not match"),
])
def test_hand_edited_summary_is_refused(tmp_path, changes, message):
    """A summary.json edited by hand (metric, wall time, status, digest) is a ResultError."""
    folder = save_result(_result(lambda t: 0.2 * t), tmp_path / "run")
    _rewrite_summary(folder, **changes)
    with pytest.raises(ResultError, match=message):
        load_result(folder)


def test_edited_configuration_is_refused(tmp_path):
    """An edit the metrics cannot see (the recorded config) is caught by manifest.json's SHA-256."""
    folder = save_result(_result(lambda t: t), tmp_path / "run")
    _rewrite_summary(folder, config={"x": 2})
    with pytest.raises(ResultError, match="summary.json was changed after it was written"):
        load_result(folder)


def test_result_npz_of_another_run_is_refused(tmp_path):
    """Copying another run's result.npz into a folder is caught by the recorded SHA-256."""
    a = save_result(_result(lambda t: t), tmp_path / "a")
    b = save_result(_result(lambda t: 2 * t), tmp_path / "b")
    (a / "result.npz").write_bytes((b / "result.npz").read_bytes())
    with pytest.raises(ResultError, match="SHA-256"):
        load_result(a)


def _replace_npz(folder: Path, members: dict) -> None:
    """Rewrite result.npz with raw .npy members and record its new digest (a consistent forgery)."""
    path = folder / "result.npz"
    with zipfile.ZipFile(path) as zf:
        raw = {n: zf.read(n) for n in zf.namelist()}
    raw.update(members)
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in raw.items():
            zf.writestr(name, data)
    _rewrite_summary(folder, result_npz_sha256=hashlib.sha256(path.read_bytes()).hexdigest())


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def test_complex_positions_are_refused(tmp_path):
    """A complex-valued q in result.npz: ResultError naming q and its dtype."""
    folder = save_result(_result(lambda t: t), tmp_path / "run")
    _replace_npz(folder, {"q.npy": _npy(np.zeros((1001, 2), dtype=complex))})
    with pytest.raises(ResultError, match="q has dtype complex128"):
        load_result(folder)


def test_array_larger_than_the_load_limit_is_refused_unread(tmp_path):
    """A q whose header declares 200e6 × 2 float64 (3.2 GB) is refused from the header alone."""
    folder = save_result(_result(lambda t: t), tmp_path / "run")
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (200_000_000, 2)})
    _replace_npz(folder, {"q.npy": header.getvalue()})
    assert 3.2e9 > MAX_LOAD_BYTES
    with pytest.raises(ResultError, match=r"declares 3\.2 GB.*q: shape \(200000000, 2\)"):
        load_result(folder)
