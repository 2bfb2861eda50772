"""The peer side of the vessel's MAVLink link: a scripted ground station / navigation computer.

For tests, benches and the simulator (which plays the navigation computer by sending ODOMETRY).
Waiting uses the injected clock, so give it a real clock (MonotonicClock).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.clock import Clock
from autopilot.messages import VehicleMode
from drivers.mavlink_core import MavEndpoint
from drivers.mavlink_nav import quaternion_from_yaw, upper21_from

LOG_LIMIT = 20000


class MavlinkPeer:
    """Records what it receives; `wait()` for a message type after a `mark()`; protocol helpers."""

    def __init__(
        self, ep: MavEndpoint, clock: Clock, target_system: int = 1, target_component: int = 1
    ) -> None:
        self.ep = ep
        self.clock = clock
        self.target = (target_system, target_component)
        self._log: list[Any] = []
        self._base = 0  # index of _log[0] in the full history
        self._cond = threading.Condition()
        ep.add_handler(self._on_message)

    def _on_message(self, m: Any, t_ns: int) -> None:
        with self._cond:
            self._log.append(m)
            if len(self._log) > LOG_LIMIT:
                drop = len(self._log) - LOG_LIMIT
                del self._log[:drop]
                self._base += drop
            self._cond.notify_all()

    def mark(self) -> int:
        with self._cond:
            return self._base + len(self._log)

    def received(self, kind: str, since: int = 0) -> list[Any]:
        with self._cond:
            start = max(0, since - self._base)
            return [m for m in self._log[start:] if m.get_type() == kind]

    def wait(
        self,
        kind: str,
        timeout_s: float = 2.0,
        since: int | None = None,
        pred: Callable[[Any], bool] | None = None,
    ) -> Any | None:
        """The first `kind` message received after `since` (default: now) matching `pred`, or None."""
        idx = self.mark() if since is None else since
        deadline = self.clock.now_ns() + int(timeout_s * 1e9)
        with self._cond:
            while True:
                start = max(0, idx - self._base)
                for m in self._log[start:]:
                    if m.get_type() == kind and (pred is None or pred(m)):
                        return m
                idx = self._base + len(self._log)
                if self.clock.now_ns() >= deadline:
                    return None
                self._cond.wait(0.01)

    # ---- GCS ----------------------------------------------------------------------------------

    def heartbeat(self) -> None:
        self.ep.send(
            self.ep.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE
            )
        )

    def wait_vehicle(self, timeout_s: float = 3.0) -> Any | None:
        """Send GCS heartbeats (so a udpin vehicle learns us) until the vehicle's heartbeat arrives."""
        deadline = self.clock.now_ns() + int(timeout_s * 1e9)
        while self.clock.now_ns() < deadline:
            since = self.mark()
            self.heartbeat()
            hb = self.wait("HEARTBEAT", 0.2, since, lambda m: m.type == mavlink2.MAV_TYPE_SURFACE_BOAT)
            if hb is not None:
                return hb
        return None

    def command_long(self, command: int, params: Sequence[float] = (), timeout_s: float = 2.0) -> int | None:
        """Send COMMAND_LONG; the COMMAND_ACK result, or None on timeout."""
        p = [*params, *([0.0] * 7)][:7]
        since = self.mark()
        self.ep.send(self.ep.mav.command_long_encode(self.target[0], self.target[1], command, 0, *p))
        ack = self.wait("COMMAND_ACK", timeout_s, since, lambda m: m.command == command)
        return None if ack is None else int(ack.result)

    def arm(self, arm: bool = True, force: bool = False) -> int | None:
        return self.command_long(
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1.0 if arm else 0.0, 21196.0 if force else 0.0]
        )

    def set_mode(self, mode: VehicleMode | int) -> int | None:
        return self.command_long(
            mavlink2.MAV_CMD_DO_SET_MODE,
            [float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(int(mode))],
        )

    def set_mission_current(self, seq: int) -> int | None:
        """MAV_CMD_DO_SET_MISSION_CURRENT: fly on from item `seq`.  The COMMAND_ACK result."""
        return self.command_long(mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT, [float(seq)])

    def upload_mission(
        self,
        items: Sequence[tuple[float, float]],
        timeout_s: float = 5.0,
        frame: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        acceptance_radius_m: float = 1.0,
    ) -> int | None:
        """Upload waypoints (lat, lon in degrees; or x, y in metres for LOCAL_NED). The MISSION_ACK type that ends it:
        an INVALID_SEQUENCE ack does not (the vehicle keeps the upload, as ArduPilot: the answer to an item sent twice
        when a request was repeated), the next request is answered."""
        since = self.mark()
        mav = self.ep.mav
        self.ep.send(mav.mission_count_encode(self.target[0], self.target[1], len(items), 0))
        deadline = self.clock.now_ns() + int(timeout_s * 1e9)
        scale = 1e4 if frame == mavlink2.MAV_FRAME_LOCAL_NED else 1e7
        while self.clock.now_ns() < deadline:
            ack = [a for a in self.received("MISSION_ACK", since) if a.type != mavlink2.MAV_MISSION_INVALID_SEQUENCE]
            if ack:
                return int(ack[0].type)
            req = self.wait("MISSION_REQUEST_INT", 0.05, since)
            if req is None:
                continue
            since = self.mark()
            a, b = items[req.seq]
            self.ep.send(
                mav.mission_item_int_encode(
                    self.target[0],
                    self.target[1],
                    req.seq,
                    frame,
                    mavlink2.MAV_CMD_NAV_WAYPOINT,
                    int(req.seq == 0),
                    1,
                    0.0,
                    acceptance_radius_m,
                    0.0,
                    math.nan,
                    round(a * scale),
                    round(b * scale),
                    0.0,
                    0,
                )
            )
        return None

    def download_mission(self, timeout_s: float = 3.0) -> list[Any] | None:
        """MISSION_ITEM_INT messages of the vehicle's mission, or None on a timeout."""
        mav = self.ep.mav
        since = self.mark()
        self.ep.send(mav.mission_request_list_encode(self.target[0], self.target[1], 0))
        count = self.wait("MISSION_COUNT", timeout_s, since)
        if count is None:
            return None
        out = []
        for seq in range(count.count):
            since = self.mark()
            self.ep.send(mav.mission_request_int_encode(self.target[0], self.target[1], seq, 0))
            item = self.wait("MISSION_ITEM_INT", timeout_s, since, _seq_is(seq))
            if item is None:
                return None
            out.append(item)
        self.ep.send(mav.mission_ack_encode(self.target[0], self.target[1], mavlink2.MAV_MISSION_ACCEPTED, 0))
        return out

    def goto_local(
        self, x_m: float, y_m: float, yaw_rad: float = math.nan, timeout_s: float = 2.0
    ) -> Any | None:
        """SET_POSITION_TARGET_LOCAL_NED (position, yaw if given); returns the echoed target."""
        mask = 0x0FF8 & ~(1 << 10) if math.isfinite(yaw_rad) else 0x0FF8  # position (+ yaw) only
        since = self.mark()
        self.ep.send(
            self.ep.mav.set_position_target_local_ned_encode(
                0,
                self.target[0],
                self.target[1],
                mavlink2.MAV_FRAME_LOCAL_NED,
                mask,
                x_m,
                y_m,
                0.0,
                0,
                0,
                0,
                0,
                0,
                0,
                yaw_rad if math.isfinite(yaw_rad) else 0.0,
                0.0,
            )
        )
        return self.wait("POSITION_TARGET_LOCAL_NED", timeout_s, since)

    def params(self, timeout_s: float = 2.0) -> dict[str, float]:
        since = self.mark()
        self.ep.send(self.ep.mav.param_request_list_encode(self.target[0], self.target[1]))
        first = self.wait("PARAM_VALUE", timeout_s, since)
        if first is None:
            return {}
        deadline = self.clock.now_ns() + int(timeout_s * 1e9)
        while self.clock.now_ns() < deadline:
            got = {m.param_id: m.param_value for m in self.received("PARAM_VALUE", since)}
            if len(got) >= first.param_count:
                return got
            self.wait("PARAM_VALUE", 0.05)
        return {m.param_id: m.param_value for m in self.received("PARAM_VALUE", since)}

    # ---- navigation computer -------------------------------------------------------------------

    def send_odometry(
        self,
        x_m: float,
        y_m: float,
        heading_rad: float,
        u_mps: float = 0.0,
        v_mps: float = 0.0,
        r_radps: float = 0.0,
        covariance: Sequence[Sequence[float]] | None = None,
        time_usec: int | None = None,
        reset_counter: int = 0,
        quality: int = 100,
    ) -> bool:
        """ODOMETRY (LOCAL_NED pose, BODY_FRD twist); covariance 6x6 over [x, y, psi, u, v, r] or None."""
        pose = [math.nan] + [0.0] * 20
        twist = [math.nan] + [0.0] * 20
        if covariance is not None:
            full_p = [[0.0] * 6 for _ in range(6)]
            full_t = [[0.0] * 6 for _ in range(6)]
            axes = (0, 1, 5)
            for a in range(3):
                for b in range(3):
                    full_p[axes[a]][axes[b]] = float(covariance[a][b])
                    full_t[axes[a]][axes[b]] = float(covariance[a + 3][b + 3])
            pose, twist = upper21_from(full_p), upper21_from(full_t)
        t_us = self.clock.now_ns() // 1000 if time_usec is None else time_usec
        return self.ep.send(
            self.ep.mav.odometry_encode(
                t_us,
                mavlink2.MAV_FRAME_LOCAL_NED,
                mavlink2.MAV_FRAME_BODY_FRD,
                x_m,
                y_m,
                0.0,
                quaternion_from_yaw(heading_rad),
                u_mps,
                v_mps,
                0.0,
                0.0,
                0.0,
                r_radps,
                pose,
                twist,
                reset_counter,
                mavlink2.MAV_ESTIMATOR_TYPE_VIO,
                quality,
            )
        )


def _seq_is(seq: int) -> Callable[[Any], bool]:
    return lambda m: bool(m.seq == seq)
