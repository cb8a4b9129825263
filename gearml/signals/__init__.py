"""Signal-processing toolbox shared by every stage: noise, spectra, and (angle-domain) order analysis.

Pure DSP on arrays in SI units: nothing here imports another gearml stage, so the simulator's plots,
the dataset generator, the feature bank and the evaluation all use one implementation of each thing.
Records are arrays (n_records, n_samples); reference page: ``docs/signals.md``.

- :mod:`gearml.signals.noise`: coloured Gaussian noise and the one SNR definition of gearml.
- :mod:`gearml.signals.spectrum`: one-sided amplitude/power spectra.
- :mod:`gearml.signals.tachometer`: pulse times, shaft angle and instantaneous speed.
- :mod:`gearml.signals.speed`: speed from a spectral line (no tachometer).
- :mod:`gearml.signals.order_tracking`: angular resampling (computed order tracking), order spectrum.
- :mod:`gearml.signals.tsa`: time-synchronous average; regular / residual / difference signals.
- :mod:`gearml.signals.envelope`: analytic band signal, envelope, squared-envelope order spectrum.
- :mod:`gearml.signals.kurtogram`: spectral kurtosis on a 1/3-binary band grid, the most impulsive band.
- :mod:`gearml.signals.lines`: line levels at given orders within a tolerance.
"""

from .envelope import analytic_band, envelope, squared_envelope, squared_envelope_order_spectrum
from .kurtogram import Kurtogram, kurtogram
from .lines import line_levels
from .noise import NOISE_COLORS, add_noise, coloured_noise, signal_power
from .order_tracking import angle_resample, order_spectrum
from .spectrum import amplitude_spectrum, one_sided_spectrum
from .speed import SpeedEstimate, speed_from_spectrum
from .tachometer import ShaftAngle, pulse_times, shaft_angle_from_tachometer
from .tsa import TSAComponents, time_synchronous_average, tsa_components

__all__ = [
    "NOISE_COLORS",
    "Kurtogram",
    "ShaftAngle",
    "SpeedEstimate",
    "TSAComponents",
    "add_noise",
    "amplitude_spectrum",
    "analytic_band",
    "angle_resample",
    "coloured_noise",
    "envelope",
    "kurtogram",
    "line_levels",
    "one_sided_spectrum",
    "order_spectrum",
    "pulse_times",
    "shaft_angle_from_tachometer",
    "signal_power",
    "speed_from_spectrum",
    "squared_envelope",
    "squared_envelope_order_spectrum",
    "time_synchronous_average",
    "tsa_components",
]
