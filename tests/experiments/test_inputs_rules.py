"""Issue 17 for experiments: every file a run reads is in its digest (the ``[plant] urdf``), a
relative preset_file is relative to the experiment file whether it comes from
``[[controllers]]`` or a sweep value, a legacy-format run folder is redone, a sample period
longer than the run is refused by --list, and a Dask address that is not a working scheduler
is one clear error with a stated deadline."""

from __future__ import annotations

import json
import shutil
import socket
import threading
from pathlib import Path

import pytest

from oft_control.cli import main
from oft_control.errors import ConfigError
from oft_control.experiments import dask_client
from oft_control.experiments.runner import run_experiment
from oft_control.experiments.spec import expand_runs, load_experiment
from oft_control.results.provenance import robot_files_digest

ROOT = Path(__file__).resolve().parents[2]

PLANT = """
[experiment]
name = "p"
[simulation]
duration = 0.05
[plant]
urdf = "arms/plant.urdf"
[[controllers]]
name = "adaptive_oft"
label = "oft"
"""


def run(path: Path, out: Path, **kw):
    return run_experiment(path, output=out, figures=False, progress=False, **kw)


def test_editing_the_plant_urdf_makes_runs_stale(tmp_path, monkeypatch):
    """A link mass of the [plant] urdf 10 → 11 kg: the finished run is redone (1 executed,
    0 skipped) and the run digest records the new file's digest."""
    (tmp_path / "arms").mkdir()
    plant = tmp_path / "arms" / "plant.urdf"
    shutil.copy(ROOT / "urdf" / "two_link.urdf", plant)
    path = tmp_path / "p.toml"
    path.write_text(PLANT)
    monkeypatch.chdir(tmp_path / "arms")                   # relative to the file, not here
    out = tmp_path / "out"
    assert run(path, out).executed == 1
    assert run(path, out).executed == 0
    plant.write_text(plant.read_text().replace('<mass value="10"/>', '<mass value="11"/>', 1))
    report = run(path, out)
    assert (report.executed, report.skipped) == (1, 0)
    first = expand_runs(load_experiment(path))[0]
    assert first.inputs["plant_urdf_digest"] == robot_files_digest(plant)
    assert first.document["plant"]["urdf"] == str(plant.resolve())     # absolute: any worker


SWEPT = """
[experiment]
name = "s"
[simulation]
duration = 0.05
[[controllers]]
name = "adaptive_oft"
label = "oft"
preset_file = "presets/a.toml"
[sweep]
"controllers.oft.preset_file" = ["presets/a.toml", "presets/b.toml"]
"""


def test_a_swept_preset_file_is_relative_to_the_experiment_file(tmp_path, monkeypatch):
    """From a folder with its own presets/a.toml, both the sweep values and [[controllers]]
    name the experiment's presets (and their digests are the experiment's files')."""
    import hashlib

    exp = tmp_path / "exp"
    (exp / "presets").mkdir(parents=True)
    for name, preset in (("a", "recommended"), ("b", "high_gamma")):
        shutil.copy(ROOT / "oft_control" / "presets" / f"{preset}.toml",
                    exp / "presets" / f"{name}.toml")
    (exp / "s.toml").write_text(SWEPT)
    here = tmp_path / "here"
    (here / "presets").mkdir(parents=True)
    shutil.copy(ROOT / "oft_control" / "presets" / "seed.toml", here / "presets" / "a.toml")
    monkeypatch.chdir(here)
    runs = expand_runs(load_experiment(exp / "s.toml"))
    used = [r.document["controllers"][0]["preset_file"] for r in runs]
    assert used == [str((exp / "presets" / n).resolve()) for n in ("a.toml", "b.toml")]
    for r, n in zip(runs, ("a.toml", "b.toml")):
        digest = hashlib.sha256((exp / "presets" / n).read_bytes()).hexdigest()
        assert list(r.inputs["preset_files"].values()) == [digest]


