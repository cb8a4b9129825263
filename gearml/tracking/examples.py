"""A training config for the synthetic example dataset (:func:`gearml.datasets.examples.example_dataset`)."""

from __future__ import annotations

from typing import Any


def example_config(
    dataset: str = "example", models=("lda", "kfda"), name: str = "gearml-example", **sections: Any
) -> dict[str, Any]:
    """A training config (the dict form of an experiment TOML) for :func:`example_dataset`."""
    raw: dict[str, Any] = {
        "experiment": {"name": name, "registered_model": name, "seed": 0},
        "dataset": {"name": dataset},
        "features": {"set": "paper"},
        "ranking": {"method": "fisher", "k": "all"},
        "evaluation": {
            "schemes": ["grouped_cv", "leave_one_load_out"],
            "cv_folds": 3,
            "noise_snr_db": [10.0],
        },
        "models": [{"name": m} for m in models],
    }
    raw.update(sections)
    return raw
