"""The kernels compiled ahead of time (`simulation.kernels.ahead_of_time`): what they compute is
numba's JIT's, bit for bit, on every path that calls them; a run on them imports no numba; a
module of another key (an edited source) or a broken one is never used; the build writes a
whole module or none."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from oft_control.simulation.kernels import ahead_of_time as aot
from oft_control.simulation.warm import cache_is_cold, jit_kernels

BUILT = aot.load() is not None
needs_module = pytest.mark.skipif(
    not BUILT and os.environ.get("CI") != "true",
    reason="the ahead-of-time module is not built (python -m oft_control.simulation.warm)")


def test_ci_runs_on_the_built_module():
    """`make` builds the module for today's key; under CI its absence is a failure."""
    if os.environ.get("CI") != "true" and not BUILT:
        pytest.skip("not under CI and the module is not built")
    assert aot.entry_points().source == "ahead of time"


def _runs(**spec_fields):
    """The same run on the module's kernels and on numba's JIT: (aot result, jit result)."""
    from oft_control.experiments.run_spec import RunSpec, build_run, simulate_built
    from oft_control.model.plant_spec import PlantSpec
    from oft_control.simulation.sensor import SensorModel

    sensor = {k: spec_fields.pop(k) for k in ("sample_rate_hz", "encoder_counts_per_rev",
                                              "noise_std_rad", "delay_samples")
              if k in spec_fields}
    plant = {k: spec_fields.pop(k) for k in ("engine", "friction") if k in spec_fields}
    spec = RunSpec(**spec_fields, sensor=SensorModel(**sensor), plant=PlantSpec(**plant),
                   backend="numba")
    aot.entry_points.cache_clear()
    assert aot.entry_points().source == "ahead of time"
    first = simulate_built(build_run(spec))
    with jit_kernels():
        assert aot.entry_points().source == "numba's JIT"
        second = simulate_built(build_run(spec))
    return first, second


def _same(a, b, names=("q", "v", "tau_cmd", "tau_applied", "theta_hat", "controller_state")
          ) -> None:
    for name in names:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), name


@needs_module
@pytest.mark.parametrize("fields", [
    {"duration": 2.0},                                                    # continuous time
    {"duration": 2.0, "sample_rate_hz": 1000.0, "noise_std_rad": 1e-4,
     "encoder_counts_per_rev": 2 ** 16, "delay_samples": 1},              # sampled, noisy
    {"duration": 1.0, "sample_rate_hz": 1000.0, "friction": "cicese_two_link"},  # friction
])
def test_the_module_computes_what_the_jit_computes(fields):
    """Log rows of a 2 s two-link run (continuous, then 1 kHz with noise, 16-bit encoder and a
    one-sample delay) and of a 1 s run with the CICESE plant friction: equal bit for bit."""
    _same(*_runs(**fields))


@needs_module
def test_the_module_on_another_engine_and_in_a_batch():
    """The MuJoCo plant's loop (`step_external`) and a batch of three members: equal bit for
    bit to the JIT's."""
    _same(*_runs(robot="ur5", duration=0.5, sample_rate_hz=1000.0, engine="mujoco"))
    from oft_control.experiments.run_spec import RunSpec, build_run
    from oft_control.simulation.batch import simulate_batch

    built = build_run(RunSpec(duration=0.5))
    ctrls = [built.controller] * 3
    aot.entry_points.cache_clear()
    first = simulate_batch(built.robot, ctrls, built.options)
    with jit_kernels():
        second = simulate_batch(built.robot, ctrls, built.options)
    for b in range(3):
        _same(first.member(b), second.member(b), ("q", "tau_cmd", "theta_hat"))


