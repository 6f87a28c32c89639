"""Plant friction laws (docs/theory.md §7): closed forms, limits, validation, flat numba form."""

import re

import numpy as np
import pytest

from oft_control.errors import ConfigError
from oft_control.model.friction import (CICESE_TWO_LINK_FRICTION, FLAT_FIELDS, PANDA_SIGMOID_FRICTION,
                                  JointFriction, coulomb_mode_rate, friction_preset,
                                  from_urdf_dynamics, parse_model)
from oft_control.model.friction_law import friction_torque_flat, friction_torque_numba
from oft_control.model.catalog import URDF_DIR

STRIBECK = JointFriction("stribeck", viscous=[0.5, 0.2], coulomb=[2.0, 1.0], static=[3.0, 1.5],
                         stribeck_velocity=[0.1, 0.05], smoothing=1e-3)
ALL_MODELS = [
    CICESE_TWO_LINK_FRICTION,
    JointFriction("viscous", viscous=[1.0, 0.3]),
    JointFriction("coulomb", coulomb=[2.0, 0.5], smoothing=[0.02, 0.05]),
    STRIBECK,
    JointFriction("sigmoid+viscous", viscous=[0.1, 0.2], sigmoid_amplitude=[1.0, 0.5],
                  sigmoid_slope=[5.0, 20.0], sigmoid_offset=[0.04, -0.02]),
    PANDA_SIGMOID_FRICTION,
]


def test_cicese_preset_values():
    """Reyes & Kelly (2001): f_v = (2.288, 0.175) N·m·s/rad, f_c = (7.17, 1.734) N·m, ε = 0.01."""
    f = friction_preset("cicese_two_link")
    np.testing.assert_array_equal(f.viscous, [2.288, 0.175])
    np.testing.assert_array_equal(f.coulomb, [7.17, 1.734])
    np.testing.assert_array_equal(f.smoothing, [0.01, 0.01])


def test_viscous_coulomb_closed_form(rng):
    """τ_f = f_v q̇ + f_c tanh(q̇/ε) entry by entry, over a (T, B, n) batch of velocities."""
    f = CICESE_TWO_LINK_FRICTION
    v = rng.uniform(-2, 2, (5, 3, 2))
    expected = np.stack([2.288 * v[..., 0] + 7.17 * np.tanh(v[..., 0] / 0.01),
                         0.175 * v[..., 1] + 1.734 * np.tanh(v[..., 1] / 0.01)], axis=-1)
    np.testing.assert_allclose(f.torque(v), expected, rtol=0, atol=1e-12)


def test_coulomb_limits_and_odd_symmetry():
    """Smoothed Coulomb → ±f_c for |q̇| ≫ ε, 0 at rest, slope f_c/ε at 0 (central difference)."""
    f = JointFriction("coulomb", coulomb=[2.0, 0.5], smoothing=0.02)
    np.testing.assert_allclose(f.torque(np.array([5.0, -5.0])), [2.0, -0.5], atol=1e-12)
    np.testing.assert_array_equal(f.torque(np.zeros(2)), [0.0, 0.0])
    h = 1e-7
    slope = (f.torque(np.full(2, h)) - f.torque(np.full(2, -h))) / (2 * h)
    np.testing.assert_allclose(slope, [2.0 / 0.02, 0.5 / 0.02], rtol=1e-6)
    np.testing.assert_allclose(f.damping_slope(), [100.0, 25.0])


def test_stribeck_breakaway_and_high_speed_asymptote():
    """Stribeck: → f_s at q̇ = 0⁺ (q̇ ≫ ε, ≪ v_s), → f_c + f_v q̇ at q̇ ≫ v_s; closed form between."""
    f = STRIBECK
    low = f.torque(np.array([1e-2, 5e-3]))      # 10 ε and 5 ε, below v_s
    np.testing.assert_allclose(low, [3.0, 1.5], rtol=1.5e-2)
    v = np.array([2.0, 1.0])                    # 20 v_s: exp(−400) = 0
    np.testing.assert_allclose(f.torque(v), [2.0 + 0.5 * 2.0, 1.0 + 0.2 * 1.0], rtol=1e-12)
    v = np.array([0.1, -0.03])
    expected = [(2.0 + 1.0 * np.exp(-1.0)) * np.tanh(100.0) + 0.05,
                -(1.0 + 0.5 * np.exp(-0.36)) * np.tanh(30.0) - 0.006]
    np.testing.assert_allclose(f.torque(v), expected, rtol=1e-12)


