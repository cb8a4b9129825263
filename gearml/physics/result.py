"""The simulator's result object: :class:`SimulationResult` (sensor signals, DOF states, work
counters, characteristic lines; ``to_dataframe()``, ``spectrum()``, ``plot()``, ``save_npz()``),
built by :mod:`gearml.physics.simulate`."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from gearml.errors import InputError

if TYPE_CHECKING:
    from gearml.physics.simulate import OperatingCondition, SimulationOptions


@dataclass
class SimulationResult:
    """Simulated response after the transient.

    ``time_s`` (n,), ``fs_hz``; ``sensors`` name -> (n,) m/s²; ``displacement`` / ``velocity`` /
    ``acceleration`` (n, n_dof) in m, m/s, m/s² (carrier frame, ``u`` = r·θ) with columns
    ``dof_labels`` ((0, n_dof) with ``SimulationOptions(store_dofs=False)``); ``stats`` work counters
    (method, steps, rhs_evaluations, time_per_rhs_evaluation_s, wall_time_s, batch_size, ...);
    ``frequencies_hz`` characteristic frequencies at this speed (f1, f2, fs2, ...);
    ``contact_loss_fraction`` mesh -> fraction of steps out of contact on the loaded flank;
    ``mesh_lines`` the names of ``frequencies_hz`` that are mesh lines, ``sideband_lines`` sideband
    spacing name -> the mesh line it modulates (what :meth:`plot` marks); ``tachometer_channel``: the
    sensor that is a tachometer's pulse train (V, :mod:`gearml.physics.tachometer`), if any.
    """

    time_s: np.ndarray
    fs_hz: float
    sensors: dict[str, np.ndarray]
    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    dof_labels: tuple[str, ...]
    stats: dict
    condition: OperatingCondition
    options: SimulationOptions
    gearset_name: str
    frequencies_hz: dict[str, float] = field(default_factory=dict)
    contact_loss_fraction: dict[str, float] = field(default_factory=dict)
    mesh_lines: tuple[str, ...] = ()
    sideband_lines: dict[str, str] = field(default_factory=dict)
    tachometer_channel: str | None = None

    def to_dataframe(self, dofs: bool = False) -> pd.DataFrame:
        """Columns ``time_s``, the sensors and, with ``dofs=True``, ``<dof>_disp/_vel/_acc``."""
        data = {"time_s": self.time_s, **self.sensors}
        if dofs:
            for i, label in enumerate(self.dof_labels):
                data[f"{label}_disp_m"] = self.displacement[:, i]
                data[f"{label}_vel_m_per_s"] = self.velocity[:, i]
                data[f"{label}_acc_m_per_s2"] = self.acceleration[:, i]
        return pd.DataFrame(data)

    def dof(self, label: str, kind: str = "displacement") -> np.ndarray:
        return getattr(self, kind)[:, self.dof_labels.index(label)]

    def spectrum(self, sensor: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Single-sided amplitude spectrum (Hann window, amplitude-corrected) of ``sensor`` (default: the
        first): (freq_hz, amplitude)."""
        from gearml.signals.spectrum import amplitude_spectrum

        return amplitude_spectrum(self.sensors[self._sensor(sensor)], self.fs_hz)

    def _sensor(self, sensor: str | None) -> str:
        if sensor is None:
            return next(s for s in self.sensors if s != self.tachometer_channel)
        if sensor not in self.sensors:
            raise InputError(f"no sensor {sensor!r}; the sensors are {list(self.sensors)}")
        return sensor

    def save_npz(self, path) -> None:
        np.savez_compressed(
            path,
            time_s=self.time_s,
            fs_hz=self.fs_hz,
            dof_labels=np.array(self.dof_labels),
            displacement=self.displacement,
            velocity=self.velocity,
            acceleration=self.acceleration,
            **{f"sensor_{k}": v for k, v in self.sensors.items()},
            condition=str(asdict(self.condition)),
            frequencies_hz=str(self.frequencies_hz),
        )

    def plot(
        self,
        sensor: str | None = None,
        max_frequency_hz: float = 1000.0,
        time_window_s: float = 0.2,
        sidebands: int = 3,
        fig=None,
    ):
        """The paper's Fig. 3-6 layout for ``sensor`` (default: the first): (a) time response, (b) spectrum
        with every mesh line and its harmonics and the sidebands k·f_mesh ± m·f_sideband of each damaged
        gear marked (the paper's set: f1, f2 and k·f2 ± m·fs2)."""
        import matplotlib.pyplot as plt

        sensor = self._sensor(sensor)
        if fig is None:
            fig = plt.figure(figsize=(9, 6))
        ax_t, ax_f = fig.subplots(2, 1)
        n = min(len(self.time_s), int(round(time_window_s * self.fs_hz)))
        ax_t.plot(self.time_s[:n] - self.time_s[0], self.sensors[sensor][:n], lw=0.7)
        ax_t.set_xlabel("time (s)")
        ax_t.set_ylabel(f"{sensor} (m/s²)")
        ax_t.set_title(
            f"(a) {self.gearset_name}: {self.condition.speed_rpm:g} rpm, {self.condition.load_nm:g} N·m"
        )
        freq, amp = self.spectrum(sensor)
        keep = freq <= max_frequency_hz
        ax_f.plot(freq[keep], amp[keep], lw=0.7, color="k")
        top = amp[keep].max() if np.any(keep) else 1.0
        meshes = self.mesh_lines or tuple(k for k in ("f1", "f2") if k in self.frequencies_hz)
        side = self.sideband_lines or ({"fs2": "f2"} if {"fs2", "f2"} <= set(self.frequencies_hz) else {})
        colors = plt.get_cmap("tab10")
        for i, name in enumerate(meshes):
            f = self.frequencies_hz.get(name)
            if not f:
                continue
            label = name.removeprefix("mesh_")
            for k in range(1, int(max_frequency_hz // f) + 1):
                ax_f.axvline(k * f, color=colors(i % 10), ls="--", lw=0.6, alpha=0.7)
                ax_f.text(k * f, top * 1.02, f"{k}{label}" if k > 1 else label, color=colors(i % 10),
                          fontsize=7, ha="center")  # fmt: skip
        for spacing_name, mesh_name in side.items():
            fm, fs = self.frequencies_hz.get(mesh_name), self.frequencies_hz.get(spacing_name)
            if not (fm and fs):
                continue
            for k in range(1, int(max_frequency_hz // fm) + 1):
                for m in range(1, sidebands + 1):
                    for sign in (-1, 1):
                        fb = k * fm + sign * m * fs
                        if 0 < fb <= max_frequency_hz:
                            ax_f.axvline(fb, color="tab:orange", ls=":", lw=0.5, alpha=0.6)
        ax_f.set_xlabel("frequency (Hz)")
        ax_f.set_ylabel("amplitude (m/s²)")
        ax_f.set_title("(b) spectrum: mesh lines and harmonics (dashed), damage sidebands (dotted)")
        fig.tight_layout()
        return fig
