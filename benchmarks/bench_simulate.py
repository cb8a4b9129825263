"""Benchmark: one 2 s record of the paper preset, side by side in one run:

- gearml's compiled fixed-step multistep kernel (fourth-order Störmer, one right-hand-side evaluation
  per step, batched, stiffness lookup) on one record, and per record in a batch;
- the kernel of the last release before the machine description (gearml of commit ddaa7b5, exported
  from git and run in a subprocess: the same scheme, the paper preset built in code);
- a fixed-axis two-stage train (the PHM 2009 spur gearbox of ``experiments/machines/phm09_spur.toml``,
  12 DOF) beside the paper set (39 DOF): wall time per step and degree of freedom;
- the multistep kernel before its velocity took the accelerations' second difference (gearml of
  commit 40bc0e9, exported from git and run in a subprocess: 28 steps per sample, per-step calls not
  inlined);
- the RK4 kernel it replaced (gearml of commit e3e8e82, exported from git and run in a subprocess:
  same batching and lookup, four evaluations per step, 17 steps per sample);
- the kernel of issue 10's "today" (``gearml/physics/solver.py`` of commit a4e74bf, loaded from git):
  RK4, degree-8 polynomial stiffness evaluated at every stage, run at the RK4 kernel's step;
- scipy ``solve_ivp`` LSODA on the plain-Python right-hand side (``benchmarks/reference_rhs.py``), the
  baseline of issue 10;
- the profile: time per right-hand-side evaluation and its parts, for both kernels;
- accuracy: relative RMS error of every sensor against LSODA (compiled RHS, rtol 1e-8) for the four
  corner cases (healthy / 70 % crack, 0 / 1000 N·m), full records;
- the floor: which bound sets the step (stability from the highest mode, accuracy in the output band,
  steps per mesh cycle), where the highest modes come from (support springs alone, with mean and with
  peak mesh stiffness), and the worst corner error at fewer substeps than the chosen ones;
- the one-off compile time (empty numba cache, in a subprocess).

    python benchmarks/bench_simulate.py               # everything (about 30 min: the baseline takes 15-25)
    python benchmarks/bench_simulate.py --no-baseline # skip the plain-Python LSODA run
    python benchmarks/bench_simulate.py --quick       # this kernel, ddaa7b5's and the fixed-axis row only
                                                      # (no LSODA; writes only with --out FILE)

Prints tables and writes benchmarks/results/simulate.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numba
import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "simulate.json"
OLD_COMMIT = "a4e74bf"
RK4_COMMIT = "e3e8e82"
MULTISTEP_COMMIT = "40bc0e9"
MAIN_COMMIT = "ddaa7b5"
PHM_MACHINE = HERE.parent / "experiments" / "machines" / "phm09_spur.toml"
sys.path.insert(0, str(HERE))

_COMPILE_PROBE = """
import time
t0 = time.perf_counter()
from gearml.physics.presets import paper_gearset
from gearml.physics.simulate import simulate, simulate_batch, OperatingCondition, SimulationOptions
gs = paper_gearset(0.0)
c, o = OperatingCondition(speed_rpm=700.0, load_nm=500.0), SimulationOptions(duration_s=0.01, transient_s=0.0)
t1 = time.perf_counter()
simulate(gs, c, o); simulate_batch([(gs, c, o)] * 8)
t2 = time.perf_counter()
simulate(gs, c, o); simulate_batch([(gs, c, o)] * 8)
t3 = time.perf_counter()
print((t2 - t1) - (t3 - t2))
"""


def compile_time_s() -> float:
    """First-call minus second-call time of tiny simulations (batch widths 1 and 8), empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [sys.executable, "-c", _COMPILE_PROBE], env=env, capture_output=True, text=True, check=True
        )
    return float(out.stdout.strip().splitlines()[-1])


