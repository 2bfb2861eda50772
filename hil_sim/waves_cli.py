"""`riskpilot sim waves`: generate a wave disturbance series and write it as a replayable file."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from autopilot.arg_types import path_text
from autopilot.arg_types import seed as seed_arg
from autopilot.config import load_vessel
from hil_sim.disturbance_file import DisturbanceRecord, record_disturbance, write_disturbance
from hil_sim.sim_config import CURRENT_FIELDS, FORCE_FIELDS, WAVE_FIELDS
from hil_sim.waves import (
    BoxHull,
    Current,
    ForceParams,
    WaveComponents,
    WaveDisturbance,
    estimate_sea,
    irregular_sea,
    regular_wave,
)
from planner.errors import RiskpilotError
from planner.schema import Field, parse_table

MAX_SAMPLES = 20_000_000


class WavesArgumentError(RiskpilotError):
    """A `sim waves` argument is missing, inconsistent or out of range."""


def add_waves_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the `waves` subcommand on an argparse subparsers object; its handler is `run_waves`."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "waves", help="generate a wave disturbance series (elevation, forces) as a replayable .npz file",
        description="Generate a regular wave or an irregular JONSWAP / Pierson-Moskowitz sea, compute the "
                    "forces on the hull held at a reference pose, and write a disturbance file "
                    "(format: docs/simulator.md).")
    p.add_argument("--kind", required=True, choices=("regular", "jonswap", "pm"), help="sea state")
    g = p.add_argument_group("regular wave")
    g.add_argument("--freq-hz", type=float, help="wave frequency (Hz); or --period-s")
    g.add_argument("--period-s", type=float, help="wave period (s); or --freq-hz")
    g.add_argument("--height-m", type=float, default=None, help="wave height, crest to trough (m; 0.02)")
    g.add_argument("--wavelength-m", type=float, help="wavelength (m; default: deep-water dispersion)")
    g = p.add_argument_group("irregular sea")
    g.add_argument("--hs", type=float, help="significant wave height Hs (m)")
    g.add_argument("--tp", type=float, help="peak period Tp (s)")
    g.add_argument("--gamma", type=float, default=None, help="JONSWAP peak enhancement (3.3; jonswap only: pm is 1)")
    g.add_argument("--spreading-s", type=float, default=None, help="cos-2s spreading exponent (0)")
    g.add_argument("--components", type=int, default=None, help="number of wave components (200)")
    g = p.add_argument_group("geometry and forces")
    g.add_argument("--direction-from-deg", type=float, default=270.0,
                   help="direction the waves come FROM, clockwise from north (270: from the west)")
    g.add_argument("--heading-deg", type=float, default=0.0, help="reference heading of the hull (deg; 0)")
    g.add_argument("--vessel", type=Path, help="vessel TOML for hull length and beam")
    g.add_argument("--draft-m", type=float, default=0.05, help="draft of the box hull (m; 0.05)")
    g.add_argument("--rho", type=float, default=1000.0, help="water density (kg/m^3; 1000)")
    g.add_argument("--inertia-coeff", type=float, default=1.0, help="Cm on the Froude-Krylov force (1)")
    g.add_argument("--drift-coeff", type=float, default=0.5, help="mean-drift hull factor C_d (0.5)")
    g.add_argument("--current-mps", type=float, default=0.0, help="current speed (m/s; 0)")
    g.add_argument("--current-to-deg", type=float, default=0.0, help="direction the current flows TO (deg)")
    g = p.add_argument_group("record")
    g.add_argument("--duration", type=float, default=60.0, help="record length (s; 60)")
    g.add_argument("--dt", type=float, default=0.01, help="sample step (s; 0.01)")
    g.add_argument("--seed", type=seed_arg, default=1, help="seed of the random phases (1)")
    g.add_argument("-o", "--output", type=path_text, required=True, help="output file (.npz)")
    p.set_defaults(func=run_waves)
    return p


def _positive(name: str, value: float | None, allow_zero: bool = False) -> float:
    if value is None or not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        raise WavesArgumentError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} number, "
                                 f"got {value!r}")
    return float(value)


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise WavesArgumentError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _in_sim_range(option: str, value: float, section: str, fields: tuple[Field, ...], key: str) -> None:
    """`value` within the range the [sim] config's own field takes (ConfigError naming the option and the key):
    the series is what a [sim.waves] table would generate, so it is held to that table's limits."""
    parse_table({key: value}, fields, option, f"sim.{section}", partial=True)


