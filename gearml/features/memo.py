"""The one feature cache: per-record rows keyed by the record's fingerprint and its owner's whole state.

Cross-validation fits the same records again and again (every fold, every grid candidate, every
reference in baseline mode), so each feature family remembers the rows it computed in a bounded
per-process memo (:data:`MEMO`). A row's key is

- its owner's :func:`state_key`: the family's class, its parameters (but those that change no value)
  and **every fitted attribute** (every attribute ending in ``_``), so a family fitted on another fold
  (another band plan, other healthy variances, another envelope band) never gets this one's rows;
  nothing is listed by hand, so a new fitted attribute cannot be forgotten;
- the record's :func:`fingerprints` entry: four random projections of its samples, drawn from a
  per-process secret (no record can be built to collide with another's key) and its length; hashing
  the bytes instead would cost about 35 s of a default training (49 GB of records are keyed, SHA-256
  at 1.4 GB/s, against 6 s for the projections);
- whatever else the row depends on per record (the shaft speed of a speed-reading family).

:func:`memoised_rows` is the one way to read and fill it (the families and the tachometer speeds of
:class:`~gearml.features.FeatureExtractor` use it).
"""

from __future__ import annotations

import dataclasses
import hashlib
import secrets
from collections import OrderedDict
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["MEMO", "FeatureMemo", "fingerprints", "keys", "memoised_rows", "projections", "state_key"]

_PROJECTIONS: dict[int, np.ndarray] = {}
_PROJECTION_KEY = secrets.randbits(128)  # drawn per process: no input can be made to lie in their null space


def fingerprints(X: np.ndarray) -> list[bytes]:
    """A cache key per record (row of ``X``), one pass over the data: four random projections of the
    whole row (from a per-process secret, so a row cannot be crafted to collide with another) and its
    length (any change of a sample larger than the projections' rounding moves them)."""
    return keys(projections(X), X.shape[1])


def projections(X: np.ndarray) -> np.ndarray:
    """The four random projections of every row of ``X`` (n, 4); a row holding NaN or inf gets a
    non-finite projection (what lets a caller find such rows without a second pass)."""
    n = X.shape[1]
    if n not in _PROJECTIONS:
        if len(_PROJECTIONS) > 64:
            _PROJECTIONS.clear()
        _PROJECTIONS[n] = np.random.default_rng([_PROJECTION_KEY, n]).standard_normal((n, 4))
    return np.ascontiguousarray(X @ _PROJECTIONS[n])


def keys(projected: np.ndarray, n_samples: int) -> list[bytes]:
    """The cache keys of rows of ``n_samples`` samples from their :func:`projections`."""
    length = int(n_samples).to_bytes(8, "little")
    return [length + row.tobytes() for row in projected]


def state_key(estimator, exempt: Sequence[str] = ()) -> str:
    """A digest of ``estimator``'s class, parameters (but ``exempt``) and every fitted attribute (public,
    ending in ``_``): what its rows depend on besides the records. Values are encoded exactly (floats by
    their bits, arrays by dtype, shape and bytes, nested estimators by their own state); a type it
    cannot encode is a ``TypeError`` (never a key that two states could share)."""
    digest = hashlib.blake2b(digest_size=20)
    _feed(digest, _state(estimator, tuple(exempt)))
    return digest.hexdigest()


def _state(estimator, exempt: tuple[str, ...] = ()) -> tuple:
    kind = f"{type(estimator).__module__}.{type(estimator).__qualname__}"
    params = {k: v for k, v in estimator.get_params(deep=False).items() if k not in exempt}
    fitted = {k: v for k, v in vars(estimator).items() if k.endswith("_") and not k.startswith("_")}
    return kind, params, fitted


def _feed(digest, value) -> None:
    """Feed ``value`` to ``digest`` in an encoding that tells every type and length apart."""
    from sklearn.base import BaseEstimator

    def text(tag: bytes, data: bytes) -> None:
        digest.update(tag + len(data).to_bytes(8, "little") + data)

    if value is None:
        digest.update(b"N")
    elif isinstance(value, bool | np.bool_):
        digest.update(b"T" if value else b"F")
    elif isinstance(value, int | np.integer):
        text(b"i", str(int(value)).encode())
    elif isinstance(value, float | np.floating):
        text(b"f", float(value).hex().encode())
    elif isinstance(value, str):
        text(b"s", value.encode())
    elif isinstance(value, bytes):
        text(b"y", value)
    elif isinstance(value, np.ndarray):
        text(b"a", f"{value.dtype.str}{value.shape}".encode())
        if value.dtype == object:
            for item in value.ravel():
                _feed(digest, item)
        else:
            digest.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, dict):
        text(b"d", str(len(value)).encode())
        for key in sorted(value, key=repr):
            _feed(digest, key)
            _feed(digest, value[key])
    elif isinstance(value, list | tuple):
        text(b"l" if isinstance(value, list) else b"t", str(len(value)).encode())
        for item in value:
            _feed(digest, item)
    elif isinstance(value, BaseEstimator):
        text(b"e", b"")
        _feed(digest, _state(value))
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        text(b"c", f"{type(value).__module__}.{type(value).__qualname__}".encode())
        _feed(digest, {f.name: getattr(value, f.name) for f in dataclasses.fields(value)})
    else:
        raise TypeError(
            f"the feature memo cannot key on a {type(value).__name__}: a family's parameters and fitted "
            "attributes must be numbers, strings, arrays, lists, tuples or dicts of them, dataclasses or "
            "estimators"
        )


class FeatureMemo:
    """Bounded memo of per-record feature rows, shared by every family of one process (a row depends only
    on its record and its owner's state, so folds and grid candidates reuse them). Oldest rows are dropped
    beyond ``max_rows``."""

    def __init__(self, max_rows: int = 600_000):
        self.max_rows = max_rows
        self._rows: OrderedDict = OrderedDict()

    def __contains__(self, key) -> bool:
        return key in self._rows

    def __len__(self) -> int:
        return len(self._rows)

    def get(self, key) -> np.ndarray:
        return self._rows[key]

    def put(self, key, row: np.ndarray) -> None:
        self._rows[key] = row
        while len(self._rows) > self.max_rows:
            self._rows.popitem(last=False)

    def clear(self) -> None:
        self._rows.clear()


#: The memo of this process.
MEMO = FeatureMemo()


def memoised_rows(keys: Sequence, width: int, compute: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Rows (len(keys), width): remembered ones from :data:`MEMO`, the others from ``compute(indices)``
    (indices into ``keys``, in order; it returns their rows) and remembered."""
    out = np.empty((len(keys), width))
    missing = []
    for i, key in enumerate(keys):
        if key in MEMO:
            out[i] = MEMO.get(key)
        else:
            missing.append(i)
    if missing:
        index = np.asarray(missing, dtype=np.int64)
        out[index] = compute(index)
        for i in missing:
            MEMO.put(keys[i], out[i].copy())
    return out
