"""Modal analysis of a gear set at mean mesh stiffness (undamped, K φ = ω² M φ).

Each mode is classified from how its kinetic energy splits between the central members' (sun,
ring, carrier) translations, their rotations and the planets, as in Lin & Parker (1999):
``rotational`` (central members rotate only), ``translational`` (central members translate only),
``planet`` (central members at rest), ``mixed`` otherwise (possible in compound sets).
Repeated roots are merged into one entry with a multiplicity; the classification of a merged
group uses the energy summed over the group (independent of the basis eigh picks).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.linalg

from gearml.errors import InputError
from gearml.physics.gearset import GearSet


@dataclass(frozen=True)
class ModeGroup:
    """One distinct natural frequency: ``frequency_hz``, ``multiplicity``, ``kind``, and the
    indices of its modes in :attr:`ModalResult.frequencies_hz`."""

    frequency_hz: float
    multiplicity: int
    kind: str
    mode_indices: tuple[int, ...]

    def to_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "multiplicity": self.multiplicity, "kind": self.kind}


@dataclass(frozen=True)
class ModalResult:
    """Natural frequencies (Hz, ascending), mass-normalised mode shapes (columns) and groups."""

    gearset_name: str
    dof_labels: tuple[str, ...]
    frequencies_hz: np.ndarray
    shapes: np.ndarray
    kinds: tuple[str, ...]
    groups: tuple[ModeGroup, ...]

    def to_dicts(self) -> list[dict]:
        return [g.to_dict() for g in self.groups]

    def to_json(self) -> str:
        return json.dumps(self.to_dicts(), indent=2)

    def to_dataframe(self) -> pd.DataFrame:
        return pd.DataFrame(self.to_dicts(), columns=["frequency_hz", "multiplicity", "kind"])

    def frequencies_of(self, kind: str) -> np.ndarray:
        return np.array([g.frequency_hz for g in self.groups if g.kind == kind])

    def plot(self, group: int = 0, ax=None):
        """Bar plot of the mode shape of one group's first mode (per DOF)."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(10, 3))
        g = self.groups[group]
        shape = self.shapes[:, g.mode_indices[0]]
        ax.bar(range(len(shape)), shape / (np.max(np.abs(shape)) or 1.0))
        ax.set_xticks(range(len(shape)), self.dof_labels, rotation=90, fontsize=7)
        ax.set_title(f"{self.gearset_name}: {g.frequency_hz:.1f} Hz ({g.kind}, x{g.multiplicity})")
        ax.figure.tight_layout()
        return ax


def _energy_split(gearset: GearSet, shapes: np.ndarray) -> np.ndarray:
    """Kinetic-energy fractions (n_modes, 3): central translation, central rotation, planets."""
    m = gearset.mass_vector()[:, None]
    energy = m * shapes**2
    central_t, central_r, planet = [], [], []
    for i, b in enumerate(gearset.bodies):
        if b.kind == "planet":
            planet += [3 * i, 3 * i + 1, 3 * i + 2]
        else:
            central_t += [3 * i, 3 * i + 1]
            central_r.append(3 * i + 2)
    parts = [
        energy[idx].sum(axis=0) if idx else np.zeros(shapes.shape[1])
        for idx in (central_t, central_r, planet)
    ]
    split = np.stack(parts, axis=1)
    return split / split.sum(axis=1, keepdims=True)


def _classify(split: np.ndarray, tol: float) -> str:
    trans, rot, _ = split
    if trans < tol and rot < tol:
        return "planet"
    if trans < tol:
        return "rotational"
    if rot < tol:
        return "translational"
    return "mixed"


def modal_analysis(gearset: GearSet, rel_tol: float = 1e-5, energy_tol: float = 1e-6) -> ModalResult:
    """Natural frequencies, mode shapes and kinds at mean mesh stiffness.

    ``rel_tol``: relative tolerance for merging repeated roots (frequencies below
    ``rel_tol`` times the highest one count as rigid-body zeros);
    ``energy_tol``: kinetic-energy fraction below which a part counts as not moving.
    """
    for key, value in (("rel_tol", rel_tol), ("energy_tol", energy_tol)):
        if not (isinstance(value, int | float) and 0 < value < 1):  # NaN and -1 would merge nothing
            raise InputError(f"{key} must be a fraction in (0, 1), got {value!r}")
    if not gearset.meshes:
        raise InputError(
            f"gear set {gearset.name!r} has no meshes: its bodies are coupled by supports only, so its "
            "frequencies would be those of separate bodies, not of a gear train; give the meshes"
        )
    k = gearset.stiffness_matrix()
    m = gearset.mass_matrix()
    eigvals, shapes = scipy.linalg.eigh(k, m)
    f_max = np.sqrt(max(eigvals.max(), 0.0)) / (2 * np.pi)
    freqs = np.sqrt(np.clip(eigvals, 0.0, None)) / (2 * np.pi)
    freqs[freqs < 1e-4 * f_max] = 0.0  # rigid-body modes (numerical noise ~ sqrt(eps))
    split = _energy_split(gearset, shapes)
    kinds = tuple(_classify(s, energy_tol) for s in split)

    groups: list[ModeGroup] = []
    i = 0
    n = len(freqs)
    while i < n:
        j = i + 1
        while j < n and abs(freqs[j] - freqs[i]) <= rel_tol * max(freqs[i], 1e-300):
            j += 1
        if freqs[i] == 0.0:
            while j < n and freqs[j] == 0.0:
                j += 1
        idx = tuple(range(i, j))
        group_split = split[list(idx)].sum(axis=0) / len(idx)
        groups.append(
            ModeGroup(float(np.mean(freqs[i:j])), len(idx), _classify(group_split, energy_tol), idx)
        )
        i = j
    return ModalResult(gearset.name, tuple(gearset.dof_labels), freqs, shapes, kinds, tuple(groups))