REGULAR_ONLY = ("freq_hz", "period_s", "height_m", "wavelength_m")
IRREGULAR_ONLY = ("hs", "tp", "gamma", "spreading_s", "components")


def _refuse_other_kind(args: argparse.Namespace) -> None:
    """An option of the other sea kind was silently ignored (`--kind regular --components 50` wrote the same
    file as without it): refuse it, naming the options that kind takes."""
    regular = args.kind == "regular"
    wrong = [n for n in (IRREGULAR_ONLY if regular else REGULAR_ONLY) if getattr(args, n) is not None]
    if args.kind == "pm" and args.gamma is not None:
        wrong.append("gamma")
    if wrong:
        given = ", ".join("--" + n.replace("_", "-") for n in wrong)
        takes = ("--freq-hz or --period-s, --height-m, --wavelength-m" if regular else
                 "--hs, --tp, " + ("--gamma, " if args.kind == "jonswap" else "") + "--spreading-s, --components")
        what = ("a Pierson-Moskowitz sea has gamma 1" if wrong == ["gamma"] and args.kind == "pm"
                else f"--kind {args.kind} takes {takes}")
        raise WavesArgumentError(f"{given} {'is' if len(wrong) == 1 else 'are'} not for --kind {args.kind}: {what}")


def components_from_args(args: argparse.Namespace) -> tuple[WaveComponents, dict[str, Any]]:
    """The wave components the arguments ask for, and their description for the file header."""
    for name in ("direction_from_deg", "heading_deg", "current_to_deg"):   # angles: any finite number of degrees
        _finite("--" + name.replace("_", "-"), getattr(args, name))
    _refuse_other_kind(args)
    if args.kind == "regular":
        if (args.freq_hz is None) == (args.period_s is None):
            raise WavesArgumentError("--kind regular needs exactly one of --freq-hz or --period-s")
        f = _positive("--freq-hz", args.freq_hz) if args.freq_hz is not None else 1.0 / _positive(
            "--period-s", args.period_s)
        h = _positive("--height-m", 0.02 if args.height_m is None else args.height_m, allow_zero=True)
        lam = _positive("--wavelength-m", args.wavelength_m) if args.wavelength_m is not None else None
        _in_sim_range("--freq-hz" if args.freq_hz is not None else "--period-s", f, "waves", WAVE_FIELDS, "freq_hz")
        _in_sim_range("--height-m", h, "waves", WAVE_FIELDS, "height_m")
        if lam is not None:
            _in_sim_range("--wavelength-m", lam, "waves", WAVE_FIELDS, "wavelength_m")
        _in_sim_range("--direction-from-deg", args.direction_from_deg, "waves", WAVE_FIELDS, "direction_from_deg")
        comp = regular_wave(h, freq_hz=f, wavelength_m=lam, direction_from_deg=args.direction_from_deg)
        return comp, {"kind": "regular", "freq_hz": f, "height_m": h,
                      "wavelength_m": 2 * math.pi / float(comp.k_rad_m[0]),
                      "direction_from_deg": args.direction_from_deg}
    if args.hs is None or args.tp is None:
        raise WavesArgumentError(f"--kind {args.kind} needs both --hs (m) and --tp (s)")
    hs, tp = _positive("--hs", args.hs, allow_zero=True), _positive("--tp", args.tp)
    gamma = 1.0 if args.kind == "pm" else (3.3 if args.gamma is None else args.gamma)
    if not (1.0 <= gamma <= 20.0):
        raise WavesArgumentError(f"--gamma must be in [1, 20], got {gamma!r}")
    n_comp = 200 if args.components is None else args.components
    if not (1 <= n_comp <= 2000):
        raise WavesArgumentError(f"--components must be in [1, 2000], got {n_comp}")
    spread = _positive("--spreading-s", 0.0 if args.spreading_s is None else args.spreading_s, allow_zero=True)
    for option, value, key in (("--hs", hs, "hs_m"), ("--tp", tp, "tp_s"),
                               ("--spreading-s", spread, "spreading_s"),
                               ("--direction-from-deg", args.direction_from_deg, "direction_from_deg")):
        _in_sim_range(option, value, "waves", WAVE_FIELDS, key)
    comp = irregular_sea(hs, tp, gamma, args.direction_from_deg, spread, n_comp, args.seed)
    return comp, {"kind": args.kind, "hs_m": hs, "tp_s": tp, "gamma": gamma, "spreading_s": spread,
                  "n_components": n_comp, "seed": args.seed,
                  "direction_from_deg": args.direction_from_deg,
                  "discretisation": "equal energy, random frequency within each band, band 0.5-5 wp"}


