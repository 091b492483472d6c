"""The msd pass's bounds at their edges: the stability region (SPEC pass 3), the cascade's resonance gain, the
Nyquist warning. Each boundary is computed by hand here, not read back from the code."""

from __future__ import annotations

import math

import numpy as np
import pytest
from unit_scenes import euler_curve

from overlap_cli.passes.msd import MsdParams, cascade_gain, spring_chain, stability_problem


def spectral_radius(kappa: float, d: float) -> float:
    """Largest |eigenvalue| of the recurrence's matrix [[1-kappa, 1-d], [-kappa, 1-d]] (SPEC pass 3)."""
    return float(np.abs(np.linalg.eigvals(np.array([[1.0 - kappa, 1.0 - d], [-kappa, 1.0 - d]]))).max())


@pytest.mark.parametrize("d", [0.5, 1.0, 1.5])
def test_the_bound_itself_is_unstable(d):
    """SPEC: stable exactly when 0 < kappa < 4 - 2d, strictly. At kappa = 4 - 2d the matrix has the eigenvalue -1
    (z^2 - (2 - kappa - d) z + (1 - d) = (z + 1)(z + 1 - d)): the motion flips sign each frame forever."""
    kappa = 4.0 - 2.0 * d  # 3, 2 and 1: exact in binary
    assert spectral_radius(kappa, d) == pytest.approx(1.0, abs=1e-12)
    assert stability_problem(kappa, 1.0, d) is not None
    assert stability_problem(2.0 * kappa, 2.0, d) is not None  # k/m, not k
    assert stability_problem(kappa - 1e-9, 1.0, d) is None


def test_no_stiffness_is_outside_the_region():
    """kappa = 0 is the other edge: the eigenvalue 1, no pull back to the target (0 < kappa, strictly)."""
    assert spectral_radius(0.0, 0.5) == pytest.approx(1.0)
    assert stability_problem(0.0, 1.0, 0.5) is not None
    assert stability_problem(1e-9, 1.0, 0.5) is None


def textbook_peak(zeta: float) -> float:
    """Resonance peak of a damped spring's response, 1 / (2 zeta sqrt(1 - zeta^2)), for zeta < 1/sqrt(2)."""
    return 1.0 / (2.0 * zeta * math.sqrt(1.0 - zeta * zeta))


def seconds_spring(zeta: float, **extra) -> MsdParams:
    return MsdParams(solver="time", frequency_hz=2.0, damping_ratio=zeta, **extra)


@pytest.mark.parametrize("zeta", [0.1, 0.5, 0.6, 0.7])
@pytest.mark.parametrize("bones", [2, 5])
def test_cascade_gain_is_the_resonance_peak_through_each_spring_below_the_root(zeta, bones):
    got = cascade_gain(seconds_spring(zeta), bones)
    assert got is not None
    assert got[0] == zeta and got[1] == pytest.approx(textbook_peak(zeta) ** (bones - 1), rel=1e-12)


def test_no_cascade_gain_from_a_damping_ratio_of_one_over_root_two_or_one_bone():
    """At zeta >= 1/sqrt(2) the response has no peak above 1; one bone has nothing below it."""
    assert cascade_gain(seconds_spring(0.5**0.5 + 1e-12), 5) is None
    assert cascade_gain(seconds_spring(1.0), 5) is None
    assert cascade_gain(seconds_spring(0.3), 1) is None


def cascade_warnings(zeta: float, bones: int) -> list[str]:
    curves = [euler_curve(f"b{i}") for i in range(bones)]
    _, _, warnings = spring_chain(curves, np.zeros((bones, 30)), 1, seconds_spring(zeta, mode="cascade"))
    return [w for w in warnings if "compounds the spring's resonance" in w]


@pytest.mark.parametrize("zeta, bones, whips", [
    (0.5, 5, False),  # (2/sqrt(3))^4 = 16/9: below 2
    (0.5, 6, True),  # (2/sqrt(3))^5 = 2.05
    (0.26, 2, False),  # one spring below the root: peak 1.99
    (0.255, 2, True),  # peak 2.03
])
def test_a_cascade_warns_when_the_gain_down_the_chain_passes_two(zeta, bones, whips):
    gain = textbook_peak(zeta) ** (bones - 1)
    assert (gain > 2.0) == whips  # the cases are on the side they say
    assert bool(cascade_warnings(zeta, bones)) == whips


@pytest.mark.parametrize("frequency_hz, warns", [(11.5, False), (12.0, False), (12.5, True), (20.0, True)])
def test_the_nyquist_warning_is_for_frequencies_above_half_the_frame_rate(frequency_hz, warns):
    """At 24 fps whole-frame keys show oscillations up to 12 Hz; above that they alias."""
    _, _, warnings = spring_chain([euler_curve("b")], np.zeros((1, 30)), 0,
                                  MsdParams(solver="time", frequency_hz=frequency_hz, damping_ratio=0.5), 24.0)
    assert any("above half the frame rate" in w for w in warnings) == warns
