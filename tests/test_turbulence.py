"""Von Karman turbulence (flexase.aero.turbulence) against the formula."""

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.signal import welch

from flexase.aero import turbulence as tb
from flexase.errors import InputError

SIGMA, L, V, DT = 1.5, 20.0, 10.0, 0.01  # tau = 2 s; band: omega <= 0.1 pi / dt = 31.4 rad/s


def test_formula_integrates_to_sigma_squared():
    tau = L / V
    # substitute omega = x / tau on a log grid: the tail falls as omega^-5/3
    value, _ = integrate.quad(lambda u: tb.von_karman_psd(math.exp(u) / tau, SIGMA, L, V) * math.exp(u) / tau,
                              -20, 25, limit=400)
    assert value == pytest.approx(SIGMA ** 2, rel=1e-4)


def test_filter_state_space_is_the_rational_approximation():
    a, b, c = tb.filter_state_space(SIGMA, L, V)
    omega = np.logspace(-3, 3, 40)
    h = np.array([(c @ np.linalg.solve(1j * w * np.eye(len(a)) - a, b))[0, 0] for w in omega])
    assert np.allclose(np.abs(h) ** 2 / np.pi, tb.filter_psd(omega, SIGMA, L, V), rtol=1e-8)
    assert np.all(np.linalg.eigvals(a).real < 0)
    assert tb.fit_error() < 2e-3  # the claim of the module: 0.11% over tau omega <= 5000


def test_welch_psd_and_variance_of_20_seeds():
    records = [tb.VonKarmanTurbulence(SIGMA, L, V, seed=s, duration_s=2 ** 18 * DT, sample_interval_s=DT)
               for s in range(20)]
    ws = [r.samples[1] for r in records]
    variance = np.mean([np.mean(w ** 2) for w in ws])
    assert variance == pytest.approx(SIGMA ** 2, rel=0.03)
    assert records[0].variance_m2_s2 == pytest.approx(SIGMA ** 2, rel=1e-3)
    nperseg = 4096
    f, p = welch(np.array(ws), fs=1.0 / DT, nperseg=nperseg, axis=-1)
    omega = 2 * np.pi * f
    psd = p.mean(axis=0) / (2 * np.pi)  # per Hz -> per rad/s
    low, high = records[0].band_rad_s
    assert high == pytest.approx(0.1 * np.pi / DT)
    # from the third resolved bin (the window's leakage at zero) to the claimed upper end,
    # in bands of 1/20 decade (every band holds at least one bin)
    inside = (omega >= 3 * omega[1]) & (omega <= high)
    edges = np.logspace(np.log10(omega[inside][0]), np.log10(high), 41)
    bands = np.digitize(omega[inside], edges[1:-1])
    ratios = []
    for k in np.unique(bands):
        sel = bands == k
        measured = psd[inside][sel].mean()
        formula = tb.von_karman_psd(omega[inside][sel], SIGMA, L, V).mean()
        ratios.append(measured / formula)
    ratios = np.array(ratios)
    assert len(ratios) >= 30
    assert np.all(np.abs(ratios - 1.0) < 0.10), ratios


def test_deterministic_per_seed():
    one = tb.VonKarmanTurbulence(SIGMA, L, V, seed=7, duration_s=50.0, sample_interval_s=DT)
    two = tb.VonKarmanTurbulence(SIGMA, L, V, seed=7, duration_s=50.0, sample_interval_s=DT)
    other = tb.VonKarmanTurbulence(SIGMA, L, V, seed=8, duration_s=50.0, sample_interval_s=DT)
    assert np.array_equal(one.samples[1], two.samples[1])
    assert not np.allclose(one.samples[1], other.samples[1])
    # between samples: linear interpolation; outside the record: zero
    t, w = one.samples
    assert one.intensity(0.5 * (t[3] + t[4])) == pytest.approx(0.5 * (w[3] + w[4]))
    assert one(-1.0)[0] == 0.0 and one(t[-1] + 1.0)[0] == 0.0


def test_fade_in_and_scaling():
    raw = tb.VonKarmanTurbulence(1.0, L, V, seed=2, duration_s=20.0, sample_interval_s=DT)
    faded = tb.VonKarmanTurbulence(2.0, L, V, seed=2, duration_s=20.0, sample_interval_s=DT, fade_in_s=4.0)
    t, w = faded.samples
    assert w[0] == 0.0
    assert np.allclose(w[t >= 4.0], 2.0 * raw.samples[1][t >= 4.0])


@pytest.mark.parametrize("kwargs, key", [
    ({"sigma_m_s": -0.1}, "sigma_m_s"),
    ({"scale_length_m": 0.0}, "scale_length_m"),
    ({"airspeed_m_s": -1.0}, "airspeed_m_s"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"duration_s": 0.0}, "duration_s"),
    ({"sample_interval_s": float("nan")}, "sample_interval_s"),
    ({"fade_in_s": -1.0}, "fade_in_s"),
])
def test_bad_fields_are_named(kwargs, key):
    base = dict(sigma_m_s=1.0, scale_length_m=L, airspeed_m_s=V)
    with pytest.raises(InputError, match=key):
        tb.VonKarmanTurbulence(**{**base, **kwargs})
