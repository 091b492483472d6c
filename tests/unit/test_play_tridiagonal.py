"""``play._tridiagonal`` (the auto handles' smoothing solve, Blender's ``BLI_tridiagonal_solve[_cyclic]``) against
numpy's dense solve of the same matrix, built here entry by entry: plain and cyclic, from 1 to 300 unknowns."""

from __future__ import annotations

import numpy as np
import pytest

from overlap_cli.play import _tridiagonal


def dense(a, b, c, cyclic: bool) -> np.ndarray:
    """The system's matrix: row i holds a[i] left of the diagonal, b[i] on it and c[i] right of it; cyclic, the
    row's ends wrap round (a[0] in the last column, c[-1] in the first; with 2 unknowns both land twice)."""
    n = len(b)
    m = np.zeros((n, n))
    for i in range(n):
        m[i, i] += b[i]
        if i > 0 or cyclic:
            m[i, (i - 1) % n] += a[i]
        if i < n - 1 or cyclic:
            m[i, (i + 1) % n] += c[i]
    return m


def system(rng, n: int):
    """A random diagonally dominant system (well conditioned), signs of every kind."""
    a, c = rng.uniform(-1.0, 1.0, n), rng.uniform(-1.0, 1.0, n)
    b = (np.abs(a) + np.abs(c) + rng.uniform(0.2, 2.0, n)) * rng.choice([-1.0, 1.0], n)
    return a, b, c, rng.uniform(-10.0, 10.0, n)


@pytest.mark.parametrize("cyclic", [False, True])
@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 50, 300])
def test_the_linear_time_solve_agrees_with_the_dense_one(n, cyclic):
    rng = np.random.default_rng(1000 * n + cyclic)
    for _ in range(20):
        a, b, c, d = system(rng, n)
        if not cyclic:
            a[0] = c[-1] = 0.0  # (not part of a plain system: the dense matrix has no place for them)
        x = _tridiagonal(a, b, c, d, cyclic)
        expected = np.linalg.solve(dense(a, b, c, cyclic), d)
        np.testing.assert_allclose(x, expected, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(dense(a, b, c, cyclic) @ x, d, rtol=1e-10, atol=1e-10)


def test_a_cyclic_system_with_no_corners_is_the_plain_one():
    rng = np.random.default_rng(7)
    a, b, c, d = system(rng, 9)
    a[0] = c[-1] = 0.0
    np.testing.assert_array_equal(_tridiagonal(a, b, c, d, True), _tridiagonal(a, b, c, d, False))


def test_a_zero_pivot_is_no_solution():
    """As Blender's, the elimination does not pivot: a zero on the way is a failed solve (None), not a crash."""
    a, b, c, d = np.array([0.0, 1.0, 1.0]), np.array([0.0, 1.0, 1.0]), np.array([1.0, 1.0, 0.0]), np.ones(3)
    assert _tridiagonal(a, b, c, d, False) is None
    assert _tridiagonal(np.zeros(1), np.zeros(1), np.zeros(1), np.ones(1), True) is None
