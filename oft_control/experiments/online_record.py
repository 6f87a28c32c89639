"""`OnlineRecorder`: what a user's loop around an `OnlineController` saw, as a `SimResult`.

After each ``tau = controller.step(t, q)`` the loop calls ``recorder.record()`` (optionally
with the plant's true q and v, when it has them — a simulator does, hardware does not). The
recorder keeps per tick: t_j, the reading the law used, τ_cmd, sat(τ_cmd), θ̂_j and z_j, and
`result()` turns them into the results format (`results.sim_result.SimResult`; q is the true q
when given, else the reading; v is NaN when not given), with a configuration that names the
robot, trajectory and controller of the run spec, so `save_result`, `load_result`,
``oft animate``, the plots and comparisons work on a run that oft did not simulate.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError, UsageError

if TYPE_CHECKING:
    from ..results.sim_result import SimResult



class OnlineRecorder:
    """Records the ticks of one `OnlineController` (arrays grow by doubling).

    Args:
        controller: the `OnlineController` whose ticks are recorded.
        capacity: ticks preallocated (grows as needed).
    """

    def __init__(self, controller, capacity: int = 4096) -> None:
        self.controller = controller
        n, p, nz = controller.n, controller.p, controller.nz
        self._widths = {"t": 0, "reading": n, "tau_cmd": n, "tau_applied": n, "theta_hat": p,
                        "z": nz, "q": n, "v": n}
        self._data = {k: np.full((max(int(capacity), 1),) + ((w,) if w else ()), np.nan)
                      for k, w in self._widths.items()}
        self.count = 0

    def record(self, q_true=None, v_true=None) -> None:
        """Keep the last tick (and the plant's true q, rad, and v, rad/s, if known)."""
        c = self.controller
        status = c.status
        if status is None:
            raise UsageError("record() before the controller's first step()")
        if self.count == len(self._data["t"]):
            self._data = {k: np.concatenate([a, np.full_like(a, np.nan)])
                          for k, a in self._data.items()}
        i, d = self.count, self._data
        d["t"][i] = status.sample * c.sample_period
        d["reading"][i], d["tau_cmd"][i] = c.reading, c.tau_cmd
        d["tau_applied"][i], d["theta_hat"][i], d["z"][i] = c.tau_applied, c.theta_hat, \
            c.tick_state
        for name, value in (("q", q_true), ("v", v_true)):
            if value is not None:
                value = np.asarray(value, float)
                if value.shape != (c.n,):
                    raise ConfigError(f"{name}_true has shape {value.shape}; expected ({c.n},)",
                                      value=value.shape, valid=(c.n,))
                d[name][i] = value
        self.count += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded columns (copies): t (N,), reading, tau_cmd, tau_applied, theta_hat, z,
        q, v (N, ·); q and v are NaN where not given."""
        return {k: a[:self.count].copy() for k, a in self._data.items()}

    def result(self, theta_true=None, message: str = "") -> "SimResult":
        """The recorded ticks as a `SimResult` (see the module docstring); `theta_true`: the
        plant's parameters in the controller's parametrisation when known (default NaN: a
        real arm's are not)."""
        from ..controllers.base import ReferenceSample
        from ..results.provenance import package_version, robot_files_digest
        from ..results.sim_result import SimResult

        if self.count == 0:
            raise UsageError("result() of an empty recorder: record() after each step()")
        c = self.controller
        a = self.arrays()
        known = ~np.isnan(a["q"]).any(axis=1)
        q = np.where(known[:, None], a["q"], a["reading"])
        s = c.trajectory.evaluate(a["t"])
        ref = ReferenceSample(a["t"], s.q, s.qd, s.qdd, s.qddd)
        law = c.controller
        filt = law.filter_output(ref, a["reading"], a["z"])
        built = c.built
        robot = built.robot if built is not None else None
        theta = np.full(c.p, np.nan) if theta_true is None else np.asarray(theta_true, float)
        if theta.shape != (c.p,):
            raise ConfigError(f"theta_true has shape {theta.shape}; the controller has {c.p} "
                              f"parameters", value=theta.shape, valid=(c.p,))
        config = {
            "source": "online",
            "online": {"sample_period_s": c.sample_period, "reference": c.reference_mode,
                       "emulate_sensor": c.emulate_sensor, "ticks": self.count,
                       "true_q_recorded": bool(known.all())},
            "oft_control_version": package_version(),
            "trajectory": c.trajectory.to_dict(),
            "controller": law.config(),
            "simulation": {**c.options.to_dict(), "backend": "online"},
        }
        if robot is not None:
            config["robot"] = {
                "name": robot.name, "urdf": str(robot.urdf_path) if robot.urdf_path else None,
                "files_digest": robot_files_digest(robot.urdf_path, robot.package_dirs),
                "torque_limit_Nm": c.limit.tolist(), "joint_names": robot.joint_names}
            config["run_spec"] = built.spec.to_dict()
        names = robot.joint_names if robot is not None else [f"joint{i + 1}" for i in range(c.n)]
        diverged = not (np.isfinite(a["tau_cmd"]).all() and np.isfinite(a["z"]).all())
        return SimResult(
            t=a["t"], q=q, v=a["v"], q_desired=s.q, qd_desired=s.qd, tau_cmd=a["tau_cmd"],
            tau_applied=a["tau_applied"], theta_hat=a["theta_hat"],
            filter_output=filt if filt is not None else np.zeros_like(q),
            controller_state=a["z"], theta_true=theta, torque_limit=c.limit.copy(),
            joint_names=list(names), status="diverged" if diverged else "ok", message=message,
            config=config)

    def save(self, folder, figures=None, theta_true=None):
        """`save_result` of `result(theta_true)` into `folder` (refuses to overwrite what oft
        did not write); `figures` as for `save_result` (e.g. `viz.plots.save_figures`)."""
        from ..results.storage import save_result
        return save_result(self.result(theta_true), folder, figures=figures)
