"""Benchmark (linear analysis, priced with measured costs): the fewest right-hand-side evaluations per
output sample that an explicit time integrator of a given family needs on the paper preset, at the
in-band accuracy of the RK4 kernel gearml had before its multistep kernel (commit e3e8e82: 17 substeps
per sample), and what one record would then take. This study chose the product's multistep scheme.

Linear analysis on the model's own modes. A scheme qualifies at ``s`` substeps per sample when:

- stability: it is stable for every mode, with that RK4 kernel's margin (``max_omega_dt`` 2.5 / 2√2).
  It is checked on the undamped imaginary axis up to the highest mode at peak mesh stiffness, and at
  the damped eigenvalues of the first-order system at mean and at peak mesh stiffness;
- accuracy: its relative frequency (phase) error at the top of the output band, ω = π·fs, is no larger
  than RK4's at 17 substeps. RK4's measured sensor error grew as dt⁴, as this phase error does.

Families: RK4 (as a check: the analysis must reproduce the 17 substeps that kernel chose); the order-p Taylor
polynomials (the stability polynomial of every order-p method with p stages; from p = 5 on such
methods need more than p stages, so p evaluations per step is optimistic);
s-stage order-4 stability polynomials with the higher coefficients chosen by search (Nelder-Mead from
fixed starts) to need the fewest evaluations; a one-evaluation-per-step multistep scheme
(4th-order explicit Störmer for the displacements, 4th-order Adams-Bashforth for the velocities; the
two integrations are independent, so the scheme also carries a neutral root: a drift between the
velocity and the displacements' rate that nothing damps); and the product's scheme (the same Störmer
formula, the velocity from the displacements to second order: no neutral root), at the substeps
``choose_substeps`` picks with the product's own stability margin and band bound.

This is a lower bound for one-step methods: a polynomial found here is a stability polynomial, not a
method. A Runge-Kutta tableau with it must also meet the order conditions of the nonlinear,
time-varying model. The multistep scheme also needs a lookup, the sensors and the contact state at
every step, so its count of evaluations overstates its gain in time. The time column prices each
scheme with this run's measured cost of one evaluation, one stiffness lookup of the 15 meshes and one
sensor evaluation (``bench_simulate.profile_new``, one record): RK4 looks up twice per step, the
multistep scheme once, an s-stage polynomial method s − 1 times (its first stage shares the previous
step's end; an optimistic count), each scheme evaluates the sensors once per step.

    python benchmarks/integrator_floor.py    # about a minute

Prints a table and writes benchmarks/results/integrator_floor.json.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import scipy.optimize

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
RESULTS = HERE / "results" / "integrator_floor.json"
RK4_IMAGINARY_LIMIT = 2.0 * math.sqrt(2.0)
RK4_MAX_OMEGA_DT, RK4_SUBSTEPS = 2.5, 17  # the RK4 kernel of commit e3e8e82 on the paper preset
PRODUCT = "Störmer-4, velocity from q (the product)"
AB4 = "Störmer-4 + Adams-Bashforth-4 (multistep)"
TARGET_RECORD_S = 0.15  # issue 10: one 2 s record on one core
STORMER4 = np.array([14.0, -5.0, 4.0, -1.0]) / 12.0  # y_{n+1} - 2y_n + y_{n-1} = h² Σ β_j a_{n-j}
ADAMS_BASHFORTH4 = np.array([55.0, -59.0, 37.0, -9.0]) / 24.0  # v_{n+1} = v_n + h Σ γ_j a_{n-j}


def model_modes(gs) -> dict:
    """Eigenvalues (rad/s, upper half plane) of the first-order system at mean and at peak mesh
    stiffness, and the highest undamped angular frequency at peak stiffness (rad/s)."""
    import scipy.linalg

    tables = [np.asarray(m.stiffness.stiffness_n_per_m, dtype=float) for m in gs.meshes]
    mass = gs.mass_matrix()
    inv_mass = np.linalg.inv(mass)
    out = {}
    for name, k_mesh in (("mean", [t.mean() for t in tables]), ("peak", [t.max() for t in tables])):
        k = gs.stiffness_matrix(np.array(k_mesh))
        c = gs.damping_matrix(np.array(k_mesh))
        n = k.shape[0]
        a = np.block([[np.zeros((n, n)), np.eye(n)], [-inv_mass @ k, -inv_mass @ c]])
        lam = np.linalg.eigvals(a)
        out[name] = lam[lam.imag >= 0]
        if name == "peak":
            out["omega_max"] = float(np.sqrt(scipy.linalg.eigvalsh(k, mass).max()))
    return out


def taylor(order: int) -> np.ndarray:
    """Coefficients (ascending powers) of the degree-``order`` Taylor polynomial of exp."""
    return np.array([1.0 / math.factorial(k) for k in range(order + 1)])


def polynomial_phase_error(coef: np.ndarray, x: float) -> float:
    """|arg R(ix) / x − 1| for the stability polynomial R (ascending coefficients)."""
    r = np.polynomial.polynomial.polyval(1j * x, coef)
    return abs(np.angle(r) / x - 1.0)


def polynomial_growth(coef: np.ndarray, z: np.ndarray) -> float:
    """max |R(z)| − 1 over the points z."""
    return float(np.max(np.abs(np.polynomial.polynomial.polyval(z, coef))) - 1.0)


def scaled_points(modes: dict, h: float, margin: float, n_axis: int = 2000) -> np.ndarray:
    """h·λ/margin for the undamped axis up to ω_max and the damped eigenvalues at mean and peak."""
    axis = 1j * np.linspace(0.0, modes["omega_max"], n_axis)
    return np.concatenate([axis, modes["mean"], modes["peak"]]) * h / margin


def best_polynomial(stages: int, modes: dict, fs_hz: float, eps: float, margin: float, max_substeps: int):
    """Fewest substeps (and the coefficients) for an order-4 polynomial of degree ``stages`` meeting
    stability and phase accuracy ``eps`` at π·fs; (None, None) when the search finds none up to
    ``max_substeps``. Searched from the Kinnmark-Gray bound (imaginary stability limit <= stages − 1)
    upward, Nelder-Mead from 40 fixed random starts (seed 0) per substep count, on a coarse axis;
    an answer is kept only if it holds on the fine one."""
    base = taylor(4)
    scale = taylor(stages)[5:]
    rng = np.random.default_rng(0)
    starts = [scale] + [scale * rng.normal(size=scale.size) for _ in range(39)]
    lowest = max(1, math.ceil(modes["omega_max"] / (fs_hz * margin * (stages - 1))))
    for substeps in range(lowest, max_substeps + 1):
        h = 1.0 / (fs_hz * substeps)
        x_band = math.pi * fs_hz * h
        coarse = scaled_points(modes, h, margin, n_axis=300)

        def penalty(tail, points=coarse, x_band=x_band):
            coef = np.concatenate([base, tail])
            accuracy = max(polynomial_phase_error(coef, x_band) / eps - 1.0, 0.0)
            return accuracy + 1e3 * max(polynomial_growth(coef, points), 0.0)

        for start in starts:
            res = scipy.optimize.minimize(
                penalty, start, method="Nelder-Mead", options={"maxiter": 3000, "xatol": 1e-14, "fatol": 0.0}
            )
            coef = np.concatenate([base, res.x])
            found = polynomial_substeps(coef, modes, fs_hz, eps, margin, substeps)
            if found is not None:
                return found, coef
    return None, None


def polynomial_substeps(
    coef: np.ndarray, modes: dict, fs_hz: float, eps: float, margin: float, max_substeps: int
):
    """Fewest substeps at which the fixed polynomial ``coef`` meets stability and accuracy."""
    for substeps in range(1, max_substeps + 1):
        h = 1.0 / (fs_hz * substeps)
        accurate = polynomial_phase_error(coef, math.pi * fs_hz * h) <= eps
        if accurate and polynomial_growth(coef, scaled_points(modes, h, margin)) <= 1e-12:
            return substeps
    return None


def multistep_matrix(omega: float, zeta: float, h: float) -> np.ndarray:
    """One step of Störmer-4 (displacement) + Adams-Bashforth-4 (velocity) on ÿ = −ω²y − 2ζωẏ, state
    (y_n, y_{n−1}, v_n, a_{n−1}, a_{n−2}, a_{n−3}) with a_n evaluated from (y_n, v_n)."""
    e = np.eye(6)
    a_n = np.array([-(omega**2), 0.0, -2.0 * zeta * omega, 0.0, 0.0, 0.0])
    history = [a_n, e[3], e[4], e[5]]
    step = np.zeros((6, 6))
    step[0] = 2.0 * e[0] - e[1] + h * h * sum(b * r for b, r in zip(STORMER4, history, strict=True))
    step[1] = e[0]
    step[2] = e[2] + h * sum(g * r for g, r in zip(ADAMS_BASHFORTH4, history, strict=True))
    step[3], step[4], step[5] = a_n, e[3], e[4]
    return step


def multistep_phase_error(omega: float, h: float) -> float:
    """Relative frequency error of the principal root on an undamped mode."""
    roots = np.linalg.eigvals(multistep_matrix(omega, 0.0, h))
    x = omega * h
    principal = roots[np.argmin(np.abs(roots - np.exp(1j * x)))]
    return abs(np.angle(principal) / x - 1.0)


def multistep_substeps(modes: dict, fs_hz: float, eps: float, margin: float, max_substeps: int):
    """Fewest substeps at which the multistep scheme is stable on every mode (spectral radius <= 1, ω
    scaled by 1/margin) and meets the accuracy at π·fs."""
    lam = np.concatenate([modes["mean"], modes["peak"]])
    omegas = np.abs(lam)
    zetas = -lam.real / omegas
    axis = np.linspace(1.0, modes["omega_max"], 400)
    for substeps in range(1, max_substeps + 1):
        h = 1.0 / (fs_hz * substeps)
        if multistep_phase_error(math.pi * fs_hz, h) > eps:
            continue
        cases = [(w / margin, z) for w, z in zip(omegas, zetas, strict=True)] + [
            (w / margin, 0.0) for w in axis
        ]
        radius = max(np.max(np.abs(np.linalg.eigvals(multistep_matrix(w, z, h)))) for w, z in cases)
        if radius <= 1.0 + 1e-9:
            return substeps
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-stages", type=int, default=8)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    from gearml.physics.presets import paper_gearset
    from gearml.physics.simulate import OperatingCondition, SimulationOptions, choose_substeps, substep_bounds

    gs = paper_gearset(0.0)
    condition, options = OperatingCondition(speed_rpm=700.0, load_nm=500.0), SimulationOptions()
    fs = options.fs_hz
    chosen = choose_substeps(gs, condition, options)
    bounds = substep_bounds(gs, condition, options)
    margin = RK4_MAX_OMEGA_DT / RK4_IMAGINARY_LIMIT
    modes = model_modes(gs)
    eps = polynomial_phase_error(taylor(4), math.pi / RK4_SUBSTEPS)
    max_substeps = 4 * RK4_SUBSTEPS

    rows = []
    rk4 = polynomial_substeps(taylor(4), modes, fs, eps, margin, max_substeps)
    rows.append({"scheme": "RK4 (e3e8e82)", "evaluations_per_step": 4, "substeps": rk4})
    for p in range(5, args.max_stages + 1):
        rows.append(
            {
                "scheme": f"Taylor order {p}",
                "evaluations_per_step": p,
                "substeps": polynomial_substeps(taylor(p), modes, fs, eps, margin, max_substeps),
            }
        )
    for stages in range(5, args.max_stages + 1):
        substeps, coef = best_polynomial(stages, modes, fs, eps, margin, max_substeps)
        rows.append(
            {
                "scheme": f"best order-4 polynomial, {stages} stages",
                "evaluations_per_step": stages,
                "substeps": substeps,
                "coefficients": None if coef is None else coef.tolist(),
            }
        )
    rows.append(
        {
            "scheme": AB4,
            "evaluations_per_step": 1,
            "substeps": multistep_substeps(modes, fs, eps, margin, max_substeps),
        }
    )
    rows.append({"scheme": PRODUCT, "evaluations_per_step": 1, "substeps": chosen})
    from bench_simulate import profile_new

    from gearml.physics.simulate import _prepare

    setup = _prepare(gs, condition, options)
    profiles = profile_new(setup)
    costs_ns = {
        key: {
            "evaluation": p["accelerations_ns_per_record"],
            "lookup": p["stiffness_15_meshes_ns_per_record"],
            "sensors": p["sensors_ns_per_record"],
        }
        for key, p in profiles.items()
    }
    lookups = {"RK4 (e3e8e82)": 2, AB4: 1, PRODUCT: 1}
    rk4_evals = 4 * RK4_SUBSTEPS
    for r in rows:
        if r["substeps"] is None:
            r.update(evaluations_per_sample=None, fewer_than_rk4=None, kernel_s_per_record=None)
            continue
        r["evaluations_per_sample"] = r["substeps"] * r["evaluations_per_step"]
        r["fewer_than_rk4"] = rk4_evals / r["evaluations_per_sample"]
        r["kernel_s_per_record"] = {}
        for key, cost in costs_ns.items():
            per_step_ns = (
                r["evaluations_per_step"] * cost["evaluation"]
                + lookups.get(r["scheme"], r["evaluations_per_step"] - 1) * cost["lookup"]
                + cost["sensors"]
            )
            r["kernel_s_per_record"][key] = per_step_ns * 1e-9 * r["substeps"] * setup.n_out
    priced = [r["kernel_s_per_record"]["batch_1"] for r in rows if r["substeps"] is not None]
    parts_needed = min(priced) / TARGET_RECORD_S
    if rk4 != RK4_SUBSTEPS:
        raise SystemExit(
            f"check failed: the analysis gives RK4 {rk4} substeps, the kernel chose {RK4_SUBSTEPS}"
        )

    result = {
        "preset": "paper_gearset(0.0), 700 rpm, 500 N·m",
        "fs_hz": fs,
        "rk4_substeps": RK4_SUBSTEPS,
        "chosen_substeps": chosen,
        "substep_bounds": bounds,
        "rk4_stability_margin": margin,
        "product_stability_margin": options.stability_margin,
        "phase_error_at_band_edge": eps,
        "highest_mode_hz": modes["omega_max"] / (2 * math.pi),
        "samples_per_record": setup.n_out,
        "cost_ns_per_record": costs_ns,
        "schemes": rows,
        "parts_speedup_needed_for_target": parts_needed,
    }
    print(f"RK4 (e3e8e82): {RK4_SUBSTEPS} substeps per sample, {rk4_evals} evaluations per sample; "
          f"the product: {chosen} substeps (bounds {bounds})")  # fmt: skip
    print(f"accuracy: relative phase error at pi*fs <= {eps:.3g}; RK4's stability margin {margin:.3f}, "
          f"highest mode {result['highest_mode_hz']:.0f} Hz")  # fmt: skip
    for key, cost in costs_ns.items():
        print(f"priced at this run's costs (ns per record, {key.replace('_', ' ')}): "
              f"evaluation {cost['evaluation']:.0f}, lookup {cost['lookup']:.0f}, "
              f"sensors {cost['sensors']:.0f}")  # fmt: skip
    print(f"kernel s/record: {setup.n_out} samples (record, transient, filter tail), no set-up or decimation")
    header = f"{'scheme':44s}{'evals/step':>11s}{'substeps':>10s}{'evals/sample':>14s}{'vs RK4':>8s}"
    print(f"{header}{'s/record':>10s}{'batch 8':>9s}")
    for r in rows:
        line = f"{r['scheme']:44s}{r['evaluations_per_step']:11d}"
        if r["substeps"] is None:
            print(f"{line}{'-':>10s}{'-':>14s}{'-':>8s}{'-':>10s}{'-':>9s}")
            continue
        per = r["kernel_s_per_record"]
        print(f"{line}{r['substeps']:10d}{r['evaluations_per_sample']:14d}{r['fewer_than_rk4']:7.2f}x"
              f"{per['batch_1']:10.3f}{per['batch_8']:9.3f}")  # fmt: skip
    if parts_needed <= 1.0:
        print(f"the cheapest scheme's kernel is within {TARGET_RECORD_S} s per record "
              f"({1 / parts_needed:.2f}x below it, before set-up and decimation)")  # fmt: skip
    else:
        print(f"to reach {TARGET_RECORD_S} s per record, the cheapest scheme needs its parts "
              f"{parts_needed:.2f}x cheaper than this run's")  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
