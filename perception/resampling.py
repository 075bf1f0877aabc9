"""Low-variance (systematic) resampling of particle weights (Thrun et al., Probabilistic Robotics)."""

from __future__ import annotations

import numpy as np


def normalized_weights(log_weight: np.ndarray) -> np.ndarray:
    """Weights (P,) summing to 1 from log-weights (P,), stable for large magnitudes; -inf is zero."""
    lw = np.asarray(log_weight, dtype=np.float64)
    finite = np.isfinite(lw)
    if not np.any(finite):
        return np.full(lw.shape, 1.0 / lw.size)
    w = np.zeros_like(lw)
    w[finite] = np.exp(lw[finite] - lw[finite].max())
    return w / w.sum()


def systematic_resample(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Indices (n,) drawn with one uniform offset and n equal strides through the cumulative weights.

    Unbiased: the expected count of index i is n * w_i, with variance below multinomial resampling.
    `weights` (P,) non-negative, not all zero (normalised here).
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1 or w.size == 0 or np.any(w < 0) or not np.all(np.isfinite(w)) or w.sum() <= 0:
        raise ValueError("weights must be a non-empty vector of non-negative finite numbers, not all zero")
    n = w.size if n is None else int(n)
    cdf = np.cumsum(w / w.sum())
    cdf[-1] = 1.0
    positions = (rng.random() + np.arange(n)) / n
    return np.searchsorted(cdf, positions, side="right").clip(0, w.size - 1)


def effective_sample_size(weights: np.ndarray) -> float:
    """1 / sum(w^2) of normalised weights: P for uniform weights, 1 for a single survivor."""
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    return float(1.0 / np.sum(w * w))
