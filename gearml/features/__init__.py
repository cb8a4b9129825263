"""Feature bank: the paper's 11 indicators, classical gear indicators on the TSA, the scikit-learn
``FeatureExtractor``, ``feature_frame(dataset)`` and the change-percentage sensitivity analysis
(``gearml.features.sensitivity``). Details and conventions: ``docs/features.md``.
"""

from .classical import (
    CLASSICAL_FEATURES,
    STATELESS_CLASSICAL_FEATURES,
    GearSpec,
    RunHistory,
    classical_indicators,
    time_synchronous_average,
    tsa_components,
)
from .indicators import (
    FREQUENCY_FEATURES,
    PAPER_FEATURES,
    TIME_FEATURES,
    FeatureWarning,
    IndicatorConventions,
    paper_indicators,
)
from .transformer import FeatureExtractor, feature_frame

__all__ = [
    "CLASSICAL_FEATURES",
    "FREQUENCY_FEATURES",
    "PAPER_FEATURES",
    "STATELESS_CLASSICAL_FEATURES",
    "TIME_FEATURES",
    "FeatureExtractor",
    "FeatureWarning",
    "GearSpec",
    "IndicatorConventions",
    "RunHistory",
    "classical_indicators",
    "feature_frame",
    "paper_indicators",
    "time_synchronous_average",
    "tsa_components",
]
