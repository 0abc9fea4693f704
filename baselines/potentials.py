"""Dispersion potentials of Section 3.1 in closed form, and the per-link force of eq. (3.2).

Every function takes ``beta``, the squared inter-robot distance (m^2), as a scalar or an array of
any shape, and works elementwise in float64. The potentials are written in the normalised squared
distance ``b = beta / d1**2`` and ``e = eta / d1``, so their shape does not depend on the length
unit, and are multiplied by a gain ``scale`` (by default :data:`UNIT_SCALE`, the normalised form;
the controllers pass their own gains). With ``scale`` in m^2/s the potentials are in m^2/s
and eq. (3.2), ``u_i1 = -sum_j 2 dV/dbeta_ij (q_i - q_j)``, returns a velocity in m/s.

Closed forms, with ``x = b - 1``, ``A = 1 - (1 - e)**2 = e (2 - e)`` and
``C = (1 + e)**2 - 1 = e (2 + e)`` (psi's barriers sit at ``x = -A`` and ``x = C``):

* ``gamma = scale (1 - b)**3 / b`` for ``b < 1``, ``0`` beyond (dispersion, Section 3.1).
* ``psi = scale x**2 / ((x + A) (C - x))`` on ``(1 - A, 1 + C)``, the open interval
  ``((d1 - eta)**2, (d1 + eta)**2)`` (connectivity maintenance).
* ``psi_h = P (3 t**2 - 2 t**3)`` with ``t = clip(x / C, 0, 1)`` and ``P = scale C / (3 A)``
  (the pull on a new edge).

A C^2 gamma has zero slope at ``d1**2``: under gamma alone ``beta`` approaches ``d1**2`` only
asymptotically (its rate vanishes like ``(d1**2 - beta)**2``), so it never equals ``d1**2`` in
finite time. The switching instant ``t*_ij`` of eq. (3.1) is therefore detected with a tolerance
``switch_tol < eta`` (see ``swarm_env.links.advance_phase``), never by equality.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from baselines.protocol import positive
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE

UNIT_SCALE: float = 1.0
"""Gain (m^2/s) at which every potential here is its normalised form of Section 3.1.

The default ``scale`` (and ``gamma_scale``, ``psi_scale``) of the functions of this module, for
studying the shapes: with it, ``gamma``, ``psi`` and ``psi_h`` are the paper's formulas in ``b``
and ``e`` with no gain. It is not what the controllers use: a gain that keeps the sampled loop
stable at the env's ``dt`` is a property of the controller, defined once in
:mod:`baselines.dispersion` (``DEFAULT_GAMMA_SCALE``, ``DEFAULT_PSI_SCALE``), which explains
its values and passes them here explicitly.
"""
PSI_SLOPE_CAP: float = 1.0e6
"""Cap on the dimensionless slope ``d1**2 |dpsi/dbeta| / scale``.

psi is a barrier, so its exact slope is unbounded at the edges of its domain, and a discrete-time
step can land a link outside the domain, where psi has no slope at all. :func:`dpsi_dbeta` clips to
``+-PSI_SLOPE_CAP * scale / d1**2`` so a controller stays finite and still pushes the link back in
the right direction. At the cap a link of length ``~d1`` gets a speed of ``~2e6 scale / d1`` m/s,
far above any actuator limit, so the cap never weakens an action that the env does not saturate
anyway. For ``eta / d1 = 0.2`` the exact slope exceeds the cap only within ``4e-4 d1**2`` of the
domain edges (``sqrt(A**2 / ((A + C) PSI_SLOPE_CAP))`` in ``b``).
"""

_PHASE_CODES: tuple[int, ...] = (NONE, DISPERSING, CONFINED, NEW)


def _check_d1(d1: float) -> float:
    return positive("d1", d1, "m")


def _check_eta(eta: float, d1: float) -> float:
    eta = positive("eta", eta, "m")
    if eta >= d1:
        # psi's inner barrier sits at (d1 - eta)**2, which must be a positive squared distance.
        raise ValueError(f"eta must be smaller than d1 = {d1!r} (m), got eta = {eta!r}")
    return eta


def _check_scale(scale: float, name: str = "scale") -> float:
    return positive(name, scale, "m^2/s")


def _check_beta(beta: ArrayLike) -> np.ndarray:
    b = np.asarray(beta, dtype=np.float64)
    bad = np.isnan(b) | (b < 0)
    if bad.any():
        raise ValueError(
            f"beta must be squared distances >= 0 (m^2), got {b[bad].ravel()[0]!r} "
            f"in {int(bad.sum())} entr{'y' if bad.sum() == 1 else 'ies'}"
        )
    return b


def _barriers(d1: float, eta: float) -> tuple[float, float]:
    """psi's inner and outer barriers ``((d1 - eta)**2, (d1 + eta)**2)`` (m^2)."""
    return (d1 - eta) ** 2, (d1 + eta) ** 2


