"""Simulated datasets: a sweep of the simulator over crack level, load, speed and noise, cut into records.

Every grid point × repeat is one *work unit* = one simulated recording, cut into equal records that keep
the unit's ``recording_id``. Units are seeded from ``numpy.random.SeedSequence(seed, spawn_key=(index,))``
so the result does not depend on the order or place they run (local process pool or a Dask cluster).
Finished units are stored as they complete in ``datasets/.<name>.partial-<hash>/units/`` (each written
under a temporary name and renamed), so an interrupted run resumes where it stopped; the dataset is then
assembled and renamed into ``datasets/<name>/`` in one step. A dataset whose manifest carries the same
config hash is a cache hit.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
import uuid
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from gearml.signals.noise import add_noise

from .config import GenerationConfig, load_config
from .metadata import RecordingInfo, metadata_table, record_metadata
from .segment import segment_channels
from .store import MANIFEST_FILE, Dataset, dataset_dir, datasets_root, load, write_dataset

UNIT_SUFFIX = ".npz"
SIGNAL_UNIT = "m/s^2"


@dataclass(frozen=True)
class WorkUnit:
    """One simulated recording of the sweep (nominal values; scatter is drawn from the unit's seed)."""

    index: int
    crack_level: float
    load_nm: float
    speed_rpm: float
    snr_db: float
    noise_color: str
    run: int
    damage_level: int

    @property
    def label(self) -> str:
        return crack_label(self.crack_level)

    @property
    def recording_id(self) -> str:
        return (
            f"sim{self.index:05d}_c{round(100 * self.crack_level):02d}_l{self.load_nm:g}"
            f"_s{self.speed_rpm:g}_r{self.run}"
        )

    @property
    def file_name(self) -> str:
        return f"{self.index:06d}{UNIT_SUFFIX}"


def crack_label(crack_level: float) -> str:
    """Class label of a crack level (fraction): 0.3 -> ``"crack_30"``."""
    return f"crack_{round(100 * crack_level):02d}"


def work_units(config: GenerationConfig) -> list[WorkUnit]:
    """The sweep's units in a fixed order (index = position), full grid or seeded random design."""
    g = config.grid
    levels = {c: i for i, c in enumerate(sorted(g.crack_levels))}
    points: list[tuple[float, float, float, float, str]] = []
    if config.design == "grid":
        for crack in sorted(g.crack_levels):
            for load_nm in g.loads_nm:
                for speed in g.speeds_rpm:
                    for snr in g.snr_db:
                        for color in g.noise_colors:
                            points.append((crack, load_nm, speed, snr, color))
    else:  # random: cracks, loads, colours drawn from the lists, speed and SNR uniform over their ranges
        rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(2**32 - 1,)))
        for _ in range(config.n_points):
            crack = float(rng.choice(sorted(g.crack_levels)))
            load_nm = float(rng.choice(g.loads_nm))
            speed = float(rng.uniform(min(g.speeds_rpm), max(g.speeds_rpm)))
            finite = [s for s in g.snr_db if math.isfinite(s)]
            snr = float(rng.uniform(min(finite), max(finite))) if finite else math.inf
            color = str(rng.choice(g.noise_colors))
            points.append((crack, load_nm, speed, snr, color))
    units = []
    for crack, load_nm, speed, snr, color in points:
        for run in range(g.repeats):
            units.append(WorkUnit(len(units), crack, load_nm, speed, snr, color, run, levels[crack]))
    return units


def _perturb_gearset(gearset, rng: np.random.Generator, tolerance: float):
    """Small multiplicative tolerances (std ``tolerance``, clipped at ±3σ) on masses, inertias, supports,
    mesh damping: the scatter between nominally identical builds."""
    if tolerance == 0:
        return gearset

    def factor() -> float:
        return float(1.0 + tolerance * np.clip(rng.standard_normal(), -3, 3))

    def scaled(obj, names):
        changes = {n: getattr(obj, n) * factor() for n in names if isinstance(getattr(obj, n, None), float)}
        return dataclasses.replace(obj, **changes) if changes else obj

    bodies = tuple(
        scaled(b, [f.name for f in dataclasses.fields(b) if f.name.startswith(("mass", "inertia"))])
        for b in gearset.bodies
    )
    supports = tuple(scaled(s, ("stiffness_n_per_m", "damping_ns_per_m")) for s in gearset.supports)
    meshes = tuple(scaled(m, ("damping_coefficient_s",)) for m in gearset.meshes)
    return dataclasses.replace(gearset, bodies=bodies, supports=supports, meshes=meshes)


