"""Block averages and their standard errors."""

from __future__ import annotations

import numpy as np

__all__ = ["block_mean", "ratio_block_mean", "jackknife"]


def block_mean(values, block, n_blocks):
    """Mean of ``values`` and its standard error by block averaging.

    Parameters
    ----------
    values : (K,) float
        One value per item (e.g. contacts per sphere).
    block : (K,) int
        Block index ``0..n_blocks-1`` of each item (items with a negative index are dropped).
    n_blocks : int

    Returns
    -------
    mean : float
        Mean over all items.
    se : float
        Standard error of the mean from the scatter of the block means (weighted by item
        counts), ``sqrt(n_b/(n_b - 1) Σ w_b² (m_b - m)²)`` with ``w_b = n_items_b / n_items``;
        NaN with fewer than two non-empty blocks.
    """
    values = np.asarray(values, dtype=np.float64)
    block = np.asarray(block)
    keep = block >= 0
    return ratio_block_mean(np.bincount(block[keep], weights=values[keep], minlength=n_blocks),
                            np.bincount(block[keep], minlength=n_blocks).astype(float))


def ratio_block_mean(num, den):
    """Ratio estimate ``Σ num / Σ den`` and its block standard error.

    ``num`` and ``den`` (B,) are per-block sums (e.g. solid volume and region volume, or
    contact counts and sphere counts). The standard error is the linearised (delta-method)
    one, ``sqrt(B/(B-1) Σ_b (num_b - R den_b)²) / Σ den``; NaN for fewer than two blocks with
    ``den > 0``.
    """
    num = np.asarray(num, dtype=np.float64)
    den = np.asarray(den, dtype=np.float64)
    tot = den.sum()
    if tot <= 0:
        return float("nan"), float("nan")
    R = num.sum() / tot
    ok = den > 0
    B = int(ok.sum())
    if B < 2:
        return float(R), float("nan")
    res = num[ok] - R * den[ok]
    return float(R), float(np.sqrt(B / (B - 1) * np.sum(res * res)) / tot)


def jackknife(stat, blocks):
    """Delete-one-block jackknife of a statistic.

    Parameters
    ----------
    stat : callable
        ``stat(mask) -> float`` for a boolean mask over the items.
    blocks : (K,) int
        Block index of each item (negative: never used).

    Returns
    -------
    value : float
        ``stat`` of all items.
    se : float
        Jackknife standard error; NaN with fewer than two blocks.
    """
    blocks = np.asarray(blocks)
    use = blocks >= 0
    value = stat(use)
    ids = np.unique(blocks[use])
    if ids.size < 2:
        return float(value), float("nan")
    loo = np.array([stat(use & (blocks != b)) for b in ids])
    n = ids.size
    return float(value), float(np.sqrt((n - 1) / n * np.sum((loo - loo.mean()) ** 2)))
