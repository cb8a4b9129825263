"""Labelled datasets: simulated sweeps and real recordings cut into records, stored as HDF5 + Parquet.

``load(name_or_path) -> Dataset`` reads one back (see :mod:`gearml.datasets.store` for the format);
``import_recordings`` / ``import_spectraquest`` bring recordings in; ``generate`` runs a simulated sweep
(:mod:`gearml.datasets.generation`). Every name is imported on first use (the simulator, h5py and
the importers only when needed).
"""

from __future__ import annotations

import importlib

# eager: what reading a recording needs; and ``segment`` is also the name of its module, which would
# shadow the function once the module is imported
from .readers import Recording, read_recording
from .segment import record_length, segment, segment_channels, segment_starts

#: Where each other name lives; imported on first use (reading a recording needs neither the generation
#: config nor the store).
_HOMES = {
    "GenerationConfig": "config",
    "config_from_dict": "config",
    "load_config": "config",
    "SPECTRAQUEST_ASSUMED_FS_HZ": "importing",
    "import_recordings": "importing",
    "import_spectraquest": "importing",
    "labels_from_manifest": "importing",
    "labels_from_pattern": "importing",
    "Dataset": "store",
    "datasets_root": "store",
    "load": "store",
    "write_dataset": "store",
    "generate": "generation",
    "ensure": "generation",
    "run_generation": "generation",
    "GenerationReport": "generation",
}

__all__ = [
    "Dataset",
    "GenerationConfig",
    "GenerationReport",
    "Recording",
    "SPECTRAQUEST_ASSUMED_FS_HZ",
    "datasets_root",
    "ensure",
    "generate",
    "config_from_dict",
    "import_recordings",
    "import_spectraquest",
    "labels_from_manifest",
    "labels_from_pattern",
    "load",
    "load_config",
    "read_recording",
    "record_length",
    "run_generation",
    "segment",
    "segment_channels",
    "segment_starts",
    "write_dataset",
]


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'gearml.datasets' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_HOMES))
