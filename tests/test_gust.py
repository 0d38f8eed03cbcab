"""Tests of the gust fields (paper eqs. 30 and 45)."""

import numpy as np
import pytest

from flexase.aero import gust as g


def test_darpa_intensity_peak_window_and_sign():
    t_g, u_g = 2.0, 0.7
    t = np.linspace(-1, 3, 4001)
    w = g.darpa_intensity(t, t_g, u_g)
    assert w.shape == t.shape
    assert np.all(w[(t <= 0) | (t >= t_g)] == 0.0)
    assert w.min() == pytest.approx(-u_g)  # eq. 45: minus sign, peak -u_g
    assert t[np.argmin(w)] == pytest.approx(t_g / 2)
    assert np.all(w <= 0)
    assert float(g.darpa_intensity(0.5, t_g, u_g)) == pytest.approx(
        -0.5 * (1 - np.cos(np.pi / 2)) * u_g)


def test_darpa_intensity_continuity():
    t_g, u_g = 1.5, 2.0
    eps = 1e-6
    for t0 in (0.0, t_g):
        w = g.darpa_intensity(np.array([t0 - eps, t0 + eps]), t_g, u_g)
        assert abs(w[1] - w[0]) < 1e-9  # value continuous (slope too: O(eps^2))
    # slope continuous: one-sided differences agree at the edges
    h = 1e-4
    for t0 in (0.0, t_g):
        left = (g.darpa_intensity(t0, t_g, u_g) - g.darpa_intensity(t0 - h, t_g, u_g)) / h
        right = (g.darpa_intensity(t0 + h, t_g, u_g) - g.darpa_intensity(t0, t_g, u_g)) / h
        assert abs(left - right) < 1e-3


def test_spanwise_shapes_values_and_symmetry():
    y = np.linspace(-36.6, 36.6, 201)
    c = g.spanwise_cosine(y)
    omc = g.spanwise_one_minus_cos(y)
    uni = g.spanwise_uniform(y)
    for s in (c, omc, uni):
        assert s.shape == (y.size, 3)
        assert np.all(s[:, :2] == 0)
        np.testing.assert_allclose(s[:, 2], s[::-1, 2], atol=1e-14)  # symmetric
    assert c[100, 2] == pytest.approx(0.5)
    assert omc[100, 2] == pytest.approx(1.0)
    np.testing.assert_allclose(uni[:, 2], 1.0)
    # both vanish at y0 +- L_y/2
    edge = np.array([-36.0, 36.0])
    np.testing.assert_allclose(g.spanwise_cosine(edge)[:, 2], 0, atol=1e-15)
    np.testing.assert_allclose(g.spanwise_one_minus_cos(edge)[:, 2], 0, atol=1e-15)
    # 1-cos is zero outside its window, continuous at the edge
    assert np.all(g.spanwise_one_minus_cos(np.array([-40.0, 37.0, 50.0]))[:, 2] == 0)
    assert g.spanwise_one_minus_cos(np.array([36.0 - 1e-6]))[0, 2] < 1e-12
    # off-centre
    assert g.spanwise_cosine(np.array([5.0]), y0=5.0)[0, 2] == pytest.approx(0.5)


def test_gust_shape_and_darpa_velocity():
    r = np.zeros((3, 3))
    r[:, 1] = [-18.0, 0.0, 18.0]
    gust = g.DarpaGust(u_g_m_s=2.0, t_g_s=1.0, gust_start_s=0.5)
    assert gust.shape.name == "cosine"
    v = gust.velocity(1.0, r)  # mid-gust
    assert v.shape == (3, 3)
    expected = -2.0 * 0.5 * np.cos(np.pi * r[:, 1] / 72.0)
    np.testing.assert_allclose(v[:, 2], expected)
    assert np.all(gust.velocity(0.5, r) == 0) and np.all(gust.velocity(1.6, r) == 0)
    # peak |v| = u_g/2 for the eq. 45 shape
    assert np.abs(v).max() == pytest.approx(1.0)
    for shape in (g.GustShape.one_minus_cos(), g.GustShape.uniform()):
        vv = g.DarpaGust(2.0, 1.0, 0.0, shape).velocity(0.5, r)
        assert vv[1, 2] == pytest.approx(-2.0)
    # eq. 30: field linear in intensity
    np.testing.assert_allclose(gust.velocity(0.75, r),
                               gust.intensity(0.75) * gust.shape(r))