_KERNEL_PROBE = """
import json, sys, time, warnings
warnings.simplefilter("ignore", RuntimeWarning)
from gearml.physics.presets import paper_gearset
from gearml.physics.simulate import simulate, simulate_batch, OperatingCondition, SimulationOptions
duration, transient, load, batch, repeats = json.loads(sys.argv[1])
gs, c = paper_gearset(0.0), OperatingCondition(speed_rpm=700.0, load_nm=load)
o = SimulationOptions(duration_s=duration, transient_s=transient)
simulate(gs, c, SimulationOptions(duration_s=0.01, transient_s=0.0))
runs = [(paper_gearset(0.1 * (i % 8)), c,
         SimulationOptions(duration_s=duration, transient_s=transient, seed=i, store_dofs=False))
        for i in range(batch)]
simulate_batch([(gs, c, SimulationOptions(duration_s=0.01, transient_s=0.0))] * batch)
single, per_record, cpu_single, cpu_batch = [], [], [], []
for _ in range(repeats):
    t0, c0 = time.perf_counter(), time.process_time(); r = simulate(gs, c, o)
    single.append(time.perf_counter() - t0); cpu_single.append(time.process_time() - c0)
    t0, c0 = time.perf_counter(), time.process_time(); simulate_batch(runs)
    per_record.append((time.perf_counter() - t0) / batch)
    cpu_batch.append((time.process_time() - c0) / batch)
print(json.dumps({"single": single, "batch_per_record": per_record, "cpu_single": cpu_single,
                  "cpu_batch_per_record": cpu_batch, "steps": r.stats["steps"],
                  "substeps": r.stats["substeps"], "rhs_evaluations": r.stats["rhs_evaluations"]}))
"""


