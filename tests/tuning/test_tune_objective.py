"""The score of an `oft tune` candidate (worst member; penalties) and the Monte Carlo members
and batched evaluation it is computed from."""

import numpy as np
import pytest

from oft_control.controllers import build_controller
from oft_control.errors import ConfigError
from oft_control.experiments.run_spec import RunSpec, build_run
from oft_control.simulation import SensorModel, simulate
from oft_control.tuning.monte_carlo import monte_carlo_members
from oft_control.tuning.objective import Evaluator, score


def _m(settle, final, clipped=0.0, status="ok", peak=(1.0, 2.0), after5=None):
    return {"status": status, "settling_time_s": settle, "final_error_rad": final,
            "max_error_after_5s_rad": after5, "saturated_fraction": clipped,
            "peak_torque_cmd_Nm": list(peak), "torque_limit_Nm": [150.0, 15.0]}


def test_settled_candidate_scores_its_worst_settling_time():
    s = score([_m(1.2, 2e-4), _m(1.7, 5e-4, peak=(3.0, 1.0))], duration=6.0)
    assert s.value == 1.7 and s.worst_settling_s == 1.7
    assert s.worst_final_error_rad == 5e-4 and s.peak_torque_Nm == [3.0, 2.0]


def test_unsettled_scores_above_the_duration_by_the_worst_final_error():
    """One member not settled with final error 3e-3 rad: 6 + 3e-3/1e-3 = 9, above any settled
    score (≤ 6 − 2 = 4 s)."""
    s = score([_m(1.2, 2e-4), _m(None, 3e-3)], duration=6.0)
    assert s.value == pytest.approx(9.0) and s.worst_settling_s is None


def test_headroom_clipping_and_failure_are_penalised_in_tiers():
    """D = 6 s, P = 106. Peak 14.25 of 15 N·m (95 %, h = 0.1 → excess 0.05): 1.2 + 106·1.5 =
    160.2; clipped 1 % of the time: 1.2 + 3·106·1.01 = 322.38; a diverged member: 10600. An
    unsettled member with a huge error stays below the headroom tier (6 + 100 < 106)."""
    assert score([_m(1.2, 2e-4, peak=(1.0, 14.25))], 6.0).value == pytest.approx(160.2)
    assert score([_m(1.2, 2e-4, peak=(1.0, 14.25))], 6.0, headroom=0.0).value == 1.2
    assert score([_m(1.2, 2e-4, peak=(1.0, 14.25))], 6.0).peak_torque_ratio == 0.95
    assert score([_m(1.2, 2e-4, clipped=0.01)], 6.0).value == pytest.approx(322.38)
    assert score([_m(1.2, 2e-4), _m(None, float("nan"), status="diverged")],
                 6.0).value == 10600.0
    assert score([_m(None, 1.0)], 6.0).value == 106.0
    with pytest.raises(ConfigError, match="torque headroom 1.0"):
        score([_m(1.2, 2e-4)], 6.0, headroom=1.0)


def test_a_final_error_close_to_the_bound_is_penalised_by_the_error_margin():
    """D = 6 s, m = 0.3: a worst final error of 9e-4 rad is 0.2 into the band (0.9 − 0.7),
    so 1.2 + (6/4)·0.2/0.3 = 2.2; 7e-4 rad or m = 0 leave 1.2; the penalty grows to D/4 at
    the bound; an unsettled member is in the tier above (no margin term)."""
    assert score([_m(1.2, 9e-4)], 6.0).value == pytest.approx(2.2)
    assert score([_m(1.2, 9e-4)], 6.0, error_margin=0.0).value == 1.2
    assert score([_m(1.2, 7e-4), _m(0.5, 1e-4)], 6.0).value == pytest.approx(1.2)
    assert score([_m(1.2, 0.999999e-3)], 6.0).value == pytest.approx(2.7, abs=1e-5)
    assert score([_m(1.2, 9e-4), _m(None, 3e-3)], 6.0).value == pytest.approx(9.0)
    with pytest.raises(ConfigError, match="error margin 1.0"):
        score([_m(1.2, 2e-4)], 6.0, error_margin=1.0)


def test_the_error_margin_sees_the_spikes_after_5_s():
    """D = 20 s, m = 0.3, settled at 1.2 s with final error 2e-4 rad: a spike of 9e-4 rad after
    5 s (a velocity reversal) is 0.2 into the band, 1.2 + (20/4)·0.2/0.3 = 4.5333; 5e-4 rad
    leaves 1.2; a member that settles at 8 s (its error after 5 s ≥ 1e-3 rad) gets the whole
    D/4 = 5, not more (8 + 5 = 13 < D + 1, the unsettled tier)."""
    assert score([_m(1.2, 2e-4, after5=9e-4)], 20.0).value == pytest.approx(1.2 + 5 * 0.2 / 0.3)
    assert score([_m(1.2, 2e-4, after5=5e-4)], 20.0).value == pytest.approx(1.2)
    assert score([_m(1.2, 2e-4, after5=9e-4)], 20.0, error_margin=0.0).value == 1.2
    assert score([_m(8.0, 2e-4, after5=4e-3)], 20.0).value == pytest.approx(13.0)
    assert score([_m(None, 3e-3, after5=4e-3)], 20.0).value == pytest.approx(23.0)


