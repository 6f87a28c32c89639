"""`oft tune`: the batched Optuna search for the adaptive OFT's gains of one task.

The task (arm, plant, trajectory, torque limits, sensor, θ̂(0), duration) is built and checked
first — an infeasible trajectory, a Monte Carlo size of 0, an unknown space override or an
unusable output path fail before any simulation. Then batches of `batch` candidates are asked
from the sampler (CMA-ES, one generation per batch; TPE when the budget is under three
batches), simulated on the Monte Carlo members (`objective.Evaluator`) and told their
worst-case score (`objective.score`).

The study lives in an Optuna journal file in `study_dir` (`study_folder`: locked for one
process, repaired after a kill, never a file oft did not create): a killed ``oft tune``
started again with the same arguments continues where it stopped (trials left running are
marked failed and asked again) until `trials` trials are complete; a study of another task is
refused, naming what differs. The task's fingerprint is derived from every `RunSpec` field and
every `TuneRequest` field but `RESUMABLE` (the plant and the uncertainty ranges included),
with each file the task reads (robot URDF and
meshes, plant URDF, preset file) by its contents' digest, not its path.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from ..errors import ConfigError, check_seed
from ..experiments.run_spec import BuiltRun, RunSpec, build_run, is_trajectory_file
from ..trajectory_file import trajectory_file_digests
from . import study_folder
from .limits import check_sizes
from .monte_carlo import PlantUncertainty, check_uncertainty, monte_carlo_members
from .objective import ERROR_MARGIN, TORQUE_HEADROOM, Evaluator, Score, StabilityCheck
from .space import GainContext, SearchSpace

log = logging.getLogger(__name__)

STUDY_NAME = study_folder.STUDY_NAME
JOURNAL_FILE = study_folder.JOURNAL_FILE
RESUMABLE = ("trials", "workers", "study_dir", "sampler", "scheduler")
"""`TuneRequest` fields a resume may change (the sampler is the study's own; where the members
run — local workers or a Dask scheduler — gives the same study)."""
CMA_MIN_BATCHES = 3
"""Below this many batches the budget is too small for CMA-ES: TPE is used."""


@dataclass(frozen=True)
class TuneRequest:
    """What `oft tune` was asked.

    Attributes:
        spec: the task as a `RunSpec` (robot, trajectory, duration, dt, torque_limit,
            theta0_scale, sensor, adapt_friction); its gains fields are ignored.
        trials: candidates to evaluate in total (counting those of a resumed study).
        batch: candidates per batch (evaluated together; the CMA-ES population).
        monte_carlo: members per candidate (≥ 1).
        workers: processes simulating the members of a batch.
        seed: seed of the sampler and of the Monte Carlo draws.
        overrides: {dimension: (low, high)} (`space.SearchSpace.default`).
        study_dir: the study's folder (its journal file).
        sampler: ``auto`` (CMA-ES, TPE for tiny budgets), ``cmaes`` or ``tpe``.
        torque_headroom: h: commanded torques above (1 − h) τ_max are penalised
            (`objective.score`).
        error_margin: m: worst final errors above (1 − m)·1e-3 rad are penalised
            (`objective.score`).
        uncertainty: the ranges the Monte Carlo members m ≥ 1 are drawn from
            (`monte_carlo.PlantUncertainty`: inertias, friction, armature, offsets).
        scheduler: a Dask scheduler address (``tcp://host:8786``) whose workers simulate a
            batch's members instead of local processes (None: `workers` local processes).
    """

    spec: RunSpec
    trials: int
    study_dir: Path
    batch: int = 8
    monte_carlo: int = 8
    workers: int = 1
    seed: int = 0
    overrides: dict = field(default_factory=dict)
    sampler: str = "auto"
    torque_headroom: float = TORQUE_HEADROOM
    error_margin: float = ERROR_MARGIN
    uncertainty: PlantUncertainty = PlantUncertainty()
    scheduler: str | None = None

    def fingerprint(self) -> dict:
        """What must match for a study to be resumed: every `RunSpec` field (files by their
        contents, `file_digests`), every field of this request but `RESUMABLE`, the space."""
        own = {f.name: getattr(self, f.name) for f in fields(self)
               if f.name not in RESUMABLE + ("spec", "overrides", "uncertainty")}
        from ..experiments.inputs import looks_like_path

        task = self.spec.to_dict()
        if looks_like_path(task["robot"]):       # a file: its contents are in "files"
            task["robot"] = "<file>"
        if task["preset_file"] is not None:
            task["preset_file"] = "<file>"
        if task["plant"].get("urdf") is not None:
            task["plant"]["urdf"] = "<file>"
        if is_trajectory_file(self.spec.trajectory):
            task["trajectory"] = "<file>"
        if task.get("theta0_file") is not None:
            task["theta0_file"] = "<file>"
        return json.loads(json.dumps({
            "task": task, "files": file_digests(self.spec), **own,
            "uncertainty": self.uncertainty.to_dict(),
            "overrides": {k: list(v) for k, v in sorted(self.overrides.items())},
            "space": SearchSpace.default(bool(self.spec.adapt_friction),
                                         self.overrides).names}))


def file_digests(spec: RunSpec) -> dict:
    """The digests of the files a task reads: the robot's URDF and meshes, the plant's URDF,
    a preset file, a trajectory file, a θ̂(0) file (None where the spec names no file)."""
    from ..experiments.inputs import input_file_digest, run_inputs
    from ..results.provenance import robot_files_digest

    def digest(path) -> str | None:
        if path is None:
            return None
        try:
            return robot_files_digest(path, ())
        except (OSError, ValueError, SyntaxError) as exc:
            raise ConfigError(f"cannot read {str(path)!r} to take its digest: {exc}") from None

    urdf = spec.plant.urdf if spec.plant is not None else None
    return {"robot": run_inputs(spec.robot)["robot_files_digest"], "plant_urdf": digest(urdf),
            "preset_file": (None if spec.preset_file is None
                            else input_file_digest(spec.preset_file, "preset_file",
                                                   "preset file")),
            "trajectory": (trajectory_file_digests(spec.trajectory)
                           if is_trajectory_file(spec.trajectory) else None),
            "theta0_file": (None if spec.theta0_file is None
                            else input_file_digest(spec.theta0_file, "theta0_file",
                                                   "θ̂(0) file"))}


def with_later_settings(old: dict) -> dict:
    """A stored fingerprint with the run settings added since it was written at their
    defaults (a study made before a setting existed ran at its default, so it resumes)."""
    if not isinstance(old.get("task"), dict):
        return old
    defaults = RunSpec().to_dict()
    return {**old, "task": {**{k: v for k, v in defaults.items() if k not in old["task"]},
                            **old["task"]}}


def differences(old, new, prefix: str = "") -> list[str]:
    """'key: study X, now Y' for every leaf where two fingerprints differ (dotted keys)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            out += differences(old.get(k), new.get(k), f"{prefix}{k}.")
        return out
    if old == new:
        return []
    key = prefix[:-1]
    if key.startswith("files."):
        return [f"{key}: the file's contents changed (digest {str(old)[:12]} → {str(new)[:12]})"]
    return [f"{key}: study {json.dumps(old)}, now {json.dumps(new)}"]


@dataclass
class Task:
    """A checked request: the built run, the search space, the Monte Carlo members."""

    request: TuneRequest
    built: BuiltRun
    space: SearchSpace
    context: GainContext
    members: list


@dataclass
class Candidate:
    """A finished trial: its point, gains and worst-case figures."""

    number: int
    point: dict
    gains: object
    score: dict


@dataclass
class TuneResult:
    """The outcome: best and runner-up, history, time spent."""

    best: Candidate
    runner_up: Candidate | None
    history: list[float]
    elapsed_s: float
    sampler: str
    trials: int
    task: Task
    scores: list = field(default_factory=list)
    """Every complete trial's score (`Score.to_dict`), in trial order."""


def prepare(request: TuneRequest) -> Task:
    """Build and check everything a study needs (no simulation runs here)."""
    for name in ("trials", "batch", "workers"):
        value = getattr(request, name)
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ConfigError(f"{name} = {value!r}: expected a whole number ≥ 1", value=value)
    if isinstance(request.monte_carlo, bool) or int(request.monte_carlo) != request.monte_carlo \
            or request.monte_carlo < 1:
        raise ConfigError(f"monte carlo size {request.monte_carlo!r}: expected a whole number "
                          f"≥ 1 (members per candidate; 8–20 is typical)",
                          value=request.monte_carlo)
    check_sizes(request.trials, request.batch, request.monte_carlo)
    check_seed(request.seed, "seed (--seed)")
    if not 0 <= request.torque_headroom < 1:
        raise ConfigError(f"torque headroom {request.torque_headroom!r}: expected a fraction "
                          f"in [0, 1) (0.1: commanded torques above 90 % of the limit are "
                          f"penalised)", value=request.torque_headroom)
    if not 0 <= request.error_margin < 1:
        raise ConfigError(f"error margin {request.error_margin!r}: expected a fraction in "
                          f"[0, 1) (0.3: worst final errors above 0.7e-3 rad are penalised)",
                          value=request.error_margin)
    if request.sampler not in ("auto", "cmaes", "tpe"):
        raise ConfigError(f"sampler {request.sampler!r}: valid: auto, cmaes, tpe")
    if request.spec.controller != "adaptive_oft":
        raise ConfigError(f"oft tune tunes adaptive_oft, not {request.spec.controller!r}")
    if not isinstance(request.uncertainty, PlantUncertainty):
        raise ConfigError(f"uncertainty = {request.uncertainty!r}: expected a "
                          f"PlantUncertainty (inertia_pct, friction_pct, armature_pct, q0_spread)")
    check_uncertainty(request.spec.plant.engine, request.uncertainty, request.monte_carlo)
    if request.scheduler is not None:         # a silent or foreign service: before building
        from ..experiments.dask_client import probe_scheduler
        probe_scheduler(request.scheduler)
    space = SearchSpace.default(friction=bool(request.spec.adapt_friction),
                                overrides=request.overrides)
    built = build_run(request.spec)   # robot, plant (engine refusals), trajectory, feasibility
    context = gain_context(built)
    members = monte_carlo_members(built, request.monte_carlo, request.seed,
                                  request.uncertainty)
    return Task(request, built, space, context, members)


def gain_context(built) -> GainContext:
    """Margins, inertia and margin-sized Γ of a built run (`sizing.margin_sized_gains`).

    The inertia of the cap is the one the joints really have: M_ii of the plant at the
    trajectory's offset posture, its armature (rotor inertia) included — on the Panda of
    experiments/friction_panda.toml joint 7 has M_77 ≈ 0.007 kg·m² in the model but
    0.057 kg·m² with its 0.05 kg·m² armature, so a cap from the model alone keeps K_7 below
    that joint's own Coulomb friction."""
    from ..controllers.sizing import GainSizing, margin_sized_gains, torque_margin

    robot, traj = built.robot, built.trajectory
    limit, peak = robot.effort_limit, built.peak_required_torque
    inertia = np.diag(robot.mass_matrix(traj.offset)).copy()
    armature = np.asarray(built.plant.robot.model.armature, dtype=float)
    if armature.shape == inertia.shape:       # the plant's rotor inertia, kg·m² (0: none)
        inertia = inertia + armature
    theta = built.regressor.true_parameters(robot)
    sized = margin_sized_gains(limit, peak, inertia, theta, GainSizing())
    p = built.regressor.num_parameters
    full = np.broadcast_to(np.asarray(built.setup.oft_gains.adaptation_gain, float),
                           (built.setup.regressor.num_parameters,))
    return GainContext(margin=torque_margin(limit, peak), inertia=inertia,
                       gamma_sized=np.asarray(sized.adaptation_gain, float),
                       gamma_friction=np.asarray(full[p:], float))


def default_point(space: SearchSpace) -> dict[str, float]:
    """The point of the margin-sized gains (`GainSizing()` defaults), clipped into the space."""
    from ..controllers.sizing import GainSizing

    s = GainSizing()
    point = {"k_total": 2 * s.share, "k_split": 0.5, "sigma": s.sigma,
             "filter_pole": s.filter_pole, "b_over_sigma": s.filter_gain / s.sigma,
             "xi_fraction": s.xi * s.filter_gain / s.filter_pole, "gamma_scale": 1.0,
             "gamma_friction": 1.0, "cap_omega": s.omega}
    return {d.name: float(np.clip(point[d.name], d.low, d.high)) for d in space.dimensions}


def _sampler(request: TuneRequest, space: SearchSpace):
    import optuna

    name = request.sampler
    if name == "auto":
        name = "cmaes" if request.trials >= CMA_MIN_BATCHES * request.batch else "tpe"
    if name == "cmaes":
        return "cmaes", optuna.samplers.CmaEsSampler(
            seed=request.seed, popsize=max(request.batch, 2),
            warn_independent_sampling=False)
    return "tpe", optuna.samplers.TPESampler(seed=request.seed, multivariate=True,
                                             n_startup_trials=min(10, request.trials))


def open_study(request: TuneRequest, space: SearchSpace):
    """(sampler name, the Optuna study in `request.study_dir`), new or resumed; the caller
    holds the study folder (`study_folder.hold`)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = study_folder.storage(request.study_dir)
    fingerprint = request.fingerprint()
    try:
        existing = STUDY_NAME in optuna.get_all_study_names(storage)
        if existing:
            study = optuna.load_study(study_name=STUDY_NAME, storage=storage)
    except study_folder.REPLAY_ERRORS as exc:
        raise study_folder.replay_error(request.study_dir, exc) from None
    if existing:
        old = with_later_settings(study.user_attrs.get("fingerprint") or {})
        if old != fingerprint and "files" not in old:
            raise ConfigError("the folder holds a study made by an earlier oft_control (its "
                              "fingerprint does not cover the task's files); it cannot be "
                              "resumed safely: use another --study-dir (or --out), or move it "
                              "away", where=str(request.study_dir))
        if old != fingerprint:
            diff = differences(old, fingerprint)
            raise ConfigError(f"the folder holds a study of another task; resumed with other "
                              f"options: {'; '.join(diff[:8])}"
                              f"{f' (and {len(diff) - 8} more)' if len(diff) > 8 else ''}; "
                              f"use another --study-dir (or --out) or the study's options",
                              where=str(request.study_dir))
        request = replace(request, sampler=study.user_attrs.get("sampler", request.sampler))
    sampler_name, sampler = _sampler(request, space)
    if existing:
        study = optuna.load_study(study_name=STUDY_NAME, storage=storage, sampler=sampler)
    else:
        study = optuna.create_study(study_name=STUDY_NAME, storage=storage,
                                    direction="minimize", sampler=sampler)
        study.set_user_attr("fingerprint", fingerprint)
        study.set_user_attr("sampler", sampler_name)
        if sampler_name == "tpe":
            study.enqueue_trial(default_point(space))
    return sampler_name, study


def run_study(task: Task, on_batch: Callable[[int, float], None] | None = None,
              progress: bool | None = None) -> TuneResult:
    """Run (or resume) the study until `task.request.trials` trials are complete.

    `on_batch(completed, best)` is called after each batch (a hook for progress and tests).
    The study folder is held (`study_folder.hold`) for the whole run.
    """
    with study_folder.hold(task.request.study_dir):
        return _run_held(task, on_batch, progress)


def _run_held(task: Task, on_batch, progress) -> TuneResult:
    """`run_study` with the study folder held."""
    from optuna.trial import TrialState

    from .progress import TuneProgress

    request = task.request
    sampler_name, study = open_study(request, task.space)
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(t.number, state=TrialState.FAIL)      # left by a killed run: asked again
    dists = task.space.distributions()
    duration = request.spec.duration
    done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    spent = float(study.user_attrs.get("elapsed_s", 0.0))
    bar = TuneProgress(request.trials, done=done, enabled=progress,
                       best=_best_value(study))
    try:
        with Evaluator(task.built.setup, task.members, duration, request.workers,
                       request.torque_headroom, request.error_margin,
                       scheduler=request.scheduler, stability=StabilityCheck(task.built)) as ev:
            while done < request.trials:
                start = time.perf_counter()
                k = min(request.batch, request.trials - done)
                trials = [study.ask(dists) for _ in range(k)]
                gains = [task.space.gains(t.params, task.context) for t in trials]
                scores: list[Score] = ev.scores(gains)
                for t, g, s in zip(trials, gains, scores):
                    t.set_user_attr("score", s.to_dict())
                    t.set_user_attr("gains", g.to_dict())
                    if s.pruned:
                        t.set_user_attr("pruned", s.pruned)
                    study.tell(t, s.value)
                done += k
                spent += time.perf_counter() - start
                study.set_user_attr("elapsed_s", spent)
                best = _best_value(study)
                for _ in range(k):
                    bar.trial_done(best)
                if on_batch is not None:
                    on_batch(done, best)
    finally:
        bar.close()
    return collect(task, study, sampler_name, spent)


def _best_value(study) -> float | None:
    from optuna.trial import TrialState
    values = [t.value for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
    return min(values) if values else None


def collect(task: Task, study, sampler_name: str, elapsed: float) -> TuneResult:
    """Best, runner-up and best-so-far history of a study's complete trials."""
    from optuna.trial import TrialState

    from ..controllers.gains import OFTGains

    complete = sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)),
                      key=lambda t: t.number)
    if not complete:
        raise ConfigError("the study has no complete trial")
    history = list(np.minimum.accumulate([t.value for t in complete]))
    ranked = sorted(complete, key=lambda t: (t.value, t.number))

    def candidate(t) -> Candidate:
        return Candidate(t.number, dict(t.params), OFTGains.from_dict(t.user_attrs["gains"]),
                         dict(t.user_attrs["score"]))

    return TuneResult(candidate(ranked[0]), candidate(ranked[1]) if len(ranked) > 1 else None,
                      [float(h) for h in history], elapsed, sampler_name, len(complete), task,
                      [dict(t.user_attrs["score"]) for t in complete])
