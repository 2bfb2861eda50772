"""Exact discretisation of an affine LTI error model over a step h (analytic-risk.md 2.6): one matrix
exponential (Van Loan) gives the transition Phi, the affine term g and the noise covariance Q. Pure.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

try:  # scipy.linalg.expm's own Pade steps: its bandwidth test and input checks are half its cost at 13x13
    from scipy.linalg._matfuncs_expm import pade_UV_calc as _pade_uv
    from scipy.linalg._matfuncs_expm import pick_pade_structure as _pade_pick
except ImportError:  # pragma: no cover - a scipy without them: the public expm
    _pade_uv = _pade_pick = None

FloatArray = NDArray[np.float64]


def _fast_expm_works() -> bool:
    """The private Pade steps, called as van_loan_exp calls them, give this scipy's expm on a general
    13x13 test matrix.  Checked once at import: a scipy whose private functions changed their signature
    or behaviour falls back to the public expm instead of failing or drifting."""
    if _pade_pick is None or _pade_uv is None:
        return False
    M = 0.5 * np.sin(np.arange(169.0)).reshape(13, 13)
    try:
        Am = np.empty((5, 13, 13))
        Am[0] = M
        m, s = _pade_pick(Am)
        if not (m >= 0 and _pade_uv(Am, m) == 0):
            return False
        F = Am[0].copy()
        for _ in range(s):
            F = F @ F
        return bool(np.allclose(F, sla.expm(M), rtol=1e-12, atol=1e-14))
    except Exception:  # noqa: BLE001 - any failure of a private API means: do not use it
        return False


FAST_EXPM = _fast_expm_works()


@dataclass(frozen=True)
class Discrete:
    """Exact discretisation over h: ebar+ = Phi ebar + g,  Sigma+ = Phi Sigma Phi' + Q (2.6)."""

    h: float
    Phi: FloatArray
    g: FloatArray
    Q: FloatArray
    PhiT: FloatArray = field(init=False, repr=False, compare=False)   # Phi.T, the view made once

    def __post_init__(self) -> None:
        object.__setattr__(self, "PhiT", self.Phi.T)

    def then(self, other: Discrete) -> Discrete:
        """This piece followed by `other`."""
        P2 = other.Phi
        Q = P2 @ self.Q @ P2.T + other.Q
        return Discrete(self.h + other.h, P2 @ self.Phi, P2 @ self.g + other.g, 0.5 * (Q + Q.T))


def van_loan(A: FloatArray, c: FloatArray, GWG: FloatArray, h: float) -> Discrete:
    """One exact piece (2.6) from a single matrix exponential of

        M = [[-A, G W G', 0], [0, A', 0], [0, c', 0]] h   ->   expm(M) = [[., F12, 0], [0, F22, 0], [0, g', 1]]

    with Phi = F22' (transition), Q = Phi F12 (Van Loan) and g' = c' int_0^h e^{A's} ds, i.e.
    g = int_0^h e^{As} ds c (the affine term; exact also for singular A)."""
    return _discrete_from(np.asarray(sla.expm(van_loan_matrix(A, c, GWG) * h), dtype=float), h)


def van_loan_matrix(A: FloatArray, c: FloatArray, GWG: FloatArray) -> FloatArray:
    """van_loan's M over h = 1 (M h is van_loan's M bit for bit: each block scaled by h)."""
    n = A.shape[0]
    M = np.zeros((2 * n + 1, 2 * n + 1))
    M[:n, :n] = -A
    M[:n, n:2 * n] = GWG
    M[n:2 * n, n:2 * n] = A.T
    M[2 * n, n:2 * n] = c
    return M


def _discrete_from(F: FloatArray, h: float) -> Discrete:
    """(Phi, g, Q) over h from the exponential F of van_loan's M: Phi = F22', Q = Phi F12, g' = F[2n, n:2n]."""
    n = (F.shape[0] - 1) // 2
    Phi = F[n:2 * n, n:2 * n].T
    Q = Phi @ F[:n, n:2 * n]
    return Discrete(h, Phi, F[2 * n, n:2 * n].copy(), 0.5 * (Q + Q.T))


def van_loan_exp(M1: FloatArray, h: float) -> Discrete:
    """van_loan from its M over h = 1 (M1 h is van_loan's M bit for bit, and so is the result).

    expm(M) runs scipy.linalg.expm's steps for a general matrix (scaled Pade, then squaring) without the
    test for a triangular or diagonal one, which this M never is: -A h holds A[5, 2] h = h below the
    diagonal and A' h holds cos(psi_e) h, sin(psi_e) h above it."""
    n = 6
    F: FloatArray | None = None
    if FAST_EXPM:
        Am = np.empty((5, 2 * n + 1, 2 * n + 1))   # expm's scratch: Am[0] = M in, expm(M) out (s = 0)
        np.multiply(M1, h, out=Am[0])
        m, s = _pade_pick(Am)
        if m >= 0 and _pade_uv(Am, m) == 0:
            F = Am[0].copy()                       # not a view: the cached piece keeps no scratch alive
            for _ in range(s):
                F = F @ F
    if F is None:  # pragma: no cover - no such scipy, or an allocation/LAPACK failure that expm reports
        F = np.asarray(sla.expm(M1 * h), dtype=float)
    return _discrete_from(F, h)
