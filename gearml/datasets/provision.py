"""An experiment's dataset: what it will hold, known before any work, and providing it.

A training experiment names its dataset in ``[dataset]`` (:class:`DatasetSpec`): made by ``generate``
(a dataset config), imported by ``[dataset.import]`` (importer keywords) or already under
``datasets/``. :func:`dataset_facts` says, in milliseconds and without generating or importing anything,
what that dataset will hold (rate, channels, tachometer, record length: :class:`DatasetFacts`) from
the dataset config, the import table or the existing dataset, so a config is checked against its data
before the work starts. :func:`provide_dataset` then generates it (cached by its config), imports it on
first use, or loads it. Both read datasets only through :func:`gearml.datasets.load` and
:func:`gearml.datasets.load_config`.
"""

from __future__ import annotations

import inspect
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gearml.errors import InputError, StoreError

from .config import tachometer_channel

__all__ = ["DatasetFacts", "DatasetSpec", "IMPORT_KINDS", "dataset_facts", "provide_dataset"]

#: ``[dataset.import] kind`` -> the importer of :mod:`gearml.datasets` it calls.
IMPORT_KINDS = {"recordings": "import_recordings", "spectraquest": "import_spectraquest"}


@dataclass(frozen=True)
class DatasetSpec:
    """The experiment's dataset: ``name`` under ``datasets/``, made by ``generate`` (a dataset config
    path) or ``import_`` (importer keywords, TOML table ``[dataset.import]``), or already present;
    ``channels``: the channels to read (default all; the tachometer is read whenever the dataset has
    one); ``replace_stale``: regenerate a generated dataset whose config changed."""

    name: str
    generate: str | None = None
    import_: dict | None = None
    channels: tuple[str, ...] | None = None
    replace_stale: bool = True

    def __post_init__(self) -> None:
        from gearml.paths import check_name

        check_name(self.name, "name")  # read_table names the [dataset] table
        if self.generate is not None and self.import_ is not None:
            raise ValueError("give at most one of 'generate' and 'import'")


@dataclass(frozen=True)
class DatasetFacts:
    """What an experiment's dataset holds or will hold: the sampling rate (Hz), its channels (the
    tachometer's among them), the tachometer channel, samples per record and, for a dataset already made,
    its metadata columns; ``None`` where that is only known once the recordings are read. ``source`` says
    where the facts come from (a dataset config, ``[dataset.import]``, an existing dataset)."""

    name: str
    source: str
    fs_hz: float | None = None
    channels: tuple[str, ...] | None = None
    tachometer_channel: str | None = None
    record_samples: int | None = None
    metadata_columns: tuple[str, ...] | None = None


def _resolve(base_dir: Path, path: str | os.PathLike) -> Path:
    p = Path(os.path.expanduser(str(path)))
    return p if p.is_absolute() else base_dir / p


def _existing(name: str, datasets_dir):
    """The dataset ``name`` under the datasets folder, None when there is none."""
    from gearml import datasets
    from gearml.datasets.store import dataset_dir

    folder = dataset_dir(name, datasets_dir)
    try:
        return datasets.load(folder)
    except FileNotFoundError:
        return None


def _facts_of(dataset, source: str) -> DatasetFacts:
    return DatasetFacts(
        name=dataset.name,
        source=source,
        fs_hz=float(dataset.fs_hz),
        channels=tuple(dataset.channels),
        tachometer_channel=dataset.tachometer_channel,
        record_samples=int(dataset.n_samples),
        metadata_columns=tuple(dataset.metadata.columns),
    )


