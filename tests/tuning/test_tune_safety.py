"""What `oft tune` promises about files and studies: a user's files are never replaced (checked
byte for byte), the outputs are one unit, the study is locked for one process (checked with
the holder's PID in the process table), a killed tune's leftovers (Optuna's lock, a cut
journal line) never hang or break a resume, a journal oft did not write is never appended to,
sizes and seeds are bounded, and the fingerprint follows the files' contents."""

import dataclasses
import errno
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from oft_control.cli import main
from oft_control.errors import ConfigError
from oft_control.experiments.run_spec import RunSpec
from oft_control.simulation import SensorModel
from oft_control.tuning import objective, outputs, study_folder
from oft_control.tuning.study import TuneRequest, differences, prepare, run_study

ROOT = Path(__file__).resolve().parents[2]
SPEC = RunSpec(theta0_scale=0.0, duration=2.0, sensor=SensorModel(1000.0, 65536, 1e-4))
TINY = ["tune", "two_link", "--trials", "2", "--batch", "2", "--monte-carlo", "2",
        "--duration", "1", "--no-progress"]


def _request(tmp_path, **kw):
    args = dict(spec=SPEC, trials=2, batch=2, monte_carlo=2, study_dir=tmp_path / "study")
    args.update(kw)
    return TuneRequest(**args)


def _complete(folder: Path) -> list:
    from optuna.trial import TrialState
    import optuna

    with study_folder.hold(folder):
        storage = study_folder.storage(folder)
        study = optuna.load_study(study_name="oft-tune", storage=storage)
        return [(t.number, t.value) for t in study.get_trials(states=(TrialState.COMPLETE,))]


@pytest.fixture
def no_simulation(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("simulated")
    monkeypatch.setattr(objective, "_member_batch", refuse)


# --- a user's files -------------------------------------------------------------------------

@pytest.mark.parametrize("out, mine", [
    ("notes.toml", ["notes.toml", "notes.md", "notes_convergence.png"]),
    ("notes.toml", ["notes.md"]),
    ("README.toml", ["README.md"]),
])
def test_user_files_beside_out_are_never_replaced(tmp_path, capsys, no_simulation, out, mine):
    """Each of the user's files is named, exit 2 before any simulation, every byte kept,
    and no study folder is created."""
    for name in mine:
        (tmp_path / name).write_bytes(b"my own " + name.encode() + b"\n\x00\xff")
    code = main([*TINY, "--out", str(tmp_path / out)])
    err = capsys.readouterr().err
    assert code == 2 and "oft did not write" in err and "Traceback" not in err
    for name in mine:
        assert str(tmp_path / name) in err
        assert (tmp_path / name).read_bytes() == b"my own " + name.encode() + b"\n\x00\xff"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(mine)


def _unit(study, out, tag: bytes) -> dict:
    contents = {"figure": b"png " + tag, "report": b"md " + tag, "preset": b"toml " + tag}
    with study_folder.hold(study):
        return outputs.write_unit(out, study, contents, trials=len(tag))


def test_outputs_are_replaced_only_while_they_are_oft_bytes(tmp_path):
    """oft's own outputs are replaced; one edited byte in the preset and it is refused, the
    edit kept."""
    study, out = tmp_path / "p.study", tmp_path / "p.toml"
    _unit(study, out, b"4")
    _unit(study, out, b"40")
    assert out.read_bytes() == b"toml 40" and out.with_suffix(".md").read_bytes() == b"md 40"
    out.write_bytes(b"toml 40 # my note")
    with pytest.raises(ConfigError, match="p.toml'.* oft did not write it"):
        _unit(study, out, b"400")
    assert out.read_bytes() == b"toml 40 # my note"
    assert tmp_path.joinpath("p_convergence.png").read_bytes() == b"png 40"


def test_a_kill_between_the_renames_is_finished_by_the_next_start(tmp_path, monkeypatch):
    """A 4-trial unit, then a 40-trial one killed after its first rename (figure new, report
    and preset old): the next start renames the pending files in — all three are 40's."""
    study, out = tmp_path / "p.study", tmp_path / "p.toml"
    _unit(study, out, b"4")
    real = os.replace

    def killed(src, dst):              # the record and the figure are in place, then a kill
        if Path(dst).name == "p.md":
            raise KeyboardInterrupt("SIGKILL stand-in")
        real(src, dst)
    monkeypatch.setattr(outputs.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        _unit(study, out, b"40")
    monkeypatch.setattr(outputs.os, "replace", real)
    assert tmp_path.joinpath("p_convergence.png").read_bytes() == b"png 40"
    assert out.read_bytes() == b"toml 4"
    with study_folder.hold(study):
        outputs.finish_pending(out, study)
    assert [tmp_path.joinpath(n).read_bytes() for n in ("p_convergence.png", "p.md", "p.toml")] \
        == [b"png 40", b"md 40", b"toml 40"]
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]


# --- the study lock, a killed tune's leftovers ----------------------------------------------

HOLDER = ("import sys, time; from oft_control.tuning import study_folder as f; "
          "c = f.hold(sys.argv[1]); c.__enter__(); print('held', flush=True); time.sleep(60)")


def test_a_second_tune_on_a_held_study_refuses_naming_the_pid(tmp_path, capsys):
    """Another process holds p.study: `oft tune` exits 2 at once naming its PID (alive in the
    process table); once that holder is SIGKILLed the study is free again."""
    folder = tmp_path / "p.study"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], env=env,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        start = time.perf_counter()
        code = main([*TINY, "--out", str(tmp_path / "p.toml")])
        err = capsys.readouterr().err
        assert code == 2 and f"in use by another oft tune (PID {holder.pid})" in err
        assert time.perf_counter() - start < 30
        assert Path(f"/proc/{holder.pid}").exists()
    finally:
        holder.kill()
        holder.wait()
    assert not Path(f"/proc/{holder.pid}").exists()
    with study_folder.hold(folder):
        assert study_folder.holds(folder)


