"""The two msd integrators as one linear frame step, and what linearity buys. Pure numpy.

State per channel: ``s = (p, v)``, position in channel units and velocity in channel
units per frame. Both solvers advance one frame as

    s_{n+1} = A s_n + B u_n

with ``u_n`` the target data of step n:

- ``per_frame`` (the paper, SPEC pass 3): ``A = [[1-kappa, 1-d], [-kappa, 1-d]]``,
  ``B = [kappa, kappa]``, ``u_n = x_{n+1}``; constants per frame, tuned at 24 fps.
- ``time``: the spring ``x'' = w^2 (target - x) - 2 zeta w x'`` in seconds
  (``w = 2 pi frequency_hz``), stepped exactly (``time_step``).

Because the step is linear, a loop's periodic steady state is one 2x2 solve
(``periodic_state``), quaternion components can be simulated independently, and a
cascade is just a change of targets.
"""

from __future__ import annotations

import math

from ..lazy import np

PAPER_FPS = 24.0  # the paper's per-frame constants are taken as tuned at this rate (SPEC "Frame-rate")


def per_frame_step(k: float, m: float, d: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the paper's recurrence; its input per step is the target at the new frame."""
    kappa, keep = k / m, 1.0 - d
    return np.array([[1.0 - kappa, keep], [-kappa, keep]]), np.array([[kappa], [kappa]])


def time_constants(k: float, m: float, d: float, fps: float = PAPER_FPS) -> tuple[float, float]:
    """``(frequency_hz, damping_ratio)`` of the continuous spring with the same poles as (k, m, d) at ``fps``.

    The recurrence's eigenvalues z (roots of z^2 - (2 - kappa - d) z + (1 - d)) map to
    s = fps ln z; for a pair s1, s2 of x'' + 2 zeta w x' + w^2 x = 0, w^2 = s1 s2 and
    2 zeta w = -(s1 + s2) (complex pair: underdamped, two real roots: overdamped).
    Same poles means the same free motion sampled at ``fps``: frequency, decay
    rate, overshoot ratio. The responses to a moving target still differ by about
    one frame: the recurrence reacts to x_t within the step that produces p_t
    (transfer function kappa z^2 / (...), a one-frame lead a causal spring cannot have).
    Raises ValueError when a pole is on the negative real axis or at 0 (d >= 1 or
    a very stiff spring: the per-frame motion flips sign each frame or stops at once),
    which no continuous spring reproduces.
    """
    kappa = k / m
    trace, det = 2.0 - kappa - d, 1.0 - d
    disc = trace * trace - 4.0 * det
    if disc < 0.0:  # z = r e^{+-i theta}
        log_r, theta = 0.5 * math.log(det), math.acos(trace / (2.0 * math.sqrt(det)))
        s_sum, s_prod = 2.0 * fps * log_r, fps * fps * (log_r * log_r + theta * theta)
    else:
        z1, z2 = (trace + math.sqrt(disc)) / 2.0, (trace - math.sqrt(disc)) / 2.0
        if not (z1 > 0.0 and z2 > 0.0):
            raise ValueError(f"the per-frame spring has a pole at z = {min(z1, z2):.4g} <= 0")
        s1, s2 = fps * math.log(z1), fps * math.log(z2)
        s_sum, s_prod = s1 + s2, s1 * s2
    if not s_prod > 0.0:
        raise ValueError("the per-frame spring has no stiffness (k = 0)")
    omega = math.sqrt(s_prod)
    return omega / (2.0 * math.pi), -s_sum / (2.0 * omega)


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices; numpy has none)."""
    norm = float(np.abs(a).sum(axis=1).max())
    squarings = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0.0 else 0
    scaled = a / 2.0**squarings  # norm <= 1/2: 20 terms are exact to double precision
    term = out = np.eye(len(a))
    for i in range(1, 20):
        term = term @ scaled / i
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


def time_step(frequency_hz: float, damping_ratio: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of one frame of ``x'' = w^2 (u - x) - 2 zeta w x'``, exact when u is a cubic over the frame.

    Why exact rather than RK4 with sub-steps: between two samples the target is a
    cubic Hermite (``hermite_inputs``), so appending its derivatives (u, u', u'', u''',
    with u'''' = 0) to the state makes the forced spring an autonomous linear
    system, and one frame of it is a single 6x6 matrix exponential, computed once
    per pass. That is the limit of infinitely many sub-steps: no step-size error,
    no stability limit (RK4 needs |w h| below about 2.8), no sub-step count to tune,
    at any frequency and damping. The only approximation left is the target's
    interpolation between frames. Time is in frames inside (w per frame), so the
    velocity is per frame like the per-frame solver's.
    """
    return cubic_driven_step(2.0 * math.pi * frequency_hz / fps, damping_ratio)


