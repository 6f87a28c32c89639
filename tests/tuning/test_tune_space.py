"""The search space of `oft tune`: every point gives gains that satisfy the enforced
conditions of docs/theory.md §4, and overrides are checked by name and range."""

import numpy as np
import pytest

from oft_control.errors import ConfigError
from oft_control.experiments.run_spec import RunSpec, build_run
from oft_control.tuning.space import GainContext, SearchSpace, parse_override
from oft_control.tuning.study import gain_context


@pytest.fixture(scope="module")
def context():
    return gain_context(build_run(RunSpec(theta0_scale=0.0, duration=20.0)))


def test_two_link_margins_are_the_documented_ones(context):
    """T1 over 20 s on the two-link arm: margins 150 − 85.28 = 64.72 N·m and 15 − 8.62 = 6.38 N·m
    (docs/theory.md §4: 'τ_2^max − sup|τ_d,2| = 15 − 8.6 = 6.4 N·m')."""
    assert context.margin == pytest.approx([64.717, 6.380], abs=2e-3)


def test_the_inertia_cap_sees_the_plants_armature(context):
    """The cap's inertia is the joint's own: on T1's offset posture q = (π/3, π/6) the closed
    form M11 = θ1 + θ3 + 2θ2 cos q2 = 1.6667 + 8.3333 + 5 cos(π/6) = 14.330 kg·m², M22 = θ1 =
    1.6667 kg·m² (docs/theory.md); a plant with armature (0.2, 0.05) kg·m² adds exactly that."""
    from oft_control.model.plant_spec import PlantSpec
    closed = np.array([10.0 + 5.0 * np.cos(np.pi / 6), 5.0 / 3.0])
    assert context.inertia == pytest.approx(closed, rel=1e-4)
    spec = RunSpec(theta0_scale=0.0, duration=20.0, plant=PlantSpec(armature=(0.2, 0.05)))
    assert gain_context(build_run(spec)).inertia == pytest.approx(closed + [0.2, 0.05], rel=1e-4)


def test_every_point_satisfies_the_enforced_conditions(context):
    """200 random points of the default space: K_ϑ + K_σ ≤ margin, each K ≤ the inertia cap
    M_ii ω²/(B+σ), B > σ, ξ < min A/B, Γ > 0."""
    space = SearchSpace.default()
    rng = np.random.default_rng(3)
    for _ in range(200):
        point = {d.name: (float(np.exp(rng.uniform(np.log(d.low), np.log(d.high)))) if d.log
                          else float(rng.uniform(d.low, d.high))) for d in space.dimensions}
        g = space.gains(point, context)
        k_d, k_s = np.asarray(g.k_damping), np.asarray(g.k_stiffness)
        a, b = np.asarray(g.filter_pole), np.asarray(g.filter_gain)
        cap = context.inertia * point["cap_omega"] ** 2 / (b + g.sigma)
        assert np.all(k_d + k_s <= context.margin + 1e-12)
        assert np.all(k_d <= cap + 1e-12) and np.all(k_s <= cap + 1e-12)
        assert np.all(b > g.sigma)
        assert g.xi < np.min(a / b)
        assert np.all(np.asarray(g.adaptation_gain) > 0)
        g.validated(2, 5)


def test_a_point_maps_to_the_hand_computed_gains():
    """margin (10, 2) N·m, inertia (1, 0.01) kg·m², ω = 80 rad/s: k_total 0.5, k_split 0.4 give
    K_ϑ = (2, 0.4), K_σ = (3, 0.6) N·m; σ = 10 and B/σ = 9 give B = 90 and the cap of joint 2
    0.01·6400/100 = 0.64 N·m (not binding); ξ = 0.5·A/B = 0.5·30/90 = 1/6; Γ = 2·(1, 3)."""
    ctx = GainContext(margin=np.array([10.0, 2.0]), inertia=np.array([1.0, 0.01]),
                      gamma_sized=np.array([1.0, 3.0]), gamma_friction=np.array([]))
    g = SearchSpace.default().gains({"k_total": 0.5, "k_split": 0.4, "sigma": 10.0,
                                     "filter_pole": 30.0, "b_over_sigma": 9.0,
                                     "xi_fraction": 0.5, "gamma_scale": 2.0,
                                     "cap_omega": 80.0}, ctx)
    assert g.k_damping == pytest.approx([2.0, 0.4])
    assert g.k_stiffness == pytest.approx([3.0, 0.6])
    assert g.filter_gain == pytest.approx([90.0, 90.0])
    assert g.xi == pytest.approx(1 / 6)
    assert g.adaptation_gain == pytest.approx([2.0, 6.0])
    point = {"k_total": 1.0, "k_split": 0.5, "sigma": 10.0, "filter_pole": 30.0,
             "b_over_sigma": 9.0, "xi_fraction": 0.5, "gamma_scale": 1.0, "cap_omega": 80.0}
    capped = SearchSpace.default().gains(point, ctx)
    assert capped.k_damping == pytest.approx([5.0, 0.64])     # 0.5·2 = 1 > cap 0.64
    wider = SearchSpace.default().gains({**point, "cap_omega": 160.0}, ctx)
    assert wider.k_damping == pytest.approx([5.0, 1.0])       # cap 0.01·25600/100 = 2.56


def test_unknown_override_is_refused_with_the_valid_names():
    with pytest.raises(ConfigError) as err:
        SearchSpace.default(overrides={"stiffness": (1.0, 2.0)})
    assert "'stiffness': unknown name" in str(err.value)
    assert "k_total" in str(err.value) and "gamma_scale" in str(err.value)
    with pytest.raises(ConfigError, match="gamma_friction needs --adapt-friction"):
        SearchSpace.default(overrides={"gamma_friction": (1.0, 2.0)})


@pytest.mark.parametrize("name, low, high, message", [
    ("k_total", 0.5, 1.5, "no-saturation margin"),       # K_ϑ + K_σ would exceed the margin
    ("b_over_sigma", 1.0, 5.0, "B > σ"),
    ("xi_fraction", 0.1, 1.0, "ξ < A/B"),
    ("sigma", 5.0, 2.0, "expected LO < HI"),
])
def test_override_that_breaks_a_condition_is_refused(name, low, high, message):
    with pytest.raises(ConfigError, match=message):
        SearchSpace.default(overrides={name: (low, high)})


def test_override_narrows_the_range_and_parses():
    name, rng = parse_override("sigma=5,40")
    space = SearchSpace.default(overrides={name: rng})
    dim = {d.name: d for d in space.dimensions}["sigma"]
    assert (dim.low, dim.high) == (5.0, 40.0)
    assert len(space.names) == 8 and len(SearchSpace.default(friction=True).names) == 9
    with pytest.raises(ConfigError, match="expected NAME=LO,HI"):
        parse_override("sigma=5")
