"""The kernels' lane vectors (gearml.physics.simd) and the vectorised stiffness lookup round exactly as
numpy's scalar float64 operations do, at width 4 and at width 1, so a recording's numbers cannot
depend on whether its lanes fall in a vector or in the tail of its batch."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba
import numpy as np
import pytest

from gearml.physics import kernels, simd, stiffness_fit
from gearml.physics.model import pack_batch
from gearml.physics.presets import paper_gearset
from gearml.physics.simulate import OperatingCondition, SimulationOptions, _prepare
from gearml.physics.stiffness_fit import lookup_lanes, lookup_table

WIDE, ONE = (0,) * simd.WIDE, (0,)


def special_values(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    x[:12] = [0.0, -0.0, np.inf, -np.inf, np.nan, 1e-310, -1e-310, 1.0, -1.0, 5e-324, 1.7e308, -1.7e308]
    return rng.permutation(x)


@numba.njit
def lane_ops(a, b, c, out, flags, lanes):
    zero = simd.splat(0.0, lanes)
    for i in range(0, a.shape[0], len(lanes)):
        x, y, z = simd.load(a, i, lanes), simd.load(b, i, lanes), simd.load(c, i, lanes)
        front = simd.splat(False, lanes) | (x > zero)
        back = ~front & (x < zero - y)
        simd.store(out, 7 * i, x + y)
        simd.store(out, 7 * i + len(lanes), x - y)
        simd.store(out, 7 * i + 2 * len(lanes), x * y + z)
        simd.store(out, 7 * i + 3 * len(lanes), simd.where(front, x, simd.where(back, x + y, zero)))
        simd.store(out, 7 * i + 4 * len(lanes), simd.where(front | back, y, z) * simd.splat(2, lanes))
        simd.store(out, 7 * i + 5 * len(lanes), x / y)
        simd.store(out, 7 * i + 6 * len(lanes), simd.floor(x))
        simd.store_sign(flags, i, front, back)


def lane_ops_numpy(a, b, c, width):
    with np.errstate(all="ignore"):
        front = a > 0.0
        back = ~front & (a < 0.0 - b)
        cols = [
            a + b,
            a - b,
            a * b + c,
            np.where(front, a, np.where(back, a + b, 0.0)),
            np.where(front | back, b, c) * 2.0,
            a / b,
            np.floor(a),
        ]
    out = np.stack([col.reshape(-1, width) for col in cols], axis=1).ravel()
    return out, np.where(front, 1, np.where(back, -1, 0))


@pytest.mark.parametrize("lanes", [WIDE, ONE], ids=["width 4", "width 1"])
def test_lane_operations_round_as_numpy_scalars(lanes):
    a, b, c = (special_values(400, seed) for seed in (1, 2, 3))
    b[:40] = np.abs(b[:40])  # a backlash is not negative: exercise the dead zone and the back flank
    a[:40] = -0.5 * b[:40]
    a[40:50] = -2.0 * b[40:50]
    out, flags = np.empty(7 * 400), np.zeros(400, dtype=np.int64)
    lane_ops(a, b, c, out, flags, lanes)
    expected, expected_flags = lane_ops_numpy(a, b, c, len(lanes))
    np.testing.assert_array_equal(
        out.view(np.uint64)[~np.isnan(out)], expected.view(np.uint64)[~np.isnan(out)]
    )
    np.testing.assert_array_equal(np.isnan(out), np.isnan(expected))
    np.testing.assert_array_equal(flags, expected_flags)
    assert {-1, 0, 1} <= set(flags.tolist())


@numba.njit
def lanes_and_any(a, lanes):
    """Each vector's lanes read back one by one, and whether any lane is positive."""
    copy, any_positive = np.empty(a.shape[0]), np.zeros(a.shape[0] // len(lanes), dtype=np.bool_)
    for i in range(0, a.shape[0], len(lanes)):
        x = simd.load(a, i, lanes)
        for lane in range(len(lanes)):
            copy[i + lane] = simd.lane(x, lane)
        any_positive[i // len(lanes)] = simd.any_lane(x > simd.splat(0.0, lanes))
    return copy, any_positive


@pytest.mark.parametrize("lanes", [WIDE, ONE], ids=["width 4", "width 1"])
def test_a_lane_reads_back_and_any_lane_reduces_a_mask(lanes):
    a = special_values(400, 4)
    a[:40] = -np.abs(a[:40])  # whole vectors with no positive lane
    copy, any_positive = lanes_and_any(a, lanes)
    np.testing.assert_array_equal(copy.view(np.uint64), a.view(np.uint64))
    np.testing.assert_array_equal(any_positive, (a > 0).reshape(-1, len(lanes)).any(axis=1))
    assert any_positive.any() and not any_positive.all()


@numba.njit
def sines(x, lanes):
    out = np.empty((2, x.shape[0]))
    for i in range(0, x.shape[0], len(lanes)):
        sin_x, cos_x = simd.sin_cos(simd.load(x, i, lanes), lanes)
        simd.store(out[0], i, sin_x)
        simd.store(out[1], i, cos_x)
    return out


def test_sin_cos_is_within_two_ulp_of_the_exact_value_and_the_same_at_every_width():
    """Against 60-digit mpmath values: arguments over the kinematics' range (a speed ripple's phase, a
    carrier angle over an hour) and up to the exact-reduction limit, the octant edges where the quadrant
    changes, and specials (NaN and ±inf give NaN)."""
    import mpmath

    rng = np.random.default_rng(5)
    edges = np.pi / 4 * np.arange(-40, 41)
    x = np.concatenate(
        [
            rng.uniform(-10, 10, 1200),
            rng.uniform(-5e4, 5e4, 800),
            rng.uniform(-simd.SIN_COS_EXACT_BELOW, simd.SIN_COS_EXACT_BELOW, 400),
            edges,
            np.nextafter(edges, np.inf),
            np.nextafter(edges, -np.inf),
            [0.0, -0.0, 1e-300, -5e-324, 1e-8, np.pi / 2, np.pi],
        ]
    )
    x = x[: len(x) - len(x) % simd.WIDE]
    wide, one = sines(x, WIDE), sines(x, ONE)
    np.testing.assert_array_equal(wide.view(np.uint64), one.view(np.uint64))
    mpmath.mp.dps = 60
    for row, exact_function in ((0, mpmath.sin), (1, mpmath.cos)):
        exact = np.array([float(exact_function(mpmath.mpf(v))) for v in x])
        ulps = np.abs(wide[row] - exact) / np.spacing(np.abs(exact))
        assert ulps.max() <= 2.0, (row, x[ulps.argmax()], ulps.max())
    specials = np.array([np.nan, np.inf, -np.inf, 1.0])
    assert np.isnan(sines(specials, WIDE)[:, :3]).all()


@numba.njit
def looked_up(coef, start, n_intervals, inv_period, phase, lanes):
    out = np.empty(phase.shape[0])
    for i in range(0, phase.shape[0], len(lanes)):
        simd.store(out, i, lookup_lanes(coef, start, n_intervals, inv_period, phase, np.uint64(i), lanes))
    return out


@pytest.mark.parametrize("lanes", [WIDE, ONE], ids=["width 4", "width 1"])
def test_the_vectorised_lookup_is_the_tables_own_arithmetic(lanes):
    """Two tables of the paper's gear set back to back, as a batch stores them; phases over many cycles,
    negative, at the period's multiples and just below them, and just below 0 (there u - floor(u)
    rounds to 1 and the interval index to n: the clamp)."""
    gearset = paper_gearset(0.5)
    tables = [lookup_table(gearset.meshes[j].stiffness) for j in (0, 6)]
    coef = np.ascontiguousarray(np.vstack([t.coef for t in tables]))
    rng = np.random.default_rng(7)
    phases, rows, counts, inverse, expected = [], [], [], [], []
    first = 0
    for t in tables:
        p = t.period_cycles
        phase = np.concatenate(
            [
                rng.uniform(-50, 3000, 200),
                p * np.arange(-3, 5),
                np.nextafter(p * np.arange(1, 5), 0),
                [0.0, -0.0, -1e-20, -5e-324],
            ]
        )
        phases.append(phase)
        rows.append(np.full(len(phase), first, np.uint64))
        counts.append(np.full(len(phase), len(t.coef), np.uint64))
        inverse.append(np.full(len(phase), 1.0 / p))
        expected.append(t.at(phase))
        first += len(t.coef)
    got = looked_up(coef, *(np.concatenate(x) for x in (rows, counts, inverse, phases)), lanes)
    np.testing.assert_array_equal(got, np.concatenate(expected))


@pytest.mark.parametrize("linear", [False, True], ids=["backlash", "linear meshes"])
def test_batch_accelerations_equal_a_numpy_transcription_in_every_contact_state(linear):
    """A batch of 5 (lanes 0-3 in a vector, lane 4 alone) at random states that put meshes in contact,
    in the dead zone and on the back flank: ``kernels.accelerations`` against the model's equations
    written out with numpy, bit for bit, and the contact flags."""
    n_lanes = 5
    runs = [
        _prepare(paper_gearset(0.1 * b), OperatingCondition(700.0, 0.0), SimulationOptions(seed=b))
        for b in range(n_lanes)
    ]
    packed = list(pack_batch([r.model for r in runs], [r.kin for r in runs]))
    n, m = runs[0].model.n_dof, runs[0].model.n_mesh
    packed[15] = np.full(m, linear)  # mesh_linear
    rng = np.random.default_rng(0)
    q, v = 1e-4 * rng.standard_normal(n * n_lanes), 1e-2 * rng.standard_normal(n * n_lanes)
    k, te, dte = (
        rng.uniform(2e8, 6e8, m * n_lanes),
        1e-6 * rng.standard_normal(m * n_lanes),
        rng.standard_normal(m * n_lanes),
    )
    acc, contact = np.empty(n * n_lanes), np.zeros(m * n_lanes, np.int64)
    kernels.accelerations(q, v, acc, k, te, dte, contact, tuple(packed), tuple(range(n_lanes)))

    inv_mass, indptr, indices, lin_k, lin_c, g_idx, g_val = packed[:7]
    mu, backlash, force = (packed[i].reshape(-1, n_lanes) for i in (13, 14, 17))
    Q, V = q.reshape(n, n_lanes), v.reshape(n, n_lanes)
    K, C, G = lin_k.reshape(-1, n_lanes), lin_c.reshape(-1, n_lanes), g_val.reshape(m, -1, n_lanes)
    k, te, dte = k.reshape(m, n_lanes), te.reshape(m, n_lanes), dte.reshape(m, n_lanes)
    expected = force.copy()
    for i in range(n):
        for p in range(indptr[i], indptr[i + 1]):
            expected[i] = expected[i] - (K[p] * Q[indices[p]] + C[p] * V[indices[p]])
    flags = np.zeros((m, n_lanes), np.int64)
    for j in range(m):
        d, dd = G[j, 0] * Q[g_idx[j, 0]], G[j, 0] * V[g_idx[j, 0]]
        for r in range(1, g_idx.shape[1]):
            d, dd = d + G[j, r] * Q[g_idx[j, r]], dd + G[j, r] * V[g_idx[j, r]]
        x = d - te[j]
        front = linear | (x > 0.0)
        back = ~front & (x < 0.0 - backlash[j])
        elastic = np.where(front, x, np.where(back, x + backlash[j], 0.0))
        f = k[j] * elastic + mu[j] * k[j] * (dd - dte[j]) * np.where(front | back, 1.0, 0.0)
        flags[j] = np.where(front, 1, np.where(back, -1, 0))
        for r in range(g_idx.shape[1]):
            expected[g_idx[j, r]] = expected[g_idx[j, r]] - G[j, r] * f
    expected = expected * inv_mass.reshape(n, n_lanes)
    np.testing.assert_array_equal(acc, expected.ravel())
    np.testing.assert_array_equal(contact, flags.ravel())
    assert set(contact.tolist()) == ({1} if linear else {-1, 0, 1})


def test_the_kernels_cache_is_dropped_when_a_file_compiled_into_it_changes(tmp_path):
    """numba checks a cached function's own file only; ``drop_stale_cache`` drops the kernels' index
    when the content of a dependency (simd.py, stiffness_fit.py) changes, and only then: a new
    modification time alone or another module's cache keeps it, and the compiled objects are kept
    for numba to overwrite."""
    dependency = tmp_path / "simd.py"
    dependency.write_text("WIDE = 4\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()

    def fill():
        kernel_files = ("kernels.multistep-300.py311.nbi", "kernels.multistep-300.py311.1.nbc")
        for name in (*kernel_files, "other.f-1.py311.nbi"):
            (cache / name).write_bytes(b"cached")

    fill()
    assert kernels.drop_stale_cache(cache, "kernels", [dependency])  # no record yet: dropped
    assert sorted(p.name for p in cache.iterdir()) == [
        "kernels.dependencies.sha256",
        "kernels.multistep-300.py311.1.nbc",
        "other.f-1.py311.nbi",
    ]
    fill()
    dependency.touch()
    assert not kernels.drop_stale_cache(cache, "kernels", [dependency])  # same content: kept
    assert (cache / "kernels.multistep-300.py311.nbi").exists()
    dependency.write_text("WIDE = 8\n")
    assert kernels.drop_stale_cache(cache, "kernels", [dependency])
    assert not (cache / "kernels.multistep-300.py311.nbi").exists()
    assert (cache / "other.f-1.py311.nbi").exists()
    # the real module recorded its dependencies' digest beside its cache at import
    real = Path(kernels.multistep._cache.cache_path) / "kernels.dependencies.sha256"
    expected = hashlib.sha256(Path(simd.__file__).read_bytes() + Path(stiffness_fit.__file__).read_bytes())
    assert real.read_text() == expected.hexdigest()