def test_a_stale_optuna_lock_with_a_relative_target_does_not_hang(tmp_path, monkeypatch):
    """The symlink lock a SIGKILLed tune left, pointing at a relative path that resolves to
    nothing: the resume removes it and completes its trials."""
    monkeypatch.chdir(tmp_path)
    request = _request(tmp_path, study_dir=Path("study"))
    run_study(prepare(request), progress=False)
    os.symlink("study/journal.log", "study/journal.log.lock")      # as Optuna leaves it
    start = time.perf_counter()
    result = run_study(prepare(dataclasses.replace(request, trials=4)), progress=False)
    assert result.trials == 4 and time.perf_counter() - start < 60
    assert not os.path.lexists("study/journal.log.lock")


def test_a_read_only_study_is_refused_with_a_clear_message(tmp_path, monkeypatch):
    """EROFS on the lock (a study on a read-only file system): one message naming the
    folder and what to do."""
    folder = tmp_path / "study"
    folder.mkdir()
    real = os.open

    def read_only(path, flags, *a):
        if str(path).endswith(".oft-lock"):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real(path, flags, *a)
    monkeypatch.setattr(os, "open", read_only)
    with pytest.raises(ConfigError, match=r"cannot be written \(Read-only file system\): a "
                                          r"study appends every trial.*--study-dir COPY"):
        run_study(prepare(_request(tmp_path)), progress=False)


# --- the journal ------------------------------------------------------------------------------

def test_a_cut_last_line_is_removed_and_the_study_resumes(tmp_path):
    """A kill mid-append leaves half a line (and NULs): the resume drops it, keeps every
    whole entry, and the study ends with the asked total."""
    request = _request(tmp_path)
    run_study(prepare(request), progress=False)
    journal = tmp_path / "study" / "journal.log"
    before = _complete(tmp_path / "study")
    whole = journal.read_bytes()
    journal.write_bytes(whole + b'{"op_code": 5, "worker_id": "x", "tri' + b"\x00" * 16)
    result = run_study(prepare(dataclasses.replace(request, trials=4)), progress=False)
    assert result.trials == 4
    assert journal.read_bytes().startswith(whole) and set(before) <= set(_complete(
        tmp_path / "study"))