def test_a_legacy_run_folder_is_redone_not_trusted(tmp_path):
    """A finished run doctored into format 1 (digests and manifest removed, final error
    divided by 100): resume redoes it and the index holds the recomputed value."""
    from oft_control.results.storage import MANIFEST

    path = tmp_path / "p.toml"
    path.write_text(PLANT.replace('[plant]\nurdf = "arms/plant.urdf"\n', ""))
    out = tmp_path / "out"
    run(path, out)
    folder = out / "runs" / "00000-oft"
    summary = json.loads((folder / "summary.json").read_text())
    truth = summary["final_error_rad"]
    summary.update(format_version=1, final_error_rad=truth / 100)
    summary.pop("result_npz_sha256")
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / MANIFEST).unlink()
    report = run(path, out)
    assert (report.executed, report.skipped) == (1, 0)
    assert report.rows[0]["final_error_rad"] == pytest.approx(truth, rel=1e-12)
    assert "| n/a (< 2 s run) |" in report.table        # 0.05 s runs have no settling time


def test_list_refuses_a_sample_period_longer_than_the_run(tmp_path, capsys):
    """sample_rate_hz = 1e-20 (and 0.5 Hz for a 0.05 s run): --list exits 2 in one line."""
    for rate in ("1e-20", "0.5"):
        path = tmp_path / "p.toml"
        path.write_text(PLANT.replace('[plant]\nurdf = "arms/plant.urdf"\n',
                                      f"[sensor]\nsample_rate_hz = {rate}\n"))
        code = main(["experiment", str(path), "--list"])
        err = capsys.readouterr().err
        assert code == 2 and "longer than the run" in err and err.count("\n") == 1, err


def _listener(answer: bytes | None):
    """A loopback service that accepts and sends `answer` (None: says nothing)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            held.append(conn)
            if answer:
                conn.sendall(answer)
    threading.Thread(target=serve, daemon=True).start()
    return srv, f"tcp://127.0.0.1:{srv.getsockname()[1]}"


def test_a_silent_listener_fails_after_the_stated_deadline(monkeypatch):
    """Accepts and never answers: ConfigError naming the handshake deadline (0.3 s here)."""
    monkeypatch.setattr(dask_client, "HANDSHAKE_TIMEOUT_S", 0.3)
    srv, address = _listener(None)
    with srv, pytest.raises(ConfigError, match="sent no Dask handshake within 0.3 s"):
        dask_client.probe_scheduler(address, handshake_timeout=0.3)


def test_a_banner_is_not_read_as_a_frame_length(tmp_path, capsys):
    """An SSH banner at --scheduler: exit 2, one line, nothing allocated, no folder made."""
    srv, address = _listener(b"SSH-2.0-OpenSSH_9.2\r\n")
    path = tmp_path / "p.toml"
    path.write_text(PLANT.replace('[plant]\nurdf = "arms/plant.urdf"\n', ""))
    with srv:
        code = main(["experiment", str(path), "--out", str(tmp_path / "out"), "--scheduler",
                     address])
    err = capsys.readouterr().err
    assert code == 2 and "is not a Dask scheduler" in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


def test_bad_addresses_are_one_clear_error():
    """A closed port and a malformed address: ConfigError, no traceback, no wait."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]                       # closed once the block ends
    with pytest.raises(ConfigError, match="cannot reach"):
        dask_client.probe_scheduler(f"tcp://127.0.0.1:{port}")
    with pytest.raises(ConfigError, match="expected an address like tcp://host:8786"):
        dask_client.probe_scheduler("tcp://nohost")


def test_a_scheduler_without_workers_fails_after_the_stated_deadline():
    """A real scheduler with no worker: ConfigError after the worker deadline (1 s here)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cl:
        with pytest.raises(ConfigError, match="has no worker after 1 s"):
            dask_client.connect(cl.scheduler_address, worker_timeout=1)


def test_runs_stop_with_an_error_when_the_scheduler_has_no_worker():
    """Runs waiting on a scheduler without workers: `completed` raises after the worker
    deadline (1 s) naming how many runs are not done; with a worker every run is yielded,
    in submission order (3, 7, 11)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        futures = [client.submit(sum, [k, 1], pure=False) for k in range(2)]
        with pytest.raises(ConfigError, match="no worker for 1 s with 2 runs not done"):
            list(dask_client.completed(client, futures, worker_timeout=1, poll=0.2))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        futures = [client.submit(sum, [k, k + 1, 2], pure=False) for k in (0, 2, 4)]
        assert [f.result() for f in dask_client.completed(client, futures, poll=0.2)] == \
            [3, 7, 11]