@pytest.fixture(scope="module")
def built():
    return build_run(RunSpec(theta0_scale=0.0, duration=2.0,
                             sensor=SensorModel(1000.0, 65536, 1e-4)))


def test_monte_carlo_members_spread_as_documented(built):
    """Member 0 nominal, on the trajectory, seed 5; members 1–3: masses within ±10 % of the
    nominal ones (and not all equal to them), offsets within ±0.01 rad, seeds 6–8."""
    members = monte_carlo_members(built, 4, seed=5)
    assert members[0].plant is built.plant and members[0].options.q0_offset is None
    assert [m.options.sensor.seed for m in members] == [5, 6, 7, 8]
    nominal = np.array([built.robot.model.inertias[j].mass for j in (1, 2)])
    changed = False
    for m in members[1:]:
        mass = np.array([m.plant.robot.model.inertias[j].mass for j in (1, 2)])
        assert np.all(np.abs(mass / nominal - 1) <= 0.1)
        changed |= not np.allclose(mass, nominal)
        assert np.all(np.abs(m.options.q0_offset) <= 0.01)
    assert changed
    with pytest.raises(ConfigError, match="Monte Carlo size 0: expected a whole number ≥ 1"):
        monte_carlo_members(built, 0)


def test_batched_evaluation_equals_single_runs(built):
    """Candidate c on member m in the batch = simulate(member m's plant, candidate c,
    member m's options): same final error and settling (the numba batch is exact)."""
    members = monte_carlo_members(built, 2, seed=1)
    g0 = built.setup.oft_gains
    gains = [g0, g0.scaled(adaptation_gain=3.0)]
    metrics = Evaluator(built.setup, members, 2.0).member_metrics(gains)
    from dataclasses import replace
    for c, g in enumerate(gains):
        for m, member in enumerate(members):
            ctrl = build_controller("adaptive_oft", replace(built.setup, oft_gains=g))
            one = simulate(member.plant, ctrl, member.options).metrics()
            assert metrics[c][m]["final_error_rad"] == pytest.approx(one["final_error_rad"],
                                                                     rel=1e-9)
            assert metrics[c][m]["peak_torque_cmd_Nm"] == pytest.approx(
                one["peak_torque_cmd_Nm"], rel=1e-9)
    assert metrics[0][0]["final_error_rad"] != metrics[1][0]["final_error_rad"]


def test_a_candidate_beyond_the_sampled_bound_is_refused_without_a_simulation(built,
                                                                              monkeypatch):
    """On the two-link arm sampled at 1 kHz: the recommended gains with K_ϑ, K_σ multiplied
    by 2 g* (g* = 0.5) and with Γ multiplied by 2 g*_Γ (g*_Γ = 0.5) are refused — not
    simulated, the reason "stability bound g* = 0.5 < 1" / "g*_Γ = 0.5 < 1" in the score,
    which ranks with a divergence (100 P); the recommended gains alone are simulated (the
    bound itself is checked against the simulator in tests/controllers/test_stability.py),
    and the failed tune's "what bound it" list counts the refused trials."""
    from types import SimpleNamespace

    from oft_control.tuning import objective
    from oft_control.tuning.objective import StabilityCheck
    from oft_control.tuning.report import unsettled_reasons

    check = StabilityCheck(built)
    g0 = built.setup.oft_gains
    f0 = check.factors(g0)
    assert f0["g*"] > 1 and f0["g*_Γ"] > 1
    fast = g0.scaled(k_damping=2 * f0["g*"], k_stiffness=2 * f0["g*"])
    eager = g0.scaled(adaptation_gain=2 * f0["g*_Γ"])
    simulated = []
    real = objective._member_batch

    def counting(m, gains, setup=None, members=None):
        simulated.append(len(gains))
        return real(m, gains, setup, members)
    monkeypatch.setattr(objective, "_member_batch", counting)
    members = monte_carlo_members(built, 1, seed=1)
    scores = Evaluator(built.setup, members, 2.0, stability=check).scores([g0, fast, eager])
    assert simulated == [1]                              # one member, one candidate run
    assert scores[0].pruned is None and scores[0].stability_factor == pytest.approx(
        min(f0.values()))
    assert "stability bound g* = 0.5 < 1" in scores[1].pruned
    assert "g*_Γ = 0.5 < 1" in scores[2].pruned and "not simulated" in scores[2].pruned
    assert scores[1].value == scores[2].value == 100 * (2.0 + 100)
    assert scores[0].value < scores[1].value
    request = SimpleNamespace(spec=built.spec, torque_headroom=0.1, monte_carlo=1)
    result = SimpleNamespace(task=SimpleNamespace(request=request), trials=3,
                             scores=[s.to_dict() for s in scores],
                             best=SimpleNamespace(score=scores[0].to_dict(), number=0))
    reasons = unsettled_reasons(result)
    assert any("2 of 3 trials were refused before simulating" in r and "0.5 < 1" in r
               for r in reasons)
