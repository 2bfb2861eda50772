"""Continuous-time LQR design that returns what a caller needs to check it (python-control style). Pure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from planner.errors import ModelError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LqrDesign:
    """u = -K x minimising J = integral (x' Q x + u' R u) dt for x_dot = A x + B u.

    K = R^-1 B' S, with S the stabilising solution of A'S + SA - S B R^-1 B' S + Q = 0.
    `eigs` are the eigenvalues of A - B K; `residual` is the relative Riccati residual.
    """

    K: FloatArray
    S: FloatArray
    eigs: NDArray[np.complex128]
    residual: float


def design_lqr(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, name: str = "") -> LqrDesign:
    """Solve the CARE; raise ModelError if it fails or the closed loop is not stable."""
    try:
        S = sla.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ModelError(f"LQR design for trim {name!r} failed: {exc}") from exc
    S = 0.5 * (S + S.T)
    K = np.linalg.solve(R, B.T @ S)
    res = A.T @ S + S @ A - S @ B @ K + Q
    scale = max(1.0, float(np.abs(Q).max()), float(np.abs(S).max()))
    residual = float(np.abs(res).max()) / scale
    eigs = np.asarray(np.linalg.eigvals(A - B @ K), dtype=np.complex128)
    if not np.all(eigs.real < 0.0) or residual > 1e-6:
        raise ModelError(
            f"LQR design for trim {name!r} is not stabilising (max Re eig {eigs.real.max():.3g}, "
            f"residual {residual:.2g})"
        )
    return LqrDesign(K=K, S=S, eigs=eigs, residual=residual)