def _import_options(spec: DatasetSpec, source: str) -> tuple[str, dict[str, Any]]:
    """``[dataset.import]``'s importer kind and its keywords, every key checked (``InputError`` naming it)."""
    from gearml import datasets

    options = dict(spec.import_ or {})
    kind = options.pop("kind", "recordings")
    if kind not in IMPORT_KINDS:
        raise InputError(
            f"{source}: [dataset.import] kind must be one of {sorted(IMPORT_KINDS)}, got {kind!r}"
        )
    importer = getattr(datasets, IMPORT_KINDS[kind])
    allowed = set(inspect.signature(importer).parameters) - {"source", "source_dir", "name", "datasets_dir"}
    allowed |= {"path", "exclude"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise InputError(f"{source}: unknown [dataset.import] key(s) {unknown}; allowed: {sorted(allowed)}")
    return kind, options


def dataset_facts(
    spec: DatasetSpec,
    *,
    base_dir: Path,
    source: str,
    datasets_dir: str | os.PathLike | None = None,
    data_dir: str | os.PathLike | None = None,
) -> DatasetFacts:
    """What the dataset of ``spec`` holds or will hold (see the module docstring), without making it:
    from its dataset config (``generate``), from the existing dataset (an import already made, unless
    ``data_dir`` replaces it, or a dataset named alone), else from ``[dataset.import]``. ``InputError``
    naming ``source`` and the key for a request that cannot be met (another dataset config's name, a
    missing dataset, an unknown import key, ``--data`` for a dataset that is not imported)."""
    from gearml import datasets

    if spec.generate is not None:
        if data_dir is not None:
            raise InputError(f"--data: the dataset {spec.name!r} is generated, not imported")
        path = _resolve(base_dir, spec.generate)
        config = datasets.load_config(path)
        if config.name != spec.name:
            raise InputError(
                f"{source}: [dataset] name {spec.name!r} differs from {config.name!r} in {spec.generate}"
            )
        return DatasetFacts(
            name=spec.name,
            source=str(spec.generate),
            fs_hz=float(config.recording.fs_hz),
            channels=tuple(config.recording.channels),
            tachometer_channel=tachometer_channel(config),
            record_samples=int(config.record_samples),
        )
    if spec.import_ is None:
        if data_dir is not None:
            raise InputError(f"--data: the experiment's dataset {spec.name!r} has no [dataset.import]")
        dataset = _existing(spec.name, datasets_dir)
        if dataset is None:
            datasets.load(spec.name, datasets_dir=datasets_dir)  # raises FileNotFoundError naming the folder
        return _facts_of(dataset, f"dataset {dataset.path}")
    kind, options = _import_options(spec, source)
    dataset = _existing(spec.name, datasets_dir) if data_dir is None else None
    if dataset is not None:
        return _facts_of(dataset, f"dataset {dataset.path}")
    names = options.get("channel_names")
    if names is None and options.get("channels") and all(isinstance(c, str) for c in options["channels"]):
        names = options["channels"]
    fs_hz = options.get("fs_hz")
    if kind == "spectraquest" and fs_hz is None:
        fs_hz = datasets.SPECTRAQUEST_ASSUMED_FS_HZ
    record_samples = options.get("record_samples")
    if record_samples is None and fs_hz is not None and options.get("record_duration_s", 2.0) is not None:
        record_samples = int(round(float(options.get("record_duration_s", 2.0)) * float(fs_hz)))
    return DatasetFacts(
        name=spec.name,
        source=f"{source}: [dataset.import]",
        fs_hz=None if fs_hz is None else float(fs_hz),
        channels=None if names is None else tuple(str(c) for c in names),
        tachometer_channel=options.get("tachometer_channel"),
        record_samples=None if record_samples is None else int(record_samples),
    )


def provide_dataset(
    spec: DatasetSpec,
    *,
    base_dir: Path,
    source: str,
    datasets_dir: str | os.PathLike | None = None,
    data_dir: str | os.PathLike | None = None,
    workers: int | None = None,
    progress: bool = True,
):
    """The dataset of ``spec``: generated (cached by its config), imported on first use, or loaded.

    ``base_dir`` resolves the config's relative paths, ``source`` (the config file) names them in errors.
    ``data_dir`` replaces ``[dataset.import] path`` (another folder of recordings in the same layout);
    an existing imported dataset must match the config's rate and record length (else ``InputError``).
    """
    from gearml import datasets

    if spec.generate is not None:
        dataset_facts(spec, base_dir=base_dir, source=source, data_dir=data_dir)  # the request checked
        dataset_config = datasets.load_config(_resolve(base_dir, spec.generate))
        _refuse_replacing(spec.name, datasets_dir, "simulation", "generate")
        return datasets.generate(
            dataset_config,
            datasets_dir=datasets_dir,
            workers=workers,
            overwrite=spec.replace_stale,
            progress=progress,
        )
    if spec.import_ is None:
        if data_dir is not None:
            raise InputError(f"--data: the experiment's dataset {spec.name!r} has no [dataset.import]")
        return datasets.load(spec.name, datasets_dir=datasets_dir)
    kind, options = _import_options(spec, source)
    importer = getattr(datasets, IMPORT_KINDS[kind])
    source_path = options.pop("path", None)
    exclude = list(options.pop("exclude", []))
    if data_dir is not None:
        recordings = Path(data_dir)
    elif source_path is not None:
        recordings = _resolve(base_dir, source_path)
    else:
        raise InputError(f"{source}: [dataset.import] path is required (or --data DIR)")
    if options.get("manifest_csv") is not None and not Path(options["manifest_csv"]).is_absolute():
        options["manifest_csv"] = str(recordings / options["manifest_csv"])
    name = spec.name
    dataset = _existing(name, datasets_dir)
    if dataset is not None:  # an import reuses or replaces only an import, never another kind
        _refuse_replacing(name, datasets_dir, "import", "import --data into" if data_dir else "read")
    if dataset is not None and data_dir is None and not recordings.exists():
        print(
            f"dataset {name!r}: its source {recordings} is not here; using it as imported, unchecked",
            file=sys.stderr,
        )
        return dataset
    if not recordings.exists():
        raise FileNotFoundError(f"[dataset.import] path {recordings} does not exist (give --data DIR)")
    files: Any = recordings
    if exclude:  # e.g. hold recordings out for gearml.predict
        from fnmatch import fnmatch

        from gearml.datasets.importing import find_recordings

        found = find_recordings(recordings)
        files = [p for p in found if not any(fnmatch(p.name, pattern) for pattern in exclude)]
        if len(files) == len(found):
            raise InputError(f"[dataset.import] exclude {exclude} matches no file in {recordings}")
    replace = dataset is not None and data_dir is not None
    reuse = dataset is not None and data_dir is None  # the same request gives the dataset back, else refused
    if not reuse:
        print(f"dataset {name!r}: importing {recordings}", file=sys.stderr)
    return importer(files, name, datasets_dir=datasets_dir, overwrite=replace, reuse=reuse, **options)


def _refuse_replacing(name: str, datasets_dir, kind: str, action: str) -> None:
    """``InputError`` when dataset ``name`` exists and is not of ``kind`` (``simulation`` / ``import``): a
    training run replaces only what it made the same way (never imported recordings by a simulation)."""
    from gearml.datasets.store import MANIFEST_FILE, dataset_dir

    folder = dataset_dir(name, datasets_dir)
    if not (folder / MANIFEST_FILE).is_file():
        return
    try:
        existing = _existing(name, datasets_dir)
    except (OSError, ValueError, StoreError) as exc:  # a damaged dataset: never replaced unasked
        raise InputError(
            f"dataset {name!r} at {folder} cannot be read ({exc}), and this experiment would {action} it; "
            "rename [dataset] name, or delete the folder yourself if it may go"
        ) from exc
    found = None if existing is None else existing.manifest.get("kind")
    if found != kind:
        raise InputError(
            f"dataset {name!r} at {folder} is of kind {found!r}, and this experiment would {action} "
            f"it as kind {kind!r}; rename [dataset] name, or delete the folder yourself if it may go"
        )
