"""Tests for baselines.potentials: the properties Section 3.1 asks of gamma, psi and psi^h."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from baselines import potentials as pot
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE

D1 = 1.0
"""Hand-computed cases use d1 = 1 m, eta = 0.2 m: A = 0.36, C = 0.44 in b = beta / d1**2."""
ETA = 0.2
A_HAND, C_HAND = 0.36, 0.44
EPS = np.finfo(np.float64).eps
GRID_POINTS = 4001
"""Dense grids for monotonicity checks."""

# Central differences: h = STEP_FRAC * L, with L the distance to the nearest pole or kink. The
# truncation error h**2 f''' / 6 is then ~(h / L)**2 = 1e-8 relative to the slope (pole terms) or
# to scale / L (smooth terms), so TRUNC_SAFETY leaves a 100x margin and still catches any wrong
# factor above 1e-6. Rounding: each evaluation is off by a few ulps of |f| and of |f'| beta (beta
# itself is rounded), divided by 2 h.
STEP_FRAC = 1.0e-4
TRUNC_SAFETY = 100.0
ROUND_ULPS = 16.0
MIN_DIST_FRAC = 1.0e-4
"""Sampled points stay this far (in units of d1**2) from any pole or kink."""

d1s = st.floats(min_value=0.05, max_value=50.0)
eta_fracs = st.floats(min_value=0.02, max_value=0.95)
scales = st.floats(min_value=0.1, max_value=10.0)
unit = st.floats(min_value=0.0, max_value=1.0)
FAST = settings(max_examples=60, deadline=None)


def _band(d1: float, eta: float) -> tuple[float, float, float]:
    """``(inner, d1**2, outer)`` barriers of psi (m^2)."""
    return (d1 - eta) ** 2, d1**2, (d1 + eta) ** 2


def _assert_derivative(
    f: Callable[[np.ndarray], np.ndarray],
    df: Callable[[np.ndarray], np.ndarray],
    beta: float,
    dist: float,
    scale: float,
) -> None:
    h = STEP_FRAC * dist
    fp, fm = float(f(np.array(beta + h))), float(f(np.array(beta - h)))
    fd = (fp - fm) / (2.0 * h)
    exact = float(df(np.array(beta)))
    trunc = TRUNC_SAFETY * STEP_FRAC**2 * (abs(exact) + scale / dist)
    roundoff = ROUND_ULPS * EPS * (abs(fp) + abs(fm) + abs(exact) * beta) / (2.0 * h)
    assert abs(fd - exact) <= trunc + roundoff, (beta, fd, exact, trunc + roundoff)


# --------------------------------------------------------------------------- hand-computed values


def test_gamma_hand_values() -> None:
    # b = 0.5: (1 - b)**3 / b = 0.25; slope -(1 - b)**2 (1 + 2 b) / b**2 = -2 per unit b.
    assert pot.gamma(0.5, D1) == pytest.approx(0.25)
    assert pot.dgamma_dbeta(0.5, D1) == pytest.approx(-2.0)
    # d1 = 2: same b = 0.5, slope divided by d1**2 = 4; scale multiplies both.
    assert pot.gamma(2.0, 2.0, scale=3.0) == pytest.approx(0.75)
    assert pot.dgamma_dbeta(2.0, 2.0, scale=3.0) == pytest.approx(-1.5)
    np.testing.assert_array_equal(pot.gamma(np.array([1.0, 1.5, np.inf]), D1), 0.0)
    assert pot.gamma(0.0, D1) == np.inf
    assert pot.dgamma_dbeta(0.0, D1) == -np.inf


def test_psi_hand_values() -> None:
    # x = 0.2: 0.04 / (0.56 * 0.24); slope 0.2 (2 A C + 2 e**2 x) / (0.56 * 0.24)**2.
    assert pot.psi(1.2, D1, ETA) == pytest.approx(0.04 / (0.56 * 0.24))
    assert pot.dpsi_dbeta(1.2, D1, ETA) == pytest.approx(
        0.2 * (2 * A_HAND * C_HAND + 0.08 * 0.2) / (0.56 * 0.24) ** 2
    )
    # x = -0.2: 0.04 / (0.16 * 0.64).
    assert pot.psi(0.8, D1, ETA) == pytest.approx(0.04 / (0.16 * 0.64))


def test_psi_h_hand_values() -> None:
    peak = C_HAND / (3 * A_HAND)
    assert pot.psi_h_peak(D1, ETA) == pytest.approx(peak)
    # Mid-band t = 1/2: smoothstep 1/2, slope 6 t (1 - t) / C = 1.5 / C.
    assert pot.psi_h(1.0 + C_HAND / 2, D1, ETA) == pytest.approx(peak / 2)
    assert pot.dpsi_h_dbeta(1.0 + C_HAND / 2, D1, ETA) == pytest.approx(peak * 1.5 / C_HAND)


def test_shapes_and_dtype() -> None:
    beta = np.full((2, 3, 4), 0.9)
    for out in (
        pot.gamma(beta, D1),
        pot.dgamma_dbeta(beta, D1),
        pot.psi(beta, D1, ETA),
        pot.dpsi_dbeta(beta, D1, ETA),
        pot.psi_h(beta, D1, ETA),
        pot.dpsi_h_dbeta(beta, D1, ETA),
    ):
        assert out.shape == beta.shape
        assert out.dtype == np.float64


# ------------------------------------------------------------------------------------ validation

ALL_FUNCS: list[Callable[..., object]] = [
    lambda beta, d1, eta: pot.gamma(beta, d1),
    lambda beta, d1, eta: pot.dgamma_dbeta(beta, d1),
    pot.psi,
    pot.dpsi_dbeta,
    pot.psi_h,
    pot.dpsi_h_dbeta,
    pot.in_psi_domain,
    lambda beta, d1, eta: pot.pair_force_coefficient(beta, np.int8(CONFINED), d1, eta),
]
ETA_FUNCS = ALL_FUNCS[2:]


@pytest.mark.parametrize("func", ALL_FUNCS)
@pytest.mark.parametrize("d1", [0.0, -1.0, np.nan, np.inf, True])
def test_bad_d1_raises(func: Callable[..., object], d1: float) -> None:
    with pytest.raises(ValueError, match="d1"):
        func(0.5, d1, 0.1)


@pytest.mark.parametrize("func", ETA_FUNCS)
@pytest.mark.parametrize("eta", [0.0, -0.1, np.nan, 1.0, 1.5])
def test_bad_eta_raises(func: Callable[..., object], eta: float) -> None:
    with pytest.raises(ValueError, match="eta"):
        func(0.5, 1.0, eta)


@pytest.mark.parametrize("func", ALL_FUNCS)
@pytest.mark.parametrize("beta", [-1e-3, np.nan, [0.5, -2.0]])
def test_bad_beta_raises(func: Callable[..., object], beta: object) -> None:
    with pytest.raises(ValueError, match="beta"):
        func(beta, 1.0, 0.1)


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: pot.gamma(0.5, D1, scale=0.0), "scale"),
        (lambda: pot.psi(0.9, D1, ETA, scale=-1.0), "scale"),
        (lambda: pot.psi_h_peak(D1, ETA, scale=np.inf), "scale"),
        (lambda: pot.pair_force_coefficient(0.5, 1, D1, ETA, gamma_scale=0.0), "gamma_scale"),
        (lambda: pot.pair_force_coefficient(0.5, 1, D1, ETA, psi_scale=-2.0), "psi_scale"),
        (lambda: pot.pair_force_coefficient(0.5, 4, D1, ETA), "phase"),
        (lambda: pot.pair_force_coefficient(0.5, -1, D1, ETA), "phase"),
        (lambda: pot.pair_force_coefficient(0.5, 1.0, D1, ETA), "phase"),
    ],
)
def test_bad_gains_and_phases_raise(call: Callable[[], object], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        call()


# ----------------------------------------------------------------------------------------- gamma


@FAST
@given(d1=d1s, scale=scales)
def test_gamma_blows_up_at_zero_like_one_over_b(d1: float, scale: float) -> None:
    t = 10.0 ** -np.arange(3, 13)  # b = beta / d1**2 -> 0
    beta = t * d1**2
    value = pot.gamma(beta, d1, scale)
    assert np.all(np.diff(value) > 0)
    # gamma b / scale = (1 - b)**3 in [1 - 3 b, 1]: unbounded at the rate 1 / b.
    np.testing.assert_array_less(np.abs(value * t / scale - 1.0), 3.0 * t + ROUND_ULPS * EPS)
    # dgamma d1**2 b**2 / scale = -(1 - b)**2 (1 + 2 b) = -(1 - 3 b**2 + 2 b**3).
    slope = pot.dgamma_dbeta(beta, d1, scale)
    np.testing.assert_array_less(
        np.abs(slope * d1**2 * t**2 / scale + 1.0), 3.0 * t**2 + ROUND_ULPS * EPS
    )


@FAST
@given(d1=d1s, scale=scales)
def test_gamma_decreasing_then_flat(d1: float, scale: float) -> None:
    m = d1**2
    below = np.linspace(0.0, m, GRID_POINTS)[1:-1]
    assert np.all(np.diff(pot.gamma(below, d1, scale)) < 0)
    assert np.all(pot.dgamma_dbeta(below, d1, scale) < 0)
    beyond = np.concatenate([[m], np.linspace(m, 10 * m, GRID_POINTS)[1:]])
    np.testing.assert_array_equal(pot.gamma(beyond, d1, scale), 0.0)
    np.testing.assert_array_equal(pot.dgamma_dbeta(beyond, d1, scale), 0.0)


@FAST
@given(d1=d1s, scale=scales)
def test_gamma_is_c2_at_d1_squared(d1: float, scale: float) -> None:
    m = d1**2
    t = 10.0 ** -np.arange(2, 6)  # one-sided steps, in units of d1**2
    delta = t * m
    # Values: gamma(m - delta) = scale t**3 / (1 - t) -> 0 = gamma(m).
    assert pot.gamma(m, d1, scale) == 0.0
    np.testing.assert_allclose(pot.gamma(m - delta, d1, scale), scale * t**3 / (1 - t), rtol=1e-9)
    # First derivative from the left, as a difference quotient of values, vanishes like t**2,
    # and so does the closed-form slope (-3 scale t**2 / m to leading order).
    left_quotient = (pot.gamma(m, d1, scale) - pot.gamma(m - delta, d1, scale)) / delta
    np.testing.assert_array_less(np.abs(left_quotient), 2.0 * scale * t**2 / m)
    np.testing.assert_array_less(
        np.abs(pot.dgamma_dbeta(m - delta, d1, scale)), 4 * scale * t**2 / m
    )
    # Second derivative from the left, a one-sided second difference of values: 6 scale t / m**2
    # to leading order, vanishing linearly. A C^1-only gamma (e.g. (1 - b)**2 / b) would leave
    # 2 scale / m**2 here. From the right every difference is exactly 0.
    second_left = (
        pot.gamma(m, d1, scale)
        - 2 * pot.gamma(m - delta, d1, scale)
        + pot.gamma(m - 2 * delta, d1, scale)
    ) / delta**2
    np.testing.assert_array_less(np.abs(second_left), 7.0 * scale * t / m**2)
    assert np.all(second_left > 0)  # convex approach, not rounding noise
    second_right = (
        pot.gamma(m, d1, scale)
        - 2 * pot.gamma(m + delta, d1, scale)
        + pot.gamma(m + 2 * delta, d1, scale)
    ) / delta**2
    np.testing.assert_array_equal(second_right, 0.0)
    # The slope's own left difference quotient is the second derivative too: 3 scale t / m**2.
    slope_quotient = (
        pot.dgamma_dbeta(m, d1, scale) - pot.dgamma_dbeta(m - delta, d1, scale)
    ) / delta
    np.testing.assert_array_less(np.abs(slope_quotient), 4.0 * scale * t / m**2)


@FAST
@given(d1=d1s, scale=scales, u=unit)
def test_dgamma_matches_finite_differences(d1: float, scale: float, u: float) -> None:
    m = d1**2
    beta = 2.0 * m * u  # (0, 2 d1**2): the pole at 0, the kink at d1**2, and the flat part
    dist = min(beta, abs(beta - m))
    assume(dist >= MIN_DIST_FRAC * m)
    _assert_derivative(
        lambda b: pot.gamma(b, d1, scale),
        lambda b: pot.dgamma_dbeta(b, d1, scale),
        beta,
        dist,
        scale,
    )


# ------------------------------------------------------------------------------------------- psi


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales)
def test_psi_zero_value_and_slope_at_d1_squared(d1: float, frac: float, scale: float) -> None:
    eta = frac * d1
    assert pot.psi(d1**2, d1, eta, scale) == 0.0
    assert pot.dpsi_dbeta(d1**2, d1, eta, scale) == 0.0


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales)
def test_psi_well_shape(d1: float, frac: float, scale: float) -> None:
    eta = frac * d1
    inner, m, outer = _band(d1, eta)
    left = np.linspace(inner, m, GRID_POINTS)[1:]
    right = np.linspace(m, outer, GRID_POINTS)[:-1]
    assert np.all(np.diff(pot.psi(left, d1, eta, scale)) < 0)
    assert np.all(np.diff(pot.psi(right, d1, eta, scale)) > 0)
    assert np.all(pot.psi(np.concatenate([left, right]), d1, eta, scale) >= 0)
    assert np.all(pot.dpsi_dbeta(left[:-1], d1, eta, scale) < 0)
    assert np.all(pot.dpsi_dbeta(right[1:], d1, eta, scale) > 0)


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales)
def test_psi_blows_up_at_both_barriers(d1: float, frac: float, scale: float) -> None:
    eta = frac * d1
    inner, m, outer = _band(d1, eta)
    a, c = (m - inner) / m, (outer - m) / m
    k = 10.0 ** -np.arange(3, 10)  # distance to the barrier as a fraction of A (resp. C)
    # Near x = -A: psi delta / scale = (1 - k)**2 A**2 / (A + C - k A) -> A**2 / (A + C), so psi
    # grows like 1 / delta; the relative gap is -2 k + k A / (A + C) to first order. delta is
    # read back from the rounded beta, which is what psi actually sees.
    beta = inner + k * a * m
    near_inner = pot.psi(beta, d1, eta, scale)
    assert np.all(np.diff(near_inner) > 0)
    ratio = near_inner * ((beta - inner) / m) / (scale * a**2 / (a + c))
    np.testing.assert_array_less(np.abs(ratio - 1.0), 3.0 * k)
    beta = outer - k * c * m
    near_outer = pot.psi(beta, d1, eta, scale)
    assert np.all(np.diff(near_outer) > 0)
    ratio = near_outer * ((outer - beta) / m) / (scale * c**2 / (a + c))
    np.testing.assert_array_less(np.abs(ratio - 1.0), 3.0 * k)


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales)
def test_psi_slope_unbounded_toward_barriers_until_the_cap(
    d1: float, frac: float, scale: float
) -> None:
    eta = frac * d1
    inner, m, outer = _band(d1, eta)
    a, c = (m - inner) / m, (outer - m) / m
    cap = pot.PSI_SLOPE_CAP * scale / m
    k = 10.0 ** -np.arange(1, 13, 0.5)
    beta_inner, beta_outer = inner + k * a * m, outer - k * c * m
    toward_inner = pot.dpsi_dbeta(beta_inner, d1, eta, scale)
    toward_outer = pot.dpsi_dbeta(beta_outer, d1, eta, scale)
    assert np.all(np.diff(toward_inner) <= 0) and np.all(np.diff(toward_outer) >= 0)
    assert toward_inner[-1] == pytest.approx(-cap, rel=4 * EPS)
    assert toward_outer[-1] == pytest.approx(cap, rel=4 * EPS)
    # Below the cap (with a margin, so no capped entry slips in) the slope is the derivative of
    # the partial fractions, -A**2 / ((A + C) (x + A)**2) + C**2 / ((A + C) (C - x)**2) in b,
    # with the same rounding allowance as test_psi_matches_partial_fractions.
    for beta, slope in ((beta_inner, toward_inner), (beta_outer, toward_outer)):
        free = np.abs(slope) < 0.5 * cap
        near, far = (beta[free] - inner) / m, (outer - beta[free]) / m
        expected = (scale / m) * (c**2 / far**2 - a**2 / near**2) / (a + c)
        np.testing.assert_allclose(slope[free], expected, rtol=ROUND_ULPS * EPS / a)


def test_psi_outside_domain() -> None:
    inner, m, outer = _band(D1, ETA)
    cap = pot.PSI_SLOPE_CAP / m
    outside_low = np.array([0.0, inner / 2, inner])
    outside_high = np.array([outer, 2 * outer, np.inf])
    for beta, sign in ((outside_low, -1.0), (outside_high, 1.0)):
        assert not pot.in_psi_domain(beta, D1, ETA).any()
        np.testing.assert_array_equal(pot.psi(beta, D1, ETA), np.inf)
        np.testing.assert_array_equal(pot.dpsi_dbeta(beta, D1, ETA), sign * cap)
    inside = np.nextafter(np.array([inner, outer]), m)
    assert pot.in_psi_domain(inside, D1, ETA).all()
    assert np.isfinite(pot.psi(inside, D1, ETA)).all()


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales)
def test_capped_psi_slope_is_monotone_everywhere(d1: float, frac: float, scale: float) -> None:
    # psi is convex on its domain and the cap matches the value outside, so the slope a
    # controller sees is non-decreasing over all of [0, inf): no jump back at the barriers.
    eta = frac * d1
    _, _, outer = _band(d1, eta)
    beta = np.linspace(0.0, 2.0 * outer, 4 * GRID_POINTS)
    assert np.all(np.diff(pot.dpsi_dbeta(beta, d1, eta, scale)) >= 0)


@FAST
@given(d1=d1s, frac=eta_fracs, u=unit)
def test_psi_matches_partial_fractions(d1: float, frac: float, u: float) -> None:
    # Independent oracle: psi = -1 + A**2 / ((A + C)(x + A)) + C**2 / ((A + C)(C - x)) in b.
    eta = frac * d1
    inner, m, outer = _band(d1, eta)
    beta = inner + u * (outer - inner)
    assume(pot.in_psi_domain(beta, d1, eta))
    a, c = (m - inner) / m, (outer - m) / m
    # x + A and C - x taken from beta directly, so the oracle keeps its precision at the poles.
    poles = a**2 / ((a + c) * (beta - inner) / m) + c**2 / ((a + c) * (outer - beta) / m)
    # Rounding: A and C carry ulps of d1**2 / (A d1**2) relative error (the subtraction
    # d1**2 - inner), and -1 cancels against the poles near x = 0: so ulps of (poles + 1) / A.
    tol = ROUND_ULPS * EPS * (poles + 1.0) / a
    assert pot.psi(beta, d1, eta) == pytest.approx(poles - 1.0, rel=0.0, abs=tol)


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales, u=unit)
def test_dpsi_matches_finite_differences(d1: float, frac: float, scale: float, u: float) -> None:
    eta = frac * d1
    inner, m, outer = _band(d1, eta)
    beta = inner + u * (outer - inner)
    dist = min(beta - inner, outer - beta)
    assume(dist >= MIN_DIST_FRAC * m)
    assume(abs(pot.dpsi_dbeta(beta, d1, eta, scale)) < 0.5 * pot.PSI_SLOPE_CAP * scale / m)
    _assert_derivative(
        lambda b: pot.psi(b, d1, eta, scale),
        lambda b: pot.dpsi_dbeta(b, d1, eta, scale),
        beta,
        dist,
        scale,
    )


# ----------------------------------------------------------------------------------------- psi^h


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales)
def test_psi_h_shape(d1: float, frac: float, scale: float) -> None:
    eta = frac * d1
    _, m, outer = _band(d1, eta)
    peak = pot.psi_h_peak(d1, eta, scale)
    assert pot.psi_h(m, d1, eta, scale) == 0.0
    assert pot.dpsi_h_dbeta(m, d1, eta, scale) == pot.dpsi_dbeta(m, d1, eta, scale) == 0.0
    band = np.linspace(m, outer, GRID_POINTS)[1:-1]
    assert np.all(np.diff(pot.psi_h(band, d1, eta, scale)) > 0)
    assert np.all(pot.dpsi_h_dbeta(band, d1, eta, scale) > 0)
    beyond = np.concatenate([[outer], np.linspace(outer, 10 * outer, GRID_POINTS)[1:], [np.inf]])
    np.testing.assert_array_equal(pot.psi_h(beyond, d1, eta, scale), peak)
    np.testing.assert_array_equal(pot.dpsi_h_dbeta(beyond, d1, eta, scale), 0.0)
    below = np.linspace(0.0, m, GRID_POINTS)
    np.testing.assert_array_equal(pot.psi_h(below, d1, eta, scale), 0.0)
    np.testing.assert_array_equal(pot.dpsi_h_dbeta(below, d1, eta, scale), 0.0)
    assert scale / 3 <= peak < scale


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales)
def test_psi_h_is_c1_at_both_ends(d1: float, frac: float, scale: float) -> None:
    # Differentiable everywhere: the one-sided difference quotients at d1**2 and (d1 + eta)**2
    # tend to the slope there (0 on both sides), at the rate 3 P t / width of the smoothstep.
    eta = frac * d1
    _, m, outer = _band(d1, eta)
    width = outer - m
    peak = pot.psi_h_peak(d1, eta, scale)
    t = 10.0 ** -np.arange(2, 7)
    delta = t * width
    bound = 3.0 * peak * t / width
    at_start = (pot.psi_h(m + delta, d1, eta, scale) - pot.psi_h(m, d1, eta, scale)) / delta
    at_end = (pot.psi_h(outer, d1, eta, scale) - pot.psi_h(outer - delta, d1, eta, scale)) / delta
    np.testing.assert_array_less(np.abs(at_start), bound)
    # At the far end the quotient subtracts two values close to P: allow ulps of P / delta.
    np.testing.assert_array_less(np.abs(at_end), bound + ROUND_ULPS * EPS * peak / delta)
    np.testing.assert_array_less(pot.dpsi_h_dbeta(m + delta, d1, eta, scale), 2 * bound)
    np.testing.assert_array_less(pot.dpsi_h_dbeta(outer - delta, d1, eta, scale), 2 * bound)


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales)
def test_psi_h_default_peak_matches_psi_curvature(d1: float, frac: float, scale: float) -> None:
    # Same value, slope and curvature at d1**2: the slopes agree to first order, so their ratio
    # tends to 1 (any other peak P' leaves P' / P). In b, with x = delta / d1**2:
    # dpsi = 2 x / (A C) + 3 x**2 (A - C) / (A C)**2 + ..., dpsi_h = 6 P x / C**2 - 6 P x**2 / C**3,
    # so ratio - 1 = (3 C - 5 A) x / (2 A C) + O(x**2), below 4 x / min(A, C) in size.
    eta = frac * d1
    inner, m, outer = _band(d1, eta)
    a, c = (m - inner) / m, (outer - m) / m
    x = c * 10.0 ** -np.arange(2, 6)
    ratio = pot.dpsi_h_dbeta(m + x * m, d1, eta, scale) / pot.dpsi_dbeta(m + x * m, d1, eta, scale)
    np.testing.assert_array_less(np.abs(ratio - 1.0), 8.0 * x / min(a, c))


@FAST
@given(d1=d1s, frac=eta_fracs, scale=scales, u=unit)
def test_dpsi_h_matches_finite_differences(d1: float, frac: float, scale: float, u: float) -> None:
    eta = frac * d1
    _, m, outer = _band(d1, eta)
    beta = 0.5 * m + u * (2.0 * outer - 0.5 * m)
    dist = min(abs(beta - m), abs(beta - outer))
    assume(dist >= MIN_DIST_FRAC * m)
    _assert_derivative(
        lambda b: pot.psi_h(b, d1, eta, scale),
        lambda b: pot.dpsi_h_dbeta(b, d1, eta, scale),
        beta,
        dist,
        scale,
    )


# ---------------------------------------------------------------------------- pair coefficients


def _potential(beta: float, phase: int, d1: float, eta: float) -> float:
    """V_ij of one link by phase, summed naively (the integral of pair_force_coefficient)."""
    if phase == NONE:
        return 0.0
    value = float(pot.gamma(beta, d1))
    if phase == CONFINED:
        value += float(pot.psi(beta, d1, eta))
    elif phase == NEW:
        value += float(pot.psi_h(beta, d1, eta))
    return value


def _coefficient_oracle(beta: np.ndarray, phase: np.ndarray, d1: float, eta: float) -> np.ndarray:
    out = np.zeros(beta.shape)
    for idx in np.ndindex(beta.shape):
        b, p = float(beta[idx]), int(phase[idx])
        if p == DISPERSING:
            out[idx] = pot.dgamma_dbeta(b, d1)
        elif p == CONFINED:
            out[idx] = pot.dgamma_dbeta(b, d1) + pot.dpsi_dbeta(b, d1, eta)
        elif p == NEW:
            out[idx] = pot.dgamma_dbeta(b, d1) + pot.dpsi_h_dbeta(b, d1, eta)
    return out


def test_pair_coefficient_matches_loop_oracle() -> None:
    rng = np.random.default_rng(7)
    beta = rng.uniform(0.05, 2.0, size=(3, 5, 6))
    phase = rng.integers(0, 4, size=beta.shape).astype(np.int8)
    np.testing.assert_allclose(
        pot.pair_force_coefficient(beta, phase, D1, ETA),
        _coefficient_oracle(beta, phase, D1, ETA),
        rtol=1e-12,
    )


def test_pair_coefficient_ignores_padding_of_empty_slots() -> None:
    beta = np.array([np.nan, 0.0, np.inf, -1.0, 0.5])
    phase = np.array([NONE, NONE, NONE, NONE, DISPERSING], dtype=np.int8)
    out = pot.pair_force_coefficient(beta, phase, D1, ETA)
    np.testing.assert_array_equal(out[:4], 0.0)
    assert out[4] == pytest.approx(-2.0)


def test_pair_coefficient_broadcasts() -> None:
    beta = np.array([0.5, 0.9, 1.1])
    phase = np.array([[DISPERSING], [CONFINED]], dtype=np.int8)
    out = pot.pair_force_coefficient(beta, phase, D1, ETA)
    assert out.shape == (2, 3)
    np.testing.assert_allclose(out[0], pot.dgamma_dbeta(beta, D1))
    np.testing.assert_allclose(out[1], pot.dgamma_dbeta(beta, D1) + pot.dpsi_dbeta(beta, D1, ETA))


def _two_robot_separation_rate(distance: float, phase: int) -> float:
    """d(beta)/dt for robots 0 and 1 under eq. (3.2), summed by a naive loop over neighbours."""
    q = np.array([[0.3, -0.1], [0.3 + distance * 0.6, -0.1 + distance * 0.8]])
    u = np.zeros_like(q)
    for i in range(2):
        for j in range(2):
            if i == j:
                continue
            beta = float(np.sum((q[i] - q[j]) ** 2))
            coeff = float(pot.pair_force_coefficient(beta, np.int8(phase), D1, ETA))
            u[i] -= 2.0 * coeff * (q[i] - q[j])
    return float(2.0 * np.dot(q[0] - q[1], u[0] - u[1]))


@pytest.mark.parametrize(
    ("distance", "phase", "sign"),
    [
        (0.5, DISPERSING, 1.0),  # gamma pushes apart
        (0.95, DISPERSING, 1.0),
        (0.9, CONFINED, 1.0),  # gamma and psi both push apart below d1
        (1.01, CONFINED, -1.0),  # psi pulls back just above d1
        (1.15, CONFINED, -1.0),
        (1.05, NEW, -1.0),  # psi^h pulls a new edge in
        (0.5, NEW, 1.0),  # gamma still repels a new edge that overshot
        (1.1, DISPERSING, 0.0),  # gamma is flat beyond d1
        (1.3, NEW, 0.0),  # psi^h is flat beyond d1 + eta
        (0.5, NONE, 0.0),
    ],
)
def test_two_robots_push_apart_or_pull_together(distance: float, phase: int, sign: float) -> None:
    rate = _two_robot_separation_rate(distance, phase)
    assert np.sign(rate) == sign, rate


@pytest.mark.parametrize(
    ("phase", "distance"),
    [(DISPERSING, 0.5), (DISPERSING, 0.9), (NEW, 0.5), (NEW, 1.05), (NEW, 1.15)]
    + [(CONFINED, r) for r in (0.85, 0.9, 1.05, 1.15)],  # psi lives on (0.8, 1.2) only
)
def test_coefficient_is_the_gradient_of_the_link_potential(phase: int, distance: float) -> None:
    # dV_ij/dq_i = 2 dV/dbeta (q_i - q_j): checks the factor 2 and the sign in eq. (3.2).
    q_i = np.array([0.2, 0.4])
    q_j = q_i + distance * np.array([np.cos(0.7), np.sin(0.7)])
    beta = float(np.sum((q_i - q_j) ** 2))
    coeff = float(pot.pair_force_coefficient(beta, np.int8(phase), D1, ETA))
    # Every case is >= 0.08 m^2 in beta from a kink or pole, so this step is far below that.
    h = STEP_FRAC * ETA
    grad = np.zeros(2)
    for axis in range(2):
        step = np.zeros(2)
        step[axis] = h
        grad[axis] = (
            _potential(float(np.sum((q_i + step - q_j) ** 2)), phase, D1, ETA)
            - _potential(float(np.sum((q_i - step - q_j) ** 2)), phase, D1, ETA)
        ) / (2.0 * h)
    np.testing.assert_allclose(grad, 2.0 * coeff * (q_i - q_j), rtol=1e-6, atol=1e-9)