def simulate_unit(config: GenerationConfig, unit: WorkUnit) -> dict[str, Any]:
    """Simulate one recording, cut it into records, add noise per record and channel at the unit's SNR
    (:func:`add_noise`: ``SNR_dB = 10·log10(mean(x²) of the record / noise variance)``, so every record
    carries its labelled ``snr_db``; with ``overlap`` > 0 overlapping records get independent noise
    draws). Runs in a worker process."""
    from gearml.physics.presets import paper_gearset
    from gearml.physics.simulate import OperatingCondition, SimulationOptions, simulate

    rec, sc = config.recording, config.scatter
    rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(unit.index,)))
    speed = unit.speed_rpm * (1.0 + sc.speed_std_fraction * float(np.clip(rng.standard_normal(), -3, 3)))
    # random phase: the simulator shifts each stage's mesh phases (where the cracked tooth starts)
    phase_seed = int(rng.integers(2**63)) if sc.random_phase else None
    fluctuation_phase = float(rng.uniform(0.0, 2 * math.pi))
    gearset = _perturb_gearset(
        paper_gearset(crack_level=unit.crack_level, **config.gearset), rng, sc.tolerance_fraction
    )
    condition = OperatingCondition(
        speed_rpm=speed,
        load_nm=unit.load_nm,
        speed_fluctuation=sc.speed_fluctuation_fraction,
        speed_fluctuation_hz=sc.speed_fluctuation_hz if sc.speed_fluctuation_fraction > 0 else 0.0,
        speed_fluctuation_phase_rad=fluctuation_phase if sc.speed_fluctuation_fraction > 0 else 0.0,
    )
    n_total = int(round(rec.duration_s * rec.fs_hz))
    options_kwargs: dict[str, Any] = {
        "fs_hz": rec.fs_hz,
        "duration_s": rec.duration_s,
        "seed": phase_seed,
        "random_mesh_phase": sc.random_phase,
        "warn_contact_loss": False,
        **config.simulation,
    }
    if rec.transient_s is not None:
        options_kwargs["transient_s"] = rec.transient_s
    t0, cpu0 = time.perf_counter(), time.process_time()
    with threadpool_limits(1):  # one BLAS thread everywhere: the same rounding in-process, in pools, on Dask
        result = simulate(gearset, condition, SimulationOptions(**options_kwargs))
    wall_s, cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
    signals = {}
    for channel in rec.channels:
        if channel not in result.sensors:
            raise ValueError(
                f"recording.channels: {channel!r} is not a sensor of the simulation; "
                f"sensors: {sorted(result.sensors)}"
            )
        raw = np.asarray(result.sensors[channel], dtype=np.float64)[:n_total]
        if raw.size < n_total or not np.all(np.isfinite(raw)):
            problem = "non-finite samples" if raw.size == n_total else f"{raw.size} < {n_total} samples"
            raise ValueError(
                f"simulation of unit {unit.index} ({unit.recording_id}) gave {problem} on {channel!r}"
            )
        signals[channel] = raw
    records, starts = segment_channels(signals, config.record_samples, rec.overlap, name=unit.recording_id)
    for channel in rec.channels:  # noise per record and channel at the record's own power (add_noise)
        records[channel] = add_noise(records[channel], unit.snr_db, unit.noise_color, rng)
    stats = getattr(result, "stats", {}) or {}
    return {
        "index": unit.index,
        "records": records,
        "start_s": starts / rec.fs_hz,
        "speed_actual_rpm": speed,
        "contact_loss_fraction": max(dict(getattr(result, "contact_loss_fraction", {}) or {0: 0.0}).values()),
        "sim_wall_s": wall_s,
        "sim_cpu_s": cpu_s,
        "stats": {k: float(v) for k, v in dict(stats).items() if isinstance(v, (int, float, np.number))},
    }


# --- persistence of finished units ---------------------------------------------------------------------


def _save_unit(folder: Path, unit: WorkUnit, result: dict[str, Any]) -> None:
    payload = {f"records__{c}": v for c, v in result["records"].items()}
    payload["start_s"] = result["start_s"]
    payload["info"] = np.array(
        json.dumps(
            {
                k: result[k]
                for k in (
                    "index",
                    "speed_actual_rpm",
                    "contact_loss_fraction",
                    "sim_wall_s",
                    "sim_cpu_s",
                    "stats",
                )
            }
        )
    )
    tmp = folder / f".{unit.file_name}.{uuid.uuid4().hex[:8]}.tmp.npz"
    np.savez(tmp, **payload)
    os.replace(tmp, folder / unit.file_name)


