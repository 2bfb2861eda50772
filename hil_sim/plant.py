"""The nonlinear 3-DOF plant, vectorised over many vessels, and the azimuthing thruster actuator.

The same equations as planner.model.VesselModel (paper eqs 1-2), integrated at a fixed step:
the deterministic part by the midpoint rule (RK2), the velocity noise by Euler-Maruyama with the
repo's spectral-density convention (N(0, W h) per step, analytic-risk.md 1.4).  Its parameters may
differ from the planner's so that model mismatch can be tested.  Heading is kept unwrapped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.model import VesselModel
from planner.vessel import ModelParams, ThrusterParams

FloatArray = NDArray[np.float64]


@dataclass
class PlantState:
    """State of n vessels: body velocities nu (n, 3), position (n, 2) north/east, heading (n,) unwrapped."""

    nu: FloatArray
    pos: FloatArray
    psi: FloatArray

    def copy(self) -> PlantState:
        return PlantState(self.nu.copy(), self.pos.copy(), self.psi.copy())


class Plant:
    """x_dot = f(x, tau) + noise for n vessels at once; `step` advances all of them by h seconds."""

    def __init__(self, model: ModelParams, W: FloatArray, n: int, rng: np.random.Generator) -> None:
        self.model = VesselModel(model)
        self.sqrtW = np.sqrt(np.diag(W))
        self.n = n
        self.rng = rng
        self.state = PlantState(np.zeros((n, 3)), np.zeros((n, 2)), np.zeros(n))

    def reset(self, nu: FloatArray, pos: FloatArray, psi: FloatArray) -> None:
        self.state = PlantState(np.broadcast_to(nu, (self.n, 3)).astype(float).copy(),
                                np.broadcast_to(pos, (self.n, 2)).astype(float).copy(),
                                np.broadcast_to(psi, (self.n,)).astype(float).copy())

    def _deriv(self, nu: FloatArray, psi: FloatArray, force: FloatArray,
               extra: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        gen = force @ self.model.B_t.T
        if extra is not None:
            gen = gen + extra
        nu_dot = (gen - self.model.forces(nu)) / self.model.m
        c, s = np.cos(psi), np.sin(psi)
        pos_dot = np.stack([c * nu[:, 0] - s * nu[:, 1], s * nu[:, 0] + c * nu[:, 1]], axis=1)
        return nu_dot, pos_dot

    def step(self, force: FloatArray, h: float, extra: FloatArray | None = None,
             noise: FloatArray | None = None) -> PlantState:
        """Advance by h with the body force of the thruster `force` (n, 2) held constant.

        `extra` (n, 3) adds generalised disturbance forces [X (N), Y (N), N (N m)] (waves, drift);
        `noise` (n, 3) replaces the drawn standard-normal increments (for replay), else the RNG draws.
        """
        st = self.state
        nu_dot1, pos_dot1 = self._deriv(st.nu, st.psi, force, extra)
        nu_mid = st.nu + 0.5 * h * nu_dot1
        psi_mid = st.psi + 0.5 * h * st.nu[:, 2]
        nu_dot2, pos_dot2 = self._deriv(nu_mid, psi_mid, force, extra)
        z = self.rng.standard_normal((self.n, 3)) if noise is None else noise
        st.pos += h * pos_dot2
        st.psi += h * nu_mid[:, 2]
        st.nu += h * nu_dot2 + np.sqrt(h) * self.sqrtW * z
        return st


class AzimuthThruster:
    """Thrust magnitude with a first-order lag and an azimuth with a slew-rate limit and range, for n vessels.

    Commands are (thrust_n, azimuth_rad): the force on the hull is thrust * [cos az, sin az] in the
    body frame (azimuth 0 pushes the vessel forward).  Faults: `failed` (no thrust), `stuck` (the
    azimuth does not move).
    """

    def __init__(self, p: ThrusterParams, n: int) -> None:
        self.p = p
        self.thrust_n = np.zeros(n)
        self.azimuth_rad = np.zeros(n)
        self.failed = np.zeros(n, dtype=bool)
        self.stuck = np.zeros(n, dtype=bool)

    def step(self, thrust_cmd: FloatArray, azimuth_cmd: FloatArray, h: float) -> FloatArray:
        p = self.p
        lim = p.max_thrust_n
        cmd = np.clip(thrust_cmd, -lim if p.reverse_thrust else 0.0, lim)
        cmd = np.where(self.failed, 0.0, cmd)
        if p.thrust_time_constant_s > 0:
            a = 1.0 - np.exp(-h / p.thrust_time_constant_s)
            self.thrust_n += a * (cmd - self.thrust_n)
        else:
            self.thrust_n = cmd.copy()
        az_lim = np.deg2rad(p.azimuth_limit_deg)
        target = np.clip(azimuth_cmd, -az_lim, az_lim) if p.azimuth_limit_deg < 180.0 else azimuth_cmd
        err = (target - self.azimuth_rad + np.pi) % (2 * np.pi) - np.pi
        if p.azimuth_limit_deg < 180.0:
            err = target - self.azimuth_rad
        max_step = np.deg2rad(p.azimuth_rate_deg_s) * h
        move = np.clip(err, -max_step, max_step)
        self.azimuth_rad = np.where(self.stuck, self.azimuth_rad, self.azimuth_rad + move)
        if p.azimuth_limit_deg >= 180.0:
            self.azimuth_rad = (self.azimuth_rad + np.pi) % (2 * np.pi) - np.pi
        return np.stack([self.thrust_n * np.cos(self.azimuth_rad), self.thrust_n * np.sin(self.azimuth_rad)], axis=1)


def saturate(force: FloatArray, max_thrust_n: float) -> FloatArray:
    """Scale body force vectors (n, 2) down to the thrust limit, keeping their direction."""
    mag = np.hypot(force[:, 0], force[:, 1])
    scale = np.minimum(1.0, max_thrust_n / np.maximum(mag, 1e-12))
    return force * scale[:, None]
