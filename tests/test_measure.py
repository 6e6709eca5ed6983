"""Tests of fjcal.measure against hand-worked or analytic oracles (no LAMMPS)."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import ArrayLike

from fjcal import measure as m

# --------------------------------------------------------------------------------------------------
# reference method: kept here, not in fjcal.measure, because fjcal does not use it (the E/nu
# bundle of one axial strain)


@dataclass(frozen=True)
class ElasticConstants:
    """Elastic constants of one compression test (moduli in Pa)."""

    E_secant: float
    nu_secant: float
    E_average: float
    nu_average: float
    E_tangent: float
    nu_tangent: float


def elastic_constants(
    axial_strain: ArrayLike,
    lateral_strain: ArrayLike,
    stress: ArrayLike,
    fraction: float = 0.5,
    at: float = 0.5,
    window: float = 0.1,
) -> ElasticConstants:
    """All three E/nu pairs: secant and average over 0..``fraction``, tangent at ``at`` of peak."""
    return ElasticConstants(
        E_secant=m.secant_modulus(axial_strain, stress, fraction),
        nu_secant=m.secant_poisson(axial_strain, lateral_strain, stress, fraction),
        E_average=m.average_modulus(axial_strain, stress, fraction),
        nu_average=m.average_poisson(axial_strain, lateral_strain, stress, fraction),
        E_tangent=m.tangent_modulus(axial_strain, stress, at, window),
        nu_tangent=m.tangent_poisson(axial_strain, lateral_strain, stress, at, window),
    )


# --------------------------------------------------------------------------------------------------
# synthetic curves


def bilinear_test(n: int = 801, h: float = 1e-5):
    """UCS-like curve: slope E1 to 70 % of peak, E2 to the peak (30 MPa), then softening.

    Lateral strain: nu1 = 0.2 on the first branch, 0.5 afterwards. Non-zero initial offsets check
    that the first sample is taken as origin.
    """
    e1, e2, nu1, pk = 10e9, 5e9, 0.2, 30e6
    ek = 0.7 * pk / e1
    ep = ek + 0.3 * pk / e2
    e = h * np.arange(n)
    s = np.where(e <= ek, e1 * e, np.where(e <= ep, 0.7 * pk + e2 * (e - ek), pk - 20e9 * (e - ep)))
    lat = np.where(e <= ek, -nu1 * e, -nu1 * ek - 0.5 * (e - ek))
    e0, s0, l0 = 2e-5, 1e5, -3e-6
    return e + e0, s + s0, lat + l0, e1, nu1


def parabola_test(n: int = 150_001):
    """s = E0 e - b e^2 (peak 30 MPa at e_p = 6e-3), lateral = -(nu e + c e^2)."""
    e0_mod, pk = 10e9, 30e6
    b = e0_mod**2 / (4 * pk)
    e_p = e0_mod / (2 * b)
    h = 1.5 * e_p / (n - 1)
    e = h * np.arange(n)
    s = e0_mod * e - b * e * e
    nu, c = 0.2, 20.0
    lat = -(nu * e + c * e * e)
    return e, s, lat, {"E0": e0_mod, "b": b, "pk": pk, "e_p": e_p, "h": h, "nu": nu, "c": c}


def strain_at_fraction(q: float, e_p: float) -> float:
    """Strain where the parabola s = pk (1 - (1 - e/e_p)^2) first reaches q * pk."""
    return e_p * (1.0 - math.sqrt(1.0 - q))


# --------------------------------------------------------------------------------------------------
# peak and stop


def test_peak_and_post_peak() -> None:
    s = [0.0, 4.0, 10.0, 9.0, 8.01]
    assert m.peak(s) == (2, 10.0)
    assert not m.post_peak_reached(s, 0.2)
    assert m.post_peak_reached([*s, 7.99], 0.2)
    assert not m.post_peak_reached([0.0, 5.0, 7.0], 0.2)  # still rising
    with pytest.raises(m.MeasureError, match="drop"):
        m.post_peak_reached(s, 1.2)


# --------------------------------------------------------------------------------------------------
# elastic constants


def test_bilinear_moduli_exact() -> None:
    e, s, lat, e1, nu1 = bilinear_test()
    assert m.secant_modulus(e, s) == pytest.approx(e1, rel=1e-9)
    assert m.average_modulus(e, s) == pytest.approx(e1, rel=1e-9)
    assert m.tangent_modulus(e, s) == pytest.approx(e1, rel=1e-9)
    assert m.secant_poisson(e, lat, s) == pytest.approx(nu1, rel=1e-9)
    assert m.average_poisson(e, lat, s) == pytest.approx(nu1, rel=1e-9)
    assert m.tangent_poisson(e, lat, s) == pytest.approx(nu1, rel=1e-9)
    ec = elastic_constants(e, lat, s)
    assert ec.E_tangent == pytest.approx(e1, rel=1e-9) and ec.nu_average == pytest.approx(nu1)
    # tangent at 85 % of peak sits on the second branch: E2 = 5 GPa, d(lat)/d(e) = -0.5
    assert m.tangent_modulus(e, s, at=0.85) == pytest.approx(5e9, rel=1e-9)
    assert m.tangent_poisson(e, lat, s, at=0.85) == pytest.approx(0.5, rel=1e-9)


def test_parabola_secant_average_tangent() -> None:
    e, s, lat, p = parabola_test()
    e_p, h, b, pk = p["e_p"], p["h"], p["b"], p["pk"]
    # secant: 0.5 pk / e50 with e50 = e_p (1 - 1/sqrt 2)
    e50 = strain_at_fraction(0.5, e_p)
    assert m.secant_modulus(e, s) == pytest.approx(0.5 * pk / e50, rel=1e-9)
    assert m.secant_poisson(e, lat, s) == pytest.approx(p["nu"] + p["c"] * e50, rel=1e-9)
    # average: discrete LSQ through origin over samples i = 0..N (e_i = i h <= e50), exact sums
    n_top = e50 / h
    assert 0.01 < n_top % 1 < 0.99  # not at a sample boundary
    nn = math.floor(n_top)
    s2 = nn * (nn + 1) * (2 * nn + 1) / 6
    s3 = (nn * (nn + 1) / 2) ** 2
    e_av = p["E0"] - b * h * s3 / s2
    assert m.average_modulus(e, s) == pytest.approx(e_av, rel=1e-9)
    assert e_av == pytest.approx(p["E0"] - 0.75 * b * e50, rel=1e-4)  # continuous limit
    assert m.average_poisson(e, lat, s) == pytest.approx(p["nu"] + p["c"] * h * s3 / s2, rel=1e-9)
    # tangent: the LSQ slope of a quadratic over contiguous uniform samples equals its derivative
    # at the samples' mean strain
    ia = math.ceil(strain_at_fraction(0.45, e_p) / h)
    ib = math.floor(strain_at_fraction(0.55, e_p) / h)
    mean_e = h * (ia + ib) / 2
    assert m.tangent_modulus(e, s) == pytest.approx(p["E0"] - 2 * b * mean_e, rel=1e-9)
    assert m.tangent_poisson(e, lat, s) == pytest.approx(p["nu"] + 2 * p["c"] * mean_e, rel=1e-9)
    # softening: E_av = E0 - 0.75 b e50 > E_s = E0 - b e50 > E_t = E0 - 2 b e50 (continuous limit)
    assert m.average_modulus(e, s) > m.secant_modulus(e, s) > m.tangent_modulus(e, s)


def test_elastic_input_errors() -> None:
    e, s, _lat, _, _ = bilinear_test()
    with pytest.raises(m.MeasureError, match="compression-positive"):
        m.secant_modulus(-e, -s)
    with pytest.raises(m.MeasureError, match="equal lengths"):
        m.secant_modulus(e[:-1], s)
    with pytest.raises(m.MeasureError, match="fraction"):
        m.average_modulus(e, s, fraction=0.0)
    with pytest.raises(m.MeasureError, match="window"):
        m.tangent_modulus(e, s, at=0.9, window=0.4)
    with pytest.raises(m.MeasureError, match="tangent window"):
        m.tangent_modulus(e[::200], s[::200], window=0.01)
    bad = s.copy()
    bad[5] = np.nan
    with pytest.raises(m.MeasureError, match=r"stress\[5\]"):
        m.secant_modulus(e, bad)


# --------------------------------------------------------------------------------------------------
# crack thresholds


def test_volumetric_strain_and_crack_damage() -> None:
    n, i0, ipk = 1001, 612.3, 800
    i = np.arange(n, dtype=float)
    sig = np.where(i <= ipk, 1e5 * i, 1e5 * ipk - 3e5 * (i - ipk))
    axial = 1e-5 * i
    ev_true = 1e-3 - 1e-9 * (i - i0) ** 2
    lateral = ev_true - axial
    ev = m.volumetric_strain_2d(axial, lateral)
    np.testing.assert_allclose(ev, ev_true, rtol=0, atol=1e-15)
    # parabolic vertex at i0 and stress linear in the index there: sigma_cd = 1e5 * i0
    assert m.crack_damage_stress(sig, ev) == pytest.approx(1e5 * i0, rel=1e-9)
    # no reversal before the peak: compaction still increasing at the peak, or reversal only after
    assert math.isnan(m.crack_damage_stress(sig, axial))
    assert math.isnan(m.crack_damage_stress(sig, -((i - 900.0) ** 2)))


def test_strain_ratio_change_hand_values() -> None:
    ax = [0.0, 1.0, 2.0, 3.0, 4.0]
    lat = [0.0, -0.2, -0.4, -0.7, -1.0]  # ratios 0.2, 0.2, 0.3, 0.3
    d = m.strain_ratio_change(ax, lat)
    assert np.isnan(d[:2]).all()
    np.testing.assert_allclose(d[2:], [0.0, 0.1, 0.0], atol=1e-15)


def _ratio_series(r: np.ndarray, h: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """Axial and lateral strains whose increment k has instantaneous ratio r[k]."""
    axial = h * np.arange(r.size + 1)
    lateral = np.concatenate([[0.0], np.cumsum(-r * h)])
    return axial, lateral


def test_crack_initiation_on_known_jump() -> None:
    n_inc, kj = 999, 459
    rng = np.random.default_rng(20230607)
    r = 0.2 + rng.normal(0.0, 1e-3, n_inc)
    k = np.arange(n_inc)
    r[kj:] += 0.03 * np.where(k[kj:] % 2 == 0, 1.0, -1.0)  # volatile ratio from increment kj
    axial, lateral = _ratio_series(r)
    sig = 1e10 * axial  # peak at the last sample
    # d[j] = |r[j-1] - r[j-2]| first jumps at j = kj + 1
    assert m.crack_initiation_stress(sig, axial, lateral) == pytest.approx(sig[kj + 1], rel=1e-12)


def test_crack_initiation_ignores_seating_noise() -> None:
    """Noisy strain ratios during the first 3 % of the peak (platen seating) must not count as
    the perturbation: with the default start_fraction = 0.05 the jump at increment 459 is found,
    with start_fraction = 0 the seating noise fires the detector at the start."""
    n_inc, kj = 999, 459
    rng = np.random.default_rng(7)
    r = 0.2 + rng.normal(0.0, 1e-3, n_inc)
    r[:30] += 0.05 * np.where(np.arange(30) % 2 == 0, 1.0, -1.0)  # seating: first 30 increments
    k = np.arange(n_inc)
    r[kj:] += 0.03 * np.where(k[kj:] % 2 == 0, 1.0, -1.0)
    axial, lateral = _ratio_series(r)
    sig = 1e10 * axial
    assert m.crack_initiation_stress(sig, axial, lateral) == pytest.approx(sig[kj + 1], rel=1e-12)
    assert m.crack_initiation_stress(sig, axial, lateral, start_fraction=0.0) < 0.05 * sig[-1]
    with pytest.raises(m.MeasureError, match="start_fraction"):
        m.crack_initiation_stress(sig, axial, lateral, start_fraction=0.5)


def test_crack_initiation_noise_free_ramp_and_none() -> None:
    n_inc, kj = 999, 300
    r = np.full(n_inc, 0.25)
    r[kj:] += 1e-3 * (np.arange(n_inc - kj) + 1)  # ratio starts growing at increment kj
    axial, lateral = _ratio_series(r)
    sig = 1e10 * axial
    assert m.crack_initiation_stress(sig, axial, lateral) == pytest.approx(sig[kj + 1], rel=1e-12)
    axial, lateral = _ratio_series(np.full(n_inc, 0.25))
    assert math.isnan(m.crack_initiation_stress(1e10 * axial, axial, lateral))
    with pytest.raises(m.MeasureError, match="baseline samples"):
        m.crack_initiation_stress(sig[::100], axial[::100], lateral[::100])


def test_crack_onset_from_counts() -> None:
    i = np.arange(1001, dtype=float)
    sig = np.where(i <= 900, 1e5 * i, 9e7 - 1e6 * (i - 900))
    count = np.maximum(0.0, i - 100.0)  # 800 cracks at the peak; 1 % = 8 -> first count 9 at i=109
    assert m.crack_onset_stress(sig, count) == pytest.approx(1e5 * 109)
    assert math.isnan(m.crack_onset_stress(sig, np.zeros_like(i)))


def test_crack_initiation_lsr_bilinear() -> None:
    sig = 1e5 * np.arange(1001, dtype=float)
    s_ci, s_cd = 4e7, 8e7
    lateral = -1e-11 * sig - 3e-11 * np.maximum(0.0, sig - s_ci)  # kink at sigma_ci
    # the departure from the origin-to-sigma_cd chord is piecewise linear, zero at both ends,
    # so its maximum is the kink
    assert m.crack_initiation_lsr(sig, lateral, s_cd) == pytest.approx(s_ci)
    assert m.crack_initiation_lsr(sig, -lateral, s_cd) == pytest.approx(s_ci)
    assert math.isnan(m.crack_initiation_lsr(sig, lateral, math.nan))
    with pytest.raises(m.MeasureError, match="sigma_cd"):
        m.crack_initiation_lsr(sig, lateral, 2e8)


# --------------------------------------------------------------------------------------------------
# Hoek-Brown and Mohr-Coulomb (oracles: doc/solvers.md Sect. 4.3)

ORACLES = [
    # sigma_ci, m_i, sigma3, sigma1 (table, 2 dp), phi' , c' (Hoek 2002), phi, c (LSQ MC)
    (
        200.0,
        28.9,
        [0, 10, 20, 30, 40, 50],
        [200.00, 322.73, 414.46, 491.95, 560.77, 623.59],
        53.25,
        34.67,
        51.74,
        39.50,
    ),
    (
        50.0,
        17.0,
        [0, 2.5, 5, 7.5, 10, 12.5],
        [50.00, 70.51, 87.16, 101.71, 114.88, 127.06],
        48.41,
        9.11,
        45.89,
        10.90,
    ),
    (
        100.0,
        9.0,
        [0, 5, 10, 15, 20, 25],
        [100.00, 125.42, 147.84, 168.30, 187.33, 205.28],
        41.78,
        20.69,
        37.91,
        25.26,
    ),
]


def hb_exact(s3: np.ndarray, sci: float, mi: float) -> np.ndarray:
    """Intact Hoek-Brown written out independently of the module."""
    return s3 + sci * np.sqrt(mi * s3 / sci + 1.0)


@pytest.mark.parametrize(("sci", "mi", "s3", "s1_table", "phi_h", "c_h", "phi_l", "c_l"), ORACLES)
def test_hoek_brown_and_mc_oracles(sci, mi, s3, s1_table, phi_h, c_h, phi_l, c_l) -> None:
    s3 = np.asarray(s3, dtype=float)
    s1 = hb_exact(s3, sci, mi)
    np.testing.assert_allclose(s1, s1_table, atol=0.005)  # the table is the formula, rounded
    np.testing.assert_allclose(m.hoek_brown_sigma1(s3, sci, mi), s1_table, atol=0.005)
    fit = m.hoek_brown_fit(s3, s1)
    assert fit.sigma_ci == pytest.approx(sci, rel=1e-9)
    assert fit.m_i == pytest.approx(mi, rel=1e-9)
    assert fit.r2 == pytest.approx(1.0, abs=1e-9) and fit.n == 6
    phi, c = m.hoek_brown_phi(mi, sci, 0.25 * sci)
    assert phi == pytest.approx(phi_h, abs=0.01) and c == pytest.approx(c_h, abs=0.01)
    mc = m.mohr_coulomb_fit(s3, s1)
    assert mc.phi_deg == pytest.approx(phi_l, abs=0.01) and mc.c == pytest.approx(c_l, abs=0.01)
    # identities
    assert mc.k == pytest.approx(m.mc_k(mc.phi_deg), rel=1e-12)
    assert mc.c == pytest.approx(mc.ucs / (2 * math.sqrt(mc.k)), rel=1e-12)


def test_mc_lsq_ldb_and_chord() -> None:
    s3 = np.arange(0.0, 51.0, 10.0)
    mc = m.mohr_coulomb_fit(s3, hb_exact(s3, 200.0, 28.9))
    assert mc.k == pytest.approx(8.313, abs=1e-3)
    chord = m.mohr_coulomb_fit(s3[:2], hb_exact(s3[:2], 200.0, 28.9))
    assert chord.k == pytest.approx(12.273, abs=1e-3)
    assert chord.phi_deg == pytest.approx(58.14, abs=0.01)
    assert chord.c == pytest.approx(28.54, abs=0.01)
    assert chord.ucs == pytest.approx(200.0) and chord.r2 == 1.0


def test_mc_identities() -> None:
    assert m.mc_k(30.0) == pytest.approx(3.000, abs=5e-4)
    assert m.mc_k(45.0) == pytest.approx(5.828, abs=5e-4)
    assert m.mc_k(55.0) == pytest.approx(10.059, abs=5e-4)
    assert m.mc_k(59.0) == pytest.approx(13.002, abs=5e-4)
    assert m.mc_phi(3.0) == pytest.approx(30.0, abs=1e-12)
    # sigma1 = 60 + 3 sigma3 exactly: phi = 30, c = 60 / (2 sqrt 3)
    fit = m.mohr_coulomb_fit([0.0, 5.0, 10.0], [60.0, 75.0, 90.0])
    assert fit.phi_deg == pytest.approx(30.0) and fit.c == pytest.approx(30.0 / math.sqrt(3.0))
    assert fit.r2 == pytest.approx(1.0)


def test_hoek_brown_noisy_band() -> None:
    """+-2 % on sigma1 (all 64 sign patterns) keeps m_i within a first-order error bound.

    Linearising m = b / sqrt(A) (b = S_xy/S_xx, A = sigma_ci^2 = ybar - b xbar) with respect to
    sigma1_j -> sigma1_j (1 + d_j): dy_j = 2 sigma1_j (sigma1_j - sigma3_j) d_j, db = sum w_j dy_j
    with w_j = (x_j - xbar)/S_xx, dA = sum (1/n - xbar w_j) dy_j, dm = (db - m dA/(2 sigma_ci)) /
    sigma_ci. The worst case of |dm| over |d_j| <= 0.02 is L = 0.02 sum_j |dm/dd_j|, reached at a
    sign corner to first order. Second-order terms scale with L/m (~16 % here), so the band is
    1.25 L (about +-20 % of m_i for these 6 tests); the worst corner must also come near L.
    """
    sci, mi = 200.0, 28.9
    s3 = np.arange(0.0, 51.0, 10.0)
    s1 = hb_exact(s3, sci, mi)
    n, xbar = s3.size, s3.mean()
    w = (s3 - xbar) / np.sum((s3 - xbar) ** 2)
    dy = 2.0 * s1 * (s1 - s3)
    grad = dy * (w - mi / (2 * sci) * (1.0 / n - xbar * w)) / sci
    bound = 0.02 * np.abs(grad).sum()
    assert 4.0 < bound < 5.5  # hand value 4.69
    devs = [
        m.hoek_brown_fit(s3, s1 * (1.0 + 0.02 * np.array(sg))).m_i - mi
        for sg in itertools.product((-1.0, 1.0), repeat=n)
    ]
    assert max(abs(d) for d in devs) <= 1.25 * bound
    assert max(abs(d) for d in devs) >= 0.9 * bound


def test_hoek_brown_least_squares_when_the_regression_intercept_is_not_positive() -> None:
    # peaks of a Table 5 forward run at lambda 0.58 (R = 20, packing 1, MPa): sigma3 reaches
    # half of sigma_c, the regression intercept sigma_ci^2 comes out negative
    s3 = np.array([0.0, 2.025, 4.05, 6.075, 8.1])
    s1 = np.array([14.88, 33.93, 51.66, 64.64, 78.75])
    slope, intercept, _ = m._regression(s3, (s1 - s3) ** 2)
    assert intercept < 0.0 < slope
    fit = m.hoek_brown_fit(s3, s1)
    assert fit.method == "least_squares" and fit.sigma_ci > 0.0 and fit.m_i > 0.0

    # it is the least-squares envelope: no nearby (sigma_ci, m_i) has smaller sigma1 residuals
    def sse(ci: float, mi: float) -> float:
        return float(np.sum((m.hoek_brown_sigma1(s3, ci, mi) - s1) ** 2))

    best = sse(fit.sigma_ci, fit.m_i)
    for dc, dm in itertools.product((0.99, 1.0, 1.01), repeat=2):
        assert sse(fit.sigma_ci * dc, fit.m_i * dm) >= best * (1.0 - 1e-9)
    # on exact Hoek-Brown data with a positive intercept the regression is kept (and exact)
    exact = m.hoek_brown_sigma1(s3, 15.0, 60.0)
    again = m.hoek_brown_fit(s3, exact)
    assert again.method == "regression"
    assert again.sigma_ci == pytest.approx(15.0, rel=1e-9) and again.m_i == pytest.approx(60.0)
    # and the least-squares path recovers an exact envelope to round-off
    lsq = m._hoek_brown_least_squares(s3, exact, (exact - s3) ** 2)
    assert lsq.sigma_ci == pytest.approx(15.0, rel=1e-7) and lsq.m_i == pytest.approx(60.0, 1e-7)


def test_fit_input_errors() -> None:
    with pytest.raises(m.MeasureError, match="need at least 3"):
        m.hoek_brown_fit([0.0, 10.0], [200.0, 320.0])
    with pytest.raises(m.MeasureError, match=r"sigma1\[1\]"):
        m.hoek_brown_fit([0.0, 10.0, 20.0], [200.0, 5.0, 400.0])
    with pytest.raises(m.MeasureError, match="finite"):
        m.hoek_brown_fit([0.0, 10.0, 20.0], [200.0, math.nan, 400.0])
    with pytest.raises(m.MeasureError, match="distinct"):
        m.hoek_brown_fit([5.0, 5.0, 5.0], [200.0, 210.0, 220.0])
    with pytest.raises(m.MeasureError, match="must match"):
        m.mohr_coulomb_fit([0.0, 10.0], [200.0])
    with pytest.raises(m.MeasureError, match="need at least 2"):
        m.mohr_coulomb_fit([0.0], [200.0])
    with pytest.raises(m.MeasureError, match="m_i"):
        m.hoek_brown_phi(-1.0, 200.0, 50.0)


# --------------------------------------------------------------------------------------------------
# strain from particle positions


def test_displacement_gradient_recovers_affine_map() -> None:
    rng = np.random.default_rng(7)
    ref = rng.uniform(-0.02, 0.02, size=(40, 2))
    grad = np.array([[1e-3, 2e-4], [-5e-4, -2e-3]])
    cur = ref + ref @ grad.T + np.array([1e-4, -3e-4])
    np.testing.assert_allclose(m.displacement_gradient(ref, cur), grad, rtol=0, atol=1e-12)
    tri = ref[:3]
    np.testing.assert_allclose(m.displacement_gradient(tri, cur[:3]), grad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        m.strain_from_gradient(grad), [[1e-3, -1.5e-4], [-1.5e-4, -2e-3]], atol=1e-18
    )


def test_strain_conventions() -> None:
    spin = np.array([[0.0, -1e-4], [1e-4, 0.0]])  # small rigid rotation: no strain
    np.testing.assert_allclose(m.strain_from_gradient(spin), 0.0, atol=0)
    # uniaxial shortening along y by 1e-3 with lateral bulging 2e-4
    ax, lat = m.axial_lateral_strain(np.diag([2e-4, -1e-3]))
    assert ax == pytest.approx(1e-3) and lat == pytest.approx(-2e-4)
    assert -lat / ax == pytest.approx(0.2)  # positive Poisson's ratio
    line = np.column_stack([np.linspace(0, 1, 5), np.zeros(5)])
    with pytest.raises(m.MeasureError, match="collinear"):
        m.displacement_gradient(line, line * 1.01)