def kernel_at(commit, duration_s, transient_s, load_nm, batch, repeats) -> dict:
    """Times of the simulator of an earlier ``commit`` (its gearml exported from git, run in a
    subprocess that imports it instead of this checkout's; None: this checkout), same records."""
    with tempfile.TemporaryDirectory() as tree:
        if commit is None:  # this checkout, in the same kind of subprocess (its own numba cache)
            env = dict(os.environ, PYTHONPATH=str(HERE.parent))
        else:
            archive = subprocess.run(
                ["git", "archive", commit, "gearml"], cwd=HERE.parent, capture_output=True, check=True
            ).stdout
            subprocess.run(["tar", "-x", "-C", tree], input=archive, check=True)
            env = dict(os.environ, PYTHONPATH=tree, NUMBA_CACHE_DIR=str(Path(tree) / "numba"))
        spec = json.dumps([duration_s, transient_s, load_nm, batch, repeats])
        out = subprocess.run(
            [sys.executable, "-c", _KERNEL_PROBE, spec], cwd=tree, env=env, capture_output=True, text=True
        )
    if out.returncode:
        raise RuntimeError(f"the simulator of {commit} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def old_solver():
    """The previous solver module (commit a4e74bf), loaded from git into a temporary file."""
    source = subprocess.run(
        ["git", "show", f"{OLD_COMMIT}:gearml/physics/solver.py"],
        cwd=HERE.parent, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    path = Path(tempfile.mkdtemp()) / "old_solver.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("old_solver", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["old_solver"] = module  # dataclasses look the module up
    spec.loader.exec_module(module)
    return module


def _cpu(fn, *fargs, repeats=3):
    """Smallest CPU time of ``fn(*fargs)`` over ``repeats`` calls."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn(*fargs)
        best = min(best, time.process_time() - t0)
    return best


def profile_new(setup, n_calls=100_000):
    """CPU time per call of the new kernel's parts (one record; and per record in a batch of 8)."""
    from gearml.physics import kernels
    from gearml.physics.model import pack_batch

    @numba.njit
    def loop_acc(n_iter, q, v, acc, k, te, dte, contact, model, lanes):
        for _ in range(n_iter):
            kernels.accelerations(q, v, acc, k, te, dte, contact, model, lanes)
            q[0] += 1e-30
        return acc[0]

    @numba.njit
    def loop_mesh(n_iter, k, te, dte, model, lanes):
        for i in range(n_iter):
            kernels.mesh_state(i * 1e-5, model, k, te, dte, lanes)
        return k[0]

    @numba.njit
    def loop_sensor(n_iter, q, v, acc, model, out, lanes):
        for i in range(n_iter):
            kernels.sensor_values(i * 1e-5, q, v, acc, model, out, 0, lanes)
        return out[0, 0, 0]

    rows = {}
    for lanes_n in (1, 8):
        packed = pack_batch([setup.model] * lanes_n, [setup.kin] * lanes_n)
        lanes = tuple(range(lanes_n))
        q = np.repeat(setup.q0[:, None], lanes_n, 1).ravel().copy()
        v = np.full_like(q, 1e-4)
        acc = np.zeros_like(q)
        m = setup.model.n_mesh * lanes_n
        k, te, dte, contact = np.full(m, 1e9), np.zeros(m), np.zeros(m), np.zeros(m, np.int64)
        out = np.zeros((lanes_n, 3, 1))
        loop_acc(10, q, v, acc, k, te, dte, contact, packed, lanes)
        loop_mesh(10, k, te, dte, packed, lanes)
        loop_sensor(10, q, v, acc, packed, out, lanes)
        t_acc = _cpu(loop_acc, n_calls, q, v, acc, k, te, dte, contact, packed, lanes) / n_calls
        t_mesh = _cpu(loop_mesh, n_calls, k, te, dte, packed, lanes) / n_calls
        t_sensor = _cpu(loop_sensor, n_calls, q, v, acc, packed, out, lanes) / n_calls
        rows[f"batch_{lanes_n}"] = {
            "accelerations_ns_per_record": 1e9 * t_acc / lanes_n,
            "stiffness_15_meshes_ns_per_record": 1e9 * t_mesh / lanes_n,
            "sensors_ns_per_record": 1e9 * t_sensor / lanes_n,
            "per_step_ns_per_record": 1e9 * (t_acc + t_mesh + t_sensor) / lanes_n,
        }
    return rows


def profile_old(old, gs, load_nm, n_calls=100_000):
    """CPU time per call of the previous kernel's parts: the whole RHS, its 15 stiffness evaluations,
    its linear (support) part and the sensors."""
    from types import SimpleNamespace

    from gearml.physics.simulate import OperatingCondition, SimulationOptions, _sensors, kinematic_parameters

    sensors = {name: spec[:2] for name, spec in _sensors(gs, SimulationOptions()).items()}  # body, direction
    model = old.compile_model(gs, load_nm, sensors)
    now = kinematic_parameters(gs, OperatingCondition(speed_rpm=700.0, load_nm=load_nm))
    # its layout of the time-varying terms: carrier rate, then the fluctuation's amplitude, frequency, phase
    kin = SimpleNamespace(
        mesh_rate_hz=now.mesh_rate_hz, time_params=lambda: np.r_[now.frame_rate_hz[0], now.time_params()]
    )
    args = model.kernel_args(kin)
    q0, v0 = old.initial_state(model, kin)
    rhs, stiff = old._rhs, old._stiffness

    @numba.njit
    def loop_rhs(n_iter, q, v, acc, contact, model_):
        for i in range(n_iter):
            rhs(i * 1e-6, q, v, acc, contact, model_)
        return acc[0]

    @numba.njit
    def loop_stiff(n_iter, model_):
        s = 0.0
        coef, start, split, period, nseg, ramp, rate, off = (
            model_[9],
            model_[10],
            model_[11],
            model_[12],
            model_[13],
            model_[14],
            model_[15],
            model_[16],
        )
        for i in range(n_iter):
            for j in range(rate.shape[0]):
                s += stiff(j, rate[j] * i * 1e-6 + off[j], coef, start, split, period, nseg, ramp)
        return s

    @numba.njit
    def loop_linear(n_iter, q, v, acc, model_):
        indptr, indices, data, cindptr, cindices, cdata = (
            model_[1],
            model_[2],
            model_[3],
            model_[4],
            model_[5],
            model_[6],
        )
        force, inv_mass = model_[21], model_[0]
        for _ in range(n_iter):
            for i in range(q.shape[0]):
                s = force[i]
                for p in range(indptr[i], indptr[i + 1]):
                    s -= data[p] * q[indices[p]]
                for p in range(cindptr[i], cindptr[i + 1]):
                    s -= cdata[p] * v[cindices[p]]
                acc[i] = s * inv_mass[i]
            q[0] += 1e-30
        return acc[0]

    q, v, acc = q0.copy(), np.full_like(q0, 1e-4), np.zeros_like(q0)
    contact = np.zeros(model.n_mesh, np.int64)
    loop_rhs(10, q, v, acc, contact, args), loop_stiff(10, args), loop_linear(10, q, v, acc, args)
    t_rhs = _cpu(loop_rhs, n_calls, q, v, acc, contact, args) / n_calls
    t_stiff = _cpu(loop_stiff, n_calls, args) / n_calls
    t_lin = _cpu(loop_linear, n_calls, q, v, acc, args) / n_calls
    return {
        "rhs_ns": 1e9 * t_rhs,
        "stiffness_15_meshes_ns": 1e9 * t_stiff,
        "linear_part_ns": 1e9 * t_lin,
        "mesh_deflections_and_forces_ns": 1e9 * (t_rhs - t_stiff - t_lin),
        "per_step_ns": 1e9 * 4 * t_rhs,
    }, (model, kin, q0, v0)


def step_floor(gs, condition, options) -> dict:
    """What sets the multistep kernel's step: the three bounds of ``choose_substeps`` and the natural
    frequencies that make the stability bound, with the support springs alone (the constant linear
    part) and with every mesh at its mean and at its peak stiffness."""
    import scipy.linalg

    from gearml.physics.simulate import (
        choose_substeps,
        highest_mesh_frequency_hz,
        stable_substeps,
        substep_bounds,
    )

    def top_hz(k_mesh):
        eig = scipy.linalg.eigvalsh(gs.stiffness_matrix(k_mesh), gs.mass_matrix())
        f = np.sqrt(np.clip(eig, 0.0, None)) / (2 * np.pi)
        return float(f.max()), int(np.sum(f > options.fs_hz / 2))

    tables = [np.asarray(m.stiffness.stiffness_n_per_m, dtype=float) for m in gs.meshes]
    support_hz, support_above = top_hz(np.zeros(len(tables)))
    mean_hz, mean_above = top_hz(np.array([t.mean() for t in tables]))
    peak_hz, peak_above = top_hz(np.array([t.max() for t in tables]))
    bounds = substep_bounds(gs, condition, options)
    return {
        "by_stability": bounds["stability"],
        "stable_without_margin": stable_substeps(gs, options.fs_hz, 1.0),
        "by_accuracy": bounds["accuracy"],
        "by_mesh_cycle": bounds["mesh_cycle"],
        "chosen": choose_substeps(gs, condition, options),
        "highest_mode_hz": {"support_only": support_hz, "mean_mesh": mean_hz, "peak_mesh": peak_hz},
        "modes_above_nyquist": {
            "support_only": support_above,
            "mean_mesh": mean_above,
            "peak_mesh": peak_above,
        },
        "fastest_mesh_hz": highest_mesh_frequency_hz(gs, condition),
    }


def fixed_axis_costs(duration_s, transient_s, batch, repeats) -> dict:
    """One record and a batch of the PHM 2009 two-stage train at the paper's rate (5120 Hz, 1800 rpm,
    50 N·m; the batch: healthy and damaged gears, seeds), wall s per record, per step and per DOF."""
    from gearml.physics.damage import parse_damage
    from gearml.physics.machine import load_machine
    from gearml.physics.simulate import OperatingCondition, SimulationOptions, simulate, simulate_batch

    machine = load_machine(PHM_MACHINE)
    gs = machine.gearset()
    condition = OperatingCondition(speed_rpm=1800.0, load_nm=50.0)
    options = SimulationOptions(duration_s=duration_s, transient_s=transient_s)
    damages = ["healthy", "input_32t:chip=0.5", "output_80t:missing", "idler_48t:crack=0.5"]
    runs = [
        (machine.gearset(parse_damage(damages[i % len(damages)])), condition,
         SimulationOptions(duration_s=duration_s, transient_s=transient_s, seed=i, store_dofs=False))
        for i in range(batch)
    ]  # fmt: skip
    simulate(gs, condition, SimulationOptions(duration_s=0.01, transient_s=0.0))
    simulate_batch([(gs, condition, SimulationOptions(duration_s=0.01, transient_s=0.0))] * batch)
    single, per_record, cpu_single, cpu_batch = [], [], [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        r = simulate(gs, condition, options)
        single.append(time.perf_counter() - t0)
        cpu_single.append(time.process_time() - c0)
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_batch(runs)
        per_record.append((time.perf_counter() - t0) / batch)
        cpu_batch.append((time.process_time() - c0) / batch)
    return {
        "machine": str(PHM_MACHINE.relative_to(HERE.parent)), "n_dof": gs.n_dof, "n_mesh": len(gs.meshes),
        "steps": r.stats["steps"], "substeps": r.stats["substeps"], "single": single,
        "batch_per_record": per_record, "cpu_single": cpu_single, "cpu_batch_per_record": cpu_batch,
    }  # fmt: skip


def print_corners(corners: list[dict], key: str) -> None:
    """One line per corner case: its ``key`` mapping (name -> relative error, None: diverged) in %."""
    for c in corners:
        errs = ", ".join(f"{k}: {'diverged' if v is None else f'{100 * v:.3f}'}" for k, v in c[key].items())
        print(f"  crack {c['crack_level']:.1f}, {c['load_nm']:g} N·m: {errs}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=2.0)
    parser.add_argument("--transient-s", type=float, default=0.2)
    parser.add_argument("--load-nm", type=float, default=500.0)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline-rtol", type=float, default=1e-6)
    parser.add_argument("--no-baseline", action="store_true")
    parser.add_argument(
        "--quick", action="store_true", help="only this kernel, ddaa7b5's and the fixed-axis train (no LSODA)"
    )
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--rounds", type=int, default=3, help="--quick: alternating rounds of both kernels")
    args = parser.parse_args(argv)

    from reference_rhs import python_rhs

    from gearml.physics.presets import paper_gearset
    from gearml.physics.simulate import (
        OperatingCondition,
        SimulationDivergedError,
        SimulationOptions,
        _prepare,
        relative_rms_error,
        simulate,
        simulate_batch,
        simulate_reference,
    )

    warnings.simplefilter("ignore", RuntimeWarning)  # tooth separation notices at 0 N·m
    if args.quick:
        return quick(args)
    compile_s = compile_time_s()
    gs = paper_gearset(0.0)
    condition = OperatingCondition(speed_rpm=700.0, load_nm=args.load_nm)
    options = SimulationOptions(duration_s=args.duration_s, transient_s=args.transient_s)
    simulated_s = args.duration_s + args.transient_s

    # one record, and per record in a batch (different crack levels and seeds, as in a dataset)
    simulate(gs, condition, SimulationOptions(duration_s=0.01, transient_s=0.0))
    single_runs, single_cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fast = simulate(gs, condition, options)
        single_runs.append(time.perf_counter() - t0)
        single_cpu.append(time.process_time() - c0)
    batch_options = [
        SimulationOptions(duration_s=args.duration_s, transient_s=args.transient_s, seed=i, store_dofs=False)
        for i in range(args.batch)
    ]
    batch_runs = [(paper_gearset(0.1 * (i % 8)), condition, o) for i, o in enumerate(batch_options)]
    simulate_batch(batch_runs[:1])
    simulate_batch([(gs, condition, SimulationOptions(duration_s=0.01, transient_s=0.0))] * args.batch)
    batch_times, batch_cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_batch(batch_runs)
        batch_times.append((time.perf_counter() - t0) / args.batch)
        batch_cpu.append((time.process_time() - c0) / args.batch)
    single_s, batch_s = min(single_runs), min(batch_times)

    same_records = (args.duration_s, args.transient_s, args.load_nm, args.batch, args.repeats)
    main_kernel = kernel_at(MAIN_COMMIT, *same_records)
    main_single_s, main_batch_s = min(main_kernel["single"]), min(main_kernel["batch_per_record"])
    fixed = fixed_axis_costs(args.duration_s, args.transient_s, args.batch, args.repeats)
    rk4 = kernel_at(RK4_COMMIT, *same_records)
    rk4_single_s, rk4_batch_s = min(rk4["single"]), min(rk4["batch_per_record"])
    before = kernel_at(MULTISTEP_COMMIT, *same_records)
    before_single_s, before_batch_s = min(before["single"]), min(before["batch_per_record"])

    # the kernel of issue 10's "today", same model representation it had, at the RK4 kernel's step
    old = old_solver()
    old_profile, (old_model, old_kin, q0, v0) = profile_old(old, gs, args.load_nm)
    setup = _prepare(gs, condition, options)
    old_runs, old_cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        raw = old.integrate_fixed_step(
            old_model, old_kin, q0, v0, options.fs_hz, setup.n_out, rk4["substeps"]
        )
        old_runs.append(time.perf_counter() - t0)
        old_cpu.append(time.process_time() - c0)
    old_s = min(old_runs)
    new_profile = profile_new(setup)

    # accuracy: the four corner cases against LSODA (compiled RHS, analytic Jacobian, rtol 1e-8)
    floor = step_floor(gs, condition, options)
    # fewer substeps than chosen: down to one below the margin-free stability bound (which diverges)
    floor_substeps = range(floor["stable_without_margin"] - 1, floor["chosen"])
    corners = []
    for crack in (0.0, 0.7):
        for load in (0.0, 1000.0):
            g = paper_gearset(crack)
            c = OperatingCondition(speed_rpm=700.0, load_nm=load)
            f = simulate(g, c, options)
            r = simulate_reference(g, c, options, method="LSODA", rtol=1e-8)
            fewer = {}  # the worst sensor's error with fewer substeps than chosen, same reference
            for sub in floor_substeps:
                try:
                    coarse = simulate(g, c, dataclasses.replace(options, substeps=sub))
                except SimulationDivergedError:
                    fewer[str(sub)] = None
                    continue
                fewer[str(sub)] = max(relative_rms_error(coarse.sensors[s], r.sensors[s]) for s in f.sensors)
            corners.append(
                {
                    "crack_level": crack,
                    "load_nm": load,
                    "errors": {s: relative_rms_error(f.sensors[s], r.sensors[s]) for s in f.sensors},
                    "worst_error_by_substeps": fewer,
                    "reference_wall_s": r.stats["wall_time_s"],
                    "reference_rhs_evaluations": r.stats["rhs_evaluations"],
                }
            )

    baseline = None
    if not args.no_baseline:
        t0, c0 = time.perf_counter(), time.process_time()
        base = simulate_reference(
            gs, condition, options, method="LSODA", rtol=args.baseline_rtol, rhs=python_rhs
        )
        baseline = {
            "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0,
            "rhs_evaluations": base.stats["rhs_evaluations"],
            "jacobian_evaluations": base.stats["jacobian_evaluations"],
            "time_per_rhs_evaluation_s": base.stats["time_per_rhs_evaluation_s"],
            "relative_rms_error_sun2_accel": relative_rms_error(
                fast.sensors["sun2_accel"], base.sensors["sun2_accel"]
            ),
            "what": "scipy solve_ivp LSODA, plain numpy RHS (benchmarks/reference_rhs.py), finite-difference "
            f"Jacobian, rtol={args.baseline_rtol:g}",
        }

    st = fast.stats
    result = {
        "record_s": args.duration_s,
        "simulated_s": simulated_s,
        "steps": st["steps"],
        "dt_s": st["dt_s"],
        "substeps": st["substeps"],
        "rhs_evaluations": st["rhs_evaluations"],
        "stiffness_evaluations": st["stiffness_evaluations"],
        "single_record_s": single_s,
        "single_record_solver_s": st["wall_time_s"],
        "single_time_per_rhs_evaluation_s": st["time_per_rhs_evaluation_s"],
        "batch_size": args.batch,
        "batch_per_record_s": batch_s,
        "main_kernel": {**main_kernel, "commit": MAIN_COMMIT},
        "main_kernel_single_s": main_single_s,
        "main_kernel_batch_per_record_s": main_batch_s,
        "speedup_vs_main_single": main_single_s / single_s,
        "speedup_vs_main_batch": main_batch_s / batch_s,
        "fixed_axis": fixed,
        "rk4_kernel": {**rk4, "commit": RK4_COMMIT},
        "rk4_kernel_single_s": rk4_single_s,
        "rk4_kernel_batch_per_record_s": rk4_batch_s,
        "speedup_vs_rk4_single": rk4_single_s / single_s,
        "speedup_vs_rk4_batch": rk4_batch_s / batch_s,
        "multistep_before": {**before, "commit": MULTISTEP_COMMIT},
        "multistep_before_single_s": before_single_s,
        "multistep_before_batch_per_record_s": before_batch_s,
        "speedup_vs_multistep_before_single": before_single_s / single_s,
        "speedup_vs_multistep_before_batch": before_batch_s / batch_s,
        "previous_kernel_s": old_s,
        "previous_time_per_rhs_evaluation_s": old_s / (4 * raw.stats["steps"]),
        "speedup_vs_previous_single": old_s / single_s,
        "speedup_vs_previous_batch": old_s / batch_s,
        "baseline": baseline,
        "speedup_vs_baseline_single": baseline["wall_s"] / single_s if baseline else None,
        "speedup_vs_baseline_batch": baseline["wall_s"] / batch_s if baseline else None,
        "cpu_s": {
            "single_record": min(single_cpu),
            "batch_per_record": min(batch_cpu),
            "previous_kernel": min(old_cpu),
            "baseline": baseline["cpu_s"] if baseline else None,
        },
        "cpu_speedup_vs_baseline_single": baseline["cpu_s"] / min(single_cpu) if baseline else None,
        "cpu_speedup_vs_baseline_batch": baseline["cpu_s"] / min(batch_cpu) if baseline else None,
        "profile_previous_kernel": old_profile,
        "profile_new_kernel": new_profile,
        "accuracy_corner_cases": corners,
        "step_floor": floor,
        "compile_s": compile_s,
        "runs_s": {"single": single_runs, "batch_per_record": batch_times, "previous": old_runs},
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg()[0],
    }

    print(f"one {args.duration_s:g} s record (+{args.transient_s:g} s transient): {st['steps']} multistep "
          f"steps of {st['dt_s'] * 1e6:.2f} µs, {st['rhs_evaluations']} RHS evaluations (RK4 kernel: "
          f"{rk4['steps']} steps, {rk4['rhs_evaluations']} evaluations)")  # fmt: skip
    print(f"{'':34s}{'s/record':>10s}{'CPU s':>8s}{'ns/RHS eval':>13s}{'vs a4e74bf':>13s}{'vs LSODA':>10s}")
    rk4_evals = rk4["rhs_evaluations"]
    rows = [
        ("a4e74bf RK4 (polynomial k)", old_s, min(old_cpu), result["previous_time_per_rhs_evaluation_s"]),
        (f"{RK4_COMMIT} RK4, one record", rk4_single_s, min(rk4["cpu_single"]), rk4_single_s / rk4_evals),
        (f"{RK4_COMMIT} RK4, batch", rk4_batch_s, min(rk4["cpu_batch_per_record"]), rk4_batch_s / rk4_evals),
        *(
            (f"{label}, {kind}", min(r[key]), min(r[cpu]), min(r[key]) / r["rhs_evaluations"])
            for label, r in (
                (f"{MULTISTEP_COMMIT} multistep", before),
                (f"{MAIN_COMMIT} (before)", main_kernel),
            )
            for kind, key, cpu in (
                ("one record", "single", "cpu_single"),
                ("batch", "batch_per_record", "cpu_batch_per_record"),
            )
        ),  # fmt: skip
        ("gearml, one record", single_s, min(single_cpu), single_s / st["rhs_evaluations"]),
        (f"gearml, batch of {args.batch}", batch_s, min(batch_cpu), batch_s / st["rhs_evaluations"]),
    ]
    for name, secs, cpu, per_eval in rows:
        ratio = f"{baseline['wall_s'] / secs:10.0f}" if baseline else f"{'-':>10s}"
        print(f"{name:34s}{secs:10.3f}{cpu:8.3f}{per_eval * 1e9:13.0f}{old_s / secs:12.1f}x{ratio}")
    if baseline:
        per_eval = baseline["time_per_rhs_evaluation_s"] * 1e9
        name, wall, cpu = "solve_ivp LSODA, python RHS", baseline["wall_s"], baseline["cpu_s"]
        print(f"{name:34s}{wall:10.1f}{cpu:8.1f}{per_eval:13.0f}"
              f"   ({baseline['rhs_evaluations']} RHS calls)")  # fmt: skip
    per_dof = print_per_dof(
        {"steps": st["steps"], "n_dof": gs.n_dof, "single": single_runs, "cpu_single": single_cpu,
         "cpu_batch_per_record": batch_cpu}, fixed,
    )  # fmt: skip
    result["per_dof"] = per_dof
    print(f"vs {MAIN_COMMIT}: {main_single_s / single_s:.2f}x one record, {main_batch_s / batch_s:.2f}x per "
          "record in a batch")  # fmt: skip
    print(f"multistep vs the {RK4_COMMIT} RK4 kernel: {rk4_single_s / single_s:.2f}x one record, "
          f"{rk4_batch_s / batch_s:.2f}x per record in a batch")  # fmt: skip
    print(f"multistep vs the {MULTISTEP_COMMIT} multistep kernel ({before['substeps']} substeps): "
          f"{before_single_s / single_s:.2f}x one record, {before_batch_s / batch_s:.2f}x per record "
          "in a batch")  # fmt: skip
    print("profile, ns per record (CPU):")
    op = old_profile
    print(f"  a4e74bf: RHS {op['rhs_ns']:.0f} = stiffness {op['stiffness_15_meshes_ns']:.0f} "
          f"+ linear {op['linear_part_ns']:.0f} + mesh forces {op['mesh_deflections_and_forces_ns']:.0f}; "
          f"per step {op['per_step_ns']:.0f}")  # fmt: skip
    for key, p in new_profile.items():
        print(f"  multistep {key}: RHS {p['accelerations_ns_per_record']:.0f}, stiffness (15 meshes) "
              f"{p['stiffness_15_meshes_ns_per_record']:.0f}, sensors {p['sensors_ns_per_record']:.0f}; "
              f"per step {p['per_step_ns_per_record']:.0f}")  # fmt: skip
    print("accuracy vs LSODA rtol 1e-8 (relative RMS, %):")
    print_corners(corners, "errors")
    print(f"step bounds (substeps per sample): stability {floor['by_stability']} "
          f"({floor['stable_without_margin']} without the margin), band accuracy "
          f"{floor['by_accuracy']}, mesh cycle {floor['by_mesh_cycle']}; "
          f"chosen {floor['chosen']}")  # fmt: skip
    hm, na = floor["highest_mode_hz"], floor["modes_above_nyquist"]
    print(f"highest mode (Hz; modes above fs/2): support springs only {hm['support_only']:.0f} "
          f"({na['support_only']}), mean mesh stiffness {hm['mean_mesh']:.0f} ({na['mean_mesh']}), "
          f"peak {hm['peak_mesh']:.0f} ({na['peak_mesh']})")  # fmt: skip
    print("worst sensor error (%) by substeps per sample:")
    print_corners(corners, "worst_error_by_substeps")
    print(f"one-off compile {compile_s:.1f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2, default=float))
    print(f"wrote {args.out}")
    return 0


def print_per_dof(paper: dict, fixed: dict) -> dict:
    """The paper set and the fixed-axis train side by side (records of the same length and rate): wall
    and CPU ns per step and per step and DOF, one record and per record in a batch."""
    print(f"{'':24s}{'DOF':>4s}{'steps':>8s}{'s/record':>9s}{'CPU s':>7s}{'CPU ns/step/DOF':>16s}"
          f"{'batch CPU ns/step/DOF':>22s}")  # fmt: skip
    out = {}
    for name, r in (("paper", paper), ("fixed-axis (PHM 2009)", fixed)):
        steps, dof = r["steps"], r["n_dof"]
        cpu, cpu_batch = min(r["cpu_single"]), min(r["cpu_batch_per_record"])
        out[name] = {"cpu_ns_per_step_per_dof": 1e9 * cpu / steps / dof,
                     "batch_cpu_ns_per_step_per_dof": 1e9 * cpu_batch / steps / dof,
                     "wall_ns_per_step_per_dof": 1e9 * min(r["single"]) / steps / dof}  # fmt: skip
        one, many = out[name]["cpu_ns_per_step_per_dof"], out[name]["batch_cpu_ns_per_step_per_dof"]
        print(f"{name:24s}{dof:4d}{steps:8d}{min(r['single']):9.3f}{cpu:7.3f}{one:16.1f}{many:22.1f}")
    return out


def _merged(results: list[dict]) -> dict:
    """One kernel's rounds as one result: the time lists joined, the counters of the first."""
    out = dict(results[0])
    for key in ("single", "batch_per_record", "cpu_single", "cpu_batch_per_record"):
        out[key] = [t for r in results for t in r[key]]
    return out


def quick(args) -> int:
    """This checkout's kernel and ddaa7b5's on the paper preset in alternating rounds (best of all), and
    the fixed-axis train."""
    from gearml.physics.presets import paper_gearset

    same = (args.duration_s, args.transient_s, args.load_nm, args.batch, args.repeats)
    runs = {None: [], MAIN_COMMIT: []}
    for r in range(args.rounds):  # alternating, the order swapped every round: both see the same load
        for commit in (None, MAIN_COMMIT) if r % 2 == 0 else (MAIN_COMMIT, None):
            runs[commit].append(kernel_at(commit, *same))
    here, before = (_merged(runs[c]) for c in (None, MAIN_COMMIT))
    fixed = fixed_axis_costs(args.duration_s, args.transient_s, args.batch, args.repeats)
    print(f"{'':30s}{'one record s':>14s}{'CPU s':>8s}{'batch s/record':>16s}{'CPU s':>8s}")
    for name, r in ((f"{MAIN_COMMIT} (before)", before), ("gearml (this checkout)", here)):
        print(f"{name:30s}{min(r['single']):14.3f}{min(r['cpu_single']):8.3f}"
              f"{min(r['batch_per_record']):16.3f}{min(r['cpu_batch_per_record']):8.3f}")  # fmt: skip
    per_dof = print_per_dof({**here, "n_dof": paper_gearset(0.0).n_dof}, fixed)
    result = {"quick": True, "here": here, "main_kernel": {**before, "commit": MAIN_COMMIT},
              "fixed_axis": fixed, "per_dof": per_dof, "load_average": os.getloadavg()[0]}  # fmt: skip
    if args.out != RESULTS:  # a check: written only where asked (the results file is the full run's)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2, default=float))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
