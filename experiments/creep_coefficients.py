"""Creep coefficients and conicity from contact mechanics (issue 7) against the fixed defaults of `Params`.

Derives C11, C22, C23 (Hertz + Kalker 1990, Table E.3) and γe (formula under Eq. 2) for the default vehicle,
their sensitivity to the wheel profile radius R, and the effect on Table 3's operating point (Rc = 280 m,
V = 13 m/s) of solving with the derived values instead of the fixed ones; then sweeps R, the radius that wheel
wear changes, with both settings.

Writes experiments/out/creep_coefficients.json and experiments/out/creep_coefficients.png.
Run: python experiments/creep_coefficients.py
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import railjax  # noqa: E402
from railjax._io import atomic_write, save_figure  # noqa: E402

OUT = Path(__file__).resolve().parent / "out"
RADIUS, SPEED = 280.0, 13.0


def derived(p: railjax.Params) -> dict:
    wheel_load = (p.car_body_mass / 4 + p.bogie_mass / 2 + p.wheelset_mass) * p.gravity / 2
    a, b = railjax.hertz_contact(wheel_load, p.wheel_radius, p.wheel_profile_radius, p.rail_profile_radius,
                                 p.youngs_modulus, p.poisson_ratio)
    c11, c22, c23 = railjax.kalker_coefficients(a / b, p.poisson_ratio)
    q = railjax.contact_parameters(p)
    return dict(wheel_load_N=wheel_load, a_m=float(a), b_m=float(b), a_over_b=float(a / b), kalker_c11=float(c11),
                kalker_c22=float(c22), kalker_c23=float(c23), C11_N=float(q.c11), C22_N=float(q.c22),
                C23_Nm=float(q.c23), conicity=float(q.conicity))


def table3(p: railjax.Params, setting: str) -> dict:
    s = railjax.solve(p, RADIUS, SPEED, creep_coefficients=setting)
    return dict(derailment_force_N=float(s.derailment_force), creep_force_N=float(s.creep_force),
                nadal_ratio=float(s.nadal_ratio), converged=bool(s.converged))


def main():
    p = railjax.Params()
    d = derived(p)
    fixed = dict(C11_N=p.c11, C22_N=p.c22, C23_Nm=p.c23, conicity=p.conicity)

    def contact_inputs(R):
        q = railjax.contact_parameters(p.replace(wheel_profile_radius=R))
        return jnp.stack([q.c11, q.c22, q.c23, q.conicity])

    sensitivity = np.asarray(jax.jacfwd(contact_inputs)(p.wheel_profile_radius)) * 1e-3  # per mm of R

    result = dict(
        operating_point=dict(radius_m=RADIUS, speed_m_s=SPEED),
        derived=d,
        fixed_defaults=fixed,
        derived_over_fixed={k: d[k] / v for k, v in fixed.items()},
        d_per_mm_of_wheel_profile_radius=dict(zip(["C11_N", "C22_N", "C23_Nm", "conicity"], sensitivity.tolist())),
        table3={setting: table3(p, setting) for setting in ("table", "hertz-kalker")},
    )

    radii = np.linspace(0.45, 1.2, 31)
    sweep_params = p.replace(wheel_profile_radius=radii)
    swept = railjax.contact_parameters(sweep_params)
    with_table = railjax.solve(sweep_params, RADIUS, SPEED)
    with_derived = railjax.solve(sweep_params, RADIUS, SPEED, creep_coefficients="hertz-kalker")
    result["sweep_wheel_profile_radius"] = dict(
        wheel_profile_radius_m=radii.tolist(), C11_N=np.asarray(swept.c11).tolist(),
        C22_N=np.asarray(swept.c22).tolist(), C23_Nm=np.asarray(swept.c23).tolist(),
        conicity=np.asarray(swept.conicity).tolist(),
        derailment_force_table_N=np.asarray(with_table.derailment_force).tolist(),
        derailment_force_hertz_kalker_N=np.asarray(with_derived.derailment_force).tolist(),
        creep_force_table_N=np.asarray(with_table.creep_force).tolist(),
        creep_force_hertz_kalker_N=np.asarray(with_derived.creep_force).tolist(),
        all_converged=bool(np.all(with_table.converged) and np.all(with_derived.converged)))

    atomic_write(OUT / "creep_coefficients.json", json.dumps(result, indent=2) + "\n")

    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4), dpi=100, constrained_layout=True)
    left.plot(radii, np.asarray(swept.c11) / 1e6, label="C11 (MN)")
    left.plot(radii, np.asarray(swept.c22) / 1e6, label="C22 (MN)")
    left.plot(radii, np.asarray(swept.c23) / 1e3, label="C23 (kN·m)")
    left.plot(radii, 100 * np.asarray(swept.conicity), label="100 γe")
    left.axvline(p.wheel_profile_radius, color="0.6", lw=0.8)
    left.set(xlabel="wheel profile radius R (m)", title="derived contact inputs")
    left.legend(fontsize=8)
    right.plot(radii, np.asarray(with_table.derailment_force) / 1e3, "C0--", label="F, table")
    right.plot(radii, np.asarray(with_derived.derailment_force) / 1e3, "C0-", label="F, hertz-kalker")
    right.plot(radii, np.asarray(with_table.creep_force) / 1e3, "C1--", label="R, table")
    right.plot(radii, np.asarray(with_derived.creep_force) / 1e3, "C1-", label="R, hertz-kalker")
    right.axvline(p.wheel_profile_radius, color="0.6", lw=0.8)
    right.set(xlabel="wheel profile radius R (m)", ylabel="kN", title=f"Rc = {RADIUS:g} m, V = {SPEED:g} m/s")
    right.legend(fontsize=8)
    save_figure(fig, OUT / "creep_coefficients.png")

    print(json.dumps({k: result[k] for k in ("derived", "derived_over_fixed", "table3")}, indent=2))


if __name__ == "__main__":
    main()
