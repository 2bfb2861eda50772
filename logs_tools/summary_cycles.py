"""The part of `riskpilot log summary` (logs_tools.summary) fed by the control cycles of /riskpilot/cycle.

`CycleStats` gathers cycles in batches of `BATCH` and reduces them with numpy into fixed-size accumulators
(`logs_tools.stats`): distance, clearance and collisions, tracking error and bands, loop timing and counter gaps,
thruster commands.  Its sections are the summary's `safety`, `tracking`, `bands` and `loop`, and the cycle half of
`thruster`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np

from autopilot.records import TOPIC_CYCLE
from logs_tools.stats import LogHistogram, ZStats
from logs_tools.summary_events import rounded
from logs_tools.typed import RecordFields
from logs_tools.world_meta import Clearance

BATCH = 4096
ERR_KEYS = ("u_mps", "v_mps", "r_radps", "x_m", "y_m", "psi_rad")
TRACK_AXES = {"along_m": 3, "cross_m": 4, "heading_rad": 5}
CYCLE_TOPIC = TOPIC_CYCLE

_r = rounded


class CycleStats:
    """Feeds on the cycles of one log (`cycle_lite` or `cycle`), in fixed memory; `rel` turns a time into seconds
    from the start of the log."""

    def __init__(self, rel: Callable[[int], float], world: Any = None, period_ns: int | None = None,
                 budget_ns: int | None = None, near_miss_m: float = 0.1, max_events: int = 200,
                 fields: RecordFields | None = None) -> None:
        self._rel = rel
        self.fields = fields or RecordFields()
        self.world = world
        self.clear = Clearance(world) if world is not None else None
        self.period_ns = period_ns
        self.budget_ns = budget_ns
        self.near_miss_m = near_miss_m
        self.max_events = max_events
        self._rows: list[tuple[Any, ...]] = []
        self._ints: list[tuple[int, int, int, int]] = []
        self.n = 0
        self.first_t: int | None = None
        self.last_t: int | None = None
        self.prev_cycle: int | None = None
        self.prev_xy: tuple[float, float] | None = None
        self.prev_t: int | None = None
        self.last_xy = (math.nan, math.nan)
        self.distance = 0.0
        self.positions = 0                  # cycles with a finite position (state.x_m, state.y_m)
        self.gaps: list[dict[str, Any]] = []
        self.n_gaps = self.missing = self.time_gaps = 0
        self.modes = Counter[str]()
        self.track = {k: LogHistogram() for k in TRACK_AXES}
        self.z = [ZStats() for _ in ERR_KEYS]
        self.late = LogHistogram()
        self.compute = LogHistogram()
        self.overruns = 0
        self.early = 0
        self.thrust = LogHistogram()
        self.limited = self.unsent = self.enabled = 0
        self.min_clear = math.inf
        self.min_clear_t: int | None = None
        self.in_collision = self.in_near = False
        self.collision_cycles = self.collision_episodes = self.near_episodes = 0

    # --- feeding -----------------------------------------------------------------------------
    def cycle_lite(self, c: Any) -> None:
        """A cycle decoded by logs_tools.typed.CycleLite (attributes instead of keys)."""
        e, pm, ps = c.error, c.predicted_mean, c.predicted_sd
        if e is None or pm is None or ps is None:        # a log of another version: not recorded
            from logs_tools.typed import NO_ERROR

            for k, v in (("error", e), ("predicted_mean", pm), ("predicted_sd", ps)):
                if v is None:
                    self.fields.count(CYCLE_TOPIC, k)
            e, pm, ps = e or NO_ERROR, pm or NO_ERROR, ps or NO_ERROR
        self._ints.append((c.t_ns, c.cycle, c.lateness_ns, c.compute_ns))
        self._rows.append((c.state.x_m, c.state.y_m, c.maneuver_index, c.plan_id, c.cmd_thrust_n, c.cmd_limited,
                           c.cmd_sent, c.cmd_enable, e.u_mps, e.v_mps, e.r_radps, e.x_m, e.y_m, e.psi_rad,
                           pm.u_mps, pm.v_mps, pm.r_radps, pm.x_m, pm.y_m, pm.psi_rad,
                           ps.u_mps, ps.v_mps, ps.r_radps, ps.x_m, ps.y_m, ps.psi_rad))
        self.modes[c.mode] += 1
        if len(self._rows) >= BATCH:
            self.flush()

    def cycle(self, d: dict[str, Any]) -> None:
        """A cycle decoded as a dict (without msgspec): the fields CycleLite has, read through RecordFields."""
        f, T = self.fields, CYCLE_TOPIC
        t_ns, cyc, st = f.need(T, d, "t_ns"), f.need(T, d, "cycle"), f.need(T, d, "state")
        e, pm, ps = (f.get(T, d, k, None) or {} for k in ("error", "predicted_mean", "predicted_sd"))
        self._ints.append((t_ns, cyc, f.get(T, d, "lateness_ns", 0), f.get(T, d, "compute_ns", 0)))
        self._rows.append((st.get("x_m"), st.get("y_m"), f.get(T, d, "maneuver_index", -1), f.get(T, d, "plan_id", -1),
                           f.get(T, d, "cmd_thrust_n"), f.get(T, d, "cmd_limited", False), f.get(T, d, "cmd_sent", True),
                           f.get(T, d, "cmd_enable", False),
                           *(e.get(k) for k in ERR_KEYS), *(pm.get(k) for k in ERR_KEYS), *(ps.get(k) for k in ERR_KEYS)))
        self.modes[f.get(T, d, "mode", "")] += 1
        if len(self._rows) >= BATCH:
            self.flush()

    def flush(self) -> None:
        """Reduce the gathered cycles into the accumulators (every BATCH cycles, and before the sections)."""
        if not self._rows:
            return
        a = np.array(self._rows, dtype=float)
        ints = np.array(self._ints, dtype=np.int64)
        self._rows, self._ints = [], []
        t, cyc, late, comp = ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3]
        self.n += len(a)
        if self.first_t is None:
            self.first_t = int(t[0])
            if self.period_ns is None and len(t) > 1:
                self.period_ns = int(np.median(np.diff(t)))
        self.last_t = int(t[-1])
        self._flush_gaps(t, cyc)
        x, y = a[:, 0], a[:, 1]
        ok = np.isfinite(x) & np.isfinite(y)
        self.positions += int(ok.sum())
        self._flush_distance(x[ok], y[ok])
        if self.clear is not None and ok.any():
            self._flush_clearance(self.clear, t, x, y, ok)
        self._flush_tracking(a)
        self._flush_timing(late, comp)
        self._flush_thruster(a)

    def _flush_gaps(self, t: np.ndarray, cyc: np.ndarray) -> None:
        """Cycle counter gaps (continuing from the previous batch) and time gaps over 1.5 periods."""
        prev_c = np.concatenate([[self.prev_cycle if self.prev_cycle is not None else cyc[0] - 1], cyc[:-1]])
        jump = cyc - prev_c
        for k in np.nonzero(jump != 1)[0]:
            self.n_gaps += 1
            self.missing += int(max(jump[k] - 1, 0))
            if len(self.gaps) < self.max_events:
                self.gaps.append({"after_cycle": int(prev_c[k]), "next_cycle": int(cyc[k]),
                                  "missing": int(jump[k] - 1), "t_s": _r(self._rel(int(t[k])))})
        self.prev_cycle = int(cyc[-1])
        if self.period_ns:
            prev_t = np.concatenate([[self.prev_t if self.prev_t is not None else t[0]], t[:-1]])
            self.time_gaps += int(((t - prev_t) > 1.5 * self.period_ns).sum())
        self.prev_t = int(t[-1])

    def _flush_distance(self, xs: np.ndarray, ys: np.ndarray) -> None:
        """Distance travelled over the finite positions, joined to the previous batch's last one."""
        if xs.size:
            if self.prev_xy is not None:
                xs, ys = np.concatenate([[self.prev_xy[0]], xs]), np.concatenate([[self.prev_xy[1]], ys])
            self.distance += float(np.hypot(np.diff(xs), np.diff(ys)).sum())
            self.prev_xy = self.last_xy = (float(xs[-1]), float(ys[-1]))

    def _flush_clearance(self, clear: Clearance, t: np.ndarray, x: np.ndarray, y: np.ndarray,
                         ok: np.ndarray) -> None:
        """Minimum clearance (at the finite positions `ok`), collision and near-miss cycles and episodes."""
        c = np.full(len(x), math.inf)
        c[ok] = clear.of(x[ok], y[ok])
        kmin = int(np.argmin(c))
        if c[kmin] < self.min_clear:
            self.min_clear, self.min_clear_t = float(c[kmin]), int(t[kmin])
        hit, near = c < 0.0, c < self.near_miss_m
        self.collision_cycles += int(hit.sum())
        self.collision_episodes += int((hit & ~np.concatenate([[self.in_collision], hit[:-1]])).sum())
        self.near_episodes += int((near & ~np.concatenate([[self.in_near], near[:-1]])).sum())
        self.in_collision, self.in_near = bool(hit[-1]), bool(near[-1])

    def _flush_tracking(self, a: np.ndarray) -> None:
        """Tracking error and band statistics, only on cycles flying a plan."""
        active = (a[:, 2] >= 0) & (a[:, 3] >= 0)
        e, m, s = a[:, 8:14], a[:, 14:20], a[:, 20:26]
        for name, ax in TRACK_AXES.items():
            self.track[name].add(e[active, ax])
        for ax in range(6):
            self.z[ax].add(e[active, ax], m[active, ax], s[active, ax])

    def _flush_timing(self, late: np.ndarray, comp: np.ndarray) -> None:
        """Start lateness, compute time and budget overruns."""
        self.early += int((late < 0).sum())
        self.late.add(np.maximum(late, 0) * 1e-9)
        self.compute.add(comp * 1e-9)
        if self.budget_ns:
            self.overruns += int((comp > self.budget_ns).sum())

    def _flush_thruster(self, a: np.ndarray) -> None:
        """Thrust magnitudes and the limited / unsent / enabled cycle counts."""
        self.thrust.add(a[:, 4])
        self.limited += int((a[:, 5] > 0).sum())
        self.unsent += int((a[:, 6] == 0).sum())
        self.enabled += int((a[:, 7] > 0).sum())

    # --- sections (after flush()) --------------------------------------------------------------
    def span_s(self) -> float:
        """Seconds from the first cycle to the last (0 without cycles)."""
        return (self.last_t - self.first_t) * 1e-9 if self.first_t is not None and self.last_t is not None else 0.0

    def tracking(self) -> dict[str, Any]:
        return {name: {"samples": h.n, "rms": _r(h.rms), "p95": _r(h.percentile(95)), "max": _r(h.max)}
                for name, h in self.track.items()}

    def bands(self) -> dict[str, Any]:
        return {k: z.bands() for k, z in zip(ERR_KEYS, self.z)}

    def thruster(self) -> dict[str, Any]:
        """The commanded half of the `thruster` section (the reported half: summary_events.ThrusterStatuses)."""
        return {"mean_abs_thrust_n": _r(self.thrust.mean), "max_abs_thrust_n": _r(self.thrust.max),
                "limited_cycles": self.limited, "unsent_cycles": self.unsent, "enabled_cycles": self.enabled}

    def safety(self) -> dict[str, Any]:
        if self.clear is None:
            return {"world_known": False, "clearance_computed": False,
                    "note": "the log records no world (metadata riskpilot.world or a scenario attachment): "
                            "clearance and collisions not computed"}
        if not self.positions:
            return {"world_known": True, "clearance_computed": False,
                    "note": f"no cycle on {CYCLE_TOPIC} records a position (state.x_m, state.y_m): clearance and "
                            "collisions not computed"}
        return {"world_known": True, "clearance_computed": True, "min_clearance_m": _r(self.min_clear, 4),
                "min_clearance_t_s": None if self.min_clear_t is None else _r(self._rel(self.min_clear_t)),
                "collision_cycles": self.collision_cycles, "collisions": self.collision_episodes,
                "near_misses": self.near_episodes, "near_miss_threshold_m": self.near_miss_m,
                "footprint_radius_m": self.world.footprint_radius_m}

    def loop(self, span: float, health: dict[str, Any] | None) -> dict[str, Any]:
        """The `loop` section; `health` is the last LoopHealth (None: not recorded)."""
        rate = (self.n - 1) / span if span > 0 and self.n > 1 else None
        nominal = 1e9 / self.period_ns if self.period_ns else None
        out: dict[str, Any] = {
               "nominal_rate_hz": _r(nominal, 3) if nominal else None, "achieved_rate_hz": _r(rate, 3) if rate else None,
               "jitter_p50_ms": _r(self.late.percentile(50) * 1e3, 3),
               "jitter_p99_ms": _r(self.late.percentile(99) * 1e3, 3),
               "jitter_max_ms": _r(self.late.max * 1e3, 3), "compute_p99_ms": _r(self.compute.percentile(99) * 1e3, 3),
               "compute_max_ms": _r(self.compute.max * 1e3, 3),
               "budget_ms": self.budget_ns * 1e-6 if self.budget_ns else None, "overruns": self.overruns,
               "counter_gaps": self.n_gaps, "missing_cycles": self.missing, "gaps": self.gaps,
               "time_gaps": self.time_gaps}
        if health is not None:
            out["scheduler"] = dict(health)
        return out