def gamma(beta: ArrayLike, d1: float, scale: float = UNIT_SCALE) -> np.ndarray:
    """Dispersion potential gamma_ij (Section 3.1): ``scale (1 - b)**3 / b`` for ``b < 1``, else 0.

    With ``f(b) = (1 - b)**3 / b = 1/b - 3 + 3 b - b**2``: ``f' = -(1 - b)**2 (1 + 2 b) / b**2 < 0``
    on ``(0, 1)`` (decreasing), ``f ~ 1/b -> +inf`` as ``b -> 0``, and ``f``, ``f'`` and
    ``f'' = 2 (1 - b) (1 + b + b**2) / b**3`` all carry a factor ``(1 - b)``, so they meet the
    zero extension at ``b = 1``: gamma is C^2 on ``(0, inf)``, not C^3 (``f'''(1) = -6``).

    Args:
        beta: squared distances (m^2), any shape, ``>= 0``.
        d1: dispersion radius (m), ``> 0``.
        scale: gain (m^2/s), ``> 0``.

    Returns:
        float64 array shaped like ``beta``.
    """
    d1 = _check_d1(d1)
    scale = _check_scale(scale)
    m = d1**2
    b = _check_beta(beta)
    inside = b < m
    # Evaluated in m^2 rather than in b: m - beta > 0 exactly where the mask says so.
    b_in = np.where(inside, b, m)
    with np.errstate(divide="ignore"):  # beta = 0 is the collision limit, +inf by definition
        value = scale * (m - b_in) ** 3 / (b_in * m**2)
    return np.where(inside, value, 0.0)


def dgamma_dbeta(beta: ArrayLike, d1: float, scale: float = UNIT_SCALE) -> np.ndarray:
    """``dgamma/dbeta = -(scale / d1**2) (1 - b)**2 (1 + 2 b) / b**2`` for ``b < 1``, else 0.

    Strictly negative on ``(0, d1**2)``; ``-inf`` at ``beta = 0`` (coincident robots, where the
    direction ``q_i - q_j`` of eq. (3.2) is undefined anyway: the caller must handle it).

    Args:
        beta: squared distances (m^2), any shape, ``>= 0``.
        d1: dispersion radius (m), ``> 0``.
        scale: gain (m^2/s), ``> 0``.

    Returns:
        float64 array shaped like ``beta`` (1/s).
    """
    d1 = _check_d1(d1)
    scale = _check_scale(scale)
    m = d1**2
    b = _check_beta(beta)
    inside = b < m
    b_in = np.where(inside, b, m)
    with np.errstate(divide="ignore"):
        slope = -scale * (m - b_in) ** 2 * (m + 2.0 * b_in) / (b_in * m) ** 2
    return np.where(inside, slope, 0.0)


def in_psi_domain(beta: ArrayLike, d1: float, eta: float) -> np.ndarray:
    """True where ``(d1 - eta)**2 < beta < (d1 + eta)**2``, the open domain of psi.

    Args:
        beta: squared distances (m^2), any shape, ``>= 0``.
        d1: dispersion radius (m), ``> 0``.
        eta: half-width of the confinement band (m), ``0 < eta < d1``.

    Returns:
        bool array shaped like ``beta``.
    """
    d1 = _check_d1(d1)
    eta = _check_eta(eta, d1)
    inner, outer = _barriers(d1, eta)
    b = _check_beta(beta)
    return (b > inner) & (b < outer)


def psi(beta: ArrayLike, d1: float, eta: float, scale: float = UNIT_SCALE) -> np.ndarray:
    """Connectivity-maintenance barrier psi_ij (Section 3.1): ``scale x**2 / ((x + A) (C - x))``.

    Zero with zero slope at ``d1**2`` (the double root ``x = 0``), non-negative, ``+inf`` at both
    ``(d1 -+ eta)**2`` (the simple roots of the denominator). In partial fractions
    ``psi / scale = -1 + A**2 / ((A + C) (x + A)) + C**2 / ((A + C) (C - x))``: a sum of two
    convex poles, so psi is strictly convex on its domain, which makes its slope increasing.
    Outside the open domain it returns ``+inf``: the barrier has been crossed, which no
    continuous-time trajectory can do.

    Args:
        beta: squared distances (m^2), any shape, ``>= 0``.
        d1: dispersion radius (m), ``> 0``.
        eta: half-width of the confinement band (m), ``0 < eta < d1``.
        scale: gain (m^2/s), ``> 0``.

    Returns:
        float64 array shaped like ``beta``.
    """
    d1 = _check_d1(d1)
    eta = _check_eta(eta, d1)
    scale = _check_scale(scale)
    inner, outer = _barriers(d1, eta)
    m = d1**2
    b = _check_beta(beta)
    inside = (b > inner) & (b < outer)
    # In m^2 (psi is scale-free): both factors of the denominator are exactly positive inside.
    b_in = np.where(inside, b, m)
    value = scale * (b_in - m) ** 2 / ((b_in - inner) * (outer - b_in))
    return np.where(inside, value, np.inf)


