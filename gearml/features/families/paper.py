"""The paper's 11 indicators (Table 1) of one channel: :func:`gearml.features.indicators.paper_indicators`."""

from __future__ import annotations

import numpy as np

from gearml.errors import InputError

from ..indicators import PAPER_FEATURES, IndicatorConventions, paper_indicators
from .base import FeatureFamily, names


class PaperIndicators(FeatureFamily):
    """RMS, σ, skewness, kurtosis, crest, clearance, shape, impulse and the mean, RMS and standard-deviation
    frequency of every record (``features``: a subset of :data:`PAPER_FEATURES`, in that order of output);
    the conventions are :class:`~gearml.features.indicators.IndicatorConventions` (defaults: the paper's).
    Stateless: ``fit`` checks the parameters. ``on_invalid``: ``"raise"`` (NaN/inf records raise
    ``ValueError`` naming them) or ``"nan"`` (NaN rows and a ``FeatureWarning``)."""

    name = "paper"
    description = "the paper's 11 indicators of Table 1 (RMS, kurtosis, crest, ..., frequency centre)"
    members = PAPER_FEATURES

    def __init__(
        self,
        fs_hz: float = 5120.0,
        features=PAPER_FEATURES,
        spectrum: str = "amplitude",
        window: str = "boxcar",
        ddof: int = 0,
        kurtosis: str = "pearson",
        std_frequency: str = "weighted",
        remove_mean: bool = True,
        on_invalid: str = "raise",
        chunk_size: int = 256,
        cache: bool = True,
    ):
        self.fs_hz = fs_hz
        self.features = features
        self.spectrum = spectrum
        self.window = window
        self.ddof = ddof
        self.kurtosis = kurtosis
        self.std_frequency = std_frequency
        self.remove_mean = remove_mean
        self.on_invalid = on_invalid
        self.chunk_size = chunk_size
        self.cache = cache

    def conventions(self) -> IndicatorConventions:
        return IndicatorConventions(
            self.spectrum, self.window, self.ddof, self.kurtosis, self.std_frequency, self.remove_mean
        )

    def check_params(self) -> None:
        super().check_params()
        self.conventions()
        unknown = [f for f in self.features if f not in PAPER_FEATURES]
        if unknown or not len(self.features):
            raise InputError(f"features: unknown or none {unknown}; allowed: {list(PAPER_FEATURES)}")
        if self.on_invalid not in ("raise", "nan"):
            raise InputError(f"on_invalid must be 'raise' or 'nan', got {self.on_invalid!r}")

    def _fit(self, X, healthy, speed_hz) -> None:
        self.feature_names_out_ = names(self.features)

    def _compute(self, X, speed_hz) -> np.ndarray:
        return paper_indicators(
            X,
            self.fs_hz,
            features=tuple(self.features),
            conventions=self.conventions(),
            on_invalid=self.on_invalid,
            chunk_size=self.chunk_size,
        )

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = self.on_invalid == "nan"
        return tags
