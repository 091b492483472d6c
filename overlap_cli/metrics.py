"""Key counts and MSDeval (paper Eq. 7). Pure (no bpy)."""

from __future__ import annotations

import numpy as np


def msdeval(processed: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-channel mean over frames of (processed - reference)^2. Inputs (channels, frames), same units."""
    processed = np.asarray(processed, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    return np.mean((processed - reference) ** 2, axis=1)


def mean_or_none(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None
