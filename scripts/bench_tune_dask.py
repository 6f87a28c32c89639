"""Speed of ``oft tune --scheduler`` against ``--workers 2``: the same study (UR5, its
friction_ur5 plant, 1 kHz / 16 bit, θ̂(0) = 0) evaluated by two local processes and by a Dask
``distributed.LocalCluster`` of two worker processes (one thread each).

    python scripts/bench_tune_dask.py [TRIALS]     # in the venv; default 16 trials

Prints the wall time of each and their ratio, and checks that both give the same trial values
(the study does not depend on where the members run). The numba kernels are compiled once by a
1-trial warm-up first; each pool's start-up is counted (it is paid once per study).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from oft_control.experiments.run_spec import RunSpec
from oft_control.model.plant_spec import PlantSpec
from oft_control.simulation import SensorModel
from oft_control.tuning.study import TuneRequest, prepare, run_study

SPEC = RunSpec(robot="ur5", theta0_scale=0.0, duration=6.0, sensor=SensorModel(1000.0, 65536),
               adapt_friction="viscous+coulomb+rotor_inertia", plant=PlantSpec(
                   friction_terms="viscous+coulomb",
                   friction_coefficients={"viscous": [0.1, 0.1, 0.1, 0.05, 0.05, 0.05],
                                          "coulomb": [2.0, 2.5, 1.8, 0.6, 0.6, 0.5]},
                   armature=(0.2, 0.2, 0.2, 0.05, 0.05, 0.05)))


def timed(folder: Path, trials: int, **kw) -> tuple[float, list[float]]:
    """(wall time, s; trial values) of a fresh study in `folder`."""
    request = TuneRequest(spec=SPEC, trials=trials, batch=8, monte_carlo=8,
                          study_dir=folder, sampler="cmaes", **kw)
    start = time.perf_counter()
    result = run_study(prepare(request), progress=False)
    return time.perf_counter() - start, [s["value"] for s in result.scores]


def main() -> None:
    """Run the comparison and print the figures."""
    from distributed import LocalCluster

    trials = int(sys.argv[1]) if len(sys.argv) > 1 else 16
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        timed(root / "warm", 1)
        local, v_local = timed(root / "local", trials, workers=2)
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            remote, v_remote = timed(root / "dask", trials, scheduler=cluster.scheduler_address)
    print(f"{trials} trials × 8 members (UR5, friction_ur5 plant, 6 s): --workers 2 "
          f"{local:.1f} s, --scheduler (LocalCluster, 2 workers) {remote:.1f} s; "
          f"speed-up of the scheduler over --workers 2: {local / remote:.2f}×; "
          f"same trial values: {v_local == v_remote}")


if __name__ == "__main__":
    main()
