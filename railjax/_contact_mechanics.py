"""Wheel–rail contact mechanics: Hertz's contact ellipse and Kalker's linear creep coefficients.

The paper takes C11, C22, C23 and γe as inputs (Eq. 10, 17–19). Here they follow from the geometry, the load and
the elastic constants, so that a tolerance on a profile radius or on a mass propagates consistently:

- Hertz (1882), as in K. L. Johnson, *Contact Mechanics*, Cambridge 1985, Sect. 4.2: the ellipse from the
  relative curvatures A = 1/(2 r0) (rolling direction; the rail is straight) and B = (1/R′ − 1/R)/2 (lateral;
  concave tread R on the convex rail crown R′, the paper's Fig. 2), solved exactly with complete elliptic
  integrals computed by the arithmetic–geometric mean.
- Kalker (1990), Table E.3 (`_kalker_table`): C11 = G ab c11, C22 = G ab c22, C23 = G (ab)^1.5 c23.
- γe from the formula under Eq. 2 (`_kinematics.effective_conicity`).
"""

import jax
import jax.numpy as jnp
import numpy as np

from . import _kalker_table
from ._kinematics import effective_conicity, wheel_load
from ._params import Params, accepted_range, check_params, out_of_range, parameter_info

__all__ = ["CREEP_COEFFICIENTS", "hertz_contact", "kalker_coefficients", "creep_coefficients", "contact_parameters"]

# The settings of `solve(..., creep_coefficients=…)`: the inputs of `Params`, or derived by `contact_parameters`.
CREEP_COEFFICIENTS = ("table", "hertz-kalker")

_AGM_STEPS = 10  # quadratic convergence: exact in float64 down to a semi-axis ratio of 1e-7
_NEWTON_STEPS = 5  # from Greenwood's start, converged to rounding for curvature ratios up to 1e6


def _concrete(name, value):
    """`value` as a float array, or None for a JAX tracer (not checked: nothing raises inside `jit`)."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None


def _check(name, value, bad, accepted):
    """Raise `ValueError` if a concrete argument is not finite or `bad`, naming it and its accepted range."""
    arr = _concrete(name, value)
    if arr is None:
        return
    wrong = bad(arr) | ~np.isfinite(arr)
    if wrong.any():
        raise ValueError(f"{name} = {arr[wrong].flat[0]:g} is outside its accepted range {accepted}")


def _check_field(name, value):
    """`_check` for an argument that is also a `Params` field, against that field's range."""
    _check(name, value, lambda arr: out_of_range(arr, parameter_info(name)), accepted_range(name))


def _elliptic(g):
    """Complete elliptic integral K(e) and s = (K − E)/(e² K), e² = 1 − g², by the arithmetic–geometric mean.

    `g` is the ratio minor/major of the ellipse, the complementary modulus. With c_0 = e, c_{n+1} = c_n²/(4 a_{n+1})
    and K = π/(2 a_∞), E = K (1 − Σ 2^(n−1) c_n²) (Abramowitz & Stegun 17.6); carrying d_n = c_n²/e² instead of
    c_n keeps s exact as e → 0 (s = 1/2 for the circle), where K − E alone would cancel to nothing.
    """
    e2 = 1.0 - g**2

    def step(n, state):
        a, b, d, s = state
        a, b = (a + b) / 2, jnp.sqrt(a * b)
        d = e2 * d**2 / (16 * a**2)
        return a, b, d, s + jnp.exp2(n - 1.0) * d

    one = jnp.ones_like(g)
    a, b, _, s = jax.lax.fori_loop(1, _AGM_STEPS, step, (one, g, one, 0.5 * one))
    return jnp.pi / (a + b), s


def _log_curvature_ratio(u):
    """log(A_max/A_min) of the ellipse with minor/major = exp(−u), u ≥ 0 (Johnson 1985, Sect. 4.2).

    B/A = ((a/b)² E − K)/(K − E) with a the major semi-axis, which is (1 − s)/(g² s) in terms of `_elliptic`.
    """
    g = jnp.exp(-u)
    _, s = _elliptic(g)
    return jnp.log((1 - s) / (g**2 * s))


