"""The nine trim setpoints (paper eq 4): steady state, per-trim LQR and the affine LTI error model. Pure.

Error coordinates (analytic-risk.md 2.1), in the *reference* body frame:
    e = [u_e, v_e, r_e, x_e, y_e, psi_e],  nu_e = nu - nu_r,  p_e = R(psi_r)' (p - p_r),  psi_e = psi - psi_r.
Control law (2.1): tau = tau_ss - K (e - e_off), with K = [K_nu | K_p | K_psi]; K_p = K_psi = 0 on the
velocity-only trims d..i.  Error dynamics inside a trim are autonomous (2.2) and are linearised at
e_off into  e_dot = A e + c + G w,  G = [I3; 0].

Imperfect state knowledge (`feedback_noise`): onboard the LQR acts on the estimated error, so with
eps = truth - estimate the true error obeys e_dot = A e + c + G w + B K eps.  For an estimator whose error
is orthogonal to its estimate (a Kalman filter in steady state, error covariance P) the true error's
covariance is the estimate's plus P, and it evolves with the noise term  G W G' + B K P + P K' B'  in place
of G W G' (docs/risk-model.md).  P comes from the vessel config's [noise] est_* fields; zero by default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from planner.discretize import Discrete, van_loan, van_loan_exp, van_loan_matrix
from planner.errors import ModelError
from planner.lqr import LqrDesign, design_lqr
from planner.model import VesselModel
from planner.vessel import TRIM_LETTERS, VesselConfig

FloatArray = NDArray[np.float64]


# per trim: cached cell models (13x13 Van Loan matrices, ~1.5 kB) and pieces (~2 kB: Phi keeps its 13x13
# exponential alive); when full a cache is emptied rather than frozen, so that a long mission's replans, which
# keep visiting new cells, neither grow memory nor stop caching (<= ~28 MB a trim)
MAX_CELL_MODELS = 5_000
MAX_PIECES = 10_000

S2 = np.array([[0.0, -1.0], [1.0, 0.0]])  # d/dt R(psi_r)' = -r_r S R(psi_r)'
G_NOISE = np.vstack([np.eye(3), np.zeros((3, 3))])

# letter -> (sign of u_r in units of U, sign of r_r in units of R)   (paper eq 4)
GRID: dict[str, tuple[int, int]] = {
    "a": (1, 1), "b": (1, 0), "c": (1, -1),
    "d": (0, 1), "e": (0, 0), "f": (0, -1),
    "g": (-1, 1), "h": (-1, 0), "i": (-1, -1),
}


@dataclass(frozen=True)
class PointConstants:
    """A trim's constants as Python floats for stat_linearize_point (TrimDesign.point_constants)."""

    model: VesselModel
    nu_r: tuple[float, ...]
    tau_ss: tuple[float, ...]
    e_off: tuple[float, ...]
    K: list[list[float]]
    bK: list[list[float]]           # b K, as error_jacobian computes it
    m: tuple[float, ...]            # model.m
    arm: float                      # B_t[2, 1] = -l_t


