"""The one SX solver for symmetric positive-definite matrices (the mass matrix, in the CasADi
forward dynamics and in the closed loops).

``spd_solve``: ``A^-1 B`` by a root-free LDL^T factorization, ``n^3 / 6`` multiply-adds for the
factor and ``2 n^2`` per right-hand side, one division per column (``-1 / d``) and no square root,
where ``casadi.solve`` / ``casadi.inv`` on a symbolic matrix expand a QR without pivoting / a
cofactor form several times larger (and the QR, on an ill-conditioned mass matrix, cond ~ 1e9 with
many links and high modes, loses digits a symmetric factorization keeps).  Same mathematics as the C
runtime's Cholesky, different rounding (relative differences of order the condition number times
1e-16).
"""

from __future__ import annotations

from typing import Any

__all__ = ["spd_inverse", "spd_solve"]


def _ldl(ca, A):
    """``(N, d, n)`` with ``A = L D L^T``: ``d`` the diagonal of ``D``, ``n[j] = -1 / d[j]`` and
    ``N = -L`` below the diagonal (``N[i][j] = s n[j]``). One division per column, the rest
    multiplications: CasADi folds ``x * (1 / d)`` back into ``x / d`` on construction, but not
    ``x * (-1 / d)``, so the factor carries the negated reciprocal and ``-L``; the signs cancel in the
    products of the solve (one negation per right-hand side is left)."""
    n = A.size1()
    # SX entries, filled below in the order each is needed
    N: list[list[Any]] = [[None] * n for _ in range(n)]
    d: list[Any] = [None] * n
    nr: list[Any] = [None] * n
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s = s - N[j][k] * N[j][k] * d[k]
        d[j] = s
        nr[j] = -1 / s
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s = s - N[i][k] * N[j][k] * d[k]
            N[i][j] = s * nr[j]
    return N, d, nr


def spd_solve(ca, A, B):
    """``A^-1 B`` for symmetric positive-definite ``A`` (only its lower triangle is read)."""
    n = A.size1()
    N, _d, nr = _ldl(ca, A)
    cols = []
    for c in range(B.size2()):
        y = [None] * n
        for i in range(n):  # L y = b
            s = B[i, c]
            for k in range(i):
                s = s + N[i][k] * y[k]
            y[i] = s
        x = [None] * n
        for i in reversed(range(n)):  # D L^T x = y: x_i = y_i / d_i - sum_k L_ki x_k
            s = None
            for k in range(i + 1, n):
                s = N[k][i] * x[k] if s is None else s + N[k][i] * x[k]
            x[i] = -(y[i] * nr[i]) if s is None else s - y[i] * nr[i]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def spd_inverse(ca, A):
    """``A^-1`` for symmetric positive-definite ``A``."""
    return spd_solve(ca, A, ca.SX.eye(A.size1()))
