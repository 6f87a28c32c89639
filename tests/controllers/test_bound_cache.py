"""The sampled bounds and sizing factors kept on disk (`controllers.bound_cache`): a cached call
returns what the computation returned, bit for bit; any change of an argument is another entry;
a damaged entry is recomputed; no cache folder, no entry; the folder stays bounded."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from oft_control.controllers import bound_cache, stability
from oft_control.controllers.gains import OFTGains
from oft_control.controllers.sizing import scale_to_margin
from oft_control.controllers.stability import ArmPostures, SampledLoop, arm_stability_bound


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder of this test's own."""
    monkeypatch.setenv("OFT_CACHE_DIR", str(tmp_path))
    return tmp_path / bound_cache.KIND


def _case(scale: float = 1.0):
    """Three-joint gains far beyond the 1 kHz bound (scale_to_margin lowers them), two postures."""
    n = 3
    gains = OFTGains(k_damping=np.full(n, 400.0 * scale), k_stiffness=np.full(n, 400.0),
                     sigma=10.0, filter_pole=np.full(n, 30.0), filter_gain=np.full(n, 90.0),
                     adaptation_gain=np.ones(1), xi=1.0)
    m_inv = np.stack([np.diag([1 / 0.15, 1 / 0.4, 1 / 0.02]), np.diag([1 / 0.2, 1 / 0.3, 1 / 0.03])])
    return gains, ArmPostures(np.array([0.0, 1.0]), m_inv), SampledLoop(1e-3)


def _broken(*args, **kwargs):
    raise AssertionError("computed, not read from the cache")


def test_a_cached_bound_is_the_computed_one(cache, monkeypatch):
    """arm_stability_bound twice: one entry, the second answer equal field by field (g*, t,
    participation bit for bit) although the computation is then broken."""
    first = arm_stability_bound(*_case())
    assert first.factor < 1 and len(list(cache.glob("*.npy"))) == 1
    monkeypatch.setattr(stability, "spectral_radius", _broken)
    second = arm_stability_bound(*_case())
    for f in dataclasses.fields(first):
        assert np.array_equal(getattr(first, f.name), getattr(second, f.name)), f.name
    assert type(second.factor) is float


def test_sizing_factors_are_cached_too(cache, monkeypatch):
    """scale_to_margin: the factors < 1 of a second call equal the first's, read from disk."""
    first = scale_to_margin(*_case(), 2.0)
    assert np.all(first < 1)
    monkeypatch.setattr(stability, "spectral_radius", _broken)
    assert np.array_equal(scale_to_margin(*_case(), 2.0), first)


def test_the_adaptive_bound_and_its_sizing_are_cached_alike(cache, monkeypatch):
    """adaptation_bound with a regressor, without one, and with a Γ whose stiffness overflows,
    and scale_adaptation_to_margin: the cached answers equal the computed ones, field types
    included."""
    from oft_control.controllers.sizing import scale_adaptation_to_margin
    from oft_control.controllers.stability import adaptation_bound

    gains, postures, loop = _case()
    gains = dataclasses.replace(gains, k_damping=np.full(3, 40.0), k_stiffness=np.full(3, 40.0),
                                adaptation_gain=np.full(4, 50.0))
    rich = ArmPostures(postures.times, postures.inverse_inertia,
                       np.random.default_rng(0).normal(size=(2, 3, 4)))
    calls = [lambda: adaptation_bound(gains, rich, loop),
             lambda: adaptation_bound(gains, postures, loop),
             lambda: adaptation_bound(dataclasses.replace(gains, adaptation_gain=np.full(4, 1e308)),
                                      rich, loop),
             lambda: scale_adaptation_to_margin(gains, rich, loop, 3.0)]
    first = [call() for call in calls]
    monkeypatch.setattr(stability, "spectral_radius", _broken)
    for a, call in zip(first, calls):
        b = call()
        if dataclasses.is_dataclass(a):
            for f in dataclasses.fields(a):
                x, y = getattr(a, f.name), getattr(b, f.name)
                assert type(x) is type(y) and np.array_equal(x, y), f.name
        else:
            assert np.array_equal(a, b) and b.dtype == a.dtype


def test_any_changed_argument_is_another_entry(cache, monkeypatch):
    """One posture's inertia one ulp off, another K_ϑ, a keyword argument: each is computed."""
    arm_stability_bound(*_case())
    monkeypatch.setattr(stability, "spectral_radius", _broken)
    gains, postures, loop = _case()
    m_inv = postures.inverse_inertia.copy()
    m_inv[1, 2, 2] = np.nextafter(m_inv[1, 2, 2], np.inf)
    for args, kwargs in [((gains, ArmPostures(postures.times, m_inv), loop), {}),
                         (_case(scale=1.001), {}), (_case(), {"candidates": 2})]:
        with pytest.raises(AssertionError, match="computed"):
            arm_stability_bound(*args, **kwargs)


def test_a_damaged_entry_is_recomputed(cache):
    """A flipped byte in the entry: the CRC fails, the bound is computed again (same answer)."""
    first = arm_stability_bound(*_case())
    entry = next(cache.glob("*.npy"))
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0xFF
    entry.write_bytes(bytes(data))
    assert arm_stability_bound(*_case()).factor == first.factor
    assert entry.read_bytes() != bytes(data)        # rewritten whole


def test_no_cache_folder_no_entry(tmp_path, monkeypatch):
    """OFT_CACHE_DIR set empty switches the cache off (nothing written under HOME or
    XDG_CACHE_HOME, both pointed here); an unkeyable argument is computed."""
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("OFT_CACHE_DIR", "")
    arm_stability_bound(*_case())
    assert list(tmp_path.rglob("*.npy")) == []
    monkeypatch.delenv("OFT_CACHE_DIR")             # the check can see an entry written here
    arm_stability_bound(*_case())
    assert len(list(tmp_path.rglob("*.npy"))) == 1
    assert bound_cache.call_key(arm_stability_bound, (object(),), {}) is None


def test_the_folder_is_bounded(cache, monkeypatch):
    """With MAX_ENTRIES = 4, six different calls leave at most four entries."""
    monkeypatch.setattr(bound_cache, "MAX_ENTRIES", 4)
    for k in range(6):
        arm_stability_bound(*_case(scale=1.0 + k / 100), tolerance=1e-2)
    assert 0 < len(list(cache.glob("*.npy"))) <= 4