@dataclass
class TrimDesign:
    """One setpoint: reference velocity, steady state, LQR, linear error model and its discretisations."""

    letter: str
    nu_r: FloatArray          # reference body velocity [u_r, v_r, r_r]
    nu_ss: FloatArray         # steady state the vessel settles to [u_r, v_ss, r_r]
    tau_ss: FloatArray        # feed-forward thrust [F_x, F_y] (N)
    position_feedback: bool
    K: FloatArray             # 2x6 gain on (e - e_off)
    e_off: FloatArray         # steady error offset [nu_ss - nu_r, 0, 0, 0]
    A: FloatArray             # 6x6 closed-loop error Jacobian at e_off
    c: FloatArray             # affine term f(e_off) - A e_off
    GWG: FloatArray           # noise term: G W G' + B K P + P K' B' (P: estimation error, zero by default)
    lqr: LqrDesign
    h_max: float              # longest single Van Loan piece (2.6 numerics)
    _cache: dict[int, Discrete] = field(default_factory=dict, repr=False)
    _pieces: dict[tuple[tuple[int, ...], int], Discrete] = field(default_factory=dict, repr=False)
    _models: dict[tuple[int, ...], FloatArray] = field(default_factory=dict, repr=False)
    _point: PointConstants | None = field(default=None, repr=False)
    # how often _pieces was emptied: a piece is computed for the first h of its microsecond, so after a clear
    # the same (key, h) may come back with other bits (planner.risk.RiskMemo keys on this count)
    piece_clears: int = field(default=0, repr=False)

    @property
    def u_r(self) -> float:
        return float(self.nu_r[0])

    @property
    def v_r(self) -> float:
        return float(self.nu_r[1])

    @property
    def r_r(self) -> float:
        return float(self.nu_r[2])

    def discrete(self, h: float) -> Discrete:
        """(Phi, g, Q) over h seconds, composed from pieces of at most h_max; cached by microsecond."""
        key = int(round(h * 1e6))
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        n_pieces = max(1, int(np.ceil(h / self.h_max - 1e-9)))
        piece = van_loan(self.A, self.c, self.GWG, h / n_pieces)
        out = piece
        for _ in range(n_pieces - 1):
            out = out.then(piece)
        if len(self._cache) < 4096:
            self._cache[key] = out
        return out

    @staticmethod
    def lin_key(ebar: FloatArray, Sigma: FloatArray) -> tuple[int, ...]:
        """Grid cell of the linearisation point.  The affine model depends only on (nu_e, psi_e) and the
        velocity spread, since f is linear in p_e: cells of 1 mm/s, 2 mrad/s, 2 mrad for the mean and
        2 mm/s, 5 mrad/s for the sd.  (Scalar arithmetic: this runs every propagation step.)"""
        e0, e1, e2, _, _, e5 = ebar.tolist()
        s0, s1, s2 = Sigma.item(0, 0), Sigma.item(1, 1), Sigma.item(2, 2)
        return (round(e0 * 1e3), round(e1 * 1e3), round(e2 * 500.0), round(e5 * 500.0),
                round(math.sqrt(s0 if s0 > 0.0 else 0.0) * 500.0), round(math.sqrt(s1 if s1 > 0.0 else 0.0) * 500.0),
                round(math.sqrt(s2 if s2 > 0.0 else 0.0) * 200.0))

    def piece(self, model: VesselModel, key: tuple[int, ...], h: float) -> Discrete:
        """(Phi, g, Q) over h of the error model relinearised at grid cell `key` (analytic-risk.md 2.7),
        with the quadratic drag statistically linearised over the velocity spread; cached.  A miss runs in
        scalar arithmetic (stat_linearize_point) and one matrix exponential (van_loan's, less its checks)."""
        full = (key, round(h * 1e6))
        hit = self._pieces.get(full)
        if hit is not None:
            return hit
        if h > self.h_max + 1e-9:
            # past h_max the exponential loses accuracy (Q to ~1e-10 relative): compose equal pieces, as
            # discrete() does
            n_pieces = int(math.ceil(h / self.h_max - 1e-9))
            one = self.piece(model, key, h / n_pieces)
            out = one
            for _ in range(n_pieces - 1):
                out = out.then(one)
        else:
            out = van_loan_exp(self._cell_model(model, key), h)
        if len(self._pieces) >= MAX_PIECES:
            self._pieces.clear()
            self.piece_clears += 1
        self._pieces[full] = out
        return out

    def _cell_model(self, model: VesselModel, key: tuple[int, ...]) -> FloatArray:
        """van_loan's M over h = 1 of the affine model of cell `key` (cached)."""
        M1 = self._models.get(key)
        if M1 is None:
            # one affine model per cell, shared by its pieces of every length (the midpoint rule asks for
            # half and whole steps of the same cell); kept as van_loan's M over h = 1
            k0, k1, k2, k3, k4, k5, k6 = key
            A, c = stat_linearize_point(model, self, (k0 / 1e3, k1 / 1e3, k2 / 500.0, 0.0, 0.0, k3 / 500.0),
                                        (k4 / 500.0, k5 / 500.0, k6 / 200.0))
            M1 = van_loan_matrix(np.array(A), np.array(c), self.GWG)
            if len(self._models) >= MAX_CELL_MODELS:
                self._models.clear()     # bounded memory; the cells in use come back at ~25 us each
            self._models[key] = M1
        return M1

    def point_constants(self, model: VesselModel) -> PointConstants:
        """The trim's constants as floats for stat_linearize_point with `model` (cached)."""
        k = self._point
        if k is None or k.model is not model:
            k = PointConstants(model, tuple(self.nu_r.tolist()), tuple(self.tau_ss.tolist()),
                               tuple(self.e_off.tolist()), self.K.tolist(), (model.b @ self.K).tolist(),
                               tuple(model.m.tolist()), float(model.B_t[2, 1]))
            self._point = k
        return k

    def tau(self, e: FloatArray) -> FloatArray:
        """Control law tau = tau_ss - K (e - e_off), vectorised over leading axes of e (..., 6)."""
        return self.tau_ss - (e - self.e_off) @ self.K.T


