"""Feature bank: the feature families (:mod:`gearml.features.families`), their union ``FeatureExtractor``,
``feature_frame(dataset)``, the paper's 11 indicators, classical gear indicators on the TSA and the
change-percentage sensitivity analysis (``gearml.features.sensitivity``). Details and conventions:
``docs/features.md``.

Names are imported lazily, so importing one module of the package (the family registry, say) does not
import the rest.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "CLASSICAL_FEATURES": "gearml.features.classical",
    "STATELESS_CLASSICAL_FEATURES": "gearml.features.classical",
    "GearSpec": "gearml.features.classical",
    "RunHistory": "gearml.features.classical",
    "classical_indicators": "gearml.features.classical",
    "time_synchronous_average": "gearml.features.classical",
    "tsa_components": "gearml.features.classical",
    "FREQUENCY_FEATURES": "gearml.features.indicators",
    "PAPER_FEATURES": "gearml.features.indicators",
    "TIME_FEATURES": "gearml.features.indicators",
    "FeatureWarning": "gearml.features.indicators",
    "IndicatorConventions": "gearml.features.indicators",
    "paper_indicators": "gearml.features.indicators",
    "FeatureExtractor": "gearml.features.transformer",
    "feature_frame": "gearml.features.transformer",
    "FAMILIES": "gearml.features.families",
    "feature_sets": "gearml.features.families",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gearml.features' has no attribute {name!r}")
