"""``oft compare RESULT RESULT …``: one table and overlaid error/torque figures of saved runs
of one robot."""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError
from ..results.metrics import (
    FINAL_ERROR,
    MAX_ERROR_AFTER,
    PEAK_TORQUE_APPLIED,
    SATURATED_TIME,
    SETTLING_TIME,
    STATUS,
    THETA_HAT_FINAL,
    THETA_TRUE,
    TORQUE_LIMIT,
)

COMPARE_FIGURES = ("error_envelopes.png", "torque_vs_limit.png")
"""The overlaid figures `oft compare` writes (drawn by `viz.comparison`)."""


def add_parser(sub) -> None:
    """``oft compare``: compare saved runs of one robot."""
    p = sub.add_parser(
        "compare", help="compare saved runs of one robot: a table and overlaid figures",
        description="Load two or more results folders (each verified like oft animate: a "
                    "tampered folder is refused), refuse runs of different robots, print one "
                    "table (final error, settling time, max error after 5 s, peak |τ|/τ_max, "
                    "time clipped, parameter error) and write it (comparison.csv) with the "
                    "overlaid tracking-error and torque figures into --out (default: a fresh "
                    "folder under results/).")
    p.add_argument("results", type=Path, nargs="+", metavar="RESULT_DIR",
                   help="folders written by oft run (two or more)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for comparison.csv and the figures (default: "
                        "results/compare-<time>)")
    p.add_argument("--no-plots", action="store_true",
                   help="print the table only; write nothing")
    p.set_defaults(func=cmd_compare)


def robot_identity(result) -> tuple[str, tuple[str, ...]]:
    """(robot name, joint names) of a result, from its configuration."""
    robot = result.config.get("robot") if isinstance(result.config, dict) else None
    name = robot.get("name") if isinstance(robot, dict) else None
    return str(name or "?"), tuple(result.joint_names)


def check_same_robot(folders: list[Path], results: list) -> None:
    """Refuse results of different robots (name or joints), naming both."""
    first = robot_identity(results[0])
    for folder, result in zip(folders[1:], results[1:]):
        other = robot_identity(result)
        if other != first:
            raise ConfigError(
                f"{folder} is a run of {other[0]} (joints {list(other[1])}) but {folders[0]} "
                f"of {first[0]} (joints {list(first[1])}); oft compare compares runs of one "
                f"robot: give RESULT_DIRs of the same robot", where="RESULT_DIR",
                value=other[0], valid=first[0])


def comparison_rows(folders: list[Path], results: list) -> list[dict]:
    """One row of figures per result (`SimResult.metrics` plus labels), in the given order."""
    import numpy as np

    rows = []
    for folder, result in zip(folders, results):
        m = result.metrics()
        config = result.config if isinstance(result.config, dict) else {}
        raw = config.get("run_spec")
        spec = raw if isinstance(raw, dict) else {}
        controller = (config.get("controller") or {}).get("name") if isinstance(
            config.get("controller"), dict) else None
        peak = np.asarray(m[PEAK_TORQUE_APPLIED.key], float)
        limit = np.asarray(m[TORQUE_LIMIT.key], float)
        ratio = peak / np.where(limit > 0, limit, np.nan)
        worst = int(np.nanargmax(ratio)) if np.isfinite(ratio).any() else 0
        truth = np.asarray(m[THETA_TRUE.key], float)
        final = np.asarray(m[THETA_HAT_FINAL.key], float)
        theta_error = (float(np.linalg.norm(final - truth) / np.linalg.norm(truth))
                       if final.size and final.shape == truth.shape and np.linalg.norm(truth) > 0
                       else None)
        rows.append({"label": str(folder), "point": 0, "folder": str(folder),
                     "controller": controller or spec.get("controller") or "?",
                     "preset": spec.get("preset_file") or spec.get("preset") or "-",
                     "trajectory": spec.get("trajectory") or "-",
                     STATUS.key: m[STATUS.key], FINAL_ERROR.key: m[FINAL_ERROR.key],
                     SETTLING_TIME.key: m[SETTLING_TIME.key],
                     MAX_ERROR_AFTER.key: m[MAX_ERROR_AFTER.key],
                     "peak_torque_ratio": float(ratio[worst]) if ratio.size else None,
                     "peak_torque_joint": (result.joint_names[worst]
                                           if worst < len(result.joint_names) else str(worst)),
                     SATURATED_TIME.key: m[SATURATED_TIME.key], "theta_error": theta_error})
    return rows