def dpsi_dbeta(beta: ArrayLike, d1: float, eta: float, scale: float = UNIT_SCALE) -> np.ndarray:
    """``dpsi/dbeta = (scale / d1**2) x (2 A C + (C - A) x) / ((x + A) (C - x))**2``, capped.

    The factor ``2 A C + (C - A) x`` is linear in ``x`` and positive at ``x = -A`` (where it is
    ``A (A + C)``), and ``C - A = 2 e**2 > 0``, so it is positive on the whole domain: the slope
    has the sign of ``x``, so psi decreases below ``d1**2`` and increases above it. The result is
    clipped to ``+-PSI_SLOPE_CAP * scale / d1**2`` (see :data:`PSI_SLOPE_CAP`), continuous with
    the value returned outside the domain: ``-cap`` at or below ``(d1 - eta)**2`` (push apart)
    and ``+cap`` at or above ``(d1 + eta)**2`` (pull together). psi being convex, the capped
    slope is non-decreasing in ``beta`` over all of ``[0, inf)``. Use :func:`in_psi_domain` to
    detect a crossed barrier.

    Args:
        beta: squared distances (m^2), any shape, ``>= 0``.
        d1: dispersion radius (m), ``> 0``.
        eta: half-width of the confinement band (m), ``0 < eta < d1``.
        scale: gain (m^2/s), ``> 0``.

    Returns:
        float64 array shaped like ``beta``.
    """
    d1 = _check_d1(d1)
    eta = _check_eta(eta, d1)
    scale = _check_scale(scale)
    inner, outer = _barriers(d1, eta)
    m = d1**2
    b = _check_beta(beta)
    inside = (b > inner) & (b < outer)
    b_in = np.where(inside, b, m)
    below, above = b_in - inner, outer - b_in
    # 2 A C + (C - A) x written as A (outer - beta) + C (beta - inner): a sum of positive terms.
    factor = (m - inner) * above + (outer - m) * below
    # Dimensionless slope d1**2 dpsi/dbeta / scale, the quantity PSI_SLOPE_CAP bounds.
    slope = m * (b_in - m) * factor / (below * above) ** 2
    capped = np.clip(slope, -PSI_SLOPE_CAP, PSI_SLOPE_CAP)
    slope = np.where(inside, capped, np.sign(b - m) * PSI_SLOPE_CAP)
    return (scale / m) * slope


def psi_h_peak(d1: float, eta: float, scale: float = UNIT_SCALE) -> float:
    """Value ``P = scale C / (3 A)`` that psi^h reaches at ``(d1 + eta)**2`` and keeps beyond.

    Chosen so that psi^h has the same curvature at ``d1**2`` as psi (``6 P / C**2 = 2 / (A C)`` in
    ``b``): with equal value and slope there too, the NEW -> CONFINED hand-over at
    ``(d1 + switch_tol)**2`` changes the force by ``O(switch_tol**2)`` only, the smooth switch that
    Section 3.2 asks of psi_bar^h. ``P`` lies in ``[scale / 3, scale)``.

    Args:
        d1: dispersion radius (m), ``> 0``.
        eta: half-width of the confinement band (m), ``0 < eta < d1``.
        scale: gain of psi (m^2/s), ``> 0``.

    Returns:
        The peak value (m^2/s).
    """
    d1 = _check_d1(d1)
    eta = _check_eta(eta, d1)
    scale = _check_scale(scale)
    e = eta / d1
    return scale * (2.0 + e) / (3.0 * (2.0 - e))  # C / A = e (2 + e) / (e (2 - e))


