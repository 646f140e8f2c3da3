"""The physically consistent variant of the quarter-vehicle model: spring forces from a potential energy.

The printed Q2 (Eq. 10) writes the spring forces in the starred (absolute) coordinates where relative deflections
belong, so they derive from no potential. Here the springs' potential energy V is written in their relative
deflections, curve geometry included, and `jax.grad` of it gives the spring forces; gravitational stiffness (Q1),
creep forces with their saturation (Q3) and flange contact are the paper model's, shared through
`_residual.wheelset_forces` and `_residual.flange_conditions` (docs/model.md, "The consistent model").

Coordinates q = [Ȳ, ᾱ, Y, ψ, y1, α1, y2, α2] are those of Eq. 5 with the paper's signs: lateral positions positive
outwards, each measured from the pure-rolling line under the body's own centre; yaw positive with the leading end
towards the outer rail, each relative to the local track tangent under the body's centre (αi is the angle of attack
of wheelset i). The model is one bogie with its two wheelsets and the half car body it carries, the rear bogie being
in the same state relative to its own track as the front one: the loads are (M̄/2, M, m + m̂, m + m̂) γnc, and the
wheelset weight W = (M̄/4 + M/2 + m + m̂) g is their consistent share.
"""

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp

from ._kinematics import (
    axle_load,
    contact_angle_factor,
    gravitational_stiffness_factor,
    gravitational_yaw_lever,
    pure_rolling_offset,
    uncompensated_acceleration,
)
from ._params import Params


def deflections(q, p: Params, curvature):
    """Relative deflections of the springs: primary lateral u_i and yaw v_i of each wheelset against the bogie,
    secondary lateral ΔY at the front and rear bogie and secondary yaw Δψ̄ of the bogie against the car body.

    A body point at distance s ahead of a body centre lies s ψ outwards of that centre's tangent, and the track
    there lies s²/(2Rc) inwards of it (versine) and is turned by −s/Rc. So, with s_i = ±a and s = ±Ā,
    u_i = y_i − Y − s_i ψ − a²/(2Rc), v_i = α_i − ψ − s_i/Rc, ΔY = Y − Ȳ ∓ Āᾱ − Ā²/(2Rc), Δψ̄ = ψ − ᾱ − Ā/Rc.
    """
    Yb, ab, Y, psi, y1, a1, y2, a2 = q
    a, A = p.half_wheelbase, p.bogie_half_spacing
    versine, bogie_versine = a**2 * curvature / 2, A**2 * curvature / 2
    u = jnp.stack([y1 - Y - a * psi - versine, y2 - Y + a * psi - versine])
    v = jnp.stack([a1 - psi - a * curvature, a2 - psi + a * curvature])
    dY = jnp.stack([Y - Yb - A * ab - bogie_versine, Y - Yb + A * ab - bogie_versine])
    dpsi = psi - ab - A * curvature
    return u, v, dY, dpsi


def spring_potential(q, p: Params, curvature):
    """Potential energy of the primary and secondary springs of one bogie and half the car body, in J.

    Each wheelset hangs on two lateral springs K_y and two longitudinal springs K_x at ±d; the bogie carries its half
    of the car body on two lateral springs K̄y and two longitudinal springs K̄x at ±d̄. The half car body rests on
    the front and the rear bogie, so its lateral springs count half at each: ½ K̄y (ΔY_f² + ΔY_r²).
    """
    u, v, dY, dpsi = deflections(q, p, curvature)
    primary = sum(p.primary_ky * ui**2 + p.primary_kx * p.primary_half_spacing**2 * vi**2 for ui, vi in zip(u, v))
    secondary = p.secondary_ky / 2 * sum(dYi**2 for dYi in dY) + p.secondary_kx * p.secondary_half_spacing**2 * dpsi**2
    return primary + secondary


def gravitational_potential(q, p: Params, curvature):
    """Potential of the gravitational stiffness of the wheelsets, Σ ½ Wζ (y_i + y0)² − ½ W γ0 ε0 α_i², in J;
    its gradient is the paper's Q1 (Eq. 10) without the cant term, which is part of the load γnc."""
    W = axle_load(p)
    y0 = pure_rolling_offset(p, curvature)
    y, alpha = jnp.stack([q[4] + y0, q[6] + y0]), jnp.stack([q[5], q[7]])
    lateral = W * gravitational_stiffness_factor(p) * jnp.sum(y**2, axis=0) / 2
    yaw = -W * p.cone_angle * gravitational_yaw_lever(p) * jnp.sum(alpha**2, axis=0) / 2
    return lateral + yaw