def _axis_ratio(log_curvature_ratio):
    """The ellipse of relative curvatures with log(A/B) = `log_curvature_ratio`: `(u, minor_along_x)`, with
    u = log(major/minor) and `minor_along_x` true where A ≥ B (the larger curvature lies across the minor axis).

    Newton's method on ρ(u) = |log(A/B)| from Greenwood's estimate u = (2/3)|log(A/B)| (ρ is nearly straight in
    these variables), then one more step written so that its derivative is the implicit-function derivative
    du/d|log(A/B)| = 1/ρ′(u); the iterations themselves are not differentiated. The sign is taken outside the
    derivative, so the derivative is right at the circle too, where |log(A/B)| has its kink.
    """
    minor_along_x = log_curvature_ratio >= 0
    target = jnp.where(minor_along_x, log_curvature_ratio, -log_curvature_ratio)
    fixed_target = jax.lax.stop_gradient(target)

    def rho_and_slope(u):
        return jax.jvp(_log_curvature_ratio, (u,), (jnp.ones_like(u),))

    def newton_step(_, u):
        rho, slope = rho_and_slope(u)
        return u - (rho - fixed_target) / slope

    u = jax.lax.stop_gradient(jax.lax.fori_loop(0, _NEWTON_STEPS, newton_step, 2.0 / 3.0 * fixed_target))
    rho, slope = rho_and_slope(u)
    return u - (rho - target) / jax.lax.stop_gradient(slope), minor_along_x


def hertz_contact(normal_load, wheel_radius, wheel_profile_radius, rail_profile_radius, youngs_modulus,
                  poisson_ratio):
    """Semi-axes of the Hertzian wheel–rail contact ellipse (Hertz 1882; Johnson 1985, Sect. 4.2), in m.

    The undeformed gap is A x² + B y² with A = 1/(2 r0) in the rolling direction x (the rail is straight) and
    B = (1/R′ − 1/R)/2 laterally (concave wheel tread of radius R on a convex rail crown of radius R′, Fig. 2).
    With g = minor/major and e² = 1 − g², the curvature ratio fixes e through
    A_max/A_min = (E(e)/g² − K(e))/(K(e) − E(e)), and the major semi-axis is
    (3 N (K − E)/(2π E* e² A_min))^(1/3), E* = E/(2(1 − ν²)) for two bodies of the same steel.

    **Arguments:** (scalars or arrays that broadcast)
    - `normal_load`: N, in N; `wheel_radius`: r0, in m;
    - `wheel_profile_radius`: R, `rail_profile_radius`: R′ < R, in m;
    - `youngs_modulus`: E, in Pa; `poisson_ratio`: ν.

    **Returns:** `(a, b)`, the semi-axes in the rolling and the lateral direction, in m. Differentiable (the
    eccentricity is found by Newton's method and differentiated implicitly); works under `jit` and `vmap`.
    """
    _check("normal_load", normal_load, lambda n: n <= 0, "(0, inf) N")
    for name, value in (("wheel_radius", wheel_radius), ("wheel_profile_radius", wheel_profile_radius),
                        ("rail_profile_radius", rail_profile_radius), ("youngs_modulus", youngs_modulus),
                        ("poisson_ratio", poisson_ratio)):
        _check_field(name, value)
    R, Rr = _concrete("wheel_profile_radius", wheel_profile_radius), _concrete("rail_profile_radius",
                                                                              rail_profile_radius)
    if R is not None and Rr is not None and np.any(R <= Rr):
        raise ValueError("wheel_profile_radius must exceed rail_profile_radius (R > R′, a concave tread on a "
                         "convex rail crown)")
    return _semi_axes(normal_load, wheel_radius, wheel_profile_radius, rail_profile_radius, youngs_modulus,
                      poisson_ratio)