def test_sigmoid_is_the_logistic_form_and_zero_at_rest():
    """Panda sigmoid: A/(1+e^(−α(q̇+s))) − A/(1+e^(−αs)) (direct logistic), 0 at q̇ = 0."""
    f = PANDA_SIGMOID_FRICTION
    a, alpha, s = f.sigmoid_amplitude, f.sigmoid_slope, f.sigmoid_offset
    for v in (np.linspace(-1.0, 1.0, 7), np.full(7, 0.3), np.full(7, -2.0)):
        direct = a / (1 + np.exp(-alpha * (v + s))) - a / (1 + np.exp(-alpha * s))
        np.testing.assert_allclose(f.torque(v), direct, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(f.torque(np.zeros(7)), np.zeros(7))
    assert f.num_joints == 7


@pytest.mark.parametrize("friction", ALL_MODELS, ids=lambda f: f.model)
def test_dict_round_trip(friction):
    """from_dict(to_dict(f)) == f and gives the same torques."""
    again = JointFriction.from_dict(friction.to_dict())
    assert again == friction
    v = np.linspace(-1, 1, friction.num_joints)
    np.testing.assert_array_equal(again.torque(v), friction.torque(v))


@pytest.mark.parametrize("friction", ALL_MODELS, ids=lambda f: f.model)
def test_numba_flat_form_equals_numpy(friction, rng):
    """friction_torque_numba(to_flat(), v) = torque(v) (≤ 1e-12 N·m) at 200 velocities."""
    n = friction.num_joints
    params = friction.to_flat()
    assert params.shape == (len(FLAT_FIELDS) * n,)
    out = np.empty(n)
    for v in rng.uniform(-1.5, 1.5, (200, n)):
        friction_torque_numba(params, v, out)
        np.testing.assert_allclose(out, friction.torque(v), rtol=0, atol=1e-12)


def test_flat_form_on_one_shared_buffer():
    """friction_torque_flat reads parameters and velocities and writes τ_f in one buffer."""
    f = STRIBECK
    v = np.array([0.07, -0.2])
    buf = np.concatenate([[9.0], f.to_flat(), v, np.zeros(2)])
    size = f.to_flat().size
    o_par, o_v, o_out = 1, 1 + size, 1 + size + 2
    friction_torque_flat(buf, o_par, 2, buf, o_v, buf, o_out)
    np.testing.assert_allclose(buf[o_out:], f.torque(v), rtol=0, atol=1e-12)
    assert buf[0] == 9.0


def test_model_names_are_canonical():
    """Terms are order- and case-insensitive; 'coulomb + viscous' is 'viscous+coulomb'."""
    assert parse_model("Coulomb + viscous") == ("viscous", "coulomb")
    f = JointFriction("coulomb+viscous", viscous=[1.0], coulomb=[1.0])
    assert f.model == "viscous+coulomb"


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(model="viscous", viscous=[1.0, -0.1]), "≥ 0"),
    (dict(model="viscous", viscous=[1.0, np.inf]), "finite"),
    (dict(model="viscous+coulomb", viscous=[1.0, 1.0], coulomb=[1.0]), "one value per joint"),
    (dict(model="coulomb", coulomb=[1.0, 1.0], smoothing=0.0), "> 0"),
    (dict(model="coulomb", coulomb=[1.0, 1.0], smoothing=[0.01, 0.01, 0.01]),
     "one value per joint"),
    (dict(model="dry", coulomb=[1.0]), "unknown term"),
    (dict(model="stribeck+coulomb", coulomb=[1.0]), "already contains"),
    (dict(model="viscous", viscous=[1.0], coulomb=[1.0]), "does not use"),
    (dict(model="viscous+coulomb", viscous=[1.0]), "needs ['coulomb']"),
    (dict(model="sigmoid", sigmoid_amplitude=[1.0], sigmoid_slope=[0.0], sigmoid_offset=[0.0]),
     "> 0"),
])
def test_invalid_friction_is_a_config_error(kwargs, fragment):
    """Bad coefficients, lengths and model names raise ConfigError naming what is valid."""
    with pytest.raises(ConfigError, match=re.escape(fragment)):
        JointFriction(**kwargs)


def test_from_dict_rejects_unknown_keys():
    with pytest.raises(ConfigError, match="unknown key"):
        JointFriction.from_dict({"model": "viscous", "viscous": [1.0], "damping": [1.0]})
    with pytest.raises(ConfigError, match="unknown friction preset"):
        friction_preset("cicese")


def test_velocity_of_wrong_length_is_rejected():
    with pytest.raises(ConfigError, match="2 joints"):
        CICESE_TWO_LINK_FRICTION.torque(np.zeros(3))


def test_urdf_dynamics(tmp_path):
    """<dynamics damping friction> → (f_v, f_c); a joint without the element gets 0;
    the values equal what Pinocchio reads into model.damping / model.friction."""
    import pinocchio as pin
    text = (URDF_DIR / "two_link.urdf").read_text()
    text = text.replace('<axis xyz="0 -1 0"/>', '<axis xyz="0 -1 0"/>'
                        '<dynamics damping="2.288" friction="7.17"/>', 1)
    path = tmp_path / "two_link_friction.urdf"
    path.write_text(text)
    f = from_urdf_dynamics(path, ["joint1", "joint2"])
    assert f.model == "viscous+coulomb"
    np.testing.assert_array_equal(f.viscous, [2.288, 0.0])
    np.testing.assert_array_equal(f.coulomb, [7.17, 0.0])
    model = pin.buildModelFromUrdf(str(path))
    np.testing.assert_array_equal(f.viscous, model.damping)
    np.testing.assert_array_equal(f.coulomb, model.friction)
    with pytest.raises(ConfigError, match="no joint"):
        from_urdf_dynamics(path, ["joint1", "elbow"])


