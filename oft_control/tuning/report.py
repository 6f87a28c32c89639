"""What `oft tune` writes next to each other: the preset file, a short Markdown report
(``<out stem>.md``) and the convergence figure (``<out stem>_convergence.png``) — as one unit,
only over files oft wrote (`outputs`), the preset read back before it is written."""

from __future__ import annotations

import json
from pathlib import Path

from ..controllers.preset_files import PresetFile, plant_record, preset_from_document
from ..errors import ConfigError
from ..toml_input import parse_toml
from . import outputs


def check_out_path(out: Path, study: Path | None = None) -> Path:
    """`out` must be a ``.toml`` file name in an existing folder, and, with the `study`
    folder, none of its three files one that oft did not write (checked before any run)."""
    out = Path(out)
    if out.suffix != ".toml":
        raise ConfigError(f"--out {str(out)!r}: expected a preset file name ending in .toml")
    if out.is_dir() or not out.parent.is_dir():
        raise ConfigError(f"--out {str(out)!r}: expected a file name in an existing folder")
    if study is not None:
        outputs.check_targets(out, study)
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
    out["plant"] = plant_record(spec.plant.to_dict())
    out["uncertainty"] = req.uncertainty.to_dict()
    return out


def settled(result) -> bool:
    """True when the best candidate settled on every member and none failed."""
    s = result.best.score
    return s["worst_settling_s"] is not None and not s["failed"]


def unsettled_reasons(result) -> list[str]:
    """What bound a search in which no candidate settled on every member: the stability
    bound (members that diverged), clipping, the torque headroom, the duration, the budget —
    each with its count over the complete trials and the option that moves it."""
    req = result.task.request
    duration, h = req.spec.duration, req.torque_headroom
    scores, n = result.scores or [result.best.score], result.trials
    pruned = [s for s in scores if s.get("pruned")]
    failed = sum(1 for s in scores if s["failed"])
    clipped = sum(1 for s in scores if not s["failed"] and s["worst_saturated_fraction"] > 0)
    band = sum(1 for s in scores if not s["failed"] and s["worst_saturated_fraction"] == 0
               and h > 0 and s["peak_torque_ratio"] > 1 - h)
    out = []
    if failed:
        rate = req.spec.sensor.sample_rate_hz
        out.append(f"the stability bound: {failed} of {n} trials diverged or failed on some "
                   f"member (gains too fast for "
                   + (f"the {rate:g} Hz sampled loop; a higher --sample-rate or narrower "
                      f"--space-override cap_omega,filter_pole help" if rate
                      else "the step --dt; a smaller --dt helps") + ")")
    if pruned:
        lowest = min(s["stability_factor"] for s in pruned)
        out.append(f"the stability bound: {len(pruned)} of {n} trials were refused before "
                   f"simulating, their linearised sampled loop unstable (lowest bound "
                   f"{lowest:.2g} < 1, docs/theory.md §8; a higher --sample-rate or a narrower "
                   f"--space-override cap_omega,gamma_scale helps)")
    if clipped:
        out.append(f"clipping: {clipped} of {n} trials clipped a torque on some member (the "
                   f"limits leave too little margin over the trajectory's torque: a slower "
                   f"trajectory or higher --torque-limit)")
    if band:
        out.append(f"the torque headroom: {band} of {n} trials commanded more than "
                   f"{100 * (1 - h):.0f} % of a limit (--torque-headroom {h:g}; 0 counts only "
                   f"clipping)")
    if duration <= 2.0 + 1e-9:
        out.append(f"the duration: a run of {duration:g} s (≤ 2 s) settles only if its error "
                   f"stays below 1e-3 rad all along: a longer --duration")
    best = result.best.score
    out.append(f"the budget: {n} trials (--trials) of {req.monte_carlo} members; the best, "
               f"trial {result.best.number}, ends at a worst final error of "
               f"{best['worst_final_error_rad']:.3e} rad (settled means below 1e-3 rad)")
    return out


def preset_file(result, name: str, command: str) -> PresetFile:
    """The preset of the best candidate (``[preset] settled = false`` when it did not
    settle on every member)."""
    s = result.best.score
    settle = ("never settled" if s["worst_settling_s"] is None
              else f"settles below 1e-3 rad in ≤ {s['worst_settling_s']:.3f} s")
    description = (f"oft tune: worst of {result.task.request.monte_carlo} Monte Carlo members "
                   f"{settle}, final error ≤ {s['worst_final_error_rad']:.2e} rad, "
                   f"{'never clipped' if s['worst_saturated_fraction'] == 0 else 'CLIPPED'}")
    if s["failed"]:
        description += f", {s['failed']} member(s) FAILED (diverged)"
    if not settled(result):
        description = "NOT SETTLED (written with --write-unsettled): " + description
    extra = {"written_by": "oft tune", "trials": result.trials}
    if not settled(result):
        extra["settled"] = False
    record = {k: _text(v) for k, v in tuned_for(result).items()}
    return PresetFile(name=_text(name), controller="adaptive_oft",
                      gains=result.best.gains.to_dict(), tuned_for=record,
                      description=description, command=_text(command), extra=extra)