def psi_h(beta: ArrayLike, d1: float, eta: float, scale: float = UNIT_SCALE) -> np.ndarray:
    """New-edge potential psi^h_ij (Section 3.1): ``P (3 t**2 - 2 t**3)``, ``t = clip(x/C, 0, 1)``.

    0 for ``beta <= d1**2``: a new edge is only pulled in, gamma (active in the NEW phase too)
    handles repulsion, and a zero there keeps psi^h C^1 at ``d1**2``, where the smoothstep's slope
    ``6 t (1 - t)`` vanishes, as it does again at ``t = 1`` where psi^h turns constant ``P``
    (:func:`psi_h_peak`). Strictly increasing on ``(d1**2, (d1 + eta)**2)``. A new edge beyond
    ``d1 + eta`` feels no pull, as the paper's definition implies.

    Args:
        beta: squared distances (m^2), any shape, ``>= 0``.
        d1: dispersion radius (m), ``> 0``.
        eta: half-width of the confinement band (m), ``0 < eta < d1``.
        scale: gain of psi (m^2/s), ``> 0``; sets the peak.

    Returns:
        float64 array shaped like ``beta``.
    """
    peak = psi_h_peak(d1, eta, scale)
    m = d1**2
    width = _barriers(d1, eta)[1] - m  # C d1**2
    t = np.clip((_check_beta(beta) - m) / width, 0.0, 1.0)
    return np.asarray(peak * t**2 * (3.0 - 2.0 * t))


def dpsi_h_dbeta(beta: ArrayLike, d1: float, eta: float, scale: float = UNIT_SCALE) -> np.ndarray:
    """``dpsi^h/dbeta = P 6 t (1 - t) / (C d1**2)``: 0 outside ``(d1**2, (d1 + eta)**2)``.

    Args:
        beta: squared distances (m^2), any shape, ``>= 0``.
        d1: dispersion radius (m), ``> 0``.
        eta: half-width of the confinement band (m), ``0 < eta < d1``.
        scale: gain of psi (m^2/s), ``> 0``; sets the peak.

    Returns:
        float64 array shaped like ``beta``.
    """
    peak = psi_h_peak(d1, eta, scale)
    m = d1**2
    width = _barriers(d1, eta)[1] - m  # C d1**2
    t = np.clip((_check_beta(beta) - m) / width, 0.0, 1.0)
    return np.asarray(peak * 6.0 * t * (1.0 - t) / width)


def pair_force_coefficient(
    beta: ArrayLike,
    phase: ArrayLike,
    d1: float,
    eta: float,
    gamma_scale: float = UNIT_SCALE,
    psi_scale: float = UNIT_SCALE,
) -> np.ndarray:
    """``dV/dbeta`` of the potential active on each link, by its phase (eq. 3.2, Section 3.2).

    ``NONE -> 0``, ``DISPERSING -> dgamma`` (psi_bar off before ``t*_ij``),
    ``CONFINED -> dgamma + dpsi`` (gamma is flat above ``d1**2``, but still repels below it),
    ``NEW -> dgamma + dpsi^h`` (psi_bar^h before ``t**_ij``). Eq. (3.2) is then
    ``u_i1 = -sum_j 2 coeff_ij (q_i - q_j)``.

    Args:
        beta: squared link lengths (m^2), broadcastable with ``phase``; ignored (may hold any
            padding, NaN included) where ``phase == NONE``, elsewhere ``>= 0``.
        phase: integer link phases from :mod:`swarm_env.links`.
        d1: dispersion radius (m), ``> 0``.
        eta: half-width of the confinement band (m), ``0 < eta < d1``.
        gamma_scale: gain of gamma (m^2/s), ``> 0``.
        psi_scale: gain of psi and psi^h (m^2/s), ``> 0``.

    Returns:
        float64 array of the broadcast shape (1/s).
    """
    d1 = _check_d1(d1)
    eta = _check_eta(eta, d1)
    gamma_scale = _check_scale(gamma_scale, "gamma_scale")
    psi_scale = _check_scale(psi_scale, "psi_scale")
    ph = np.asarray(phase)
    if not np.issubdtype(ph.dtype, np.integer):
        raise ValueError(f"phase must be an integer array of link phases, got dtype {ph.dtype}")
    bad = ~np.isin(ph, _PHASE_CODES)
    if bad.any():
        raise ValueError(
            f"phase must hold codes {_PHASE_CODES} (NONE, DISPERSING, CONFINED, NEW), "
            f"got {ph[bad].ravel()[0]!r}"
        )
    b, ph = np.broadcast_arrays(np.asarray(beta, dtype=np.float64), ph)
    active = ph != NONE
    # Empty slots carry arbitrary padding: evaluate them at d1**2, where every slope is 0.
    b_safe = np.where(active, b, d1**2)
    slope_gamma = dgamma_dbeta(b_safe, d1, gamma_scale)
    slope_psi = dpsi_dbeta(b_safe, d1, eta, psi_scale)
    slope_psi_h = dpsi_h_dbeta(b_safe, d1, eta, psi_scale)
    extra = np.where(ph == CONFINED, slope_psi, np.where(ph == NEW, slope_psi_h, 0.0))
    return np.where(active, slope_gamma + extra, 0.0)
