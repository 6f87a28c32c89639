"""The resumable `oft tune` study: an interrupted study continues to the same total, a study
of another task is refused, and bad input fails before any simulation."""

import pytest

from oft_control.errors import ConfigError, OftError
from oft_control.experiments.run_spec import RunSpec
from oft_control.simulation import SensorModel
from oft_control.tuning import objective, study_folder
from oft_control.tuning.study import TuneRequest, open_study, prepare, run_study

SPEC = RunSpec(theta0_scale=0.0, duration=2.0, sensor=SensorModel(1000.0, 65536, 1e-4))


def _request(tmp_path, **kw):
    args = dict(spec=SPEC, trials=4, batch=2, monte_carlo=2, study_dir=tmp_path / "study")
    args.update(kw)
    return TuneRequest(**args)


def test_interrupted_study_resumes_to_the_same_total(tmp_path):
    """Interrupted after the first batch of 2 (of 4 trials), the second start evaluates only
    the 2 missing trials: 4 complete, the first two values unchanged."""
    task = prepare(_request(tmp_path))
    evaluated = []
    real = objective.Evaluator.scores

    def counting(self, gains):
        evaluated.append(len(gains))
        return real(self, gains)

    def stop(done, best):
        raise KeyboardInterrupt

    objective.Evaluator.scores = counting
    try:
        with pytest.raises(KeyboardInterrupt):
            run_study(task, on_batch=stop, progress=False)
        with study_folder.hold(task.request.study_dir):
            first = open_study(task.request, task.space)[1]
        values = [t.value for t in first.trials if t.value is not None]
        assert len(values) == 2
        result = run_study(prepare(_request(tmp_path)), progress=False)
    finally:
        objective.Evaluator.scores = real
    assert evaluated == [2, 2]
    assert result.trials == 4 and len(result.history) == 4
    with study_folder.hold(task.request.study_dir):
        study = open_study(task.request, task.space)[1]
    assert [t.value for t in study.trials[:2]] == values
    assert result.history == sorted(result.history, reverse=True)   # best so far never rises


def test_study_of_another_task_is_refused(tmp_path):
    run_study(prepare(_request(tmp_path, trials=2)), progress=False)
    other = _request(tmp_path, trials=2, monte_carlo=3)
    with pytest.raises(ConfigError, match=r"study of another task; resumed with other options: "
                                          r"monte_carlo: study 2, now 3; use another"):
        run_study(prepare(other), progress=False)


@pytest.mark.parametrize("kw, message", [
    (dict(monte_carlo=0), "monte carlo size 0: expected a whole number ≥ 1"),
    (dict(overrides={"gain": (1.0, 2.0)}), "'gain': unknown name"),
    (dict(error_margin=1.5), r"error margin 1.5: expected a fraction in \[0, 1\)"),
    (dict(spec=RunSpec(theta0_scale=0.0, duration=2.0, torque_limit=(150.0, 5.0))),
     "joint2 needs"),
])
def test_bad_input_fails_before_any_simulation(tmp_path, monkeypatch, kw, message):
    def no_simulation(*a, **k):
        raise AssertionError("simulated")
    monkeypatch.setattr(objective, "_member_batch", no_simulation)
    with pytest.raises(OftError, match=message):
        run_study(prepare(_request(tmp_path, **kw)), progress=False)
    assert not (tmp_path / "study").exists()


def test_killed_tune_resumes_to_the_same_total(tmp_path):
    """`oft tune` SIGKILLed after its first trials: started again with the same arguments it
    ends with exactly --trials complete trials, the ones done before the kill kept."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    from optuna.trial import TrialState

    root = Path(__file__).resolve().parents[2]
    argv = [sys.executable, "-m", "oft_control.cli", "tune", "two_link", "--trials", "40",
            "--batch", "2", "--monte-carlo", "2", "--duration", "2", "--no-progress",
            "--write-unsettled", "--out", "p.toml"]            # relative, as by default
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root)] + sys.path)}
    journal = tmp_path / "p.study" / "journal.log"

    def complete():
        if not journal.exists():
            return []
        storage = JournalStorage(JournalFileBackend(str(journal)))
        if "oft-tune" not in optuna.get_all_study_names(storage):
            return []
        study = optuna.load_study(study_name="oft-tune", storage=storage)
        return [(t.number, t.value) for t in study.get_trials(states=(TrialState.COMPLETE,))]

    proc = subprocess.Popen(argv, env=env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while len(complete()) < 2 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not Path(f"/proc/{proc.pid}").exists()
    before = complete()
    assert 2 <= len(before) < 40 and not (tmp_path / "p.toml").exists()
    done = subprocess.run(argv, check=False, env=env, cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode in (0, 1) and "Traceback" not in done.stderr, done.stderr
    after = complete()
    assert len(after) == 40 and set(before) <= set(after)
    assert (tmp_path / "p.toml").exists()
    assert not os.path.lexists(tmp_path / "p.study" / "journal.log.lock")


def test_auto_sampler_is_cmaes_from_three_batches_on(tmp_path):
    """cmaes is a dependency (no fallback): with batch 2, ``auto`` is CMA-ES from
    CMA_MIN_BATCHES · 2 = 6 trials on and TPE at 5; ``cmaes`` and ``tpe`` are kept as given."""
    import optuna

    from oft_control.tuning import study as study_module
    assert study_module.CMA_MIN_BATCHES == 3
    space = prepare(_request(tmp_path)).space
    picked = {(sampler, trials): study_module._sampler(_request(tmp_path, sampler=sampler,
                                                                trials=trials), space)
              for sampler, trials in [("auto", 6), ("auto", 5), ("cmaes", 4), ("tpe", 30)]}
    assert {k: v[0] for k, v in picked.items()} == {
        ("auto", 6): "cmaes", ("auto", 5): "tpe", ("cmaes", 4): "cmaes", ("tpe", 30): "tpe"}
    assert isinstance(picked["auto", 6][1], optuna.samplers.CmaEsSampler)
    assert isinstance(picked["auto", 5][1], optuna.samplers.TPESampler)
