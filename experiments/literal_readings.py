"""What the literal print gives where railjax reads the paper differently (docs/model.md, section 5).

Reading A5: railjax measures y1i* from the pure-rolling line, so flange contact is at y1i* = ±c − y0. Read
literally (contact at y1i* = ±c), the flange contact rows change; this script solves that variant, built from
the public `railjax.residual` with rows 9–10 replaced, with scipy over a (μ, c) grid and reports the best match
to Table 3. Reading A3: b5 printed with −Wζγ0 instead of −Wζ y0 — the size of the difference in row 5.

    python experiments/literal_readings.py     (needs scipy)
writes experiments/out/literal_readings.json.
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

import railjax
from railjax._io import atomic_write

OUT = Path(__file__).parent / "out"
X_SCALE = np.array([1e-2, 1e-3, 1e-2, 1e-3, 1e-2, 1e-3, 1e-2, 1e-3, 1e5, 1e5])


def fb(a, b):
    return a + b - jnp.sqrt(a**2 + b**2)


@jax.jit
def literal_a5_residual(x, friction, clearance):
    p = railjax.Params().replace(friction=friction, flange_clearance=clearance)
    r = railjax.residual(x, p, 280.0, 13.0)
    k = 2 * p.primary_ky
    position = jnp.stack([x[4], x[6]])  # literal: contact at y1i* = ±c
    contact = k * fb(position + clearance, -fb(clearance - position, x[8:] / k))
    return jnp.concatenate([r[:8], contact])


jacobian = jax.jit(jax.jacfwd(literal_a5_residual))


def solve_literal(friction, clearance):
    sol = scipy.optimize.root(
        lambda z: np.asarray(literal_a5_residual(z * X_SCALE, friction, clearance)) / 1e5, np.zeros(10),
        jac=lambda z: np.asarray(jacobian(z * X_SCALE, friction, clearance)) * X_SCALE / 1e5, method="hybr")
    x = sol.x * X_SCALE
    return sol.success, x


def creep_resultant(x, friction):
    p = railjax.Params().replace(friction=friction)
    limit = friction * (p.car_body_mass / 4 + p.bogie_mass / 2 + p.wheelset_mass) * p.gravity / 2

    def saturated(xi):
        u = abs(xi) / limit
        return xi * (1 - u / 3 + u**2 / 27) if u < 3 else np.sign(xi) * limit

    return max(np.hypot(saturated(p.c11 * p.conicity / p.wheel_radius * x[k]), saturated(p.c22 * x[k + 1]))
               for k in (4, 6))


def main():
    best, solved, total = None, 0, 0
    for mu in np.arange(0.15, 0.4001, 0.01):
        for c in np.arange(0.003, 0.01201, 0.00025):
            total += 1
            ok, x = solve_literal(mu, c)
            if not ok:
                continue
            solved += 1
            F, R = float(np.max(np.abs(x[8:]))), float(creep_resultant(x, mu))
            worst = max(abs(F / 35.1e3 - 1), abs(R / 12.8e3 - 1))
            if best is None or worst < best["max_relative_error"]:
                best = dict(friction=round(float(mu), 4), flange_clearance=round(float(c), 6),
                            derailment_force=F, creep_force=R, max_relative_error=worst)
    p = railjax.Params()
    W = (p.car_body_mass / 4 + p.bogie_mass / 2 + p.wheelset_mass) * p.gravity
    zeta = ((p.half_gauge + p.wheel_profile_radius * p.cone_angle) / (p.half_gauge - p.wheel_radius * p.cone_angle)
            ) ** 2 / (p.wheel_profile_radius - p.rail_profile_radius)
    y0 = p.half_gauge * p.wheel_radius / (p.conicity * 280.0)
    result = {
        "A5_literal_best_match": best, "A5_cases_solved": solved, "A5_cases": total,
        "A3_row5_term_read_N": -W * zeta * y0, "A3_row5_term_literal_N": -W * zeta * p.cone_angle,
    }
    OUT.mkdir(exist_ok=True)
    atomic_write(OUT / "literal_readings.json", json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