def test_coulomb_mode_rate_on_the_two_link_arm(two_link):
    """λ = max eig(M⁻¹ diag(f_v + f_c/ε)) at q₂ = 0 is 462 1/s for the CICESE values at
    ε = 0.01 rad/s (the figure of the module docstring): λh = 0.46 < 2.785 at h = 1 ms."""
    m_inv = np.linalg.inv(two_link.mass_matrix(np.array([0.0, 0.0])))
    lam = coulomb_mode_rate(CICESE_TWO_LINK_FRICTION, m_inv)
    assert lam == pytest.approx(462.4, abs=0.1)
    # the same figure from the 2 × 2 eigenproblem written out
    k = np.diag([2.288 + 717.0, 0.175 + 173.4])
    assert lam == pytest.approx(np.max(np.linalg.eigvals(m_inv @ k).real), rel=1e-12)


def test_rk4_stability_limit_of_the_coulomb_mode():
    """RK4 on m v̇ = −f_c tanh(v/ε): decays for λh = 2.5, blows up (stays oscillating) for
    λh = 3 (λ = f_c/(ε m); the real-axis RK4 limit is 2.785)."""
    def run(lam_h: float) -> float:
        f_c, m, h = 7.17, 1.0, 1e-3
        eps = f_c / (m * lam_h / h)
        v = 1e-4 * eps
        for _ in range(200):
            def acc(x):
                return -f_c / m * np.tanh(x / eps)
            k1 = acc(v)
            k2 = acc(v + 0.5 * h * k1)
            k3 = acc(v + 0.5 * h * k2)
            k4 = acc(v + h * k3)
            v = v + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return abs(v) / eps
    assert run(2.5) < 1e-8
    assert run(3.0) > 1e-4


# --- the tables -------------------------------------------------------------------------------

from dataclasses import fields  # noqa: E402

from oft_control.model.friction_terms import (COEFFICIENTS, FRICTION_TERMS_TABLE,  # noqa: E402
                                              coefficient_named)


def _random_term(term, rng, n=3):
    """A JointFriction of `term` alone with random valid coefficients."""
    values = {}
    for c in term.coefficients:
        rule = COEFFICIENTS[c].rule
        values[c] = (rng.uniform(-0.05, 0.05, n) if rule == "finite"
                     else rng.uniform(0.05, 3.0, n))
    if term.name == "stribeck":
        values["static"] = values["coulomb"] + rng.uniform(0.1, 1.0, n)
    return JointFriction(term.name, **values)


def test_joint_friction_fields_are_the_coefficient_table():
    """`JointFriction`'s coefficient fields are exactly `COEFFICIENTS`, in order."""
    assert [f.name for f in fields(JointFriction)][1:] == list(COEFFICIENTS)


@pytest.mark.parametrize("name", list(FRICTION_TERMS_TABLE))
def test_compiled_law_has_every_term(name, rng):
    """Each term alone: the compiled flat law equals the term's own law (≤ 1e-12 N·m) at 50
    velocities, and the numpy path equals it too (a term left out of the flat law fails)."""
    term = FRICTION_TERMS_TABLE[name]
    f = _random_term(term, rng)
    out = np.empty(3)
    for v in rng.uniform(-1.0, 1.0, (50, 3)):
        expected = [term.law(float(v[j]), *(float(getattr(f, c)[j]) for c in term.coefficients))
                    for j in range(3)]
        friction_torque_numba(f.to_flat(), v, out)
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.torque(v), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", list(FRICTION_TERMS_TABLE))
def test_each_term_slope_is_the_derivative_at_rest(name, rng):
    """`FrictionTerm.slope` = central difference of the law at q̇ = 0 (h = 1e-7, rtol 1e-5)."""
    term = FRICTION_TERMS_TABLE[name]
    f = _random_term(term, rng)
    h = 1e-7
    fd = (f.torque(np.full(3, h)) - f.torque(np.full(3, -h))) / (2 * h)
    np.testing.assert_allclose(f.damping_slope(), fd, rtol=1e-5)


def test_absent_terms_are_exactly_zero(rng):
    """An absent term's neutral values make its law exactly 0 (the flat layout relies on it)."""
    for term in FRICTION_TERMS_TABLE.values():
        for v in rng.uniform(-2, 2, 20):
            assert term.law(float(v), *term.neutral) == 0.0, term.name


def test_coefficient_names_symbols_and_terms():
    """A coefficient is named by name, symbol or term.symbol; errors list what is valid."""
    assert coefficient_named("static") == "static"
    assert coefficient_named("f_s") == "static"
    assert coefficient_named("stribeck.f_s") == "static"
    assert coefficient_named("sigmoid.alpha") == "sigmoid_slope"
    with pytest.raises(ConfigError, match="the viscous term takes"):
        coefficient_named("viscous.f_s")
    with pytest.raises(ConfigError, match="unknown term 'dry'"):
        coefficient_named("dry.f_c")
    with pytest.raises(ConfigError, match=r"valid: \['viscous \(f_v"):
        coefficient_named("mu")
