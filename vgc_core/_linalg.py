"""Small dense linear algebra for the compiled kernels (3x3 and 4x4 matrices).

Numba's ``np.linalg`` calls LAPACK through SciPy, which costs about a microsecond per
call on matrices this small and adds a dependency; these loops cost tens of
nanoseconds. Everything here writes into caller-provided arrays so that the hot loop
never allocates.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__: list[str] = []  # private to vgc_core


@njit(cache=True, inline="always")
def mm3(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a @ b for 3x3 matrices (out must not alias a or b)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit(cache=True, inline="always")
def mm3_add(a: np.ndarray, b: np.ndarray, scale: float, out: np.ndarray) -> None:
    """out += scale * (a @ b) for 3x3 matrices."""
    for i in range(3):
        for j in range(3):
            out[i, j] += scale * (a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j])


@njit(cache=True, inline="always")
def cholesky_solve(a: np.ndarray, b: np.ndarray, work: np.ndarray, x: np.ndarray) -> bool:
    """Solve a x = b for symmetric positive definite ``a`` (n x n, n small).

    ``work`` (n x n) receives the Cholesky factor. Returns False (x untouched) when
    ``a`` is not numerically positive definite.
    """
    n = a.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= work[i, k] * work[j, k]
            if i == j:
                if s <= 0.0:
                    return False
                work[i, i] = math.sqrt(s)
            else:
                work[i, j] = s / work[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= work[i, k] * x[k]
        x[i] = s / work[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= work[k, i] * x[k]
        x[i] = s / work[i, i]
    return True


@njit(cache=True, inline="always")
def cholesky_factor(a: np.ndarray, work: np.ndarray) -> bool:
    """work = the Cholesky factor L of symmetric positive definite ``a`` (a = L L^T), to
    solve several right-hand sides with ``cholesky_back``; False if ``a`` is not
    numerically positive definite."""
    n = a.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= work[i, k] * work[j, k]
            if i == j:
                if s <= 0.0:
                    return False
                work[i, i] = math.sqrt(s)
            else:
                work[i, j] = s / work[j, j]
    return True


@njit(cache=True, inline="always")
def cholesky_back(work: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """Solve L L^T x = b with the factor from ``cholesky_factor``."""
    n = work.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= work[i, k] * x[k]
        x[i] = s / work[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= work[k, i] * x[k]
        x[i] = s / work[i, i]


@njit(cache=True)
def sym3_eig(a: np.ndarray, w: np.ndarray, v: np.ndarray) -> None:
    """Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations.

    On return ``w`` holds the eigenvalues and the columns of ``v`` the orthonormal
    eigenvectors, so that a = v diag(w) v^T. ``a`` is not modified.
    """
    b00, b01, b02 = a[0, 0], a[0, 1], a[0, 2]
    b11, b12, b22 = a[1, 1], a[1, 2], a[2, 2]
    m = np.empty((3, 3))
    m[0, 0], m[0, 1], m[0, 2] = b00, b01, b02
    m[1, 0], m[1, 1], m[1, 2] = b01, b11, b12
    m[2, 0], m[2, 1], m[2, 2] = b02, b12, b22
    for i in range(3):
        for j in range(3):
            v[i, j] = 1.0 if i == j else 0.0
    scale = abs(b00) + abs(b11) + abs(b22) + 1e-300
    for _sweep in range(30):
        off = abs(m[0, 1]) + abs(m[0, 2]) + abs(m[1, 2])
        if off <= 1e-17 * scale:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                apq = m[p, q]
                if abs(apq) <= 1e-300:
                    continue
                theta = (m[q, q] - m[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):
                    mkp = m[k, p]
                    mkq = m[k, q]
                    m[k, p] = c * mkp - s * mkq
                    m[k, q] = s * mkp + c * mkq
                for k in range(3):
                    mpk = m[p, k]
                    mqk = m[q, k]
                    m[p, k] = c * mpk - s * mqk
                    m[q, k] = s * mpk + c * mqk
                for k in range(3):
                    vkp = v[k, p]
                    vkq = v[k, q]
                    v[k, p] = c * vkp - s * vkq
                    v[k, q] = s * vkp + c * vkq
    for i in range(3):
        w[i] = m[i, i]


@njit(cache=True, inline="always")
def mm4(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a @ b for 4x4 matrices (out must not alias a or b)."""
    for i in range(4):
        for j in range(4):
            out[i, j] = (a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
                         + a[i, 3] * b[3, j])  # fmt: skip


@njit(cache=True, inline="always")
def expm4(a: np.ndarray, out: np.ndarray, c: np.ndarray, t: np.ndarray) -> None:
    """out = exp(a) for a 4x4 matrix: scaling and squaring of a degree-6 Taylor polynomial.

    ``a`` is scaled by 2^-s until its 1-norm is at most 1/8, where the polynomial's
    truncation error is below 1e-10 relative; s squarings undo the scaling. ``c`` and
    ``t`` are 4x4 scratch. The integrator's matrices have real negative eigenvalues
    down to a few thousand (stiff, decaying), so the squarings do not amplify errors.
    """
    norm = 0.0
    for j in range(4):
        s = abs(a[0, j]) + abs(a[1, j]) + abs(a[2, j]) + abs(a[3, j])
        norm = max(norm, s)
    squarings = 0
    scale = 1.0
    while norm * scale > 0.125 and squarings < 60:
        scale *= 0.5
        squarings += 1
    for i in range(4):
        for j in range(4):
            c[i, j] = a[i, j] * scale
            out[i, j] = (1.0 if i == j else 0.0) + c[i, j] / 6.0
    for k in range(5, 0, -1):
        mm4(c, out, t)
        for i in range(4):
            for j in range(4):
                out[i, j] = (1.0 if i == j else 0.0) + t[i, j] / k
    for _ in range(squarings):
        mm4(out, out, t)
        for i in range(4):
            for j in range(4):
                out[i, j] = t[i, j]