@jax.jit
def _semi_axes(normal_load, wheel_radius, wheel_profile_radius, rail_profile_radius, youngs_modulus, poisson_ratio):
    A = 0.5 / wheel_radius
    B = 0.5 * (1.0 / rail_profile_radius - 1.0 / wheel_profile_radius)
    A, B, N = jnp.broadcast_arrays(*(jnp.asarray(v, dtype=float) for v in (A, B, normal_load)))
    e_star = youngs_modulus / (2.0 * (1.0 - poisson_ratio**2))
    u, minor_along_x = _axis_ratio(jnp.log(A / B))
    g = jnp.exp(-u)
    K, s = _elliptic(g)
    # (K − E)/e² = K s; the smaller curvature lies along the major axis.
    smaller_curvature = jnp.where(minor_along_x, B, A)
    major = (3.0 * N * K * s / (2.0 * jnp.pi * e_star * smaller_curvature)) ** (1.0 / 3.0)
    a = jnp.where(minor_along_x, g * major, major)
    b = jnp.where(minor_along_x, major, g * major)
    return a, b


def _natural_spline(x, y):
    """Coefficients (y_i, b_i, c_i, d_i) of the natural cubic spline through (x_i, y_i), per interval; y may
    carry trailing axes. Computed once, with numpy, at import."""
    h = np.diff(x)
    n = len(x)
    lhs = np.zeros((n, n))
    rhs = np.zeros((n,) + y.shape[1:])
    lhs[0, 0] = lhs[-1, -1] = 1.0  # natural ends: zero second derivative
    for i in range(1, n - 1):
        lhs[i, i - 1:i + 2] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
        rhs[i] = 6 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
    m = np.linalg.solve(lhs, rhs.reshape(n, -1)).reshape(rhs.shape)
    hh = h.reshape((-1,) + (1,) * (y.ndim - 1))
    slope = (y[1:] - y[:-1]) / hh - hh * (2 * m[:-1] + m[1:]) / 6
    return np.stack([y[:-1], slope, m[:-1] / 2, (m[1:] - m[:-1]) / (6 * hh)])


# log c_k against log(a/b): nearly straight at both ends of the table (c11, c22 → const as a/b → 0,
# ∝ (a/b)/log(a/b) as a/b → ∞), so the spline does not ring and extends linearly beyond the table.
_LOG_A_OVER_B = np.log(_kalker_table.A_OVER_B)
_SPLINE = _natural_spline(_LOG_A_OVER_B, np.log(_kalker_table.TABLE))
_H_LAST = _LOG_A_OVER_B[-1] - _LOG_A_OVER_B[-2]
_END_SLOPES = (_SPLINE[1, 0], _SPLINE[1, -1] + 2 * _SPLINE[2, -1] * _H_LAST + 3 * _SPLINE[3, -1] * _H_LAST**2)


def _table_spline(log_a_over_b):
    """log c_k(ν_j) at log(a/b), shape (..., 3, 3): the natural cubic spline through Table E.3, extended
    linearly (with its end slopes) outside 0.1 ≤ a/b ≤ 10."""
    nodes = jnp.asarray(_LOG_A_OVER_B)
    x = jnp.clip(log_a_over_b, nodes[0], nodes[-1])
    i = jnp.clip(jnp.searchsorted(nodes, x, side="right") - 1, 0, len(nodes) - 2)
    t = (x - nodes[i])[..., None, None]
    y0, b, c, d = (jnp.asarray(coef)[i] for coef in _SPLINE)
    inside = y0 + t * (b + t * (c + t * d))
    end_slope = jnp.where((log_a_over_b < x)[..., None, None], _END_SLOPES[0], _END_SLOPES[1])
    return inside + end_slope * (log_a_over_b - x)[..., None, None]


