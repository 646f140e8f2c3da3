"""The equilibrium residual of the quarter vehicle, A(q) q − b of Eq. 11, with flange contact.

Unknowns x (10): the 8 coordinates of Eq. 5, q = [Ȳ*, ᾱ*, Y1*, α1*, y11*, α11, y12*, α12] (m, rad), followed by
the flange forces F11, F12 (N) of the leading and trailing wheelset. Lateral coordinates are positive towards the
outside of the curve and measured from the pure-rolling line (the track centre shifted outwards by y0; MODEL.md
reading A5). A flange force is positive when the outer rail pushes the wheelset inwards and negative when the
inner rail pushes it outwards.

Residual rows (10), each a generalised force balance "restoring forces − applied loads" (N or N·m) except the
last two, the flange contact conditions written as a semismooth complementarity function (in N):
  rows 1–8  Q1 + Q2 + Q3 − (centrifugal and curve loads) (Eq. 9–11), rows 5 and 7 plus the flange forces;
            with K̄x = 0 row 2 is replaced by the gauge K̄y Ā² ᾱ* = 0 (MODEL.md reading A7);
  rows 9–10 k φ(y + c, −φ(c − y, F/k)) with φ the Fischer–Burmeister function, y = y1i* + y0 the wheelset's
            position from the track centre and k = 2 K_y a scaling stiffness (N/m): zero exactly when on each
            rail gap ≥ 0, force ≥ 0 and gap · force = 0.
"""

import jax.numpy as jnp

from ._consistent import consistent_suspension
from ._creep import creep_forces
from ._kinematics import (
    axle_load,
    contact_angle_factor,
    gravitational_stiffness_factor,
    gravitational_yaw_lever,
    pure_rolling_offset,
    uncompensated_acceleration,
)
from ._params import Params

N_UNKNOWNS = 10


def paper_suspension(q, p: Params, curvature, gnc):
    """Suspension forces Q2 (Eq. 10) minus the car-body and bogie loads, as printed (de-garbled, MODEL.md).

    Rows 1–4 are complete equations; rows 5–8 hold the suspension part of the wheelset equations.
    """
    Yb, ab, Y, psi, y1, a1, y2, a2 = q
    A, a = p.bogie_half_spacing, p.half_wheelbase
    Kby, Ky = p.secondary_ky, p.primary_ky
    KbD = 2 * p.secondary_kx * p.secondary_half_spacing**2  # 2 K̄x d̄²
    KD = p.primary_kx * p.primary_half_spacing**2  # Kx d²
    # Paper: β's y12* term is printed under α12 (reading A1); η_i uses the bogie yaw α1* (reading A2).
    beta = ab + Y / A - (y1 - y2) / (2 * a) - psi
    eta1 = psi + (y1 - y2) / (2 * a) - a1
    eta2 = psi + (y1 - y2) / (2 * a) - a2
    secondary_lateral = Kby * (Yb + A * ab)
    # Paper: with K̄x = 0 rows 1 and 2 contradict each other; row 2 becomes the gauge ᾱ* = 0 (reading A7).
    row2 = jnp.where(p.secondary_kx > 0, KbD * beta + secondary_lateral, Kby * A**2 * ab)
    return jnp.stack([
        secondary_lateral - p.car_body_mass / 4 * gnc,
        row2,
        4 * Ky * Y + secondary_lateral - p.bogie_mass / 2 * gnc,
        -KbD * (beta + A * curvature) + 4 * Ky * a**2 * psi + 2 * KD * (eta1 + eta2),
        -2 * Ky * (Y + a * psi),
        -2 * KD * (eta1 + a * curvature),
        -2 * Ky * (Y - a * psi),
        -2 * KD * (eta2 - a * curvature),
    ])


MODELS = {"paper": paper_suspension, "consistent": consistent_suspension}


def wheelset_forces(q, p: Params, curvature, gnc):
    """Gravitational (Q1) and creep (Q3) forces on the wheelsets minus their centrifugal load, rows 5–8 (Eq. 10)."""
    W = axle_load(p)
    y0 = pure_rolling_offset(p, curvature)
    Wzeta = W * gravitational_stiffness_factor(p)
    yaw_gravity = -W * p.cone_angle * gravitational_yaw_lever(p)
    chi = contact_angle_factor(p)
    rows = []
    for y, alpha in ((q[4], q[5]), (q[6], q[7])):
        X, T, M = creep_forces(p, y, alpha)
        rows.append(Wzeta * (y + y0) - 2 * chi * T - p.wheelset_mass * gnc)  # lateral
        rows.append(yaw_gravity * alpha + 2 * p.half_gauge * X + 2 * M)  # yaw
    zero = jnp.zeros_like(rows[0])
    return jnp.stack([zero, zero, zero, zero, *rows])


def contact_scale(p: Params):
    """Scaling stiffness k = 2 K_y of the complementarity rows, in N/m (only its order of magnitude matters)."""
    return 2 * p.primary_ky


def fischer_burmeister(a, b):
    """φ(a, b) = a + b − √(a² + b²), zero exactly when a ≥ 0, b ≥ 0 and a b = 0."""
    return a + b - jnp.sqrt(a**2 + b**2)


def flange_conditions(q, flange, p: Params, curvature):
    """Complementarity rows 9–10 for the flange contact of each wheelset on either rail (Sect. 4.1).

    The wheelset position y = y1i* + y0 lies in [−c, c]; y = c needs F ≥ 0, y = −c needs F ≤ 0 and F = 0 inside.
    Billups' box form φ(y + c, −φ(c − y, F/k)) of the Fischer–Burmeister function φ states all of it in one
    equation whose squared norm is smooth enough for a line search.
    """
    y0, k, c = pure_rolling_offset(p, curvature), contact_scale(p), p.flange_clearance
    rows = []
    for y, force in ((q[4], flange[0]), (q[6], flange[1])):
        position = y + y0
        rows.append(k * fischer_burmeister(position + c, -fischer_burmeister(c - position, force / k)))
    return jnp.stack(rows)


def residual(x, params: Params, radius, speed, model: str = "paper"):
    """Residual of the equilibrium A(q) q = b (Eq. 11) with flange contact (Sect. 4.1), 10 rows (module doc).

    `x` is an array of the 10 unknowns or a sequence of 10 arrays of one shape (a batch laid out batch-last, as
    `_batch_newton` passes it); the parameters, `radius` and `speed` broadcast against the unknowns, and the rows
    are stacked in front: shape (10, *batch).
    """
    curvature = 1.0 / radius
    q, flange = tuple(x[:8]), jnp.stack(list(x[8:10]))
    gnc = uncompensated_acceleration(params, curvature, speed)
    forces = MODELS[model](q, params, curvature, gnc) + wheelset_forces(q, params, curvature, gnc)
    # The flange force acts on the wheelset's lateral row as one more restoring force (Eq. 12).
    forces = forces.at[4].add(flange[0]).at[6].add(flange[1])
    return jnp.concatenate([forces, flange_conditions(q, flange, params, curvature)])