def error_rhs(model: VesselModel, trim: TrimDesign, e: FloatArray) -> FloatArray:
    """Nonlinear closed-loop error dynamics f(e) inside a trim (2.2), vectorised: e is (..., 6)."""
    nu = trim.nu_r + e[..., 0:3]
    tau = trim.tau(e)
    nu_dot = model.accel(nu, tau)
    pe = e[..., 3:5]
    c, s = np.cos(e[..., 5]), np.sin(e[..., 5])
    u, v = nu[..., 0], nu[..., 1]
    xe_dot = trim.r_r * pe[..., 1] + c * u - s * v - trim.u_r
    ye_dot = -trim.r_r * pe[..., 0] + s * u + c * v - trim.v_r
    return np.concatenate([nu_dot, xe_dot[..., None], ye_dot[..., None], e[..., 2:3]], axis=-1)


def error_jacobian(model: VesselModel, nu_r: FloatArray, r_r: float, e_lin: FloatArray, K: FloatArray,
                   jac_nu: FloatArray | None = None) -> FloatArray:
    """A = df/de at e_lin for the control law with gain K (2.3); `jac_nu` overrides A_nu."""
    nu_bar = nu_r + e_lin[0:3]
    psi = float(e_lin[5])
    c, s = np.cos(psi), np.sin(psi)
    R = np.array([[c, -s], [s, c]])
    A = np.zeros((6, 6))
    bK = model.b @ K
    A[0:3, 0:3] = (model.jac_nu(nu_bar) if jac_nu is None else jac_nu) - bK[:, 0:3]
    A[0:3, 3:6] = -bK[:, 3:6]
    A[3:5, 0:2] = R
    A[3:5, 3:5] = -r_r * S2
    A[3:5, 5] = S2 @ R @ nu_bar[0:2]
    A[5, 2] = 1.0
    return A


