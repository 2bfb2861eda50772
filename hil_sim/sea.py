"""Sea states: linear wave components, regular waves, JONSWAP / Pierson-Moskowitz irregular seas with
cos-2s spreading, surface elevation, and the Hs / Tp estimates of a generated record. Pure.

Conventions as in hil_sim.waves (wave direction "coming from", propagation "going to" internally):

    zeta(t, x, y) = sum_i a_i cos(theta_i(t, x, y)),
    theta_i = omega_i t - k_i (x cos th_i + y sin th_i) + phi_i,   omega_i^2 = g k_i.

The forces these seas put on the hull live in hil_sim.waves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.errors import ConfigError

FloatArray = NDArray[np.float64]

G_MPS2 = 9.80665
TWO_PI = 2.0 * math.pi
WAVE_STREAM = 0x57415645  # "WAVE": entropy tag of the wave streams (sensors use their own tag)

# ----------------------------------------------------------------------------------------------
# Wave components and how to make them
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class WaveComponents:
    """A sum of linear wave components: amplitude (m), circular frequency (rad/s), wave number (rad/m),
    propagation direction ("going to", rad clockwise from north) and phase (rad), all 1-D, same length."""

    amplitude_m: FloatArray
    omega_rad_s: FloatArray
    k_rad_m: FloatArray
    to_rad: FloatArray
    phase_rad: FloatArray

    def __post_init__(self) -> None:
        arrays = [np.ascontiguousarray(np.atleast_1d(np.asarray(getattr(self, n), dtype=np.float64)))
                  for n in ("amplitude_m", "omega_rad_s", "k_rad_m", "to_rad", "phase_rad")]
        if any(a.ndim != 1 or a.shape != arrays[0].shape for a in arrays):
            raise ValueError("WaveComponents arrays must be 1-D and of equal length")
        for name, a in zip(("amplitude_m", "omega_rad_s", "k_rad_m", "to_rad", "phase_rad"), arrays):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n(self) -> int:
        return int(self.amplitude_m.size)

    @property
    def m0_m2(self) -> float:
        """Zeroth spectral moment (elevation variance) of the sum: sum a_i^2 / 2 (m^2)."""
        return float(0.5 * np.sum(self.amplitude_m**2))

    def concat(self, other: WaveComponents) -> WaveComponents:
        """Superpose two component sets (e.g. a regular swell on an irregular sea)."""
        return WaveComponents(*(np.concatenate((getattr(self, n), getattr(other, n)))
                                for n in ("amplitude_m", "omega_rad_s", "k_rad_m", "to_rad", "phase_rad")))

    def scaled(self, factor: float) -> WaveComponents:
        """The same sea with every amplitude multiplied by `factor` (for force-scaling checks)."""
        return WaveComponents(self.amplitude_m * factor, self.omega_rad_s, self.k_rad_m, self.to_rad,
                              self.phase_rad)


def deep_water_wavelength_m(freq_hz: float) -> float:
    """Deep-water dispersion omega^2 = g k: lambda = g / (2 pi f^2) (m); 2.4 Hz gives 0.271 m."""
    return G_MPS2 / (TWO_PI * freq_hz**2)


def regular_wave(height_m: float, freq_hz: float | None = None, period_s: float | None = None,
                 wavelength_m: float | None = None, direction_from_deg: float = 0.0,
                 phase_rad: float = 0.0) -> WaveComponents:
    """One regular wave of height H = 2a (crest to trough), frequency `freq_hz` or period `period_s`
    (exactly one), wavelength from deep-water dispersion unless given, coming from `direction_from_deg`.

    The paper's tank waves: regular_wave(0.02, freq_hz=2.4, wavelength_m=0.27).
    """
    if (freq_hz is None) == (period_s is None):
        raise ConfigError("a regular wave needs exactly one of the frequency (Hz) or the period (s)")
    f = float(freq_hz) if freq_hz is not None else 1.0 / float(period_s)  # type: ignore[arg-type]
    if not (math.isfinite(f) and f > 0.0):
        raise ConfigError(f"the regular wave frequency must be positive, got {f!r} Hz")
    if not (math.isfinite(height_m) and height_m >= 0.0):
        raise ConfigError(f"the regular wave height must be >= 0 m, got {height_m!r}")
    lam = deep_water_wavelength_m(f) if wavelength_m is None or wavelength_m == 0.0 else float(wavelength_m)
    if not (math.isfinite(lam) and lam > 0.0):
        raise ConfigError(f"the regular wave length must be positive, got {lam!r} m")
    to = math.radians(direction_from_deg) + math.pi
    return WaveComponents(np.array([0.5 * height_m]), np.array([TWO_PI * f]), np.array([TWO_PI / lam]),
                          np.array([to]), np.array([phase_rad]))


def jonswap_spectrum(omega_rad_s: ArrayLike, hs_m: float, tp_s: float, gamma: float = 3.3) -> FloatArray:
    """JONSWAP spectral density S(omega) (m^2 s/rad), DNV-RP-C205 (2010) eq. 3.5.5.2-3:

    S_PM = 5/16 Hs^2 wp^4 w^-5 exp(-5/4 (w/wp)^-4),  S_J = A_g S_PM g^exp(-(w-wp)^2 / (2 s^2 wp^2)),
    wp = 2 pi / Tp, s = 0.07 (w <= wp) or 0.09, A_g = 1 - 0.287 ln(gamma).  gamma = 1: Pierson-Moskowitz.
    """
    w = np.asarray(omega_rad_s, dtype=np.float64)
    wp = TWO_PI / tp_s
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        s_pm = 5.0 / 16.0 * hs_m**2 * wp**4 * w**-5.0 * np.exp(-1.25 * (w / wp) ** -4.0)
        sigma = np.where(w <= wp, 0.07, 0.09)
        peak = gamma ** np.exp(-((w - wp) ** 2) / (2.0 * sigma**2 * wp**2))
    out = (1.0 - 0.287 * math.log(gamma)) * s_pm * peak
    return np.where(w > 0.0, out, 0.0)


def pierson_moskowitz_spectrum(omega_rad_s: ArrayLike, hs_m: float, tp_s: float) -> FloatArray:
    """Pierson-Moskowitz (two-parameter, Hs and Tp) spectrum: JONSWAP with gamma = 1."""
    return jonswap_spectrum(omega_rad_s, hs_m, tp_s, 1.0)


def sample_cos2s(n: int, s: float, rng: np.random.Generator) -> FloatArray:
    """n directions (rad, relative to the mean) drawn from D(t) ~ cos^{2s}(t/2), |t| < pi (inverse CDF)."""
    grid = np.linspace(-math.pi, math.pi, 4001)
    pdf = np.cos(grid / 2.0) ** (2.0 * s)
    cdf = np.concatenate(([0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(grid))))
    out: FloatArray = np.interp(rng.random(n) * cdf[-1], cdf, grid)
    return out


def irregular_sea(hs_m: float, tp_s: float, gamma: float = 3.3, direction_from_deg: float = 0.0,
                  spreading_s: float = 0.0, n_components: int = 200, seed: int = 1,
                  band: tuple[float, float] = (0.5, 5.0)) -> WaveComponents:
    """Random-phase realisation of a JONSWAP sea (gamma = 1: Pierson-Moskowitz).

    Discretisation (equal energy, random frequency in each band): the spectrum, truncated to
    [band[0], band[1]] x omega_p, is split into `n_components` bands of equal energy m0/N; each
    component's frequency is drawn from the spectrum's own shape inside its band (stratified
    sampling), its amplitude is a = sqrt(2 m0 / N) and its phase uniform in [0, 2 pi).  The
    frequencies are incommensurate, so the record never repeats, and sum a^2/2 = m0 = (Hs/4)^2
    exactly (the truncated spectrum is rescaled).  With spreading_s > 0 each component gets its
    own direction from the cos-2s law D ~ cos^{2s}((theta - theta0)/2) (single direction per
    frequency, so no phase locking).  Frequencies, directions and phases come from three
    independent child streams of SeedSequence([seed, WAVE_STREAM]), so changing the spreading
    does not change the phases and the sea is independent of sensor noise drawn from the same seed.
    """
    if not (math.isfinite(hs_m) and hs_m >= 0.0):
        raise ConfigError(f"the significant wave height must be >= 0 m, got {hs_m!r}")
    if not (math.isfinite(tp_s) and tp_s > 0.0):
        raise ConfigError(f"the peak period must be positive, got {tp_s!r} s")
    if not (1.0 <= gamma <= 20.0):
        raise ConfigError(f"the JONSWAP peak enhancement gamma must be in [1, 20], got {gamma!r}")
    if n_components < 1:
        raise ConfigError(f"an irregular sea needs at least one component, got {n_components}")
    if spreading_s < 0.0:
        raise ConfigError(f"the spreading exponent s must be >= 0, got {spreading_s!r}")
    root = np.random.SeedSequence([int(seed), WAVE_STREAM])
    rng_f, rng_d, rng_p = (np.random.default_rng(c) for c in root.spawn(3))
    wp = TWO_PI / tp_s
    w = np.linspace(band[0] * wp, band[1] * wp, 20001)
    S = jonswap_spectrum(w, 1.0, tp_s, gamma)
    E = np.concatenate(([0.0], np.cumsum(0.5 * (S[1:] + S[:-1]) * np.diff(w))))
    E /= E[-1]
    levels = (np.arange(n_components) + rng_f.random(n_components)) / n_components
    omega = np.interp(levels, E, w)
    m0 = (hs_m / 4.0) ** 2
    amp = np.full(n_components, math.sqrt(2.0 * m0 / n_components))
    to = math.radians(direction_from_deg) + math.pi
    dirs = to + (sample_cos2s(n_components, spreading_s, rng_d) if spreading_s > 0.0 else 0.0)
    phase = rng_p.random(n_components) * TWO_PI
    return WaveComponents(amp, omega, omega**2 / G_MPS2, np.broadcast_to(dirs, omega.shape).copy(), phase)


def elevation_m(comp: WaveComponents, t_s: ArrayLike, x_m: float = 0.0, y_m: float = 0.0) -> FloatArray:
    """zeta(t) at a fixed point for an array of times (m); chunked so memory stays small."""
    t = np.asarray(t_s, dtype=np.float64)
    kx = comp.k_rad_m * np.cos(comp.to_rad)
    ky = comp.k_rad_m * np.sin(comp.to_rad)
    ph0 = comp.phase_rad - (kx * x_m + ky * y_m)
    out = np.empty(t.size)
    flat = t.ravel()
    for i in range(0, flat.size, 4096):
        tt = flat[i:i + 4096]
        out[i:i + tt.size] = np.cos(np.outer(tt, comp.omega_rad_s) + ph0) @ comp.amplitude_m
    return out.reshape(t.shape)


# ----------------------------------------------------------------------------------------------
# Measuring a generated record (the Hs / Tp checks)
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SeaEstimate:
    """Sea-state statistics of an elevation record.

    hs_m: 4 sqrt(m0), m0 the variance of the record.  te_s: energy period m_-1 / m0 of the
    Welch spectrum.  tp_s: peak period, te_s / (T_-1,0 / Tp of the stated spectral family) when
    `gamma` was given (robust: an integral, < 1 % scatter for a 300 s record), else tp_peak_s.
    tp_peak_s: 1 / f of the Welch spectrum's highest bin, refined by a parabola through the log
    of it and its neighbours (within 0.1 % for a regular wave; noisy for a broad sea).
    """

    hs_m: float
    tp_s: float
    tp_peak_s: float
    te_s: float
    n_samples: int


def energy_period_ratio(gamma: float, band: tuple[float, float] = (0.5, 5.0)) -> float:
    """T_-1,0 / Tp of the JONSWAP family (gamma = 1: PM) on the generation band; 0.859 PM, 0.904 at 3.3."""
    x = np.linspace(band[0], band[1], 100001)  # omega / omega_p
    S = jonswap_spectrum(x, 1.0, TWO_PI, gamma)  # Tp = 2 pi: omega_p = 1
    return float(np.trapezoid(S / x, x) / np.trapezoid(S, x))


def estimate_sea(zeta_m: ArrayLike, dt_s: float, gamma: float | None = None) -> SeaEstimate:
    """Hs, Tp, Te of an elevation record sampled every dt_s (see SeaEstimate for the estimators)."""
    from scipy.signal import welch  # local: only the checks and the CLI need scipy.signal

    z = np.asarray(zeta_m, dtype=np.float64)
    if z.size < 64:
        raise ConfigError(f"a record of {z.size} samples is too short to estimate the sea state (need 64)")
    z = z - z.mean()
    hs = 4.0 * float(np.std(z))
    nper = min(z.size, 2 ** int(math.floor(math.log2(max(z.size / 8, 64)))))
    f, P = welch(z, fs=1.0 / dt_s, nperseg=nper)
    df = f[1] - f[0]
    m0 = float(np.sum(P) * df)
    te = float(np.sum(P[1:] / f[1:]) * df / m0) if m0 > 0 else math.nan
    i = int(np.argmax(P))
    if 0 < i < P.size - 1 and np.all(P[i - 1:i + 2] > 0):
        lp = np.log(P[i - 1:i + 2])  # Gaussian (log-parabola) interpolation suits the Hann window
        den = lp[0] - 2.0 * lp[1] + lp[2]
        shift = 0.5 * (lp[0] - lp[2]) / den if den != 0 else 0.0
    else:
        shift = 0.0
    fp = f[i] + shift * df
    tp_peak = 1.0 / fp if fp > 0 else math.nan
    tp = te / energy_period_ratio(gamma) if gamma is not None else tp_peak
    return SeaEstimate(hs, tp, tp_peak, te, int(z.size))
