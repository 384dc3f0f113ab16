"""The streaming kernel behind large batches of JerkPlanner.nodes: equal to numpy's GEMM
on every path (AVX2 and AVX-512, 4 to 6 basis columns, split across threads, misaligned
buffers, fixed and per-row end accelerations), never used where it would be wrong, and
every call without `out=` returns new memory."""

import multiprocessing
import pickle

import numpy as np
import pytest

from jerkocp import JerkPlanner, minimize_jerk
from jerkocp._native import streaming as _streaming
from jerkocp._native.compile import compiler

needs_cc = pytest.mark.skipif(compiler() is None or _streaming._library() is None,
                              reason="no C compiler, or a CPU without AVX2 and FMA")


def case(rng, rows, cols, k=4):
    return rng.normal(size=(rows, k)), rng.normal(size=(k, cols))


def assert_gemm(out, x, mat):
    np.testing.assert_allclose(out, x @ mat, rtol=1e-14, atol=1e-14)


@pytest.fixture
def small_threshold(monkeypatch):
    """Send small outputs through the kernel, so that the tests stay quick."""
    monkeypatch.setattr(_streaming, "STREAM_BYTES", 0)


@needs_cc
@pytest.mark.parametrize("cols", [1, 7, 8, 9, 202, 203, 1024, 1025, 2500])
@pytest.mark.parametrize("k", [4, 5, 6])
def test_kernel_equals_the_gemm(rng, small_threshold, cols, k):
    x, mat = case(rng, 36, cols, k)
    out = np.full((36, cols), np.nan)
    assert _streaming.matmul_rows(x, mat, out)
    assert_gemm(out, x, mat)


@needs_cc
@pytest.mark.parametrize("shift", [1, 3, 5])
def test_kernel_on_a_buffer_not_aligned_to_cache_lines(rng, small_threshold, shift):
    x, mat = case(rng, 30, 202, 5)
    base = np.full(30 * 202 + 8, np.nan)
    out = base[shift:shift + 30 * 202].reshape(30, 202)  # 8 * shift bytes past a line
    assert _streaming.matmul_rows(x, mat, out)
    assert_gemm(out, x, mat)
    assert np.isnan(base[:shift]).all() and np.isnan(base[shift + 30 * 202:]).all()
    aligned = np.empty((30, 202))
    _streaming.matmul_rows(x, mat, aligned)
    np.testing.assert_array_equal(out, aligned)  # the same bits wherever the rows lie


@needs_cc
@pytest.mark.parametrize("workers", [1, 3])  # 3: the cuts fall mid-row and mid-line
def test_kernel_on_one_or_several_threads(rng, small_threshold, monkeypatch, workers):
    monkeypatch.setattr(_streaming, "_workers", lambda: workers)
    x, mat = case(rng, 97, 202, 6)
    out = np.full((97, 202), np.nan)
    assert _streaming.matmul_rows(x, mat, out)
    assert_gemm(out, x, mat)


@needs_cc
@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="no fork")
@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded:DeprecationWarning")
def test_kernel_in_a_forked_child(rng, small_threshold, monkeypatch):
    """The helper threads do not survive fork(): the child must make its own, not
    wait forever on the parent's pool."""
    monkeypatch.setattr(_streaming, "_workers", lambda: 2)
    x, mat = case(rng, 60, 202)
    assert _streaming.matmul_rows(x, mat, np.empty((60, 202)))  # the pool exists
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        out = pool.apply_async(_matmul_in_child, (x, mat)).get(timeout=60)
    assert_gemm(out, x, mat)


def _matmul_in_child(x, mat):
    _streaming.STREAM_BYTES = 0
    _streaming._workers = lambda: 2
    out = np.full((x.shape[0], mat.shape[1]), np.nan)
    assert _streaming.matmul_rows(x, mat, out)
    return out