@pytest.mark.parametrize("damage, message", [
    (lambda b: b.replace(b"\n", b"\ngarbage line\n", 1), "line 2 of journal.log is not"),
    (lambda b: b[:40] + b"\n" + b[40:], "line 1 of journal.log is not"),
    (lambda b: b + b"\x00" * 8 + b"\n", "is not a study journal entry"),
    (lambda b: b + bytes(range(256)) + b"\n", "is not a study journal entry"),
    (lambda b: b + b'{"op_code": 5}\n', "cannot be replayed"),
])
def test_a_corrupt_journal_is_refused_and_left_as_it_is(tmp_path, damage, message):
    request = _request(tmp_path)
    run_study(prepare(request), progress=False)
    journal = tmp_path / "study" / "journal.log"
    journal.write_bytes(damage(journal.read_bytes()))
    broken = journal.read_bytes()
    with pytest.raises(ConfigError, match=message):
        run_study(prepare(dataclasses.replace(request, trials=4)), progress=False)
    assert journal.read_bytes() == broken


def test_a_journal_oft_did_not_create_is_never_appended_to(tmp_path, no_simulation):
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "journal.log").write_bytes(b'{"op_code": 0, "study_name": "mine"}\n')
    with pytest.raises(ConfigError, match="journal.log that oft did not create"):
        run_study(prepare(_request(tmp_path)), progress=False)
    assert (folder / "journal.log").read_bytes() == b'{"op_code": 0, "study_name": "mine"}\n'
    assert sorted(p.name for p in folder.iterdir()) == [".oft-lock", "journal.log"]


# --- sizes, seeds, fingerprint ---------------------------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["--monte-carlo", "10000000"], "more than 1000"),
    (["--monte-carlo", str(2 ** 64)], "more than 1000"),
    (["--batch", "100000000", "--trials", "100000000"], "more than"),
    (["--trials", "100000", "--monte-carlo", "1000"], "at most 10,000,000 per study"),
    (["--seed", "4294967296"], "not a seed: expected a whole number in 0 … 2**32 − 1"),
])
def test_sizes_and_seeds_are_bounded_before_anything_is_built(tmp_path, capsys, args,
                                                               message, no_simulation):
    start = time.perf_counter()
    try:
        code = main([*TINY, "--out", str(tmp_path / "p.toml"), *args])
    except SystemExit as exc:            # argparse: usage line and exit 2
        code = exc.code
    assert code == 2 and message in capsys.readouterr().err
    assert time.perf_counter() - start < 10 and list(tmp_path.iterdir()) == []