def _text(value):
    """A string as a preset can hold it: a lone surrogate (a file name that is not UTF-8)
    becomes the text ``\\udcXX``; other values unchanged."""
    if isinstance(value, str):
        return value.encode("utf-8", "backslashreplace").decode("utf-8")
    return value


def round_trip(preset: PresetFile, out: Path) -> bytes:
    """The preset's file bytes, once the reader (`preset_from_document`) reads back exactly
    what is meant (else `ConfigError`, and nothing is written)."""
    text = preset.to_toml()
    try:
        back = preset_from_document(parse_toml(text, str(out)), out)
    except ConfigError as exc:
        raise ConfigError(f"the preset would not read back ({exc}); nothing written",
                          where=str(out)) from None
    for field in ("name", "controller", "description", "command", "gains", "tuned_for",
                  "extra"):
        want, got = getattr(preset, field), getattr(back, field)
        if json.dumps(want, sort_keys=True) != json.dumps(got, sort_keys=True):
            raise ConfigError(f"the preset would not read back: [{field}] reads as {got!r}, "
                              f"not {want!r}; nothing written", where=str(out))
    return text.encode("utf-8")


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
            f"- members failed: {s['failed']}"] + (
                [f"- refused: {s['pruned']}"] if s.get("pruned") else [])


def _value(c) -> float:
    return c.score["value"]


def markdown(result, preset: PresetFile, figure: str | None) -> str:
    """The report text."""
    req = result.task.request
    lines = [f"# oft tune: {preset.name}", "", f"Command: `{preset.command}`", ""]
    if not settled(result):
        lines += ["**Not settled**: no candidate settled on every member (written with "
                  "`--write-unsettled`).", ""]
    lines += [f"{result.trials} trials ({result.task.request.batch} per batch, sampler "
             f"{result.sampler}), each judged by the worst of {req.monte_carlo} Monte Carlo "
             f"members ({req.uncertainty.summary()}) on the plant "
             f"{req.spec.plant.summary()}, commanded "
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
    lines += ["", "## Monte Carlo members", "", members_table(result.task.members)]
    if figure:
        lines += ["", f"![best objective so far vs trial]({figure})"]
    return "\n".join(lines) + "\n"


def members_table(members) -> str:
    """Each member's plant (masses, armature, friction, lag), noise seed and initial offset as
    a Markdown table (member 0: the nominal plant)."""
    def nums(values, fmt=".4g") -> str:
        return "—" if values is None else ", ".join(f"{v:{fmt}}" for v in values)

    rows = ["| member | noise seed | q(0) − q_d(0), rad | link masses, kg | armature, kg·m² "
            "| friction | actuator lag, s |", "|---|---|---|---|---|---|---|"]
    for m in members:
        info, plant = m.info, m.info["plant"]
        friction = plant["friction"]
        text = "none" if friction is None else friction["model"] + ": " + "; ".join(
            f"{k} {nums(v) if isinstance(v, list) else f'{v:.4g}'}"
            for k, v in friction.items() if k != "model")
        offset = info.get("q0_offset_rad")
        rows.append(f"| {info['member']}{' (nominal)' if info.get('nominal') else ''} "
                    f"| {info['seed']} | {nums(offset, '.2e') if offset else '0'} "
                    f"| {nums(plant['link_masses_kg'])} | {nums(plant['armature_kgm2'])} "
                    f"| {text} | {nums(plant['actuator_time_constant_s'])} |")
    return "\n".join(rows)


def convergence_figure(history: list[float], duration: float) -> bytes:
    """Best-so-far objective vs trial as PNG bytes (matplotlib imported here, Agg backend);
    the title names the trial count (the study state it belongs to)."""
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
    ax.set_title(f"oft tune, {len(history)} trials: worst-case settling time, s (best "
                 f"{history[-1]:.3g})", fontsize=10)
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": "oft_control (oft tune)"})
    plt.close(fig)
    return buf.getvalue()


def write_outputs(result, out: Path, command: str) -> dict[str, Path]:
    """Write the preset, the report and the figure as one unit (`outputs.write_unit`), only
    over files oft wrote; returns their paths."""
    from . import study_folder

    out = check_out_path(out)
    paths = outputs.targets(out)
    preset = preset_file(result, out.stem, command)
    contents = {"figure": convergence_figure(result.history, result.task.request.spec.duration),
                "report": markdown(result, preset, paths["figure"].name).encode("utf-8",
                                                                                "replace"),
                "preset": round_trip(preset, out)}
    with study_folder.hold(result.task.request.study_dir) as study:
        written = outputs.write_unit(out, study, contents, result.trials)
    return {name: Path(out).with_name(p.name) for name, p in written.items()}
