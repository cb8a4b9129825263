"""The feature families and their registry: what ``features = "..."`` may name.

Every family is a small transformer over one channel's records (:mod:`.base`): it declares what it
reads (the shaft speed, the healthy training records, a gear or a gearbox) and holds its fitted state
in attributes ending in ``_``. :class:`gearml.features.FeatureExtractor` composes the families a feature
set names over every vibration channel. Adding a family is one module in this package and one line in
:data:`FAMILIES` (its name -> the class's import path); feature sets, ``gearml sensitivity --features``,
the config check and the trusted types of an exported model all come from here.
"""

from __future__ import annotations

import importlib

from gearml.errors import InputError

#: Family name -> "module.Class" (imported when first used; the path is also the type name an exported
#: model's skops file stores, so it is trusted by gearml.tracking.export).
FAMILIES: dict[str, str] = {
    "paper": "gearml.features.families.paper.PaperIndicators",
    "classical": "gearml.features.families.classical.ClassicalIndicators",
    "order_bands": "gearml.features.families.bands.OrderBands",
    "hz_bands": "gearml.features.families.bands.HzBands",
    "angle": "gearml.features.families.angle.AngleDomain",
    "spectral_kurtosis": "gearml.features.families.spectral_kurtosis.SpectralKurtosisBands",
    "component_signatures": "gearml.features.families.components.ComponentSignatures",
}

#: Feature sets that combine families (every family's name is a set too).
COMBINED_SETS: dict[str, tuple[str, ...]] = {"all": ("paper", "classical")}


def family_class(name: str) -> type:
    """The family class registered as ``name`` (``ValueError`` naming the registered ones)."""
    if name not in FAMILIES:
        raise InputError(f"no feature family {name!r}; families: {list(FAMILIES)}")
    module, _, cls = FAMILIES[name].rpartition(".")
    return getattr(importlib.import_module(module), cls)


def feature_sets() -> dict[str, tuple[str, ...]]:
    """Set name -> the families it takes: every family by its own name, then :data:`COMBINED_SETS`."""
    return {**{name: (name,) for name in FAMILIES}, **COMBINED_SETS}
