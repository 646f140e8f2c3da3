"""The solved equilibrium and the safety and comfort criteria of Sect. 4 (Eq. 12, 15–20)."""

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from ._creep import creep_forces
from ._domain import domain_flags_at
from ._kinematics import pure_rolling_offset, wheel_load
from ._params import Params
from ._residual import contact_scale
from ._solver import RootStats, Status


def _out(unit, meaning):
    return dataclasses.field(metadata=dict(unit=unit, meaning=meaning))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Solution:
    """Quasi-static equilibrium of the quarter vehicle for one case (or a batch: every field gets the batch shape
    in front). Physical outputs are NaN where `converged` is False; `status` says why."""

    q: Any = _out("m, rad", "coordinates of Eq. 5 [Ȳ*, ᾱ*, Y1*, α1*, y11*, α11, y12*, α12]")
    flange_forces: Any = _out("N", "flange forces F11, F12 (Eq. 12): > 0 outer rail pushes inwards, "
                              "< 0 inner rail pushes outwards")
    derailment_force: Any = _out("N", "F = max |F1i| (Eq. 12, 16)")
    creep_force: Any = _out("N", "largest creep resultant R = max √(X² + T²) (Eq. 20)")
    creep_forces: Any = _out("N, N, N·m", "[X, T, M] × wheelset (leading, trailing) × wheel (outer, inner) "
                             "(Eq. 17–19)")
    nadal_ratio: Any = _out("-", "F / N, derailment force over the wheel load")
    nadal_limit: Any = _out("-", "Nadal's limit (tan θmax − μ)/(1 + μ tan θmax) (Eq. 16)")
    wheel_load: Any = _out("N", "normal load N = W/2 on one wheel (under Eq. 10): scales F and R to F/N, R/N")
    safe: Any = _out("-", "converged and nadal_ratio < nadal_limit (Eq. 16)")
    in_domain: Any = _out("-", "inputs inside the model's domain of validity (railjax.domain_warnings names the "
                          "failed checks)")
    contact: Any = _out("-", "flange contact of each wheelset: +1 outer rail, −1 inner rail, 0 free")
    flange_gap: Any = _out("m", "smallest distance of each wheelset's flanges to their rails (≥ 0)")
    pure_rolling_offset: Any = _out("m", "Redtenbacher's pure-rolling offset y0 (Eq. 2)")
    converged: Any = _out("-", "residual and step below tolerance, contact state settled, all values finite")
    status: Any = _out("-", "railjax.Status code: 0 converged, 1 iteration cap, 2 non-finite")
    iterations: Any = _out("-", "Newton (or Broyden) iterations taken")
    residual_norm: Any = _out("-", "max |r_k| / scale_k at the last iterate (forces over W, moments over W a)")


def nadal_limit(p: Params):
    """Nadal's limit of F/N, (tan θmax − μ)/(1 + μ tan θmax) (Eq. 16)."""
    t = jnp.tan(p.flange_angle)
    return (t - p.friction) / (1.0 + p.friction * t)


def contact_state(x, p: Params, curvature):
    """+1 where a wheelset touches the outer rail, −1 the inner rail, 0 free: the branch of the clip in the
    complementarity rows of the residual (module `_residual`) that x lies on."""
    y0, k, c = pure_rolling_offset(p, curvature), contact_scale(p), p.flange_clearance
    trial = (x[4] + y0 + x[8] / k, x[6] + y0 + x[9] / k)
    return jnp.stack([jnp.where(t >= c, 1, jnp.where(t <= -c, -1, 0)) for t in trial]).astype(jnp.int32)


def make_solution(x, stats: RootStats, p: Params, curvature, speed) -> Solution:
    """Outputs of Sect. 4 from the unknowns x (module `_residual`) of one converged or failed case."""
    # A non-finite input the residual does not read (e.g. a vertical stiffness) must not pass as converged.
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in jax.tree_util.tree_leaves((p, speed))]))
    status = jnp.where(finite & ~jnp.isnan(curvature), stats.status, Status.NONFINITE)
    converged = status == Status.CONVERGED

    def valid(v):
        return jnp.where(converged, v, jnp.nan)

    q, flange = x[:8], x[8:10]
    forces = []
    for y, alpha in ((q[4], q[5]), (q[6], q[7])):
        X, T, M = creep_forces(p, y, alpha)
        forces.append(jnp.stack([jnp.stack([X, -X]), jnp.stack([T, T]), jnp.stack([M, M])]))  # Eq. 17–19
    creep = jnp.stack(forces, axis=1)  # (3, wheelset, wheel)
    F = jnp.max(jnp.abs(flange))  # Eq. 12, F = max |F1i|
    R = jnp.max(jnp.hypot(creep[0], creep[1]))  # Eq. 20
    ratio = F / wheel_load(p)
    limit = nadal_limit(p)
    y0 = pure_rolling_offset(p, curvature)
    position = jnp.stack([q[4], q[6]]) + y0
    gap = p.flange_clearance - jnp.abs(position)
    return Solution(
        q=valid(q), flange_forces=valid(flange), derailment_force=valid(F), creep_force=valid(R),
        creep_forces=valid(creep), nadal_ratio=valid(ratio), nadal_limit=limit, wheel_load=wheel_load(p),
        safe=converged & (ratio < limit), in_domain=domain_flags_at(p, curvature, speed) == 0,
        contact=jnp.where(converged, contact_state(x, p, curvature), 0),
        flange_gap=valid(jnp.maximum(gap, 0.0)), pure_rolling_offset=y0, converged=converged,
        status=status, iterations=stats.iterations, residual_norm=stats.residual_norm)