_COLUMNS = (("result", "label", "{}"), ("controller", "controller", "{}"),
            ("preset", "preset", "{}"), ("trajectory", "trajectory", "{}"),
            ("status", STATUS.key, "{}"), ("final (rad)", FINAL_ERROR.key, "{:.3e}"),
            ("settle (s)", SETTLING_TIME.key, "{:.3f}"),
            ("max after 5 s (rad)", MAX_ERROR_AFTER.key, "{:.3e}"),
            ("peak |τ|/τmax", "peak_torque_ratio", "percent"),
            ("clipped (s)", SATURATED_TIME.key, "{:.3f}"),
            ("‖θ̂−θ‖/‖θ‖", "theta_error", "{:.3g}"))


def _cell(row: dict, key: str, fmt: str) -> str:
    value = row[key]
    if value is None:
        return "not settled" if key == SETTLING_TIME.key else "n/a"
    text = f"{100 * value:.1f} %" if fmt == "percent" else fmt.format(value)
    return f"{text} ({row['peak_torque_joint']})" if key == "peak_torque_ratio" else text


def format_table(rows: list[dict]) -> str:
    """The comparison as an aligned text table."""
    from .run import display_width

    table = [[title for title, _, _ in _COLUMNS]]
    table += [[_cell(r, key, fmt) for _, key, fmt in _COLUMNS] for r in rows]
    widths = [max(display_width(line[k]) for line in table) for k in range(len(_COLUMNS))]

    def line(cells):
        return "  ".join(c + " " * (w - display_width(c)) for c, w in zip(cells, widths)).rstrip()
    return "\n".join([line(table[0]), line(["-" * w for w in widths])]
                     + [line(cells) for cells in table[1:]])


def table_csv(rows: list[dict]) -> bytes:
    """The comparison as CSV bytes (one row per result; pandas: read_csv(path))."""
    import csv
    import io

    keys = ["folder", "controller", "preset", "trajectory", STATUS.key, FINAL_ERROR.key,
            SETTLING_TIME.key, MAX_ERROR_AFTER.key, "peak_torque_ratio",
            "peak_torque_joint", SATURATED_TIME.key, "theta_error"]
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(keys)
    for r in rows:
        writer.writerow(["" if r[k] is None else (repr(r[k]) if isinstance(r[k], float) else r[k])
                         for k in keys])
    return text.getvalue().encode("utf-8")


def figure_bytes(rows: list[dict], loaded: dict) -> dict[str, bytes]:
    """The overlaid tracking-error and torque figures (`viz.comparison`) as PNG bytes;
    `loaded` maps each row's folder to its loaded result."""
    import io

    import matplotlib.pyplot as plt

    from ..viz import comparison

    groups = {r["label"]: [r] for r in rows}
    comparison._CACHE.update(loaded)          # verified once by cmd_compare, not reloaded
    out = {}
    for name, make in zip(COMPARE_FIGURES, (comparison.plot_error_envelopes,
                                            comparison.plot_torque_vs_limit)):
        fig = make(groups)
        if name == "error_envelopes.png":
            fig.axes[0].set_title("Tracking-error envelopes of the compared runs",
                                  fontsize="medium")
        buf = io.BytesIO()
        fig.savefig(buf, dpi=110, format="png")
        plt.close(fig)
        out[name] = buf.getvalue()
    comparison._CACHE.clear()
    return out


def cmd_compare(args) -> int:
    """Run ``oft compare``."""
    from ..results.storage import load_result, write_owned_files

    if len(args.results) < 2:
        raise ConfigError(f"oft compare needs two or more RESULT_DIRs, got {len(args.results)}",
                          where="RESULT_DIR", value=len(args.results), valid=">= 2")
    results = [load_result(folder) for folder in args.results]
    check_same_robot(args.results, results)
    rows = comparison_rows(args.results, results)
    print(format_table(rows))
    if args.no_plots:
        return 0
    out = args.out
    if out is None:
        from ..experiments.run_spec import fresh_result_dir
        from ..results.storage import claim_result_folder
        out = claim_result_folder(fresh_result_dir(Path("results"), "compare"))
    loaded = {r["folder"]: result for r, result in zip(rows, results)}
    files = {"comparison.csv": table_csv(rows), **figure_bytes(rows, loaded)}
    for path in write_owned_files(out, files):
        print(f"wrote {path}")
    return 0