def record_from_args(args: argparse.Namespace) -> tuple[DisturbanceRecord, WaveComponents]:
    comp, sea = components_from_args(args)
    dt = _positive("--dt", args.dt)
    dt_ns = round(dt * 1e9)
    if abs(dt_ns - dt * 1e9) > 1e-3 or dt_ns < 1000:
        raise WavesArgumentError(f"--dt must be a whole number of nanoseconds >= 1 us, got {args.dt!r} s")
    f_max = float(comp.omega_rad_s.max()) / (2.0 * math.pi) if len(comp.omega_rad_s) else 0.0
    if f_max >= 0.5 / dt:   # sampled at 1/dt, such a wave aliases to a slow one that is not in the sea
        raise WavesArgumentError(f"--dt {args.dt:g} s samples at {1.0 / dt:g} Hz, too slow for the sea's highest "
                                 f"wave frequency {f_max:.3g} Hz (it must be below half the sampling rate): use "
                                 f"--dt below {0.5 / f_max:.3g} s")
    n = round(_positive("--duration", args.duration) / dt)
    if not (64 <= n <= MAX_SAMPLES):
        raise WavesArgumentError(f"--duration / --dt gives {n} samples; use between 64 and {MAX_SAMPLES}")
    for name in ("draft_m", "rho", "inertia_coeff", "drift_coeff", "current_mps"):
        _positive("--" + name.replace("_", "-"), getattr(args, name), allow_zero=name not in ("draft_m", "rho"))
    if args.drift_coeff > 1.0:
        raise WavesArgumentError(f"--drift-coeff must be in [0, 1], got {args.drift_coeff!r}")
    for option, value, key in (("--draft-m", args.draft_m, "draft_m"), ("--rho", args.rho, "rho_kg_m3"),
                               ("--inertia-coeff", args.inertia_coeff, "inertia_coeff")):
        _in_sim_range(option, value, "wave_forces", FORCE_FIELDS, key)
    _in_sim_range("--current-mps", args.current_mps, "current", CURRENT_FIELDS, "speed_mps")
    _in_sim_range("--current-to-deg", args.current_to_deg, "current", CURRENT_FIELDS, "direction_to_deg")
    vessel = load_vessel(args.vessel)
    hull = BoxHull.from_vessel(vessel, args.draft_m)
    params = ForceParams(args.rho, args.inertia_coeff, args.drift_coeff)
    current = Current(args.current_mps, args.current_to_deg)
    dist = WaveDisturbance(comp, hull, params, current)
    source = {"generator": "riskpilot sim waves", "sea": sea,
              "hull": {"length_m": hull.length_m, "beam_m": hull.beam_m, "draft_m": hull.draft_m,
                       "vessel": vessel.hull.name},
              "forces": {"rho_kg_m3": params.rho_kg_m3, "inertia_coeff": params.inertia_coeff,
                         "drift_coeff": params.drift_coeff, "heading_table_size": params.heading_table_size},
              "current": {"speed_mps": current.speed_mps, "direction_to_deg": current.direction_to_deg}}
    rec = record_disturbance(dist, n, dt_ns, 0, 0.0, 0.0, math.radians(args.heading_deg), source)
    return rec, comp


