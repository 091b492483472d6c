"""Key counts, MSDeval (paper Eq. 7), loop seam error and lag. Pure (no bpy)."""

from __future__ import annotations

from .lazy import np


def msdeval(processed: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-channel mean over frames of (processed - reference)^2. Inputs (channels, frames), same units."""
    processed = np.asarray(processed, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    return np.mean((processed - reference) ** 2, axis=1)


def mean_or_none(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def seam_error(values: np.ndarray, velocities: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Jump in value and in velocity where a loop wraps from its end back to its start, per channel.

    ``values`` (..., frames) is one period at whole frames, the last sample being
    the same instant of the loop as the first (a loop's first == last key).
    ``velocities`` (same shape, channel units per frame) should be the motion's own,
    e.g. a simulation's velocity state: then a seamless loop scores 0. Without them
    they are estimated with second-order one-sided differences at each end, which
    leave about h^3 y''''/2 on a smooth loop (1e-3 for 0.5 rad over 24 frames):
    good for telling a seam from no seam, not for 1e-4 checks. Returns (|value
    jump| in channel units, |velocity jump| in channel units per frame).
    """
    values = np.asarray(values, dtype=np.float64)
    if velocities is None:
        velocities = np.gradient(values, axis=-1, edge_order=2)
    velocities = np.asarray(velocities, dtype=np.float64)
    return np.abs(values[..., -1] - values[..., 0]), np.abs(velocities[..., -1] - velocities[..., 0])


def lag_frames(processed: np.ndarray, original: np.ndarray, max_lag: int | None = None) -> np.ndarray:
    """How many frames ``processed`` trails ``original``, per channel (NaN where the original does not move).

    The shift (within +-``max_lag`` frames, default any) that maximises the
    cross-correlation of the two curves' frame-to-frame velocities, refined to a
    fraction of a frame by a parabola through the peak and its neighbours. Inputs
    (channels, frames); the correlation is computed with an FFT, zero-padded so it
    does not wrap.
    """
    dp = np.diff(np.atleast_2d(np.asarray(processed, dtype=np.float64)), axis=-1)
    dx = np.diff(np.atleast_2d(np.asarray(original, dtype=np.float64)), axis=-1)
    n = dx.shape[-1]
    reach = n - 1 if max_lag is None else min(max_lag, n - 1)
    size = 1 << (2 * n - 1).bit_length()  # >= 2n (no wrap) and a power of two: pocketfft is slow on large primes
    full = np.fft.irfft(np.conj(np.fft.rfft(dx, size)) * np.fft.rfft(dp, size), size)  # [s] = sum_t dx[t] dp[t+s]
    shifts = np.arange(-reach, reach + 1)
    corr = full[:, shifts % size]
    rows = np.arange(dx.shape[0])
    peak = np.argmax(corr, axis=-1)
    inner = (peak > 0) & (peak < len(shifts) - 1)
    left = corr[rows, np.where(inner, peak - 1, peak)]
    mid = corr[rows, peak]
    right = corr[rows, np.where(inner, peak + 1, peak)]
    curvature = left - 2.0 * mid + right
    refine = inner & (curvature < 0.0)
    out = shifts[peak] + np.where(refine, 0.5 * (left - right) / np.where(refine, curvature, 1.0), 0.0)
    return np.where(np.any(dx != 0.0, axis=-1), out, np.nan)
