"""Signal-processing toolbox shared by every stage: noise, spectra, and (angle-domain) order analysis.

Pure DSP on arrays in SI units: nothing here imports another gearml stage, so the simulator's plots,
the dataset generator, the feature bank and the evaluation all use one implementation of each thing.

- :mod:`gearml.signals.noise`: coloured Gaussian noise and the one SNR definition of gearml.
- :mod:`gearml.signals.spectrum`: one-sided amplitude/power spectra.
"""

from .noise import NOISE_COLORS, add_noise, coloured_noise, signal_power
from .spectrum import amplitude_spectrum, one_sided_spectrum

__all__ = [
    "NOISE_COLORS",
    "add_noise",
    "amplitude_spectrum",
    "coloured_noise",
    "one_sided_spectrum",
    "signal_power",
]