def point_velocity_rows(model: VesselModel, trim: TrimDesign, e: tuple[float, ...], sd_nu: tuple[float, ...]
                        ) -> tuple[list[list[float]], tuple[float, float, float], float, float]:
    """The velocity rows of the closed-loop error model at one error e, in scalar arithmetic: the rows of
    A_nu (the drag statistically linearised over sd_nu; zero spread: the plain drag) less b K, the rates
    f_nu = (B_t tau - E[forces]) / m with tau = tau_ss - K (e - e_off), and the velocity (u, v) = nu_r + e."""
    e0, e1, e2, e3, e4, e5 = e
    k = trim.point_constants(model)
    u_r, v_r, r_r = k.nu_r
    u, v, r = u_r + e0, v_r + e1, r_r + e2
    F, J = model.expected_point(u, v, r, *sd_nu)
    b0, b1, b2 = k.bK
    rows = [[J[0][0] - b0[0], J[0][1] - b0[1], J[0][2] - b0[2], -b0[3], -b0[4], -b0[5]],
            [J[1][0] - b1[0], J[1][1] - b1[1], J[1][2] - b1[2], -b1[3], -b1[4], -b1[5]],
            [J[2][0] - b2[0], J[2][1] - b2[1], J[2][2] - b2[2], -b2[3], -b2[4], -b2[5]]]
    o = k.e_off
    d0, d1, d2, d3, d4, d5 = e0 - o[0], e1 - o[1], e2 - o[2], e3 - o[3], e4 - o[4], e5 - o[5]
    K0, K1 = k.K
    t0 = k.tau_ss[0] - (K0[0] * d0 + K0[1] * d1 + K0[2] * d2 + K0[3] * d3 + K0[4] * d4 + K0[5] * d5)
    t1 = k.tau_ss[1] - (K1[0] * d0 + K1[1] * d1 + K1[2] * d2 + K1[3] * d3 + K1[4] * d4 + K1[5] * d5)
    m = k.m
    return rows, ((t0 - F[0]) / m[0], (t1 - F[1]) / m[1], (k.arm * t1 - F[2]) / m[2]), u, v


def stat_linearize_point(model: VesselModel, trim: TrimDesign, e_lin: tuple[float, ...],
                         sd_nu: tuple[float, ...]) -> tuple[list[list[float]], list[float]]:
    """stat_linearize in scalar arithmetic, as the rows of A and the list c: the per-cell path of
    TrimDesign.piece, where numpy on 3- and 6-vectors costs more than the arithmetic.  The same operations
    in the same order as stat_linearize (error_jacobian, error_rhs), up to the rounding of erf, exp and of
    numpy's dot products (a few ulp)."""
    e0, e1, e2, e3, e4, e5 = e_lin
    rows, f_nu, u, v = point_velocity_rows(model, trim, e_lin, sd_nu)
    u_r, v_r, r_r = trim.point_constants(model).nu_r
    cs, sn = math.cos(e5), math.sin(e5)
    A = rows + [[cs, -sn, 0.0, 0.0, r_r, -sn * u - cs * v],
                [sn, cs, 0.0, -r_r, 0.0, cs * u - sn * v],
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]
    # the kinematic rows of error_rhs
    f = f_nu + (r_r * e4 + cs * u - sn * v - u_r, -r_r * e3 + sn * u + cs * v - v_r, e2)
    c = [fi - (a[0] * e0 + a[1] * e1 + a[2] * e2 + a[3] * e3 + a[4] * e4 + a[5] * e5) for fi, a in zip(f, A)]
    return A, c


