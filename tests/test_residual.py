"""The residual against an independent transcription of Eq. 10–11 and the readings of MODEL.md."""

import jax
import numpy as np
import pytest
from helpers import default_derived, paper_matrix

import railjax

RNG = np.random.default_rng(1)
DEFAULT = railjax.Params()


def random_state(scale=1.0):
    """Coordinates of realistic size (mm, mrad) and zero flange forces."""
    q = RNG.normal(size=8) * scale * np.array([1e-2, 1e-3, 1e-2, 1e-3, 5e-3, 5e-3, 5e-3, 5e-3])
    return np.concatenate([q, [0.0, 0.0]])


@pytest.mark.parametrize("secondary_kx", [0.0, 2.0e5])
@pytest.mark.parametrize("scale", [0.1, 1.0, 4.0])  # linear, partly and fully saturated creep
def test_rows_1_to_8_match_printed_matrix(secondary_kx, scale):
    p = DEFAULT.replace(secondary_kx=secondary_kx)
    for radius, speed in ((280.0, 13.0), (150.0, 25.0), (1000.0, 5.0)):
        x = random_state(scale)
        r = np.asarray(railjax.residual(x, p, radius, speed))
        A, b = paper_matrix(x[:8], p, radius, speed)
        expected = A @ x[:8] - b
        if secondary_kx == 0.0:  # reading A7: row 2 is the gauge K̄y Ā² ᾱ* = 0
            expected[1] = p.secondary_ky * p.bogie_half_spacing**2 * x[1]
        np.testing.assert_allclose(r[:8], expected, rtol=1e-12, atol=1e-9 * np.max(np.abs(expected)))


def test_flange_force_is_the_dropped_row_and_equals_eq12():
    """Reading A6: with y11* held at contact, F11 = b5 − (A q)5 = Eq. 12 with the bogie's Y1*, α1*."""
    sol = railjax.solve(DEFAULT, radius=280.0, speed=13.0)
    assert int(sol.contact[0]) == 1
    q = np.asarray(sol.q)
    d = default_derived(DEFAULT, 280.0, 13.0)
    A, b = paper_matrix(q, DEFAULT, 280.0, 13.0)
    F11 = float(sol.flange_forces[0])
    np.testing.assert_allclose(F11, b[4] - A[4] @ q, rtol=1e-9)
    T = float(sol.creep_forces[1, 0, 0])
    p = DEFAULT
    eq12 = (2 * p.primary_ky * q[2] + 2 * p.primary_ky * p.half_wheelbase * q[3] + 2 * d["chi"] * T
            + p.wheelset_mass * d["gnc"] - d["W"] * d["zeta"] * (d["y0"] + q[4]))
    np.testing.assert_allclose(F11, eq12, rtol=1e-9)


def test_contact_holds_absolute_position_at_clearance():
    """Reading A5: y* is measured from the pure-rolling line, so contact means y11* = c − y0."""
    sol = railjax.solve(DEFAULT, radius=280.0, speed=13.0)
    np.testing.assert_allclose(float(sol.q[4]), DEFAULT.flange_clearance - float(sol.pure_rolling_offset),
                               atol=1e-12)


def test_b_uses_y0_not_cone_angle():
    """Reading A3: b5 = (m+m̂)γnc − Wζ y0; with q = 0 the lateral row is −b5."""
    x = np.zeros(10)
    r = np.asarray(railjax.residual(x, DEFAULT, 280.0, 13.0))
    d = default_derived(DEFAULT, 280.0, 13.0)
    np.testing.assert_allclose(r[4], -(DEFAULT.wheelset_mass * d["gnc"] - d["W"] * d["zeta"] * d["y0"]), rtol=1e-12)


@pytest.mark.parametrize("position, force, zero", [
    (0.0, 0.0, True),  # free, no force
    (1.0, 0.0, True),  # touching the outer rail without force
    (1.0, 5e3, True),  # outer contact, rail pushes inwards
    (-1.0, -5e3, True),  # inner contact, rail pushes outwards
    (1.0, -5e3, False),  # outer contact pulling: not allowed
    (0.5, 5e3, False),  # force without contact
    (1.2, 0.0, False),  # beyond the clearance
])
def test_complementarity_rows(position, force, zero):
    c = DEFAULT.flange_clearance
    y0 = 0.75 * 0.356 / (0.1 * 280.0)
    x = np.zeros(10)
    x[4] = position * c - y0
    x[8] = force
    r = np.asarray(railjax.residual(x, DEFAULT, 280.0, 13.0))
    assert (abs(r[8]) < 1e-9) == zero


def test_residual_is_jittable_and_vmappable():
    xs = np.stack([random_state() for _ in range(4)])
    batched = jax.jit(jax.vmap(railjax.residual, in_axes=(0, None, None, None)))(xs, DEFAULT, 280.0, 13.0)
    for k in range(4):
        np.testing.assert_allclose(batched[k], railjax.residual(xs[k], DEFAULT, 280.0, 13.0), rtol=1e-13)
