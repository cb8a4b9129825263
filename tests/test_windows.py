"""gearml's windows are scipy.signal.get_window's values bit for bit (they stand for it without importing
scipy.signal), and the FFT of the band powers and indicators (scipy.fft) gives numpy.fft's values."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft
import scipy.signal

from gearml.signals.windows import get_window


@pytest.mark.parametrize("name", ["boxcar", "rect", "hann", "han", "hamming", ("kaiser", 5.0)])
@pytest.mark.parametrize("n", [2, 3, 8, 9, 1000, 66663])
@pytest.mark.parametrize("fftbins", [True, False])
def test_windows_are_scipys(name, n, fftbins):
    assert np.array_equal(get_window(name, n, fftbins), scipy.signal.get_window(name, n, fftbins=fftbins))


def test_periodic_hann_is_the_raised_cosine():
    n = 16
    k = np.arange(n)
    assert np.allclose(get_window("hann", n), 0.5 - 0.5 * np.cos(2 * np.pi * k / n), rtol=0, atol=1e-15)


def test_an_unknown_window_is_refused_as_scipy_refuses_it():
    with pytest.raises(ValueError):
        get_window("no-such-window", 8)


@pytest.mark.parametrize("n", [66663, 66664, 4096, 5119])
def test_scipy_fft_gives_numpys_spectrum(n):
    x = np.random.default_rng(n).standard_normal((3, n))
    assert np.array_equal(scipy.fft.rfft(x, axis=1), np.fft.rfft(x, axis=1))
