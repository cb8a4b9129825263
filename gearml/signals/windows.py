"""Spectral windows without importing ``scipy.signal`` (about 0.1-0.4 s of a prediction's start-up).

:func:`get_window` is ``scipy.signal.get_window(window, n, fftbins=fftbins)``: the windows gearml's
features use (``"boxcar"``, ``"hann"``) computed here by scipy's own formula (the same values bit for
bit, asserted by tests/test_windows.py), any other name by scipy itself, imported only then.
"""

from __future__ import annotations

import numpy as np


def get_window(window, n: int, fftbins: bool = True) -> np.ndarray:
    """The window ``window`` of ``n`` samples, periodic when ``fftbins`` (as ``scipy.signal.get_window``)."""
    n = int(n)
    if isinstance(window, str) and n > 1:
        if window in ("boxcar", "box", "ones", "rect", "rectangular"):
            return np.ones(n, dtype=np.float64)
        if window in ("hann", "han"):
            m = n + 1 if fftbins else n  # periodic: one sample more, dropped (DFT-even symmetry)
            fac = np.linspace(-np.pi, np.pi, m, dtype=np.float64)
            w = np.zeros(m, dtype=np.float64)
            for k, a in enumerate(np.asarray([0.5, 0.5])):  # scipy's general_cosine(m, [0.5, 0.5])
                w += a * np.cos(k * fac)
            return w[:-1] if fftbins else w
    from scipy.signal import get_window as scipy_window

    return scipy_window(window, n, fftbins=fftbins)