def potential(q, p: Params, curvature):
    """Potential energy V(q) of springs and gravity, in J; the residual of the consistent model is
    ∇V(q) + Q3(q) − f (module doc)."""
    return spring_potential(q, p, curvature) + gravitational_potential(q, p, curvature)


def consistent_suspension(q, p: Params, curvature, gnc):
    """Spring forces ∇V_springs(q) minus the car-body and bogie loads (M̄/2, M) γnc, 8 rows (N, N·m).

    Same role and signature as `_residual.paper_suspension`: `_residual.wheelset_forces` adds the wheelsets'
    gravitational stiffness, creep forces and centrifugal loads.
    """
    # The potential of a batch (batch-last unknowns) is the sum over its independent cases.
    rows = list(jax.grad(lambda q: jnp.sum(spring_potential(q, p, curvature)))(tuple(q)))
    rows[0] = rows[0] - p.car_body_mass / 2 * gnc
    rows[2] = rows[2] - p.bogie_mass * gnc
    return jnp.stack(rows)


def _out(unit, meaning):
    return dataclasses.field(metadata=dict(unit=unit, meaning=meaning))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ForceBalance:
    """External forces on one bogie with its two wheelsets and the half car body it carries, at a solution (a batch:
    the solution's batch shape in front). Lateral forces positive outwards; moments about the bogie centre, positive
    turning the leading end outwards."""

    creep: Any = _out("N", "Σ 2χ T_i, lateral creep forces of the rails on the wheelsets (Eq. 10, 18)")
    flange: Any = _out("N", "−Σ F1i, flange forces of the rails on the wheelsets (Eq. 12)")
    gravity: Any = _out("N", "−Σ Wζ (y_i + y0), gravitational lateral forces on the wheelsets (Eq. 10)")
    load: Any = _out("N", "(M̄/2 + M + 2(m + m̂)) γnc = 2W γnc/g, unbalanced centrifugal load of one bogie's share")
    lateral_imbalance: Any = _out("N", "creep + flange + gravity + load; zero in equilibrium")
    yaw_moment: Any = _out("N·m", "moment of the wheel–rail forces and wheelset loads; in equilibrium it balances "
                           "the secondary yaw moment on the bogie (zero when K̄x = 0)")


def _balance_one(q, flange, creep, p: Params, radius, speed) -> ForceBalance:
    curvature = 1.0 / radius
    gnc = uncompensated_acceleration(p, curvature, speed)
    W = axle_load(p)
    y, alpha = q[jnp.array([4, 6])], q[jnp.array([5, 7])]
    X, T, M = creep[0, :, 0], creep[1, :, 0], creep[2, :, 0]  # outer wheel of each wheelset (Eq. 17–19)
    creep_lateral = 2 * contact_angle_factor(p) * T
    gravity = -W * gravitational_stiffness_factor(p) * (y + pure_rolling_offset(p, curvature))
    lateral = creep_lateral - flange + gravity + p.wheelset_mass * gnc  # on each wheelset
    yaw = -2 * p.half_gauge * X - 2 * M + W * p.cone_angle * gravitational_yaw_lever(p) * alpha
    load = (p.car_body_mass / 2 + p.bogie_mass + 2 * p.wheelset_mass) * gnc
    return ForceBalance(
        creep=jnp.sum(creep_lateral), flange=-jnp.sum(flange), gravity=jnp.sum(gravity), load=load,
        lateral_imbalance=jnp.sum(creep_lateral - flange + gravity) + load,
        yaw_moment=jnp.sum(yaw + jnp.stack([p.half_wheelbase, -p.half_wheelbase]) * lateral))


def force_balance(solution, params: Params, radius, speed) -> ForceBalance:
    """Sum of the external lateral forces and yaw moments on one bogie and its half car body at a solution.

    With either model, `solution = railjax.solve(params, radius, speed, model=...)`; `params`, `radius` and `speed`
    broadcast against the solution's batch shape as in `solve`. Every spring is internal to this system, so in
    equilibrium `lateral_imbalance` is zero and `yaw_moment` equals minus the secondary yaw moment on the bogie
    (zero when K̄x = 0). The consistent model satisfies both by construction; the paper's model fails the lateral
    one (docs/model.md).
    """
    shape = jnp.shape(solution.derailment_force)
    n = math.prod(shape)

    def flat(v, tail=()):
        return jnp.broadcast_to(jnp.asarray(v, dtype=float), shape + tail).reshape((n, *tail))

    out = jax.vmap(_balance_one)(flat(solution.q, (8,)), flat(solution.flange_forces, (2,)),
                                 flat(solution.creep_forces, (3, 2, 2)), jax.tree_util.tree_map(flat, params),
                                 flat(radius), flat(speed))
    return jax.tree_util.tree_map(lambda v: v.reshape(shape), out)