def kalker_coefficients(a_over_b, poisson_ratio):
    """Kalker's dimensionless creepage and spin coefficients c11, c22, c23 (Kalker 1990, Table E.3).

    Interpolated smoothly: a natural cubic spline of log c against log(a/b) through the 19 rows of the table
    (a/b = 0.1 … 1 and b/a = 1 … 0.1), extended linearly in these variables beyond them; in ν, the parabola
    through ν = 0, 1/4, 1/2 of 1/c, as CONTACT's `linrol` does (1/c11 is exactly linear in ν in Kalker's
    a/b → 0 asymptote, 1/c11 = 4(1 − ν)/π²). Table entries are reproduced exactly.

    **Arguments:**
    - `a_over_b`: ratio of the semi-axes, rolling direction over lateral, > 0 (scalar or array).
    - `poisson_ratio`: ν in [0, 1/2] (broadcasts with `a_over_b`).

    **Returns:** `(c11, c22, c23)`, dimensionless. Differentiable in both arguments (C² in a/b).
    """
    _check("a_over_b", a_over_b, lambda r: r <= 0, "(0, inf)")
    _check("poisson_ratio", poisson_ratio, lambda nu: (nu < 0) | (nu > 0.5), "[0, 0.5]")
    return _kalker(a_over_b, poisson_ratio)


@jax.jit
def _kalker(a_over_b, poisson_ratio):
    log_a_over_b, nu = jnp.broadcast_arrays(jnp.log(jnp.asarray(a_over_b, dtype=float)),
                                            jnp.asarray(poisson_ratio, dtype=float))
    inverse = jnp.exp(-_table_spline(log_a_over_b))  # 1/c_k(ν_j)
    nu0, nu1, nu2 = _kalker_table.POISSON_VALUES
    weights = jnp.stack([(nu - nu1) * (nu - nu2) / ((nu0 - nu1) * (nu0 - nu2)),
                         (nu - nu0) * (nu - nu2) / ((nu1 - nu0) * (nu1 - nu2)),
                         (nu - nu0) * (nu - nu1) / ((nu2 - nu0) * (nu2 - nu1))], axis=-1)
    c = 1.0 / jnp.sum(weights[..., None, :] * inverse, axis=-1)
    return c[..., 0], c[..., 1], c[..., 2]


def creep_coefficients(params: Params):
    """Kalker's creep coefficients C11 = G ab c11, C22 = G ab c22 (N) and C23 = G (ab)^1.5 c23 (N·m) of the
    default contact of `params` (Eq. 17–19 take them as inputs).

    The ellipse is `hertz_contact` under the wheel load N = W/2, W = (M̄/4 + M/2 + m + m̂) g (under Eq. 10), for the
    wheel radius r0, the profile radii R, R′ and the steel's E, ν; G = E/(2(1 + ν)); c_ij from
    `kalker_coefficients(a/b, ν)`. Any field may be an array (the results broadcast); differentiable.
    """
    check_params(params)
    return _creep_coefficients(params)


@jax.jit
def _creep_coefficients(params: Params):
    E, nu = params.youngs_modulus, params.poisson_ratio
    a, b = _semi_axes(wheel_load(params), params.wheel_radius, params.wheel_profile_radius,
                      params.rail_profile_radius, E, nu)
    c11, c22, c23 = _kalker(a / b, nu)
    shear_modulus = E / (2.0 * (1.0 + nu))
    area = a * b
    return shear_modulus * area * c11, shear_modulus * area * c22, shear_modulus * area**1.5 * c23


def contact_parameters(params: Params) -> Params:
    """`params` with c11, c22, c23 from `creep_coefficients` and the conicity γe from the formula under Eq. 2,
    i.e. with the four contact inputs the paper takes as given derived from geometry, load and material.

    The gravitational stiffness (ζ, ε0, χ under Eq. 10) needs no such step: the model always computes it from
    R, R′, γ0, e0, r0. Differentiable and vmappable; any field may be an array.
    """
    check_params(params)
    C11, C22, C23 = _creep_coefficients(params)
    return params.replace(c11=C11, c22=C22, c23=C23, conicity=effective_conicity(params))