def stat_linearize(model: VesselModel, trim: TrimDesign, e_lin: FloatArray,
                   sd_nu: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Affine error model e_dot = A e + c around e_lin, with E[drag] over nu ~ N(nu_r + nu_e, sd_nu^2).

    A is the Jacobian (2.3) with the drag slope 2|nu| replaced by E[2|nu|]; c = f_E(e_lin) - A e_lin
    where f_E uses E[|nu| nu].  With sd_nu = 0 this is plain relinearisation at e_lin.
    """
    nu_mean = trim.nu_r + e_lin[0:3]
    A = error_jacobian(model, trim.nu_r, trim.r_r, e_lin, trim.K, jac_nu=model.jac_nu_expected(nu_mean, sd_nu))
    f = error_rhs(model, trim, e_lin)
    tau = trim.tau(e_lin)
    f[0:3] = (model.B_t @ tau - model.forces_expected(nu_mean, sd_nu)) / model.m
    return A, f - A @ e_lin


def steady_sway(model: VesselModel, u: float, r: float) -> tuple[float, FloatArray]:
    """Solve a(nu) nu + b tau = 0 for nu = [u, v, r]: the sideslip v_ss and feed-forward tau_ss (2.4).

    With the thruster at x = -l_t the lateral force F_y sets both sway and yaw, so
    f_r(nu) + l_t f_v(nu) = 0 fixes v; then F_x = f_u, F_y = f_v.
    """
    l_t = model.p.thruster_arm_m

    def resid(v: float) -> float:
        f = model.forces(np.array([u, v, r]))
        return float(f[2] + l_t * f[1])

    if abs(resid(0.0)) < 1e-14:
        v_ss = 0.0
    else:
        lo, hi = -1.0, 1.0
        scale = max(1.0, abs(u) + abs(r))
        while resid(lo * scale) * resid(hi * scale) > 0:
            scale *= 2.0
            if scale > 1e3:
                raise ModelError(f"no steady sideslip for u = {u:g} m/s, r = {r:g} rad/s")
        v_ss = float(brentq(resid, lo * scale, hi * scale, xtol=1e-15, rtol=1e-14))
    f = model.forces(np.array([u, v_ss, r]))
    return v_ss, np.array([f[0], f[1]])


def feedback_noise(b: FloatArray, K: FloatArray, P: FloatArray) -> FloatArray:
    """Noise term of the state estimate's error fed back through the gain: B K P + P K' B', B = [b; 0].

    With u = -K (e - eps) the true error gets the input B K eps.  Split e = e_hat + eps: for an estimator
    in steady state whose error eps (covariance P) is orthogonal to its estimate (Kalman filter), the
    estimate e_hat is driven by the filter's innovations, of intensity F P + P F' + G W G' (the steady
    Riccati equation, F = A + B K the open loop), and Cov(e) = Cov(e_hat) + P.  Then
        d Cov(e)/dt = A Cov(e) + Cov(e) A' + G W G' + B K P + P K' B'
    exactly, so adding this term to G W G' makes the usual propagation predict the true error.  The term
    is symmetric but indefinite; the covariance it propagates stays positive while it starts at or above P
    (the estimator's own covariance at a plan start).  P = 0: zero (perfect state knowledge)."""
    B = np.vstack([b, np.zeros((3, 2))])
    BKP = B @ K @ P
    out: FloatArray = BKP + BKP.T
    return out


def design_trim(cfg: VesselConfig, model: VesselModel, letter: str) -> TrimDesign:
    """Steady state, LQR and linear error model of setpoint `letter`."""
    su, sr = GRID[letter]
    u_r = su * cfg.trims.speed_mps
    r_r = sr * np.deg2rad(cfg.trims.yaw_rate_deg_s)
    v_ss, tau_ss = steady_sway(model, u_r, r_r)
    v_r = v_ss if cfg.trims.reference_sway == "steady" else 0.0
    nu_r = np.array([u_r, v_r, r_r])
    nu_ss = np.array([u_r, v_ss, r_r])
    e_off = np.concatenate([nu_ss - nu_r, np.zeros(3)])
    position_feedback = letter in cfg.lqr.position_feedback and u_r != 0.0
    q = cfg.lqr
    R = np.diag([q.r_fx, q.r_fy])
    A_open = error_jacobian(model, nu_r, r_r, e_off, np.zeros((2, 6)))
    if position_feedback:
        B = np.vstack([model.b, np.zeros((3, 2))])
        Q = np.diag([q.q_u, q.q_v, q.q_r, q.q_x, q.q_y, q.q_psi])
        lqr = design_lqr(A_open, B, Q, R, name=letter)
        K = lqr.K
    else:
        Q = np.diag([q.q_u, q.q_v, q.q_r])
        lqr = design_lqr(A_open[0:3, 0:3], model.b, Q, R, name=letter)
        K = np.hstack([lqr.K, np.zeros((2, 3))])
    A = error_jacobian(model, nu_r, r_r, e_off, K)
    W = cfg.noise.W()
    GWG = G_NOISE @ W @ G_NOISE.T + feedback_noise(model.b, K, cfg.noise.estimation_covariance())
    trim = TrimDesign(
        letter=letter, nu_r=nu_r, nu_ss=nu_ss, tau_ss=tau_ss, position_feedback=position_feedback, K=K,
        e_off=e_off, A=A, c=np.zeros(6), GWG=GWG, lqr=lqr, h_max=1.0,
    )
    trim.c = error_rhs(model, trim, e_off) - A @ e_off
    fastest = float(np.abs(np.linalg.eigvals(A).real).max())
    trim.h_max = min(5.0, 10.0 / fastest) if fastest > 0 else 5.0
    return trim


def force_reachable(fx_n: float, fy_n: float, azimuth_limit_deg: float, reverse_thrust: bool) -> bool:
    """Whether one azimuthing thruster (F = T [cos a, sin a], |a| <= the limit, T >= 0 unless it reverses) can
    produce a body force in the direction of (fx_n, fy_n); a zero force always.  0.01 deg of tolerance."""
    if math.hypot(fx_n, fy_n) < 1e-9:
        return True
    if azimuth_limit_deg >= 180.0:
        return True
    lim = math.radians(azimuth_limit_deg) + math.radians(0.01)
    a = math.atan2(fy_n, fx_n)
    return abs(a) <= lim or (reverse_thrust and abs(math.pi - abs(a)) <= lim)


class TrimLibrary:
    """The trim library T of paper Algorithm 1: all nine setpoint designs for one vessel config."""

    def __init__(self, cfg: VesselConfig) -> None:
        self.cfg = cfg
        self.model = VesselModel(cfg.model)
        self.trims: dict[str, TrimDesign] = {ch: design_trim(cfg, self.model, ch) for ch in TRIM_LETTERS}
        # the setpoints the planner uses (its trims, its aligning turns, the waypoint legs' b) must be within the
        # thruster's reach in the steady state, before any feedback: else every plan would be unflyable
        f_max = cfg.thruster.max_thrust_n
        used = tuple(dict.fromkeys(cfg.planner.trims + cfg.planner.turn_trims + "b"))
        for ch in used:
            need = math.hypot(*self.trims[ch].tau_ss.tolist())
            if need > f_max:
                raise ModelError(
                    f"trim {ch!r} needs {need:.3g} N of steady thrust at [trims] speed_mps {cfg.trims.speed_mps:g}, "
                    f"yaw_rate_deg_s {cfg.trims.yaw_rate_deg_s:g}, more than thruster.max_thrust_n {f_max:g} N: "
                    f"lower the speed or yaw rate, or check the thruster and damping values")
        # ... and in a direction the thruster can push: a trim whose steady force lies outside the azimuth range
        # (or behind it without reverse thrust) is flown saturated, off its reference, so its risk is not the one
        # the planner computed
        th = cfg.thruster

        def reachable(ch: str) -> bool:
            fx, fy = self.trims[ch].tau_ss.tolist()
            return force_reachable(fx, fy, th.azimuth_limit_deg, th.reverse_thrust)

        out = [ch for ch in used if not reachable(ch)]
        if out:
            angle = {ch: math.degrees(math.atan2(self.trims[ch].tau_ss[1], self.trims[ch].tau_ss[0])) for ch in out}
            dirs = ", ".join(f"{ch!r} at {angle[ch]:.0f} deg" for ch in out)
            fits = "".join(ch for ch in TRIM_LETTERS if reachable(ch))
            keys = " and ".join(k for k, letters in (("planner.trims", cfg.planner.trims),
                                                     ("planner.turn_trims", cfg.planner.turn_trims))
                                if any(ch in letters for ch in out))
            raise ModelError(
                f"the thruster cannot push in the steady-force direction of trim{'s' if len(out) > 1 else ''} {dirs} "
                f"(thruster.azimuth_limit_deg {th.azimuth_limit_deg:g}, reverse_thrust "
                f"{'true' if th.reverse_thrust else 'false'}): remove {'them' if len(out) > 1 else 'it'} from "
                f"{keys or 'the trims used'} (trims within reach: {fits!r}), or lower [trims] yaw_rate_deg_s")

    def __getitem__(self, letter: str) -> TrimDesign:
        return self.trims[letter]