@needs_module
def test_the_online_controller_on_the_module():
    """The online controller's per-sample step (`sample_step`): τ of 200 ticks equal bit for
    bit, a strided q read as the same q."""
    from oft_control.experiments.online import OnlineController
    from oft_control.experiments.run_spec import RunSpec
    from oft_control.simulation.sensor import SensorModel

    spec = RunSpec(duration=1.0, sensor=SensorModel(sample_rate_hz=1000.0))

    def taus():
        ctrl = OnlineController.from_spec(spec)
        ctrl.reset(0.0, np.zeros(2))
        rng = np.random.default_rng(3)
        out = []
        for j in range(200):
            q = np.repeat(rng.normal(0, 0.01, 2), 2)[::2]      # a strided view
            out.append(np.array(ctrl.step(j * 1e-3, q)))
        return np.array(out)

    aot.entry_points.cache_clear()
    first = taus()
    with jit_kernels():
        second = taus()
    assert np.array_equal(first, second)


@needs_module
def test_a_default_run_imports_no_numba(tmp_path):
    """`oft run --no-plots` (1 s) in a fresh process never imports numba."""
    code = ("import sys; from oft_control.cli import main; "
            f"rc = main(['run', '--duration', '1', '--no-plots', '--out', {str(tmp_path / 'r')!r}]);"
            " print('numba' in sys.modules, rc)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=os.environ | {"PYTHONWARNINGS": "error"}).stdout
    assert out.split()[-2:] == ["False", "0"]


def test_switched_off_or_another_key_runs_on_the_jit(monkeypatch):
    """OFT_AHEAD_OF_TIME=0, or a process whose sources have another key than every built
    module (an edited kernel), give numba's dispatchers."""
    monkeypatch.setenv(aot.SWITCH, "0")
    aot.entry_points.cache_clear()
    assert aot.load() is None and aot.entry_points().source == "numba's JIT"
    monkeypatch.delenv(aot.SWITCH)
    monkeypatch.setattr(aot, "PROCESS_KEY", "f" * 64)
    assert aot.module_path() is None
    aot.entry_points.cache_clear()
    assert aot.entry_points().source == "numba's JIT"
    aot.entry_points.cache_clear()


def test_the_key_holds_sources_and_compiler_versions(tmp_path, monkeypatch):
    """The key changes with a compiled source's bytes, with numba's version file and with
    numpy's version; the process's key is the one taken at import."""
    first = aot.key()
    assert first == aot.PROCESS_KEY
    real = aot.sources_digest
    monkeypatch.setattr(aot, "sources_digest", lambda *a: real(*a) + "edited")
    assert aot.key() != first
    monkeypatch.setattr(aot, "sources_digest", real)
    (tmp_path / "numba").mkdir()
    (tmp_path / "numba" / "_version.py").write_text("version_json = '0.0.1'\n")
    find = aot.importlib.util.find_spec

    def other_numba(name, *args):
        spec = find(name, *args)
        if name == "numba":
            spec = aot.importlib.machinery.ModuleSpec("numba", None,
                                                      origin=str(tmp_path / "numba" / "x.py"))
        return spec

    monkeypatch.setattr(aot.importlib.util, "find_spec", other_numba)
    assert aot.key() != first
    monkeypatch.setattr(aot.importlib.util, "find_spec", find)
    monkeypatch.setattr(np, "__version__", "0.0.0")
    assert aot.key() != first


def test_a_source_edited_during_the_build_is_refused(tmp_path, monkeypatch):
    """build_here with the sources' key changed during the compile (pycc replaced by a stub
    that writes a file): KernelBuildError, no module in the folder."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # numba.pycc is "pending deprecation"
        import numba.pycc

    class StubCC:
        def __init__(self, name):
            self.output_dir = self.output_file = ""

        def export(self, name, signature):
            return lambda f: f

        def compile(self):
            open(os.path.join(self.output_dir, self.output_file), "wb").close()
            monkeypatch.setattr(aot, "key", lambda: "edited during the compile")

    monkeypatch.setattr(numba.pycc, "CC", StubCC)
    with pytest.raises(aot.KernelBuildError, match="changed during the build"):
        aot.build_here(tmp_path / "out")
    assert list((tmp_path / "out").glob(f"*{aot.EXT_SUFFIX}")) == []


def test_another_engines_state_of_the_wrong_shape_is_refused():
    """A stepping engine whose state() gives (n, 1) columns: a ConfigError naming the engine
    and the shapes (the kernel reads (n,) float64 arrays)."""
    import pinocchio as pin

    from oft_control.errors import ConfigError
    from oft_control.experiments.run_spec import RunSpec, build_run
    from oft_control.model.engines import Engine
    from oft_control.simulation.loop_stepping import simulate_stepping
    from oft_control.simulation.sensor import SensorModel

    class ColumnEuler:
        def __init__(self, plant, dt):
            self.robot, self.dt = plant.robot, dt

        def reset(self, q, v):
            self.q, self.v = np.array(q, float), np.array(v, float)

        def step(self, tau):
            a = pin.aba(self.robot.model, self.robot.data, self.q, self.v, np.asarray(tau))
            self.v = self.v + self.dt * a
            self.q = self.q + self.dt * self.v

        def state(self):
            return self.q.reshape(-1, 1), self.v.reshape(-1, 1)

        def config(self):
            return {}

    built = build_run(RunSpec(duration=0.05, sensor=SensorModel(sample_rate_hz=1000.0)))
    with pytest.raises(ConfigError, match=r"ColumnEuler.state\(\) gave q, v of shapes \(2, 1\)"):
        simulate_stepping(built.plant, built.controller, Engine("euler", "test", factory="x:y"),
                          built.options, build=ColumnEuler)


def test_a_broken_module_is_refused_with_a_warning(tmp_path, monkeypatch, caplog):
    """A file of the right name that is no extension module: not loaded, logged, the JIT runs."""
    monkeypatch.setattr(aot, "places", lambda: [tmp_path])
    (tmp_path / aot.module_name()).write_bytes(b"not an ELF file")
    assert aot.load() is None
    assert "do not load" in caplog.text and str(tmp_path) in caplog.text


def test_the_build_writes_a_whole_module_and_keeps_the_last_used(tmp_path, monkeypatch):
    """build(folder) in a fresh interpreter: this process's module, no temporary folder left;
    of six modules of other keys (other checkouts) the KEEP_MODULES = 4 used last are kept. The
    module found there runs a 0.3 s sampled run equal bit for bit to the JIT's, and
    cache_is_cold() is False for it."""
    for k in range(6):
        other = tmp_path / f"{aot.PREFIX}{k:016x}{aot.EXT_SUFFIX}"
        other.write_bytes(b"")
        os.utime(other, (1e9 + k, 1e9 + k))
    path = aot.build(tmp_path)
    assert path == tmp_path / aot.module_name() and path.is_file()
    kept = {f"{aot.PREFIX}{k:016x}{aot.EXT_SUFFIX}" for k in (2, 3, 4, 5)}
    assert {p.name for p in tmp_path.iterdir()} == kept | {path.name}
    monkeypatch.setattr(aot, "places", lambda: [tmp_path])
    assert aot.module_path() == path
    first, second = _runs(duration=0.3, sample_rate_hz=1000.0)
    _same(first, second)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "empty"))   # no JIT index there
    assert not cache_is_cold()
    aot.entry_points.cache_clear()


def test_a_failed_compile_is_a_clear_error(tmp_path):
    """build() into a path that is a file: KernelBuildError naming the folder."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(aot.KernelBuildError, match="failed"):
        aot.build(blocker)


def test_a_failed_build_leaves_runs_on_the_jit(monkeypatch, capsys):
    """`python -m oft_control.simulation.warm`'s build step: a compiler error is reported, exit
    status 0 (1 with --strict)."""
    from oft_control.simulation import warm

    def fail():
        raise RuntimeError("no C compiler")

    monkeypatch.setattr(aot, "build", fail)
    monkeypatch.setattr(sys, "argv", ["warm"])
    assert warm.build_ahead_of_time() == 0
    assert "no C compiler" in capsys.readouterr().err
    monkeypatch.setattr(sys, "argv", ["warm", "--strict"])
    assert warm.build_ahead_of_time() == 1