@needs_cc
@pytest.mark.parametrize("k", [4, 5, 6])
def test_avx2_and_avx512_kernels_give_the_same_bits(rng, k):
    """On an AVX-512 machine the AVX2 kernel is otherwise never run: compare the two."""
    if _streaming._STATE.get("level") != 2:
        pytest.skip("this CPU has no AVX-512")
    cdll = _streaming._STATE["cdll"]
    x, mat = case(rng, 61, 203, k)
    outs = []
    for isa in ("avx2", "avx512"):
        out = np.full((61, 203), np.nan)
        done = _streaming._entry(cdll, isa)(x.ctypes.data, k, mat.ctypes.data, 203,
                                            out.ctypes.data, 0, 61)
        assert done == 0
        outs.append(out)
    assert_gemm(outs[0], x, mat)
    np.testing.assert_array_equal(outs[0], outs[1])


@needs_cc
@pytest.mark.parametrize("k", [3, 7])
def test_kernel_declines_other_column_counts(rng, small_threshold, k):
    x, mat = case(rng, 12, 202, k)
    out = np.full((12, 202), np.nan)
    assert not _streaming.matmul_rows(x, mat, out)
    cdll = _streaming._STATE["cdll"]
    entry = _streaming._entry(cdll, "avx2")  # and the C entry refuses them itself
    assert entry(x.ctypes.data, k, mat.ctypes.data, 202, out.ctypes.data, 0, 12) == -1
    assert np.isnan(out).all()


def test_small_outputs_and_disabled_kernel_decline(rng):
    x, mat = case(rng, 6, 202)
    out = np.full((6, 202), np.nan)
    assert not _streaming.matmul_rows(x, mat, out)  # 9.7 kB: below STREAM_BYTES
    with _streaming.disabled():
        big = np.empty((_streaming.STREAM_BYTES // (8 * 202) + 1, 202))
        assert not _streaming.matmul_rows(np.zeros((big.shape[0], 4)), mat, big)
    assert np.isnan(out).all()


@pytest.mark.parametrize("acc, per_row", [
    ({}, ()),                                                    # 4 basis columns
    ({"a_start": 0.0}, ("a_start",)),                            # 5: a moving start
    ({"a_end": 0.4}, ()),                                        # 5: the default end
    ({"a_start": 0.3, "a_end": -0.2}, ("a_start", "a_end")),     # 6, every row its own
    ({"a_start": [0.5, -1.0, 0.0], "a_end": [1.0, 0.0, 2.0]}, ("a_end",)),
])
def test_planner_nodes_same_with_and_without_the_kernel(rng, small_threshold, acc, per_row):
    p = JerkPlanner(np.cumsum(rng.uniform(0.05, 0.2, 31)), **acc)
    q0, q1, v1 = (rng.normal(size=(5, 4, 3)) for _ in range(3))
    given = {k: rng.normal(size=(5, 4, 3)) for k in per_row}
    fast = p.nodes(q0, q1, 0.0, v1, **given)
    with _streaming.disabled():
        slow = p.nodes(q0, q1, 0.0, v1, **given)
    for f, s in zip(fast, slow, strict=True):
        np.testing.assert_allclose(f, s, rtol=1e-13, atol=1e-13)
    # and both are the optimum of minimize_jerk for one member of the batch
    kw = {**acc, **{k: v[2, 1] for k, v in given.items()}}
    ref = minimize_jerk(p.times, q0[2, 1], q1[2, 1], 0.0, v1[2, 1], **kw)
    np.testing.assert_allclose(fast[0][2, 1], ref(p.times), atol=1e-12)
    np.testing.assert_allclose(fast[1][2, 1], ref.accelerations, atol=1e-10)


def test_nodes_without_out_returns_new_memory_every_call(rng, small_threshold):
    """No hidden reuse: the planner keeps no part of a result, so no later call can
    overwrite one."""
    p = JerkPlanner(np.linspace(0.0, 1.0, 21))
    q0, q1 = rng.normal(size=(2, 8, 6))
    held_q, held_a = p.nodes(q0, q1)
    keep = held_q.copy()
    q, a = p.nodes(q1, q0)
    assert not np.shares_memory(q, held_q)
    np.testing.assert_array_equal(held_q, keep)
    assert set(vars(p)) == set(vars(JerkPlanner(p.times)))  # the planner keeps nothing
    clone = pickle.loads(pickle.dumps(p))  # and pickles as it was built
    np.testing.assert_array_equal(clone.nodes(q0, q1)[0], keep)