def cubic_driven_step(w: float, zeta: float, h: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(A(h), B(h)) of the spring ``x'' = w^2 (u - x) - 2 zeta w x'`` over ``h`` frames (``w`` per frame) driven
    by a cubic given by (u, u', u'', u''') at its start: the top rows of exp(F h), F the 6x6 generator of the
    state (x, x', u, u', u'', u''') (the time solver's frame, h = 1, and ``exact``'s pieces of a frame)."""
    f = np.zeros((6, 6))
    f[0, 1] = 1.0
    f[1, 0], f[1, 1], f[1, 2] = -w * w, -2.0 * zeta * w, w * w
    f[2, 3] = f[3, 4] = f[4, 5] = 1.0
    e = expm(f * h)
    return e[:2, :2], e[:2, 2:]


def _five_point(y: np.ndarray) -> np.ndarray:
    return (y[..., :-4] - 8.0 * y[..., 1:-3] + 8.0 * y[..., 3:-1] - y[..., 4:]) / 12.0


def frame_slopes(values: np.ndarray, cyclic: bool = False) -> np.ndarray:
    """d(values)/d(frame) at every sample of ``values`` (..., frames).

    Five-point central differences (4th order) inside, numpy's second-order
    formulas at the two samples at each end. A loop (``cyclic``: the last sample is
    the first one a period later) wraps around instead, so both ends get the same slope.
    """
    y = np.asarray(values, dtype=np.float64)
    if y.shape[-1] < 2:
        return np.zeros_like(y)
    if cyclic:
        period = y[..., :-1]
        ext = np.concatenate([period[..., -2:], period, period[..., :2]], axis=-1)
        slopes = _five_point(ext)
        return np.concatenate([slopes, slopes[..., :1]], axis=-1)
    slopes = np.gradient(y, axis=-1, edge_order=2 if y.shape[-1] > 2 else 1)
    slopes[..., 2:-2] = _five_point(y)
    return slopes


def hermite_inputs(targets: np.ndarray, cyclic: bool = False) -> np.ndarray:
    """The time solver's inputs: per step n, (u, u', u'', u''') at frame n of the cubic Hermite through the samples.

    ``targets`` (channels, frames) -> (channels, frames - 1, 4). The Hermite uses
    ``frame_slopes``; on smooth curves its error is O(h^4 y^(5)), at a Bezier key
    (where y'' jumps) it is locally O(h^2 |jump in y''|). Measured on the paper's
    scenarios: the 24 fps result differs from the 120 fps one by at most 6e-5 rad
    RMS (Impact, hair); Catmull-Rom tangents would give 1.5e-4.
    """
    y = np.asarray(targets, dtype=np.float64)
    m = frame_slopes(y, cyclic)
    y0, y1, m0, m1 = y[:, :-1], y[:, 1:], m[:, :-1], m[:, 1:]
    c2 = 3.0 * (y1 - y0) - 2.0 * m0 - m1
    c3 = 2.0 * (y0 - y1) + m0 + m1
    return np.stack([y0, m0, 2.0 * c2, 6.0 * c3], axis=-1)


def run(a: np.ndarray, b: np.ndarray, inputs: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """States (channels, steps + 1, 2) from ``initial`` (channels, 2) and ``inputs`` (channels, steps, q)."""
    states = np.empty((inputs.shape[0], inputs.shape[1] + 1, 2))
    states[:, 0] = initial
    for n in range(inputs.shape[1]):
        states[:, n + 1] = states[:, n] @ a.T + inputs[:, n] @ b.T
    return states


def periodic_state(a: np.ndarray, b: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """The initial states (channels, 2) that the loop's inputs bring back to themselves after one period.

    Linear, so solved directly rather than by running periods until the start is
    forgotten: s_N = A^N s_0 + r, where r is where the period ends from rest, and
    s_N = s_0 gives (I - A^N) s_0 = r. A damped spring has |eigenvalues of A| < 1,
    so I - A^N is invertible; lstsq also copes with an undamped spring at resonance.
    """
    rest = run(a, b, inputs, np.zeros((inputs.shape[0], 2)))[:, -1]
    cycle = np.eye(2) - np.linalg.matrix_power(a, inputs.shape[1])
    return np.linalg.lstsq(cycle, rest.T, rcond=None)[0].T
