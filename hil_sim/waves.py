"""Waves and current: the forces of a sea (hil_sim.sea) on the hull, mean drift, current. Pure.

Frames and conventions (ARCHITECTURE.md): global x north, y east; headings clockwise from north;
body frame x forward, y starboard; yaw moment N positive clockwise (bow to starboard).

* **Wave direction is "coming from"** (the meteorological/oceanographic convention for waves):
  ``direction_from_deg = 0`` is a sea from the north, travelling south.  Internally every
  component carries its propagation ("going to") direction ``theta_i = from + pi``.
* **Current direction is "going to"** (the oceanographic "set"): ``direction_to_deg = 90`` is
  a current flowing east.
* Time enters as integer nanoseconds ``t_ns`` (the sim clock); ``t_s = t_ns * 1e-9``.

Elevation (linear, deep water, long-crested per component; DNV-RP-C205 (2010) sec. 3.2/3.5):

    zeta(t, x, y) = sum_i a_i cos(theta_i(t, x, y)),
    theta_i = omega_i t - k_i (x cos th_i + y sin th_i) + phi_i,   omega_i^2 = g k_i.

First-order (Froude-Krylov) force on a box hull (length L, beam B, draft T) -- the integral of
the undisturbed incident-wave pressure p = rho g a e^{kz} cos(theta) over the hull surface,
written by Gauss as -int grad p dV (Faltinsen, *Sea Loads on Ships and Offshore Structures*,
1990, ch. 3; Fossen, *Handbook of Marine Craft Hydrodynamics*, 2011, sec. 10.2).  With the
body-frame wave numbers kx = k cos(beta), ky = k sin(beta), beta = th_i - psi (beta = 0:
following sea, pi: head sea), D = (1 - e^{-kT}) / k (depth integral, -> T for long waves),
sx = sinc(kx L / 2), sy = sinc(ky B / 2) (sinc s = sin s / s) and Cm the inertia coefficient
(1: pure Froude-Krylov; 1 + Ca approximates diffraction in the Morison sense):

    X = -Cm rho g a D L B kx sx sy sin(theta)                                     (W1)
    Y = -Cm rho g a D L B ky sx sy sin(theta)                                     (W2)
    N =  Cm rho g a D [ky B sy J(kx, L) - kx L sx J(ky, B)] cos(theta)            (W3)
    J(k, L) = int_{-L/2}^{L/2} s sin(k s) ds = 2 sin(kL/2)/k^2 - L cos(kL/2)/k

theta is evaluated at the vessel's own position, so the encounter frequency (Doppler shift of
a moving hull) follows from the trajectory; no u, v argument is needed.  Long-wave limit:
X = rho V (fluid acceleration), N = rho g a T kx ky L B (L^2 - B^2)/12 cos(theta).

Second-order mean drift (Faltinsen 1990 sec. 5.4: a body that reflects a wave of amplitude
a_R feels (rho g / 2) a_R^2 per unit length, along the propagation direction):

    F_drift,i = (rho g / 2) a_i^2 C_d (1 - e^{-2 k_i T}) L_p(beta_i) [cos beta_i, sin beta_i],
    L_p(beta) = L |sin beta| + B |cos beta|                                       (W4)

(1 - e^{-2kT}) is the share of the incident energy flux above the keel, i.e. the most a
wall-sided hull of draft T can reflect; C_d in [0, 1] is a hull-shape factor [R].  The drift
yaw moment is zero for the symmetric box; slowly varying (difference-frequency) drift is
omitted.  For a regular wave (a = H/2) the drift is quadratic in H; first-order forces are linear.

Evaluation cost: per-component force coefficients are tabulated on a heading grid at
construction and interpolated linearly in psi, so a step is a phase update, one cos and one sin
of the N components, and three dot products (see bench numbers in docs/simulator.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil_sim.sea import (
    G_MPS2,
    TWO_PI,
    WAVE_STREAM,
    SeaEstimate,
    WaveComponents,
    deep_water_wavelength_m,
    elevation_m,
    energy_period_ratio,
    estimate_sea,
    irregular_sea,
    jonswap_spectrum,
    pierson_moskowitz_spectrum,
    regular_wave,
    sample_cos2s,
)
from planner.errors import ConfigError
from planner.vessel import VesselConfig

# the sea-state names stay importable from here (hil_sim.sea holds them)
__all__ = ["G_MPS2", "TWO_PI", "WAVE_STREAM", "SeaEstimate", "WaveComponents", "deep_water_wavelength_m", "elevation_m",
           "energy_period_ratio", "estimate_sea", "irregular_sea", "jonswap_spectrum", "pierson_moskowitz_spectrum",
           "regular_wave", "sample_cos2s", "MAX_TABLE_MB", "BoxHull", "ForceParams", "Current", "force_coefficients",
           "Disturbance", "CalmWater", "WaveDisturbance"]

FloatArray = NDArray[np.float64]
MAX_TABLE_MB = 256.0      # memory cap of one WaveDisturbance's heading table



# ----------------------------------------------------------------------------------------------
# Hull, force model, current
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BoxHull:
    """The box the wave forces are integrated over: length L, beam B, draft T (m)."""

    length_m: float
    beam_m: float
    draft_m: float

    @classmethod
    def from_vessel(cls, cfg: VesselConfig, draft_m: float) -> BoxHull:
        return cls(cfg.hull.length_m, cfg.hull.beam_m, draft_m)


@dataclass(frozen=True)
class ForceParams:
    """Coefficients of the wave-force model (W1)-(W4)."""

    rho_kg_m3: float = 1000.0        # towing-tank fresh water; 1025 for sea water
    inertia_coeff: float = 1.0       # Cm: 1 = pure Froude-Krylov
    drift_coeff: float = 0.5         # C_d in (W4), 0..1
    heading_table_size: int = 1440   # psi grid for the tabulated coefficients (0.25 deg)


@dataclass(frozen=True)
class Current:
    """Uniform, steady current: speed (m/s) flowing towards `direction_to_deg` (clockwise from north)."""

    speed_mps: float = 0.0
    direction_to_deg: float = 0.0

    def ne_mps(self) -> tuple[float, float]:
        """Current velocity in the global frame (north, east), m/s."""
        a = math.radians(self.direction_to_deg)
        return self.speed_mps * math.cos(a), self.speed_mps * math.sin(a)

    def body_mps(self, psi_rad: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Current in the body frame (u_c, v_c) for heading(s) psi: R(psi)^T [Vn, Ve] (m/s)."""
        vn, ve = self.ne_mps()
        psi = np.asarray(psi_rad, dtype=np.float64)
        c, s = np.cos(psi), np.sin(psi)
        return vn * c + ve * s, -vn * s + ve * c


