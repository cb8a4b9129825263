"""A simulated tachometer: the pulse train of an encoder wheel on a shaft, as a recorder samples it.

A machine's ``[tachometer]`` (``shaft``, ``pulses_per_rev``, ``channel``) gives its model a
:class:`TachometerSensor`, and every simulation of it a channel of that name in
``SimulationResult.sensors``: one voltage pulse per mark of the wheel, ``high_v`` for the first ``duty``
of each mark's pitch and ``low_v`` in between (the PHM 2009 recordings: about 0.05 V / 4.9 V, a 48 %
duty, 10 marks on the input shaft). The shaft angle is the nominal motion the mesh phases follow, the
speed fluctuation included (:meth:`gearml.physics.model.KinematicParameters.kinematic_time`): θ(t) =
(tachometer shaft's revolutions per input revolution) × f_in × τ(t), mark 0 at the simulation's start;
the shaft's torsional vibration (micro-radians) is left out. Each sample is the pulse averaged over its
sample period (an integrating converter), so an edge between two samples lands at its sub-sample time
under :func:`gearml.signals.tachometer.pulse_times`' mid-level interpolation (within 0.1 sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gearml.errors import InputError

MIN_SAMPLES_PER_PULSE = 4.0
"""Fewer samples per mark pitch than this at the fastest speed: the pulses cannot be told apart."""


@dataclass(frozen=True)
class TachometerSensor:
    """A tachometer channel (:mod:`gearml.physics.tachometer`): ``pulses_per_rev`` marks on a shaft
    turning ``rev_per_input_rev`` times per input revolution (absolute), sampled as a pulse train between
    ``low_v`` and ``high_v`` (V), high for the first ``duty`` of each mark's pitch."""

    channel: str
    rev_per_input_rev: float
    pulses_per_rev: int
    low_v: float = 0.0
    high_v: float = 5.0
    duty: float = 0.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rev_per_input_rev) and self.rev_per_input_rev > 0):
            raise ValueError(f"tachometer {self.channel!r}: rev_per_input_rev must be positive and finite")
        if (
            isinstance(self.pulses_per_rev, bool)
            or int(self.pulses_per_rev) != self.pulses_per_rev
            or (self.pulses_per_rev < 1)
        ):
            raise ValueError(f"tachometer {self.channel!r}: pulses_per_rev must be a whole number >= 1")
        if not 0.0 < self.duty < 1.0 or not self.high_v > self.low_v:
            raise ValueError(f"tachometer {self.channel!r}: duty in (0, 1) and high_v > low_v needed")


def high_time(phase: np.ndarray, duty: float) -> np.ndarray:
    """∫₀^phase of the pulse (1 while frac(φ) < duty, else 0) dφ, phase in mark pitches."""
    whole = np.floor(phase)
    return whole * duty + np.minimum(phase - whole, duty)


def check_rate(sensor, speed_hz: float, fluctuation: float, fs_hz: float) -> None:
    """``InputError`` when a mark pitch of ``sensor`` at input speed ``speed_hz`` (Hz, with a relative
    ``fluctuation``) spans fewer than :data:`MIN_SAMPLES_PER_PULSE` samples at ``fs_hz``."""
    peak = sensor.pulses_per_rev * sensor.rev_per_input_rev * speed_hz * (1.0 + abs(fluctuation))
    if peak * MIN_SAMPLES_PER_PULSE > fs_hz:
        raise InputError(
            f"tachometer {sensor.channel!r}: {peak:.4g} pulses/s at fs_hz={fs_hz:g} give fewer than "
            f"{MIN_SAMPLES_PER_PULSE:g} samples per pulse; raise fs_hz or lower pulses_per_rev"
        )


def pulse_train(sensor, kinematics, speed_hz: float, fs_hz: float, start: int, count: int) -> np.ndarray:
    """Output samples ``start .. start + count`` (V) of ``sensor`` (a :class:`TachometerSensor`) at input
    speed ``speed_hz`` with the speed fluctuation of ``kinematics`` (``KinematicParameters``), sample k at
    time k / ``fs_hz`` from the simulation's start. ``InputError`` when a mark pitch spans fewer than
    :data:`MIN_SAMPLES_PER_PULSE` samples."""
    check_rate(sensor, speed_hz, kinematics.fluctuation_amplitude, fs_hz)
    pulses_hz = sensor.pulses_per_rev * sensor.rev_per_input_rev * speed_hz
    edges_s = (start + np.arange(count + 1) - 0.5) / fs_hz  # the sample periods' bounds
    tau, _ = kinematics.kinematic_time(np.maximum(edges_s, 0.0))
    phase = pulses_hz * tau
    fraction = np.diff(high_time(phase, sensor.duty)) / np.diff(phase)
    return sensor.low_v + (sensor.high_v - sensor.low_v) * fraction