def run_waves(args: argparse.Namespace) -> int:
    """Handler of `sim waves`: write the file, print one summary line; user errors raise RiskpilotError."""
    rec, _ = record_from_args(args)
    path = write_disturbance(args.output, rec)
    dt_s = rec.dt_ns * 1e-9
    if args.kind == "regular":
        est = estimate_sea(rec.zeta_m, dt_s)
        f = rec.source["sea"]["freq_hz"]
        print(f"{path}: regular wave H {2.0 * math.sqrt(2.0) * est.hs_m / 4.0:.4g} m, T {est.tp_s:.4g} s "
              f"(requested {rec.source['sea']['height_m']:g} m, {1.0 / f:.4g} s), Hs {est.hs_m:.4g} m, "
              f"{rec.n_samples} samples at {1.0 / dt_s:g} Hz")
    else:
        gamma = rec.source["sea"]["gamma"]
        est = estimate_sea(rec.zeta_m, dt_s, gamma)
        print(f"{path}: {args.kind} Hs {est.hs_m:.4g} m ({100 * (est.hs_m / args.hs - 1):+.1f} %), "
              f"Tp {est.tp_s:.4g} s ({100 * (est.tp_s / args.tp - 1):+.1f} %) vs requested {args.hs:g} m, "
              f"{args.tp:g} s; {rec.n_samples} samples at {1.0 / dt_s:g} Hz")
    return 0


def paper_record() -> DisturbanceRecord:
    """The shipped series hil_sim/data/waves_paper_60s.npz: the paper's tank waves (2.4 Hz, 2 cm high,
    0.27 m long) on the beam from port (from 270 deg, hull heading north) plus a little JONSWAP sea
    (Hs 5 mm, Tp 0.6 s, seed 1), 60 s at 100 Hz, built-in hull with a 5 cm draft."""
    comp = regular_wave(0.02, freq_hz=2.4, wavelength_m=0.27, direction_from_deg=270.0).concat(
        irregular_sea(0.005, 0.6, 3.3, 270.0, 10.0, 60, seed=1))
    vessel = load_vessel(None)
    dist = WaveDisturbance(comp, BoxHull.from_vessel(vessel, 0.05), ForceParams())
    source = {"generator": "hil_sim.waves_cli.paper_record",
              "sea": {"kind": "regular+jonswap",
                      "regular": {"freq_hz": 2.4, "height_m": 0.02, "wavelength_m": 0.27},
                      "jonswap": {"hs_m": 0.005, "tp_s": 0.6, "gamma": 3.3, "spreading_s": 10.0,
                                  "n_components": 60, "seed": 1},
                      "direction_from_deg": 270.0},
              "hull": {"length_m": vessel.hull.length_m, "beam_m": vessel.hull.beam_m, "draft_m": 0.05,
                       "vessel": vessel.hull.name},
              "forces": {"rho_kg_m3": 1000.0, "inertia_coeff": 1.0, "drift_coeff": 0.5,
                         "heading_table_size": 1440},
              "current": {"speed_mps": 0.0, "direction_to_deg": 0.0}}
    return record_disturbance(dist, 6000, 10_000_000, 0, 0.0, 0.0, 0.0, source)


def main(argv: list[str] | None = None) -> int:
    """`python -m hil_sim.waves_cli waves ...` (the same command outside the riskpilot script)."""
    parser = argparse.ArgumentParser(prog="python -m hil_sim.waves_cli")
    add_waves_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RiskpilotError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
