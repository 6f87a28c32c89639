"""Perturbed plants (±% parameter errors): every body's inertia stays positive definite."""

import numpy as np
import pytest

from oft_control.errors import ConfigError
from oft_control.model.catalog import load_robot
from oft_control.model.variants import INERTIA_DRAWS, _perturbed_inertia, perturbed_plant


def test_panda_draws_that_once_failed_give_a_valid_plant():
    """Seed 200 (the 1st member of `oft tune panda --seed 200`) drew a non-positive inertia
    for link 3 in one ±10 % draw; redrawn, every body's inertia is positive definite and every
    entry within ±10 % of the nominal one."""
    panda = load_robot("panda")
    plant, _ = perturbed_plant(panda, 0.0, (0.0, 0.0, 0.0), 10.0, np.random.default_rng(200))
    for nominal, drawn in zip(panda.model.inertias[1:], plant.model.inertias[1:]):
        rot, rot0 = np.array(drawn.inertia), np.array(nominal.inertia)
        assert np.linalg.eigvalsh(rot).min() > 0
        assert np.all(np.abs(rot - rot0) <= 0.1 * np.abs(rot0) + 1e-15)
        assert abs(drawn.mass / nominal.mass - 1) <= 0.1


def test_an_inertia_no_draw_can_make_valid_is_refused():
    """|I_xy| = 1.5 > I_xx = I_yy = 1: ±10 % never makes it positive definite (1.1² < 1.35²)."""
    rot = np.array([[1.0, 1.5, 0.0], [1.5, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ConfigError, match=f"non-positive in {INERTIA_DRAWS} draws"):
        _perturbed_inertia(rot, 0.1, np.random.default_rng(0), "link")