def _sinc(x: FloatArray) -> FloatArray:
    return np.sinc(x / math.pi)  # numpy's sinc is sin(pi x)/(pi x)


def _j_moment(k: FloatArray, length: float) -> FloatArray:
    """J(k, L) = int_{-L/2}^{L/2} s sin(k s) ds; series k L^3/12 - k^3 L^5/480 for small |k L|."""
    h = 0.5 * length
    small = np.abs(k * length) < 0.02
    ks = np.where(small, 1.0, k)
    closed = 2.0 * np.sin(ks * h) / ks**2 - length * np.cos(ks * h) / ks
    series = k * length**3 / 12.0 - k**3 * length**5 / 480.0
    return np.where(small, series, closed)


def force_coefficients(comp: WaveComponents, hull: BoxHull, params: ForceParams,
                       psi_rad: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Exact (W1)-(W4) coefficients for headings psi (shape (P,)): X_i = SX sin(theta_i),
    Y_i = SY sin(theta_i), N_i = CN cos(theta_i), each (P, N) in N or N m; and the mean drift (P, 3)."""
    psi = np.atleast_1d(np.asarray(psi_rad, dtype=np.float64))[:, None]
    k, a = comp.k_rad_m[None, :], comp.amplitude_m[None, :]
    L, B, T = hull.length_m, hull.beam_m, hull.draft_m
    beta = comp.to_rad[None, :] - psi
    cb, sb = np.cos(beta), np.sin(beta)
    kx, ky = k * cb, k * sb
    with np.errstate(divide="ignore", invalid="ignore"):
        D = np.where(k * T < 1e-8, T, -np.expm1(-k * T) / np.where(k > 0, k, 1.0))
    sx, sy = _sinc(kx * L / 2.0), _sinc(ky * B / 2.0)
    rg = params.inertia_coeff * params.rho_kg_m3 * G_MPS2 * a * D
    SX = -rg * L * B * kx * sx * sy
    SY = -rg * L * B * ky * sx * sy
    CN = rg * (ky * B * sy * _j_moment(kx, L) - kx * L * sx * _j_moment(ky, B))
    fd = (0.5 * params.rho_kg_m3 * G_MPS2 * params.drift_coeff * a**2 * -np.expm1(-2.0 * k * T)
          * (L * np.abs(sb) + B * np.abs(cb)))
    drift = np.stack([np.sum(fd * cb, axis=1), np.sum(fd * sb, axis=1), np.zeros(psi.shape[0])], axis=1)
    return SX, SY, CN, drift


# ----------------------------------------------------------------------------------------------
# Disturbances the plant calls
# ----------------------------------------------------------------------------------------------


class Disturbance(Protocol):
    """What the plant needs each step.  Forces are body-frame (N, N, N m) on the hull at the given
    poses (scalars or arrays of equal shape: one entry per vessel); the current is applied by the
    plant as a relative velocity nu_r = nu - [u_c, v_c, 0] in the damping terms."""

    def forces(self, t_ns: int, x_m: ArrayLike, y_m: ArrayLike,
               psi_rad: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]: ...

    def elevation(self, t_ns: int, x_m: ArrayLike, y_m: ArrayLike) -> FloatArray: ...

    def current_ne_mps(self, t_ns: int) -> tuple[float, float]: ...

    def extra_forces(self, t_ns: int, pos_m: ArrayLike, psi_rad: ArrayLike) -> FloatArray: ...


@dataclass(frozen=True)
class CalmWater:
    """No waves; optionally a current."""

    current: Current = field(default_factory=Current)

    def forces(self, t_ns: int, x_m: ArrayLike, y_m: ArrayLike,
               psi_rad: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        shape = np.broadcast_shapes(np.shape(x_m), np.shape(y_m), np.shape(psi_rad))
        if not shape:
            return 0.0, 0.0, 0.0  # type: ignore[return-value]
        return np.zeros(shape), np.zeros(shape), np.zeros(shape)

    def elevation(self, t_ns: int, x_m: ArrayLike, y_m: ArrayLike) -> FloatArray:
        shape = np.broadcast_shapes(np.shape(x_m), np.shape(y_m))
        return np.zeros(shape) if shape else 0.0  # type: ignore[return-value]

    def current_ne_mps(self, t_ns: int) -> tuple[float, float]:
        return self.current.ne_mps()

    def extra_forces(self, t_ns: int, pos_m: ArrayLike, psi_rad: ArrayLike) -> FloatArray:
        return np.zeros((np.shape(psi_rad) or (1,)) + (3,))


class WaveDisturbance:
    """Waves (first-order forces W1-W3 + mean drift W4) and a current, for one or many vessels.

    Per-component coefficients are tabulated on `heading_table_size` headings and interpolated
    linearly in psi (relative error ~ (k L dpsi)^2 / 8 for the shortest waves; `exact_forces`
    evaluates the formulas directly and is the oracle in the tests).
    """

    def __init__(self, comp: WaveComponents, hull: BoxHull, params: ForceParams | None = None,
                 current: Current | None = None) -> None:
        self.comp, self.hull = comp, hull
        self.params = params if params is not None else ForceParams()
        self.current = current if current is not None else Current()
        n_psi = int(self.params.heading_table_size)
        if n_psi < 8:
            raise ConfigError(f"the heading table needs at least 8 entries, got {n_psi}")
        table_mb = (n_psi + 1) * 3 * (2 * comp.n + 1) * 8 / 1e6
        if table_mb > MAX_TABLE_MB:
            raise ConfigError(f"{comp.n} wave components on {n_psi} headings need a {table_mb:.0f} MB force table "
                              f"(limit {MAX_TABLE_MB:.0f} MB): use fewer components or a smaller heading table")
        self._dpsi = TWO_PI / n_psi
        self._n_psi = n_psi
        n = comp.n
        # Row j of the table, dotted with the basis b = [sin theta (N), cos theta (N), 1], gives
        # (X, Y, N) at heading j * dpsi; the last row repeats the first so j + 1 needs no modulo.
        grid = np.arange(n_psi + 1) * self._dpsi
        SX, SY, CN, drift = force_coefficients(comp, hull, self.params, grid)
        tab = np.zeros((n_psi + 1, 3, 2 * n + 1))
        tab[:, 0, :n], tab[:, 1, :n], tab[:, 2, n:2 * n] = SX, SY, CN
        tab[:, :, 2 * n] = drift
        self._tab = tab
        # theta = [omega, phi, k_n, k_e] . [t, 1, -x, -y]
        self._kp = np.ascontiguousarray(np.stack(
            [comp.omega_rad_s, comp.phase_rad, comp.k_rad_m * np.cos(comp.to_rad),
             comp.k_rad_m * np.sin(comp.to_rad)], axis=1))
        self._b = np.ones(2 * n + 1)
        self._n = n
        self._a = comp.amplitude_m

    def _phase(self, t_ns: int, x: FloatArray, y: FloatArray) -> FloatArray:
        t_s = t_ns * 1e-9
        kp = self._kp
        th: FloatArray = kp[:, 0] * t_s + kp[:, 1] - (np.multiply.outer(x, kp[:, 2]) + np.multiply.outer(y, kp[:, 3]))
        return th

    def elevation(self, t_ns: int, x_m: ArrayLike, y_m: ArrayLike) -> FloatArray:
        """Wave elevation zeta (m) at the given positions."""
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64))
        return np.cos(self._phase(t_ns, x, y)) @ self._a

    def forces(self, t_ns: int, x_m: ArrayLike, y_m: ArrayLike,
               psi_rad: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Body-frame surge force X (N), sway force Y (N), yaw moment N (N m): (W1)-(W4) at the poses.

        Scalars in give floats out (the fast one-vessel path); arrays in give arrays of their shape.
        """
        if isinstance(psi_rad, float | int) and isinstance(x_m, float | int) and isinstance(y_m, float | int):
            return self.forces_one(t_ns, float(x_m), float(y_m), float(psi_rad))
        x, y, psi = np.broadcast_arrays(np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64),
                                        np.asarray(psi_rad, dtype=np.float64))
        th = self._phase(t_ns, x, y)
        b = np.concatenate((np.sin(th), np.cos(th), np.ones(th.shape[:-1] + (1,))), axis=-1)
        f = (psi % TWO_PI) / self._dpsi
        j = np.minimum(f.astype(np.intp), self._n_psi - 1)
        w = f - j
        F0 = np.einsum("...dn,...n->...d", self._tab[j], b)
        F1 = np.einsum("...dn,...n->...d", self._tab[j + 1], b)
        F = F0 + w[..., None] * (F1 - F0)
        return F[..., 0], F[..., 1], F[..., 2]

    def extra_forces(self, t_ns: int, pos_m: ArrayLike, psi_rad: ArrayLike) -> FloatArray:
        """(X, Y, N) as an (n, 3) array for positions pos_m (n, 2) [north, east] and headings (n,):
        the plant's generalised disturbance force `extra`."""
        pos = np.asarray(pos_m, dtype=np.float64).reshape(-1, 2)
        psi = np.asarray(psi_rad, dtype=np.float64).reshape(-1)
        if psi.size <= 4:   # a few vessels (lockstep): the one-vessel path is cheaper than the gathers
            p, h = pos.tolist(), psi.tolist()
            return np.array([self.forces_one(t_ns, p[i][0], p[i][1], h[i]) for i in range(len(h))])
        th = self._phase(t_ns, pos[:, 0], pos[:, 1])
        b = np.concatenate((np.sin(th), np.cos(th), np.ones((th.shape[0], 1))), axis=1)
        f = (psi % TWO_PI) / self._dpsi
        j = np.minimum(f.astype(np.intp), self._n_psi - 1)
        w = (f - j)[:, None]
        F0 = np.einsum("mdn,mn->md", self._tab[j], b)
        F1 = np.einsum("mdn,mn->md", self._tab[j + 1], b)
        out: FloatArray = F0 + w * (F1 - F0)
        return out

    def forces_one(self, t_ns: int, x_m: float, y_m: float, psi_rad: float) -> tuple[float, float, float]:
        """`forces` for one vessel given as Python floats (about 5-8 us; see docs/simulator.md)."""
        n, b = self._n, self._b
        th = self._kp @ (t_ns * 1e-9, 1.0, -x_m, -y_m)
        np.sin(th, out=b[:n])
        np.cos(th, out=b[n:2 * n])
        f = (psi_rad % TWO_PI) / self._dpsi
        j = min(int(f), self._n_psi - 1)
        w = f - j
        (x0, y0, n0), (x1, y1, n1) = (self._tab[j:j + 2] @ b).tolist()
        return x0 + w * (x1 - x0), y0 + w * (y1 - y0), n0 + w * (n1 - n0)

    def exact_forces(self, t_ns: int, x_m: float, y_m: float, psi_rad: float) -> tuple[float, float, float]:
        """(W1)-(W4) evaluated directly, without the heading table (slow; the tests' oracle)."""
        SX, SY, CN, drift = force_coefficients(self.comp, self.hull, self.params, [psi_rad])
        th = self._kp @ (t_ns * 1e-9, 1.0, -x_m, -y_m)
        s, c = np.sin(th), np.cos(th)
        return (float(SX[0] @ s + drift[0, 0]), float(SY[0] @ s + drift[0, 1]),
                float(CN[0] @ c + drift[0, 2]))

    def force_amplitudes(self, psi_rad: float) -> FloatArray:
        """|X|, |Y|, |N| amplitudes (N, N, N m) of each component at heading psi, shape (3, N): the input of a
        linear (RAO) prediction of the wave-induced motion; X, Y are in phase with sin theta, N with cos."""
        SX, SY, CN, _ = force_coefficients(self.comp, self.hull, self.params, [psi_rad])
        out: FloatArray = np.abs(np.stack([SX[0], SY[0], CN[0]]))
        return out

    def mean_drift(self, psi_rad: float) -> tuple[float, float, float]:
        """The mean (second-order) part of `forces` at heading psi: (X, Y, N) in N, N, N m."""
        d = force_coefficients(self.comp, self.hull, self.params, [psi_rad])[3][0]
        return float(d[0]), float(d[1]), float(d[2])

    def current_ne_mps(self, t_ns: int) -> tuple[float, float]:
        """The current (north, east) in m/s; steady, so t_ns is unused."""
        return self.current.ne_mps()
