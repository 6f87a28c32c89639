"""An experiment expanded into its runs (`RunConfig`, numbered and seeded as the
`experiments.spec` docstring states)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from ..trajectory_file import trajectory_file_digests
from .inputs import input_file_digest, plant_urdf_digest, preset_file_digest, run_inputs
from .sections import ExperimentSpec


@dataclass(frozen=True)
class RunConfig:
    """One run: plain values (picklable, JSON-ready) that `build_experiment_run` makes concrete.

    Attributes:
        index: absolute run index (see the module docstring).
        run_id: the run's folder name, ``<index>-<label>``.
        point_index, point: sweep grid point (its index and {dotted key: value}).
        sample: Monte Carlo sample index; seed: its child seed (perturbation and noise).
        label: the controller entry's label; controller: its registered name.
        document: the experiment file's tables with the point's values substituted.
        inputs: digests of what the run reads besides the document (`run_inputs`: the
            robot's URDF and meshes, the package version).
    """

    index: int
    run_id: str
    point_index: int
    point: dict
    sample: int
    seed: int
    label: str
    controller: str
    document: dict
    inputs: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """A hash of everything that determines the run (compared when resuming).

        Covered: the document, the robot's files and the package version (`inputs`).
        Left out: the experiment's name, description, output and workers, and the number of
        Monte Carlo samples (adding samples does not change the earlier ones)."""
        d = self.to_dict()
        doc = dict(d["document"])
        doc["experiment"] = {"seed": doc.get("experiment", {}).get("seed", 0)}
        doc.pop("monte_carlo", None)
        d["document"] = doc
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def child_seed(seed: int, sample: int) -> int:
    """The 63-bit child seed of Monte Carlo sample `sample` (absolute index)."""
    state = np.random.SeedSequence(entropy=seed, spawn_key=(sample,)).generate_state(2, np.uint32)
    return int(state[0]) << 31 ^ int(state[1])


def expand_runs(spec: ExperimentSpec) -> list[RunConfig]:
    """Every run of the experiment, in index order."""
    from .spec import _apply_point, _substituted, sweep_points  # spec re-exports this module

    runs = []
    points = sweep_points(spec)
    n_c, n_s, n_p = len(spec.controllers), spec.monte_carlo.runs, len(points)
    inputs: dict[str, dict] = {}           # per robot name: its files are read once
    for p, point in enumerate(points):
        document = _substituted(spec, point)
        point_spec = _apply_point(spec, point)
        name = point_spec.robot.name
        key = repr((name, point_spec.robot.package_dirs))
        if key not in inputs:
            inputs[key] = run_inputs(name, point_spec.robot.package_dirs)
        presets = {c.preset_file: preset_file_digest(c.preset_file)
                   for c in point_spec.controllers if c.preset_file is not None}
        point_inputs = {**inputs[key], "preset_files": presets} if presets else inputs[key]
        if point_spec.trajectory.file is not None:     # the samples decide the run too
            point_inputs = {**point_inputs, "trajectory_files":
                            trajectory_file_digests(point_spec.trajectory.file)}
        plant_urdf = point_spec.plant.plant_spec(base=spec.source).urdf
        if plant_urdf is not None:
            point_inputs = {**point_inputs, "plant_urdf_digest": plant_urdf_digest(plant_urdf)}
        if point_spec.simulation.theta0_file is not None:     # θ̂(0) decides the run too
            point_inputs = {**point_inputs, "theta0_file_digest": input_file_digest(
                point_spec.simulation.theta0_file, "theta0_file", "θ̂(0) file")}
        for s in range(n_s):
            seed = child_seed(spec.experiment.seed, s)
            for c, ctrl in enumerate(point_spec.controllers):
                # Sample outermost: adding Monte Carlo samples keeps every earlier run's index.
                index = (s * n_p + p) * n_c + c
                runs.append(RunConfig(index=index, run_id=f"{index:05d}-{ctrl.label}",
                                      point_index=p, point=point, sample=s, seed=seed,
                                      label=ctrl.label, controller=ctrl.name,
                                      document=document, inputs=point_inputs))
    return sorted(runs, key=lambda r: r.index)
