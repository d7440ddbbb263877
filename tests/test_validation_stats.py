"""validation.lib.stats: block means, ratio estimates and the jackknife, against hand-computed
values, naive twins written from the formulas, and the coverage of their error bars."""

import math

import numpy as np
import pytest

from validation.lib.stats import block_mean, jackknife, ratio_block_mean


def naive_block_mean(values, block):
    """The docstring's formula, block by block."""
    ids = sorted({int(b) for b in block if b >= 0})
    items = [(v, int(b)) for v, b in zip(values, block) if b >= 0]
    n = len(items)
    m = sum(v for v, _ in items) / n
    nb = len(ids)
    if nb < 2:
        return m, math.nan
    s = 0.0
    for b in ids:
        vb = [v for v, bb in items if bb == b]
        w = len(vb) / n
        s += w * w * (sum(vb) / len(vb) - m) ** 2
    return m, math.sqrt(nb / (nb - 1) * s)


def test_block_mean_known_values():
    m, se = block_mean([1.0, 2.0, 3.0, 4.0], [0, 0, 1, 1], 2)
    # block means 1.5 and 3.5 around 2.5: sqrt(2/1 * (0.25 * 1 + 0.25 * 1)) = 1
    assert (m, se) == (2.5, 1.0)
    # unequal blocks: means 1 (one item) and 3 (three items), m = 2.5, w = 1/4, 3/4
    m, se = block_mean([1.0, 2.0, 3.0, 4.0], [0, 1, 1, 1], 2)
    assert m == 2.5 and se == pytest.approx(math.sqrt(2 * (1 / 16 * 2.25 + 9 / 16 * 0.25)), rel=1e-15)


def test_block_mean_drops_negative_blocks_and_ignores_empty_ones():
    values = [1.0, 2.0, 3.0, 4.0, 100.0]
    m, se = block_mean(values, [0, 0, 3, 3, -1], 5)  # blocks 1, 2 and 4 empty, the 100 dropped
    assert (m, se) == (2.5, 1.0)
    m, se = block_mean([1.0, 2.0, 100.0], [2, 2, -1], 4)
    assert m == 1.5 and math.isnan(se)


@pytest.mark.parametrize("seed", range(5))
def test_block_mean_matches_the_formula(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 300))
    values = rng.normal(size=k) * 3 + 1
    block = rng.integers(-1, 7, size=k)
    m, se = block_mean(values, block, 7)
    m0, se0 = naive_block_mean(values, block)
    assert m == pytest.approx(m0, rel=1e-12, abs=1e-12)
    assert (math.isnan(se) and math.isnan(se0)) or se == pytest.approx(se0, rel=1e-12)


def test_equal_blocks_se_is_the_standard_error_of_the_block_means():
    rng = np.random.default_rng(1)
    values = rng.random(120)
    block = np.repeat(np.arange(8), 15)
    m, se = block_mean(values, block, 8)
    bm = values.reshape(8, 15).mean(axis=1)
    assert se == pytest.approx(bm.std(ddof=1) / math.sqrt(8), rel=1e-12)
    # the delete-one-block jackknife of a mean with equal blocks is the same number
    v, se_j = jackknife(lambda mask: values[mask].mean(), block)
    assert v == pytest.approx(m, rel=1e-15) and se_j == pytest.approx(se, rel=1e-12)


def test_error_bars_cover_the_true_mean():
    """Independent items: |mean - μ| < 2 se in about 95 % of the samples (with 10 blocks the
    t quantile is 2.26, so the expected coverage is 93 %; 400 samples: ±3 % at 2.5 σ)."""
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(400):
        values = rng.exponential(2.0, 500)
        m, se = block_mean(values, rng.integers(0, 10, 500), 10)
        hits += abs(m - 2.0) < 2 * se
    assert 0.90 <= hits / 400 <= 0.96


def test_ratio_block_mean():
    R, se = ratio_block_mean([1.0, 3.0], [1.0, 1.0])
    assert (R, se) == (2.0, 1.0)  # residuals -1, 1: sqrt(2 * 2) / 2
    R, se = ratio_block_mean([2.0, 4.0, 6.0, 0.0], [1.0, 2.0, 3.0, 0.0])  # exact ratio; a zero-den block
    assert (R, se) == (2.0, 0.0)
    R, se = ratio_block_mean([2.0, 5.0], [0.5, 0.0])
    assert R == 14.0 and math.isnan(se)  # one block with den > 0
    R, se = ratio_block_mean([1.0, 2.0], [0.0, 0.0])
    assert math.isnan(R) and math.isnan(se)
    # the naive twin: delta-method residuals
    rng = np.random.default_rng(3)
    den = rng.uniform(1, 2, 9)
    num = den * 0.6 + rng.normal(scale=0.05, size=9)
    R, se = ratio_block_mean(num, den)
    R0 = sum(num) / sum(den)
    se0 = math.sqrt(9 / 8 * sum((a - R0 * b) ** 2 for a, b in zip(num, den))) / sum(den)
    assert R == pytest.approx(R0, rel=1e-14) and se == pytest.approx(se0, rel=1e-12)


def test_jackknife_of_a_nonlinear_statistic():
    rng = np.random.default_rng(4)
    x = rng.normal(size=90)
    blocks = np.repeat(np.arange(-1, 5), 15)  # block -1 never used

    def var(mask):
        return float(np.var(x[mask]))

    v, se = jackknife(var, blocks)
    assert v == var(blocks >= 0)
    loo = [var((blocks >= 0) & (blocks != b)) for b in range(5)]
    mean = sum(loo) / 5
    assert se == pytest.approx(math.sqrt(4 / 5 * sum((t - mean) ** 2 for t in loo)), rel=1e-12)
    v, se = jackknife(var, np.where(blocks >= 0, 2, -1))
    assert v == var(blocks >= 0) and math.isnan(se)