def test_oft_run_takes_the_same_seed_range(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--seed", "4294967296", "--out", str(tmp_path / "r")])
    assert exc.value.code == 2 and "2**32 − 1" in capsys.readouterr().err
    from oft_control.cli.args import seed
    assert seed("4294967295") == 2 ** 32 - 1


def test_the_fingerprint_covers_every_runspec_field_and_file_contents(tmp_path):
    """Changing any RunSpec field changes the fingerprint (it is derived from the spec);
    the same URDF by another path does not, one edited mass does, named as a contents
    change."""
    import shutil

    shutil.copy(ROOT / "oft_control" / "urdf" / "two_link.urdf", tmp_path / "arm.urdf")
    base = RunSpec(robot=str(tmp_path / "arm.urdf"))
    theta0 = tmp_path / "theta0.json"
    theta0.write_text('{"parameter_names": [], "theta": []}')
    changed = {"trajectory": "home", "preset": "seed", "controller": "pd_fd",
               "theta0_scale": 0.5, "q0_offset": (0.1, 0.0), "duration": 3.0, "dt": 2e-3,
               "torque_limit": (100.0, 10.0), "home": (0.1, 0.2), "amplitude": 0.1,
               "gains": {"xi": 0.1}, "sensor": SensorModel(500.0),
               "plant": dataclasses.replace(base.plant, friction="cicese_two_link"),
               "adapt_friction": "viscous", "coulomb_smoothing": 0.02, "sizing_omega": 30.0,
               "preset_file": str(ROOT / "oft_control" / "presets" / "seed.toml"),
               "waypoints": ((0.0, (0.5, 0.5)), (1.0, (0.6, 0.4))), "smoothing": 0.2,
               "package_dirs": (str(tmp_path),), "lock_joints": {"joint2": 0.1},
               "theta0_file": str(theta0), "error_bound": 1.0, "log_every": 10,
               "backend": "numpy"}
    assert set(changed) == {f.name for f in dataclasses.fields(RunSpec)} - {"robot"}
    fp = _request(tmp_path, spec=base).fingerprint()
    for name, value in changed.items():
        other = _request(tmp_path, spec=dataclasses.replace(base, **{name: value}))
        assert differences(fp, other.fingerprint()), name
    os.chdir(tmp_path)
    try:
        same = _request(tmp_path, spec=RunSpec(robot="arm.urdf")).fingerprint()
    finally:
        os.chdir(ROOT)
    assert differences(fp, same) == []
    text = (tmp_path / "arm.urdf").read_text()
    (tmp_path / "arm.urdf").write_text(text.replace('<mass value="', '<mass value="1', 1))
    diff = differences(fp, _request(tmp_path, spec=base).fingerprint())
    assert len(diff) == 1 and diff[0].startswith("files.robot: the file's contents changed")


def test_a_resume_of_another_arm_file_is_refused_naming_the_file(tmp_path, no_simulation,
                                                                 monkeypatch):
    """The study's fingerprint is stored; an edited URDF makes the resume stop naming it."""
    from oft_control.tuning import study as study_module
    request = _request(tmp_path)
    task = prepare(request)
    with study_folder.hold(request.study_dir):
        study_module.open_study(request, task.space)
    monkeypatch.setattr(study_module, "file_digests",
                        lambda spec: {"robot": "0" * 16, "plant_urdf": None,
                                      "preset_file": None})
    with pytest.raises(ConfigError, match="resumed with other options: files.robot: the "
                                          "file's contents changed"):
        run_study(task, progress=False)


# --- an unsettled search, warnings of --verify and --gain ------------------------------------

def test_an_unsettled_search_exits_1_names_its_bounds_and_writes_nothing(tmp_path, capsys):
    """2 trials of 1 s cannot settle: exit 1, the reasons (the duration, the budget), no
    preset, report or figure; the study stays for a resume."""
    code = main([*TINY, "--out", str(tmp_path / "p.toml")])
    err = capsys.readouterr().err
    assert code == 1 and "no candidate settled on every member" in err
    assert "the duration: a run of 1 s" in err and "the budget: 2 trials" in err
    assert "nothing written" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.study"]


def test_a_settled_search_writes_a_preset_without_the_unsettled_mark(tmp_path, capsys,
                                                                     monkeypatch):
    """With every member settled (the score stubbed to a settled one): exit 0, the preset
    records written_by and the trial count, no `settled` key, and `oft run` reads it."""
    from oft_control.controllers import load_preset_file

    def settled_score(metrics, duration, headroom, margin):
        return objective.Score(0.5, 0.5, 1e-4, None, [1.0, 1.0], 0.1, 0.0, 0)
    monkeypatch.setattr(objective, "score", settled_score)
    out = tmp_path / "p.toml"
    assert main([*TINY, "--out", str(out)]) == 0
    preset = load_preset_file(out)
    assert preset.extra == {"written_by": "oft tune", "trials": 2}
    assert "NOT SETTLED" not in preset.description
    assert main([*TINY, "--trials", "4", "--out", str(out)]) == 0       # its own: replaced
    assert load_preset_file(out).extra["trials"] == 4


def _preset(path, robot, xi=0.2):
    path.write_text(f'[preset]\nname = "x"\ncontroller = "adaptive_oft"\n\n[tuned_for]\n'
                    f'robot = "{robot}"\n\n[gains]\nk_damping = 20.0\nk_stiffness = 20.0\n'
                    f'sigma = 10.0\nfilter_pole = 30.0\nfilter_gain = 90.0\n'
                    f'adaptation_gain = 10.0\nxi = {xi}\n')
    return path


def test_verify_warns_about_another_robot_and_the_xi_bound(tmp_path, capsys, caplog):
    """A scalar preset tuned for ur5 verified on two_link: the same robot warning as
    `oft run`; ξ = 0.5 ≥ A/B = 1/3: a warning naming the bound."""
    import logging

    path = _preset(tmp_path / "ur5.toml", "ur5", xi=0.5)
    with caplog.at_level(logging.WARNING):
        main([*TINY, "--verify", str(path)])
    text = " ".join(r.getMessage() for r in caplog.records)
    assert "robot: tuned for 'ur5', used with 'two_link'" in text
    assert "xi = 0.5 is not below min A/B = 0.3333" in text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert main(["run", "--duration", "0.2", "--no-plots", "--gain", "xi=0.5",
                     "--out", str(tmp_path / "r")]) == 0
    assert any("xi = 0.5 is not below min A/B = 0.3333" in r.getMessage()
               and "--gain" in r.getMessage() for r in caplog.records)


def test_a_preset_the_reader_would_refuse_is_never_written(tmp_path):
    """round_trip reads the text back with the preset reader: a value it refuses stops the
    write naming the key, and no file appears."""
    from oft_control.controllers.preset_files import PresetFile
    from oft_control.tuning.report import round_trip

    bad = PresetFile("p", "adaptive_oft", {"xi": 0.2}, tuned_for={"robot": 5})
    with pytest.raises(ConfigError, match="would not read back.*tuned_for.robot = 5"):
        round_trip(bad, tmp_path / "p.toml")
    good = PresetFile("p", "adaptive_oft", {"xi": 0.2}, tuned_for={"robot": "we\x1bird.urdf"},
                      extra={"written_by": "oft tune", "trials": 2, "settled": False})
    assert b"we\\u001bird.urdf" in round_trip(good, tmp_path / "p.toml")
    assert list(tmp_path.iterdir()) == []


def test_a_study_of_an_earlier_version_is_refused_not_mixed(tmp_path, no_simulation):
    """A fingerprint without file digests (oft_control ≤ 0.2) cannot vouch for the arm."""
    from oft_control.tuning import study as study_module
    request = _request(tmp_path)
    task = prepare(request)
    with study_folder.hold(request.study_dir):
        study = study_module.open_study(request, task.space)[1]
        old = {k: v for k, v in request.fingerprint().items() if k != "files"}
        study.set_user_attr("fingerprint", old)
    with pytest.raises(ConfigError, match="made by an earlier oft_control"):
        run_study(task, progress=False)


def test_a_search_refused_by_the_stability_bound_says_so(tmp_path, capsys, monkeypatch):
    """Sampled at 1 kHz with every candidate's bound stubbed to g* = 0.7: nothing is
    simulated, each trial records "stability bound g* = 0.7 < 1" (user attr and score), and
    the failed tune counts them under "the stability bound", exits 1 and writes nothing."""
    import optuna

    monkeypatch.setattr(objective.StabilityCheck, "factors", lambda self, gains: {"g*": 0.7})

    def no_simulation(*args, **kwargs):
        raise AssertionError("a refused candidate was simulated")
    monkeypatch.setattr(objective, "_member_batch", no_simulation)
    study_dir = tmp_path / "p.study"
    code = main([*TINY, "--sample-rate", "1000", "--out", str(tmp_path / "p.toml")])
    err = capsys.readouterr().err
    assert code == 1
    assert "the stability bound: 2 of 2 trials were refused before simulating" in err
    assert "lowest bound 0.7 < 1" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.study"]
    with study_folder.hold(study_dir):
        trials = optuna.load_study(study_name=study_folder.STUDY_NAME,
                                   storage=study_folder.storage(study_dir)).get_trials()
    assert [t.user_attrs["pruned"].startswith("stability bound g* = 0.7 < 1") for t in trials] \
        == [True, True]
    assert all(t.user_attrs["score"]["pruned"] == t.user_attrs["pruned"] for t in trials)


def test_write_unsettled_never_writes_gains_no_run_has_tried(tmp_path, capsys, monkeypatch):
    """With every candidate refused by the stability bound (stubbed g* = 0.7), even
    --write-unsettled writes no preset: its best was never simulated (exit 1, the reason named)."""
    monkeypatch.setattr(objective.StabilityCheck, "factors", lambda self, gains: {"g*": 0.7})
    code = main([*TINY, "--sample-rate", "1000", "--write-unsettled",
                 "--out", str(tmp_path / "p.toml")])
    err = capsys.readouterr().err
    assert code == 1
    assert "nothing written: the best candidate was not simulated (stability bound g* = 0.7" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.study"]