def _load_unit(path: Path) -> dict[str, Any] | None:
    """A finished unit, or None when the file is unreadable (then it is recomputed)."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            records = {k.split("__", 1)[1]: npz[k] for k in npz.files if k.startswith("records__")}
            info = json.loads(str(npz["info"]))
            start_s = npz["start_s"]
    except Exception:  # a damaged unit file: recompute it
        return None
    return {"records": records, "start_s": start_s, **info}


# --- executors -------------------------------------------------------------------------------------------


class WorkUnitError(RuntimeError):
    """A work unit failed; the units finished before it stay stored and a rerun resumes after them."""


def _outcome(unit: WorkUnit, compute: Callable[[], dict]) -> dict:
    try:
        return compute()
    except Exception as exc:
        raise WorkUnitError(
            f"work unit {unit.index} ({unit.recording_id}) failed: {type(exc).__name__}: {exc}; "
            "finished units are kept, a rerun resumes"
        ) from exc


def _run_local(config, units, workers: int) -> Iterable[tuple[WorkUnit, dict]]:
    if workers == 1 or len(units) <= 1:
        for unit in units:
            yield unit, _outcome(unit, lambda u=unit: simulate_unit(config, u))
        return
    import multiprocessing

    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["gearml.physics.simulate", "gearml.datasets.generation"])  # import once
    with ProcessPoolExecutor(max_workers=min(workers, len(units)), mp_context=context) as pool:
        pending = {pool.submit(simulate_unit, config, u): u for u in units}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    unit = pending.pop(future)
                    yield unit, _outcome(unit, future.result)
        finally:
            for future in pending:
                future.cancel()


def _run_dask(config, units, scheduler) -> Iterable[tuple[WorkUnit, dict]]:
    from distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = {client.submit(simulate_unit, config, u, pure=False): u for u in units}
        for future in as_completed(futures):
            unit = futures[future]
            yield unit, _outcome(unit, future.result)
    finally:
        if client is not scheduler:
            client.close()


# --- the generation ------------------------------------------------------------------------------------


def check_overrides(config: GenerationConfig) -> None:
    """Build the gear set and the solver options once, so bad ``[gearset]``/``[simulation]`` keys fail
    before any work starts (``ValueError`` naming the section and key)."""
    from gearml.physics.presets import paper_gearset
    from gearml.physics.simulate import SimulationOptions

    for section, build in (
        ("gearset", lambda kw: paper_gearset(crack_level=0.0, **kw)),
        ("simulation", lambda kw: SimulationOptions(**kw)),
    ):
        overrides = getattr(config, section)
        try:
            build(overrides)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"config [{section}] {sorted(overrides)}: {exc}") from exc


@dataclass
class GenerationReport:
    """Outcome of :func:`run_generation`: the dataset and the work counters."""

    dataset: Dataset
    cache_hit: bool
    n_units: int
    n_computed: int
    n_resumed: int
    n_records: int
    wall_time_s: float
    workers: int | str

    @property
    def records_per_minute(self) -> float:
        """Records computed per minute of wall time (resumed units excluded)."""
        computed = self.n_records * self.n_computed / max(self.n_units, 1)
        return 60.0 * computed / self.wall_time_s if self.wall_time_s > 0 else math.nan

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self).items() if k != "dataset"} | {
            "name": self.dataset.name,
            "records_per_minute": self.records_per_minute,
        }


def _metadata(units: list[WorkUnit], results: dict[int, dict]) -> pd.DataFrame:
    frames = []
    for unit in units:
        res = results[unit.index]
        info = RecordingInfo(
            recording_id=unit.recording_id,
            label=unit.label,
            damage_level=unit.damage_level,
            source="simulation",
            crack_level=unit.crack_level,
            speed_rpm=unit.speed_rpm,
            load_nm=unit.load_nm,
            snr_db=unit.snr_db,
            run=unit.run,
            extra={
                "noise_color": unit.noise_color,
                "speed_actual_rpm": res["speed_actual_rpm"],
                "unit_index": unit.index,
                "contact_loss_fraction": res["contact_loss_fraction"],
            },
        )
        frames.append(record_metadata(info, res["start_s"]))
    return metadata_table(frames)


def run_generation(
    config: GenerationConfig | str | os.PathLike,
    *,
    datasets_dir: str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: Any = None,
    overwrite: bool = False,
    progress: bool = True,
    on_unit_done: Callable[[WorkUnit], None] | None = None,
) -> GenerationReport:
    """Generate (or find cached) the dataset of ``config``; see the module docstring.

    ``workers``: local processes (default all cores; 1 runs in this process); ``scheduler``: a Dask
    scheduler address (or ``distributed.Client``) to run the units there instead. An existing dataset of
    the same name but another config raises ``FileExistsError`` unless ``overwrite``.
    """
    from tqdm.auto import tqdm

    if not isinstance(config, GenerationConfig):
        config = load_config(config)
    t0 = time.perf_counter()
    root = datasets_root(datasets_dir)
    target = dataset_dir(config.name, datasets_dir)
    config_hash = config.config_hash()
    units = work_units(config)
    n_workers: int | str = (
        scheduler
        if isinstance(scheduler, str)
        else ("dask" if scheduler else int(workers or os.cpu_count() or 1))
    )
    if isinstance(n_workers, int) and n_workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if (target / MANIFEST_FILE).is_file():
        existing = json.loads((target / MANIFEST_FILE).read_text())
        if existing.get("config_hash") == config_hash:
            dataset = load(target)
            return GenerationReport(
                dataset, True, len(units), 0, 0, dataset.n_records, time.perf_counter() - t0, n_workers
            )
        if not overwrite:
            raise FileExistsError(
                f"{target} holds a dataset of another config (hash "
                f"{str(existing.get('config_hash'))[:12]} != {config_hash[:12]}); "
                "pass overwrite=True (--overwrite) to replace it"
            )
    check_overrides(config)
    work = root / f".{config.name}.partial-{config_hash[:16]}"
    unit_dir = work / "units"
    unit_dir.mkdir(parents=True, exist_ok=True)
    (work / "config.json").write_text(json.dumps(config.to_dict(), indent=2))

    results: dict[int, dict] = {}
    for unit in units:
        path = unit_dir / unit.file_name
        if path.is_file():
            loaded = _load_unit(path)
            if loaded is not None and set(loaded["records"]) == set(config.recording.channels):
                results[unit.index] = loaded
            else:
                path.unlink()
    n_resumed = len(results)
    todo = [u for u in units if u.index not in results]
    runner = (
        _run_dask(config, todo, scheduler) if scheduler is not None else _run_local(config, todo, n_workers)
    )
    with tqdm(
        total=len(units),
        initial=n_resumed,
        desc=f"dataset {config.name}",
        unit="recording",
        disable=not progress,
    ) as bar:
        for unit, result in runner:
            _save_unit(unit_dir, unit, result)
            results[unit.index] = result
            bar.update(1)
            if on_unit_done is not None:
                on_unit_done(unit)

    channels = config.recording.channels
    signals = {c: np.concatenate([results[u.index]["records"][c] for u in units], axis=0) for c in channels}
    sim_wall = sum(results[u.index]["sim_wall_s"] for u in units)
    sim_cpu = sum(results[u.index].get("sim_cpu_s", math.nan) for u in units)
    dataset = write_dataset(
        target,
        signals,
        _metadata(units, results),
        config.recording.fs_hz,
        units={c: SIGNAL_UNIT for c in channels},
        config=config.to_dict(),
        seed=config.seed,
        extra={
            "kind": "simulation",
            "config_hash": config_hash,
            "n_recordings": len(units),
            "simulation_wall_time_s_total": sim_wall,
            "simulation_cpu_time_s_total": sim_cpu,
        },
        overwrite=True,
    )
    shutil.rmtree(work, ignore_errors=True)
    return GenerationReport(
        dataset,
        False,
        len(units),
        len(todo),
        n_resumed,
        dataset.n_records,
        time.perf_counter() - t0,
        n_workers,
    )


def generate(config: GenerationConfig | str | os.PathLike, **kwargs: Any) -> Dataset:
    """Generate the dataset of a config (object or TOML/YAML path) and return it (:func:`run_generation`)."""
    return run_generation(config, **kwargs).dataset


def default_config_path(name: str = "default") -> Path:
    """``experiments/datasets/<name>.toml`` in the working directory, else in the gearml checkout."""
    for base in (Path.cwd(), Path(__file__).resolve().parents[2]):
        path = base / "experiments" / "datasets" / f"{name}.toml"
        if path.is_file():
            return path
    raise FileNotFoundError(
        f"no config experiments/datasets/{name}.toml in {Path.cwd()} or the gearml checkout"
    )


def ensure(name: str = "default", *, datasets_dir: str | os.PathLike | None = None, **kwargs: Any) -> Dataset:
    """The dataset ``name``: loaded when it is up to date with ``experiments/datasets/<name>.toml``,
    (re)generated from that config otherwise (what ``python -m gearml.train`` calls)."""
    try:
        path = default_config_path(name)
    except FileNotFoundError:
        return load(name, datasets_dir=datasets_dir)  # an imported dataset has no generation config
    kwargs.setdefault("overwrite", True)
    return generate(path, datasets_dir=datasets_dir, **kwargs)
