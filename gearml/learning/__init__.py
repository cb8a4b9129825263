"""learning stage of the gearml pipeline: feature ranking, kernel Fisher discriminant, torch MLP, the model
registry, evaluation on raw records, the experiment schema and runner, and the assessment model that
predicts from new recordings.

Names are imported lazily, so importing :mod:`gearml.learning` (or the experiment schema) does not load
torch; :class:`TorchMLPClassifier` loads it on first use.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "MODEL_NAMES": "gearml.learning.models",
    "TUNING_GRIDS": "gearml.learning.models",
    "GroupedGridSearch": "gearml.learning.models",
    "describe_models": "gearml.learning.models",
    "make_model": "gearml.learning.models",
    "make_tuned_model": "gearml.learning.models",
    "KernelFisherDiscriminant": "gearml.learning.kfda",
    "TorchMLPClassifier": "gearml.learning.mlp",
    "FeatureRanking": "gearml.learning.ranking",
    "RankingSelector": "gearml.learning.ranking",
    "change_percentage_score": "gearml.learning.ranking",
    "fisher_score": "gearml.learning.ranking",
    "kendall_w": "gearml.learning.ranking",
    "mean_pairwise_spearman": "gearml.learning.ranking",
    "rank_features": "gearml.learning.ranking",
    "ExperimentConfig": "gearml.learning.schema",
    "load_experiment": "gearml.learning.schema",
    "ExperimentResult": "gearml.learning.experiment",
    "run_experiment": "gearml.learning.experiment",
    "AssessmentModel": "gearml.learning.assessment",
    "assess_recordings": "gearml.learning.apply",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gearml.learning' has no attribute {name!r}")
