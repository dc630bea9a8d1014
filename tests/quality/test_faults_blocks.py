"""The blockwise helpers of the quality checks (issue 15: bounded memory) give exactly what
the whole-array formulas give: the 5-sample running-median residual, the MAD scale, the
quantisation step and the step refinement's running sums."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import median_filter

from vmast.quality import faults


@pytest.fixture(autouse=True)
def small_blocks(monkeypatch):
    monkeypatch.setattr(faults, "_BLOCK", 1000)  # many blocks, odd borders


@pytest.mark.parametrize("n", [1, 2, 5, 999, 1000, 1001, 7777])
def test_residual_blocks_equal_whole_array(n):
    x = np.random.default_rng(n).standard_normal(n)
    whole = x - median_filter(x, size=5, mode="nearest")
    parts = np.concatenate([faults._residual(x, i, min(n, i + 1000)) for i in range(0, n, 1000)])
    assert np.array_equal(parts, whole)
    assert np.array_equal(faults._residual(x, n // 3, n // 3 + 2), whole[n // 3:n // 3 + 2])


def test_robust_std_in_place_equals_mad():
    x = np.random.default_rng(2).standard_normal(4001)
    expect = 1.4826 * np.median(np.abs(x - np.median(x)))
    assert faults._robust_std(x) == expect
    assert faults._robust_std_inplace(x.copy()) == expect


@pytest.mark.parametrize("q", [0.01, 0.25])
def test_quantum_equals_unique_steps(q):
    rng = np.random.default_rng(3)
    x = np.round(rng.standard_normal(5000) / q) * q
    u = np.unique(x)
    assert faults._quantum(x) == float(np.min(np.diff(u)))
    assert faults._quantum(rng.standard_normal(5000)) == 0.0  # continuous: all distinct


def test_refine_step_finds_the_jump_with_block_running_sums():
    rng = np.random.default_rng(4)
    x = 0.01 * rng.standard_normal(12000)
    x[6543:] += 1.0
    b = 500
    L = 2 * b
    c = np.concatenate([[0.0], np.cumsum(x)])
    k = np.arange(6543 - 400 - b, 6543 - 400 + b + 1)
    d = (c[k + L] - c[k]) / L - (c[k] - c[k - L]) / L
    assert faults._refine_step(x, 6543 - 400, b) == int(k[np.argmax(np.abs(d))]) == 6543
