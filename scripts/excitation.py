"""How well a two-link trajectory excites the 5 parameters: eigenvalues and condition number of
the mean information matrix (1/T) ∫ Y_dᵀ Y_d dt over one period after the smooth start.

    python scripts/excitation.py            # T1, T2, T3
"""

from __future__ import annotations

import numpy as np

from oft_control import TwoLinkRegressor, paper_trajectory


def information_matrix(name: str, start: float = 5.0, period: float = np.pi,
                       dt: float = 1e-3) -> np.ndarray:
    """(1/T) ∫ Y_dᵀ Y_d dt over [start, start + period] s, (N·m per parameter unit)²."""
    t = np.arange(start, start + period, dt)
    reg = TwoLinkRegressor()
    y, _ = reg.along_trajectory(paper_trajectory(name), t)
    return np.einsum("tni,tnj->ij", y, y) * dt / period


def main() -> None:
    print("| trajectory | eigenvalues of the information matrix | condition number |")
    print("|---|---|---|")
    for name in ("T1", "T2", "T3"):
        ev = np.linalg.eigvalsh(information_matrix(name))
        print(f"| {name} | {', '.join(f'{e:.2g}' for e in ev)} | {ev[-1] / ev[0]:.2g} |")


if __name__ == "__main__":
    main()
