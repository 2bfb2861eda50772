"""The vessel config's [loop] section (rates, budgets, watchdog, replanning): schema, defaults and validation.

`python -m autopilot.loop_config` prints the generated reference of [loop], [failsafe] and [estimator] that
docs/onboard.md embeds (tests/onboard/test_onboard_docs.py keeps the two in step).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from planner.errors import ConfigError
from planner.schema import Field, parse_table, reference_table

LOOP_FIELDS = (
    Field("rate_hz", "Hz", "control task rate (estimate, failsafes, tracking, allocation, send, record)",
          lo=1.0, hi=100.0, default=20.0),
    Field("control_budget_fraction", "-", "compute budget of the control task as a fraction of its period",
          lo=0.05, hi=1.0, default=0.5),
    Field("telemetry_hz", "Hz", "rate of telemetry to the ground station (at most rate_hz)",
          lo=0.1, hi=100.0, default=4.0),
    Field("health_hz", "Hz", "rate of the LoopHealth message (logged and sent)", lo=0.1, hi=100.0, default=1.0),
    Field("watchdog_s", "s", "the watchdog zeroes thrust when the loop's tick counter stops this long "
          "(at least 2 control periods)", lo=0.02, hi=5.0, default=0.2),
    Field("stats_window", "-", "samples kept per timing statistic (p50/p99 are over the last this many)",
          kind=int, lo=16, hi=1_000_000, default=2048),
    Field("replan_period_s", "s", "replan periodically at this interval while in AUTO (0: only on events)",
          lo=0.0, hi=3600.0, default=10.0),
    Field("band_k_sigma", "-", "replan when the tracking error leaves the predicted k-sigma band",
          lo=0.5, hi=10.0, default=3.0),
    Field("band_debounce_s", "s", "the tracking error must stay outside the band this long to trigger a replan",
          lo=0.0, hi=60.0, default=1.0),
    Field("planner_deadline_s", "s", "deadline given to the planner worker for one search (the search at "
          "[planner] heuristic_weight gets fallback_share of it, the weighted-A* fallback the rest)",
          lo=0.05, hi=600.0, default=2.0),
    Field("slow_speed_fraction", "-", "failsafe SLOW: the plan is flown on its path at this fraction of its speed "
          "(reference clock, speed and yaw-rate setpoints scaled)", lo=0.05, hi=1.0, default=0.5),
    Field("hold_mode", "-", "HOLD: 'station_keep' (push back to the hold point, loiter style) or 'stop' "
          "(trim e: stop and drift)", kind=str, choices=("station_keep", "stop"), default="station_keep"),
    Field("hold_radius_m", "m", "station keeping: inside this distance of the hold point only velocity damping acts "
          "(the vessel rests and drifts)", lo=0.0, hi=1000.0, default=0.1),
    Field("hold_kp", "N/m", "station keeping: force per metre beyond hold_radius_m, towards the hold point",
          lo=0.0, hi=1e6, default=8.0),
    Field("hold_kd", "N s/m", "station keeping: extra force per m/s of speed over ground against the motion "
          "(on top of trim e's velocity LQR)", lo=0.0, hi=1e6, default=10.0),
    Field("hold_max_thrust_n", "N", "station keeping: largest force requested (the thruster's own limit also applies)",
          lo=0.0, hi=1e6, default=2.0),
)


@dataclass(frozen=True)
class LoopConfig:
    """Validated [loop] values (SI units); the `_ns` properties are what the scheduler and watchdog take."""

    rate_hz: float = 20.0
    control_budget_fraction: float = 0.5
    telemetry_hz: float = 4.0
    health_hz: float = 1.0
    watchdog_s: float = 0.2
    stats_window: int = 2048
    replan_period_s: float = 10.0
    band_k_sigma: float = 3.0
    band_debounce_s: float = 1.0
    planner_deadline_s: float = 2.0
    slow_speed_fraction: float = 0.5
    hold_mode: str = "station_keep"
    hold_radius_m: float = 0.1
    hold_kp: float = 8.0
    hold_kd: float = 10.0
    hold_max_thrust_n: float = 2.0

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)

    @property
    def control_budget_ns(self) -> int:
        return max(1, round(self.period_ns * self.control_budget_fraction))

    @property
    def telemetry_period_ns(self) -> int:
        return round(1e9 / self.telemetry_hz)

    @property
    def health_period_ns(self) -> int:
        return round(1e9 / self.health_hz)

    @property
    def watchdog_ns(self) -> int:
        return round(self.watchdog_s * 1e9)

    @property
    def replan_period_ns(self) -> int:
        return round(self.replan_period_s * 1e9)

    @property
    def planner_deadline_ns(self) -> int:
        return round(self.planner_deadline_s * 1e9)


def loop_config_from_dict(section: Any, source: str = "<config>") -> LoopConfig:
    """Validate a [loop] table (None or missing keys: defaults); one ConfigError naming the key otherwise."""
    vals = parse_table({} if section is None else section, LOOP_FIELDS, source, "loop")
    cfg = LoopConfig(**vals)
    if cfg.telemetry_hz > cfg.rate_hz:
        raise ConfigError(f"{source}: 'loop.telemetry_hz' = {cfg.telemetry_hz:g} exceeds 'loop.rate_hz' = "
                          f"{cfg.rate_hz:g}")
    if cfg.health_hz > cfg.rate_hz:
        raise ConfigError(f"{source}: 'loop.health_hz' = {cfg.health_hz:g} exceeds 'loop.rate_hz' = {cfg.rate_hz:g}")
    if cfg.watchdog_s < 2.0 / cfg.rate_hz - 1e-12:
        raise ConfigError(f"{source}: 'loop.watchdog_s' = {cfg.watchdog_s:g} is shorter than two control periods "
                          f"({2.0 / cfg.rate_hz:g} s at {cfg.rate_hz:g} Hz): it would trip in normal operation")
    return cfg


def default_loop_config() -> LoopConfig:
    return loop_config_from_dict({}, "<defaults>")


def reference_markdown(sections: Mapping[str, Sequence[Field]]) -> str:
    """A markdown table per section: key, unit, range, default, doc (generated, embedded in docs/onboard.md)."""
    lines: list[str] = []
    for name, fields in sections.items():
        lines += [f"### `[{name}]`", "", *reference_table(fields), ""]
    return "\n".join(lines)


def onboard_reference() -> str:
    """The generated part of docs/onboard.md: the default failsafe table and the [loop], [failsafe], [estimator] keys."""
    from autopilot.estimator_models import ESTIMATOR_FIELDS
    from autopilot.failsafe import FAILSAFE_FIELDS, default_policy, policy_markdown

    return ("### Failsafe table (defaults)\n\n" + policy_markdown(default_policy(None)) + "\n"
            + reference_markdown({"loop": LOOP_FIELDS, "failsafe": FAILSAFE_FIELDS, "estimator": ESTIMATOR_FIELDS}))


if __name__ == "__main__":  # pragma: no cover - doc generation helper
    print(onboard_reference(), end="")
