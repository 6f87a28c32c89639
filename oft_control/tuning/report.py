"""What `oft tune` writes next to each other: the preset file (atomically), a short Markdown
report (``<out stem>.md``) and the convergence figure (``<out stem>_convergence.png``)."""

from __future__ import annotations

from pathlib import Path

from ..results.atomic import write_file
from ..controllers.preset_files import PresetFile
from ..errors import ConfigError


def check_out_path(out: Path) -> Path:
    """`out` must be a ``.toml`` file name in an existing folder (checked before any run)."""
    out = Path(out)
    if out.suffix != ".toml":
        raise ConfigError(f"--out {str(out)!r}: expected a preset file name ending in .toml")
    if out.is_dir() or not out.parent.is_dir():
        raise ConfigError(f"--out {str(out)!r}: expected a file name in an existing folder")
    return out


def sensor_record(sensor) -> dict:
    """The sensor as a preset records it: its settings without the noise seed, None left out
    (the same view `scenarios.preset_file_gains` compares)."""
    return {k: v for k, v in sensor.to_dict().items() if v is not None and k != "seed"}


def tuned_for(result) -> dict:
    """The ``[tuned_for]`` table of a result."""
    req, built = result.task.request, result.task.built
    spec = built.spec
    out = {"robot": spec.robot, "trajectory": spec.trajectory,
           "torque_limit": built.robot.effort_limit.tolist(), "theta0_scale": spec.theta0_scale,
           "sensor": sensor_record(spec.sensor), "monte_carlo": req.monte_carlo,
           "duration": spec.duration, "dt": spec.dt}
    if spec.adapt_friction:
        out["adapt_friction"] = spec.adapt_friction
    return out


def preset_file(result, name: str, command: str) -> PresetFile:
    """The preset of the best candidate."""
    s = result.best.score
    settle = ("never settled" if s["worst_settling_s"] is None
              else f"settles below 1e-3 rad in ≤ {s['worst_settling_s']:.3f} s")
    description = (f"oft tune: worst of {result.task.request.monte_carlo} Monte Carlo members "
                   f"{settle}, final error ≤ {s['worst_final_error_rad']:.2e} rad, "
                   f"{'never clipped' if s['worst_saturated_fraction'] == 0 else 'CLIPPED'}")
    return PresetFile(name=name, controller="adaptive_oft", gains=result.best.gains.to_dict(),
                      tuned_for=tuned_for(result), description=description, command=command)


def _figures(c) -> list[str]:
    s = c.score
    settle = "not settled" if s["worst_settling_s"] is None else f"{s['worst_settling_s']:.3f} s"
    return [f"- trial {c.number}: objective {_value(c):.4g}",
            f"- worst settling time (1e-3 rad): {settle}",
            f"- worst final error: {s['worst_final_error_rad']:.3e} rad",
            f"- peak commanded torque (over members): "
            f"{', '.join(f'{p:.2f}' for p in s['peak_torque_Nm'])} N·m "
            f"({100 * s['peak_torque_ratio']:.1f} % of the limit)",
            f"- worst time clipped: {100 * s['worst_saturated_fraction']:.3f} %",
            f"- members failed: {s['failed']}"]


def _value(c) -> float:
    return c.score["value"]


def markdown(result, preset: PresetFile, figure: str | None) -> str:
    """The report text."""
    req = result.task.request
    lines = [f"# oft tune: {preset.name}", "", f"Command: `{preset.command}`", "",
             f"{result.trials} trials ({result.task.request.batch} per batch, sampler "
             f"{result.sampler}), each judged by the worst of {req.monte_carlo} Monte Carlo "
             f"members (±10 % plant parameters, noise seeds, initial offsets), commanded "
             f"torques above {100 * (1 - req.torque_headroom):.0f} % of the limit and worst "
             f"final errors above {1 - req.error_margin:.2g}e-3 rad penalised; "
             f"{result.elapsed_s:.0f} s of search.", "", "## Best", ""]
    lines += _figures(result.best)
    lines += ["", "Gains:", "", "| gain | value |", "|---|---|"]
    for k, v in result.best.gains.to_dict().items():
        text = ", ".join(f"{x:.4g}" for x in v) if isinstance(v, list) else f"{v:.4g}"
        lines.append(f"| {k} | {text} |")
    lines += ["", "Search point: " + ", ".join(f"{k} = {v:.4g}"
                                               for k, v in result.best.point.items())]
    if result.runner_up is not None:
        lines += ["", "## Runner-up", ""] + _figures(result.runner_up)
    if figure:
        lines += ["", f"![best objective so far vs trial]({figure})"]
    return "\n".join(lines) + "\n"


def convergence_figure(history: list[float], path: Path, duration: float) -> Path:
    """Best-so-far objective vs trial as a PNG (matplotlib imported here, Agg backend)."""
    import io

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.step(range(1, len(history) + 1), history, where="post")
    ax.axhline(duration, color="0.6", lw=0.8, ls="--")
    ax.text(1, duration, " above: not settled, or near/over the torque limit", va="bottom",
            fontsize=8, color="0.4")
    ax.set_xlabel("trial")
    ax.set_ylabel("best objective so far")
    ax.set_title(f"oft tune: worst-case settling time, s (best {history[-1]:.3g})",
                 fontsize=10)
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return write_file(path, buf.getvalue(), ConfigError)


def write_outputs(result, out: Path, command: str) -> dict[str, Path]:
    """Write the preset (atomically), the figure and the report; returns their paths."""
    out = check_out_path(out)
    figure = out.with_name(out.stem + "_convergence.png")
    convergence_figure(result.history, figure, result.task.request.spec.duration)
    preset = preset_file(result, out.stem, command)
    report = out.with_suffix(".md")
    write_file(report, markdown(result, preset, figure.name).encode(), ConfigError)
    write_file(out, preset.to_toml().encode(), ConfigError)
    return {"preset": out, "report": report, "figure": figure}
