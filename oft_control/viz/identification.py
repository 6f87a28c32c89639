"""The figure of `oft identify`: measured against predicted torque on the held-out part of
the log, one panel per joint (matplotlib, Agg backend)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save_torque_figure(path, t, measured, predictions: dict[str, np.ndarray],
                       joint_names, title: str = "") -> Path:
    """Write a PNG of measured τ (N·m, (N, n)) and each prediction (name → (N, n)) against
    t (s), one panel per joint with its RMS error in the legend; a new file only."""
    path = Path(path)
    if path.exists():
        from ..errors import ConfigError
        raise ConfigError(f"{path} exists; oft writes a figure only to a new file",
                          where=str(path))
    t = np.asarray(t, float)
    measured = np.asarray(measured, float)
    n = measured.shape[1]
    cols = 1 if n <= 3 else 2
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 2.2 * rows + 0.6), sharex=True,
                             squeeze=False)
    for j in range(rows * cols):
        ax = axes[j // cols][j % cols]
        if j >= n:
            ax.set_visible(False)
            continue
        ax.plot(t, measured[:, j], color="0.6", lw=0.6, label="measured")
        for name, tau in predictions.items():
            rms = float(np.sqrt(np.mean((measured[:, j] - tau[:, j]) ** 2)))
            ax.plot(t, tau[:, j], lw=1.0, label=f"{name} (RMS {rms:.3g})")
        ax.set_ylabel(f"{joint_names[j]}\nτ (N·m)", fontsize=8)
        ax.legend(fontsize=6, loc="upper right")
        ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title or "held-out torque: measured and predicted", fontsize=10)
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path
