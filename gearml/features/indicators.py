"""The paper's 11 indicators (Table 1), vectorised over a batch of records (records x time).

Definitions (``docs/features.md``; x is one record of N samples, peak = max|x|):
RMS sqrt(mean x²); σ = sqrt(Σ(x-x̄)²/(N-ddof)); skewness mean((x-x̄)³)/σ³; kurtosis
mean((x-x̄)⁴)/σ⁴ (Pearson, Gaussian 3, by default); crest peak/RMS; clearance peak/mean(sqrt|x|)²;
shape RMS/mean|x|; impulse peak/mean|x|; from a one-sided spectrum s(f): mean frequency
FC = Σ f s/Σ s, RMS frequency sqrt(Σ f² s/Σ s), standard-deviation frequency
sqrt(Σ (f-FC)² s/Σ s). Frequencies in Hz.

Records are processed in chunks (``chunk_size`` rows) so the temporaries stay small for large
batches. Bad records: non-finite samples raise ``ValueError`` naming the record indices
(or, with ``on_invalid="nan"``, give a NaN row and a ``FeatureWarning``); records on which an
indicator is undefined (constant: σ = 0; all zero: RMS = 0) give NaN for exactly those
indicators with a ``FeatureWarning`` naming the records; never inf.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from gearml.errors import InputError
from gearml.signals.windows import get_window

__all__ = [
    "PAPER_FEATURES",
    "TIME_FEATURES",
    "FREQUENCY_FEATURES",
    "FeatureWarning",
    "IndicatorConventions",
    "paper_indicators",
    "check_records",
    "degenerate_records",
]

TIME_FEATURES = ("rms", "std", "skewness", "kurtosis", "crest", "clearance", "shape", "impulse")
FREQUENCY_FEATURES = ("mean_frequency", "rms_frequency", "std_frequency")
PAPER_FEATURES = TIME_FEATURES + FREQUENCY_FEATURES

# σ below this fraction of the peak counts as a constant record (float round-off of x - x̄).
_CONSTANT_RTOL = 1e-10


class FeatureWarning(RuntimeWarning):
    """An indicator is undefined on some records (they get NaN); the message names them."""


@dataclass(frozen=True)
class IndicatorConventions:
    """Conventions the literature leaves open; the defaults are the ones used for the paper.

    spectrum: ``"amplitude"`` (one-sided amplitude spectrum, default) or ``"power"``
        (one-sided power spectrum); moves FC/RMSF/STDF on broadband signals.
    window: any ``scipy.signal.get_window`` name applied before the FFT; default ``"boxcar"``.
    ddof: delta degrees of freedom of σ (0 = population σ, the paper's formula).
    kurtosis: ``"pearson"`` (Gaussian 3, the paper's) or ``"excess"`` (Gaussian 0, scipy's default).
    std_frequency: ``"weighted"`` (sqrt(Σ(f-FC)²s/Σs), so RMSF² = FC² + STDF²) or ``"lei2008"``
        (sqrt(Σ(f-FC)²s/K), K spectral lines, amplitude dependent, as Lei et al. 2008).
    remove_mean: subtract the record mean before the spectrum (default True: the DC line of a
        sensor offset carries no damage information and would pull FC towards 0).
    """

    spectrum: str = "amplitude"
    window: str = "boxcar"
    ddof: int = 0
    kurtosis: str = "pearson"
    std_frequency: str = "weighted"
    remove_mean: bool = True

    def __post_init__(self):
        if self.spectrum not in ("amplitude", "power"):
            raise InputError(f"spectrum must be 'amplitude' or 'power', got {self.spectrum!r}")
        if self.kurtosis not in ("pearson", "excess"):
            raise InputError(f"kurtosis must be 'pearson' or 'excess', got {self.kurtosis!r}")
        if self.std_frequency not in ("weighted", "lei2008"):
            raise InputError(f"std_frequency must be 'weighted' or 'lei2008', got {self.std_frequency!r}")
        if not isinstance(self.ddof, int | np.integer) or self.ddof < 0:
            raise InputError(f"ddof must be a non-negative integer, got {self.ddof!r}")
        try:
            get_window(self.window, 8)
        except (ValueError, TypeError) as exc:
            raise InputError(f"window {self.window!r} is not a scipy.signal.get_window name: {exc}") from None


def _indices_text(idx, limit: int = 10) -> str:
    idx = list(map(int, idx))
    return str(idx[:limit])[:-1] + (", ...]" if len(idx) > limit else "]")


def check_records(X, *, min_samples: int = 2, name: str = "X") -> np.ndarray:
    """Return X as a C-contiguous float64 (n_records, n_samples) array; 1-D means one record.

    Raises ``ValueError`` if X is not 1-D/2-D or has fewer than ``min_samples`` samples per record.
    Finiteness is checked chunk-wise by the indicator functions (to name the records).
    """
    X = np.asarray(X)
    if X.dtype == object or not np.issubdtype(X.dtype, np.number) or np.iscomplexobj(X):
        raise TypeError(f"{name} must be a real numeric array, got dtype {X.dtype}")
    if X.ndim == 1:
        X = X[None, :]
    if X.ndim != 2:
        raise InputError(f"{name} must be 2-D (n_records, n_samples), got shape {X.shape}")
    if X.shape[1] < min_samples:
        raise InputError(
            f"{name} has {X.shape[1]} feature(s) (samples per record); the indicators need at least "
            f"{min_samples} samples per record"
        )
    return np.ascontiguousarray(X, dtype=np.float64)


def paper_indicators(
    X,
    fs_hz: float = 5120.0,
    *,
    features=PAPER_FEATURES,
    conventions: IndicatorConventions | None = None,
    on_invalid: str = "raise",
    chunk_size: int = 256,
    record_offset: int = 0,
) -> np.ndarray:
    """The paper's indicators of every record: array (n_records, len(features)), float64.

    X: (n_records, n_samples) or one record (n_samples,); fs_hz: sampling rate (Hz).
    features: names out of ``PAPER_FEATURES`` (order kept). on_invalid: ``"raise"`` (ValueError
    naming records with NaN/inf) or ``"nan"`` (NaN row + FeatureWarning). record_offset is added
    to record indices in messages (callers that pass slices of a larger batch).
    """
    conv = conventions or IndicatorConventions()
    features = tuple(features)
    unknown = [f for f in features if f not in PAPER_FEATURES]
    if unknown:
        raise InputError(f"unknown feature(s) {unknown}; allowed: {list(PAPER_FEATURES)}")
    if on_invalid not in ("raise", "nan"):
        raise InputError(f"on_invalid must be 'raise' or 'nan', got {on_invalid!r}")
    if not np.isfinite(fs_hz) or fs_hz <= 0:
        raise InputError(f"fs_hz must be a positive finite sampling rate in Hz, got {fs_hz!r}")
    if int(chunk_size) < 1:
        raise InputError(f"chunk_size must be >= 1, got {chunk_size!r}")
    X = check_records(X, min_samples=max(2, conv.ddof + 1))
    n_rec, n = X.shape
    out = np.empty((n_rec, len(features)))
    need_spec = any(f in FREQUENCY_FEATURES for f in features)
    if need_spec:
        freqs = np.fft.rfftfreq(n, d=1.0 / fs_hz)
        window = get_window(conv.window, n, fftbins=True)
        window_sum = float(window.sum())
        boxcar = bool(np.all(window == window[0]))
        gain = np.full(len(freqs), 2.0)  # one-sided: DC and Nyquist lines are not doubled
        gain[0] = 1.0
        if n % 2 == 0:
            gain[-1] = 1.0
    bad: dict[str, list[np.ndarray]] = {"non-finite": [], "constant": [], "zero": []}
    col = {f: i for i, f in enumerate(features)}
    for start in range(0, n_rec, int(chunk_size)):
        x = X[start : start + int(chunk_size)]
        finite = np.isfinite(x).all(axis=1)
        if not finite.all():
            rows = np.flatnonzero(~finite) + start + record_offset
            if on_invalid == "raise":
                raise InputError(f"X contains NaN or inf in record(s) {_indices_text(rows)}")
            bad["non-finite"].append(rows)
            x = np.where(finite[:, None], x, 0.0)
        res: dict[str, np.ndarray] = {}
        stats = np.empty((len(x), 8))
        _time_stats(x, stats)
        mean, ss, m3, m4, peak, rms, mean_abs, mean_sqrt_abs = stats.T
        with np.errstate(divide="ignore", invalid="ignore"):
            sigma = np.sqrt(ss / (n - conv.ddof))
            constant, zero = degenerate_records(sigma, peak)
            res["rms"] = rms
            res["std"] = np.where(constant, 0.0, sigma)
            res["skewness"] = np.where(constant, np.nan, m3 / sigma**3)
            kurt = m4 / sigma**4
            res["kurtosis"] = np.where(constant, np.nan, kurt - 3.0 if conv.kurtosis == "excess" else kurt)
            res["crest"] = np.where(zero, np.nan, peak / rms)
            res["clearance"] = np.where(zero, np.nan, peak / mean_sqrt_abs**2)
            res["shape"] = np.where(zero, np.nan, rms / mean_abs)
            res["impulse"] = np.where(zero, np.nan, peak / mean_abs)
            if need_spec:
                if boxcar:  # the mean only sits in the DC line
                    F = sfft.rfft(x, axis=1)
                    if conv.remove_mean:
                        F[:, 0] = 0.0
                else:
                    F = sfft.rfft((x - mean[:, None] if conv.remove_mean else x) * window, axis=1)
                sums = np.empty((len(x), 4))
                _spectral_sums(F, freqs, gain, window_sum, conv.spectrum == "power", sums)
                del F
                total, fc, rmsf, dev = sums.T
                undefined = (constant if conv.remove_mean else zero) | (total == 0)
                denom = total if conv.std_frequency == "weighted" else len(freqs)
                res["mean_frequency"] = np.where(undefined, np.nan, fc)
                res["rms_frequency"] = np.where(undefined, np.nan, rmsf)
                res["std_frequency"] = np.where(undefined, np.nan, np.sqrt(dev / denom))
        for f, i in col.items():
            out[start : start + len(x), i] = res[f]
        if not finite.all():
            out[start : start + len(x)][~finite] = np.nan
            constant &= finite
            zero &= finite
        bad["constant"].append(np.flatnonzero(constant & ~zero) + start + record_offset)
        bad["zero"].append(np.flatnonzero(zero) + start + record_offset)
    _warn_bad(bad, features)
    return out


def _time_stats(x: np.ndarray, out: np.ndarray) -> None:
    """Per row of ``x`` into ``out[:, :8]``: mean, Σ(x-x̄)², mean((x-x̄)³), mean((x-x̄)⁴), peak |x|, RMS,
    mean|x|, mean sqrt|x|. Plain numpy, two temporaries of the chunk's size (no compiled kernel: its
    start-up, about 0.4 s, would be most of a one-recording prediction)."""
    n = x.shape[1]
    mean = x.sum(axis=1) / n
    work = np.abs(x)
    out[:, 4] = work.max(axis=1)
    out[:, 6] = work.sum(axis=1) / n
    out[:, 7] = np.sqrt(work, out=work).sum(axis=1) / n
    out[:, 5] = np.sqrt(np.einsum("ij,ij->i", x, x) / n)
    d = np.subtract(x, mean[:, None], out=work)
    d2 = d * d
    out[:, 0] = mean
    out[:, 1] = d2.sum(axis=1)
    out[:, 2] = np.einsum("ij,ij->i", d2, d) / n
    out[:, 3] = np.einsum("ij,ij->i", d2, d2) / n


def _spectral_sums(F, freqs, gain, window_sum, power, out) -> None:
    """Per row of rfft lines ``F`` into ``out[:, :4]``: Σs, FC, RMSF and Σ(f-FC)²s of the one-sided
    spectrum s (amplitude, or power when ``power``); FC, RMSF NaN where Σs = 0."""
    line = np.abs(F)
    line /= window_sum
    line = line * line * gain if power else line * gain
    total = line.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        fc = np.where(total > 0, (line @ freqs) / total, np.nan)
        out[:, 0] = total
        out[:, 1] = fc
        out[:, 2] = np.where(total > 0, np.sqrt((line @ (freqs * freqs)) / total), np.nan)
        out[:, 3] = np.einsum("ij,ij->i", (freqs[None, :] - fc[:, None]) ** 2, line)


def degenerate_records(sigma, peak) -> tuple[np.ndarray, np.ndarray]:
    """Masks ``(constant, zero)`` of records from their σ and peak |x| (arrays, one value a record).

    constant: σ at most ``_CONSTANT_RTOL`` of the peak (float round-off of x - x̄ counts as 0);
    it includes the all-zero records (zero: peak = 0). Shared by every indicator family so that
    they agree on which records are degenerate.
    """
    sigma, peak = np.asarray(sigma, dtype=float), np.asarray(peak, dtype=float)
    zero = peak == 0
    constant = sigma <= _CONSTANT_RTOL * np.maximum(peak, np.finfo(float).tiny)
    return constant, zero


_PAPER_UNDEFINED = {
    "constant": {"skewness", "kurtosis"} | set(FREQUENCY_FEATURES),
    "zero": set(PAPER_FEATURES) - {"rms", "std"},
}
_BAD_TEXT = {"non-finite": "contain NaN/inf", "constant": "are constant (σ = 0)", "zero": "are all zero"}


def _warn_bad(bad: dict, features, undefined_on: dict | None = None, stacklevel: int = 3) -> None:
    """One ``FeatureWarning`` per kind of bad record, naming the records and the NaN indicators.

    bad: kind (``"non-finite"``, ``"constant"``, ``"zero"``) -> list of arrays of record indices;
    undefined_on: kind -> set of indicator names undefined on such records (default: the paper's
    indicators; non-finite records make every indicator NaN).
    """
    undefined_on = _PAPER_UNDEFINED if undefined_on is None else undefined_on
    for key, rows in bad.items():
        rows = np.concatenate(rows) if rows else np.empty(0, int)
        names = set(features) if key == "non-finite" else undefined_on.get(key, set())
        undefined = [f for f in features if f in names]
        if len(rows) and undefined:
            warnings.warn(
                f"record(s) {_indices_text(rows)} {_BAD_TEXT[key]}: {undefined} set to NaN",
                FeatureWarning,
                stacklevel=stacklevel,
            )
