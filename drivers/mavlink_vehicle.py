"""The vessel as a MAVLink system: the GroundStationLink (commands, missions, params, telemetry out).

Heartbeat: MAV_TYPE_SURFACE_BOAT + MAV_AUTOPILOT_GENERIC, custom_mode = VehicleMode (ArduPilot
Rover numbers), SAFETY_ARMED in base_mode; with SYS_STATUS at the same rate, sent from the
endpoint's rx thread so a GCS sees the link even before the loop runs.  Both carry the health of the
loop's latest telemetry (sensor bits, CRITICAL in a failsafe that stops or holds: drivers.mavlink_health).

Acknowledgements: a request the loop may refuse (arm/disarm, DO_SET_MODE, NAV_RETURN_TO_LAUNCH,
DO_SET_HOME, and the SET_MODE message, whose ack carries its message id 11 as ArduPilot's does) is
answered when the loop has decided (`command_result`, within a control cycle): ACCEPTED when it was
carried out, FAILED with a STATUSTEXT saying why when it was refused ("AUTO refused: AUTO needs
the vessel armed"; WARNING, an arming refusal CRITICAL as ArduPilot's "PreArm: ...", refusal_severity).  A
malformed request is DENIED at once; other commands are acknowledged on receipt (ACCEPTED = valid and queued for the
loop).  A guided-mode go-to (MISSION_ITEM with current = 2, MAVProxy's
`guided` with guided_use_reposition 0) waits for the loop in the same way and is answered with a MISSION_ACK: ACCEPTED,
or ERROR when the vessel is not in GUIDED (drivers.mavlink_mission).

Guided targets (DO_REPOSITION, SET_POSITION_TARGET_*): drivers.mavlink_guided.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.clock import Clock
from autopilot.messages import (
    ArmCommand,
    GcsCommand,
    GoalCommand,
    LinkStats,
    Refusal,
    SetHomeCommand,
    SetModeCommand,
    Severity,
    Telemetry,
    VehicleMode,
)
from drivers.mavlink_acks import REFUSAL_RESULTS, TARGET_REFUSALS, PendingAcks, refusal_severity
from drivers.mavlink_core import MavEndpoint, param_int
from drivers.mavlink_guided import REPOSITION_FRAMES, GuidedTargets
from drivers.mavlink_health import sensor_flags, system_status
from drivers.mavlink_mission import GLOBAL_FRAMES, MissionServer
from drivers.mavlink_nav import GeoOrigin, valid_latlon
from drivers.mavlink_params import ParamServer
from drivers.mavlink_state import MavlinkStateSource  # re-exported: it usually shares this endpoint
from planner.geometry import wrap_pi

FORCE_ARM_MAGIC = 21196
SECURITY_REJECTS = frozenset({"unsigned", "bad_signature", "replay", "stale_stream"})
REJECT_REPORT_PERIOD_NS = 10_000_000_000
STATUSTEXT_LEN = 50
STATUSTEXT_MAX_CHUNKS = 8  # a text longer than 8 x 50 bytes less the final NUL (399 bytes) is cut
CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
IGNORED = frozenset(
    {
        "HEARTBEAT",
        "REQUEST_DATA_STREAM",
        "FILE_TRANSFER_PROTOCOL",
        "SYSTEM_TIME",
        "TIMESYNC",
        "ODOMETRY",
        "GPS_INPUT",
        "ATTITUDE",
        "SET_ACTUATOR_CONTROL_TARGET",
        "ACTUATOR_OUTPUT_STATUS",
        "STATUSTEXT",
        "COMMAND_ACK",
        "PARAM_VALUE",
    }
)


@dataclass(frozen=True)
class VehicleOptions:
    origin: GeoOrigin = GeoOrigin(0.0, 0.0)
    heartbeat_period_ns: int = 1_000_000_000
    params: Mapping[str, float] = field(default_factory=dict)  # read-only, answered to PARAM_REQUEST_*
    stall_ns: int = 2_000_000_000  # no telemetry from the loop this long: heartbeat says MAV_STATE_CRITICAL
    # the vessel's one ground speed (its trims' nominal speed, m/s; NaN: not known): a DO_REPOSITION asking for
    # another is refused (_reposition)
    speed_mps: float = math.nan


def _for_us(m: Any, ep: MavEndpoint) -> bool:
    ts = getattr(m, "target_system", 0)
    tc = getattr(m, "target_component", 0)
    return ts in (0, ep.system_id) and tc in (0, ep.component_id)


def text_chunks(text: str) -> list[bytes]:
    """The STATUSTEXT text fields of `text` (UTF-8), as MAVLink 2 and ArduPilot's GCS::send_textv chunk it: up to 50
    bytes, one field; longer, fields sent with one non-zero id and chunk_seq 0, 1, ... in which every field but the
    last is 50 bytes without a NUL, and the last is shorter (a NUL ends it: "Any null character in the text field is
    taken to mean this was the last chunk"), an empty one when the text fills its fields exactly.  A field never ends
    inside a character (each chunk decodes on its own): one that would is ended before it and padded with spaces.
    At most STATUSTEXT_MAX_CHUNKS fields: a longer text is cut, its last field shorter than 50 bytes."""
    raw = text.encode("utf-8", errors="replace") or b" "
    if len(raw) <= STATUSTEXT_LEN:
        return [raw]
    out: list[bytes] = []
    i = 0
    while len(raw) - i >= STATUSTEXT_LEN and len(out) < STATUSTEXT_MAX_CHUNKS - 1:
        end = i + STATUSTEXT_LEN
        while end < len(raw) and raw[end] & 0xC0 == 0x80:     # raw[end] continues the character before it
            end -= 1
        out.append(raw[i:end].ljust(STATUSTEXT_LEN, b" "))
        i = end
    last = raw[i : i + STATUSTEXT_LEN - 1]
    while len(raw) > i + len(last) and last and raw[i + len(last)] & 0xC0 == 0x80:
        last = last[:-1]                                      # (cut: never half a character)
    out.append(last)
    return out


class MavlinkVehicleLink(GuidedTargets):
    """GroundStationLink over one MAVLink endpoint (UDP or serial); see the module doc."""

    def __init__(
        self, ep: MavEndpoint, clock: Clock, options: VehicleOptions | None = None, own_endpoint: bool = True
    ) -> None:
        self.ep = ep
        self.clock = clock
        self.options = options or VehicleOptions()
        self._own = own_endpoint
        self._t0_ns = clock.now_ns()
        self._commands: collections.deque[GcsCommand] = collections.deque(maxlen=1000)
        self._lock = threading.Lock()
        self._acks = PendingAcks()
        self.mode = VehicleMode.HOLD
        self.armed = False
        self._last: Telemetry | None = None
        self._next_heartbeat_ns = 0
        self._text_id = 0
        self._text_lock = threading.Lock()
        self._unsupported_said: dict[str, int] = {}     # STATUSTEXT 'ignored: ...' -> when it was last said
        self.gcs_last_heartbeat_ns: int | None = None
        self._last_tel_ns: int | None = None  # our clock when the loop last reported
        self._reported_rejects: dict[str, int] = {}
        self._next_reject_report_ns = 0
        self.mission = MissionServer(ep, self.options.origin, self._commands.append, self._guided_request)
        self.params = ParamServer(ep, self.options.params)
        ep.add_handler(self._on_message)
        ep.add_ticker(self._tick)

    # ---- the port -----------------------------------------------------------------------

    def poll(self) -> list[GcsCommand]:
        out = []
        while self._commands:
            out.append(self._commands.popleft())
        return out

    def command_result(self, command: GcsCommand, refused: Refusal | None) -> None:
        """The loop's decision on `command`: the deferred COMMAND_ACK (a guided-mode go-to's MISSION_ACK; module doc), its
        result by the refusal's kind (REFUSAL_RESULTS), and a refusal's text as STATUSTEXT."""
        w = self._acks.take(command)
        if w is not None and w.mission:       # a guided-mode go-to (MISSION_ITEM current = 2): ArduPilot's answer
            result = mavlink2.MAV_MISSION_ACCEPTED if refused is None else mavlink2.MAV_MISSION_ERROR
            self.ep.send(self.ep.mav.mission_ack_encode(w.system, w.component, result,
                                                        mavlink2.MAV_MISSION_TYPE_MISSION))
        elif w is not None and w.echo is not None:      # SET_POSITION_TARGET_*: no ack exists
            if refused is None:
                self._echo_position_target(w.echo, command.t_ns)
            else:
                self.ep.counters.reject(TARGET_REFUSALS.get(refused.kind, "position_target_refused"))
        elif w is not None:
            result = mavlink2.MAV_RESULT_ACCEPTED if refused is None else REFUSAL_RESULTS[refused.kind]
            self.ep.send(self.ep.mav.command_ack_encode(w.command_id, result, 255, 0, w.system, w.component))
        if refused is not None:
            self.send_status_text(refused.text, refusal_severity(refused))

    def _queue_for_decision(self, m: Any, command: GcsCommand, mav_cmd: int | None = None, echo: bool = False) -> None:
        """Queue `command` for the loop, its COMMAND_ACK (for `mav_cmd`, default m.command), or with `echo` the echo
        of `m`, sent by command_result."""
        self._acks.expect(m, command, mav_cmd, echo=echo)
        self._commands.append(command)

    def _guided_request(self, m: Any, goal: GoalCommand) -> None:
        """A guided-mode go-to from the mission protocol: queued for the loop, its MISSION_ACK sent by command_result."""
        self._acks.expect(m, goal, mission=True)
        self._commands.append(goal)

    def send_telemetry(self, tel: Telemetry) -> None:
        ep, mav = self.ep, self.ep.mav
        with self._lock:
            last, self._last = self._last, tel
            self._last_tel_ns = self.clock.now_ns()
        boot_ms = self._boot_ms(tel.t_ns)
        pose = (tel.x_m, tel.y_m, tel.heading_rad, tel.u_mps, tel.v_mps, tel.r_radps)
        if all(math.isfinite(v) for v in pose):
            try:
                self._send_pose(tel, boot_ms)
            except (ValueError, OverflowError):
                ep.counters.reject("telemetry_range")  # e.g. a position no lat/lon can hold
        else:
            ep.counters.reject("telemetry_non_finite")  # the loop's bug must not stop the link
        for name, value in (
            ("P_HIT", tel.p_hit),
            ("PLAN_T", tel.plan_duration_s),
            ("THRUST_N", tel.thrust_n),
        ):
            if math.isfinite(value):
                ep.send(mav.named_value_float_encode(boot_ms, name.encode(), float(value)))
        self._send_status_texts(tel, last)
        if tel.plan and (last is None or last.plan != tel.plan):
            self.send_status_text(f"PLAN {tel.plan}", Severity.INFO)
        if tel.mission_seq >= 0 and (last is None or last.mission_seq != tel.mission_seq):
            ep.send(mav.mission_current_encode(tel.mission_seq, len(self.mission.items)))
        if tel.reached_seq >= 0 and (last is None or last.reached_seq != tel.reached_seq):
            ep.send(mav.mission_item_reached_encode(tel.reached_seq))
        with self._lock:    # the heartbeat's mode only now: a ground station hears the last item reached before HOLD
            self.mode, self.armed = tel.mode, tel.armed
        if last is None or (last.home_x_m, last.home_y_m) != (tel.home_x_m, tel.home_y_m):
            self.send_home()

    def _send_status_texts(self, tel: Telemetry, last: Telemetry | None) -> None:
        """The loop's failsafe status transitions since its last telemetry, in order, each a STATUSTEXT at its
        severity; before them, when the loop dropped older ones since its last telemetry (more waited than one
        telemetry carries; the loop records the count in its LoopHealth), a WARNING saying how many."""
        dropped = tel.status_texts_dropped - (last.status_texts_dropped if last is not None else 0)
        if dropped > 0:
            self.send_status_text(f"{dropped} older failsafe text{'s' if dropped > 1 else ''} not sent (too many)",
                                  Severity.WARNING)
        for st in tel.status_texts:
            self.send_status_text(st.text, st.severity)

    def send_home(self) -> bool:
        """HOME_POSITION (RTL's goal) from the latest telemetry; False when home is not known or not representable."""
        with self._lock:
            tel = self._last
        if tel is None or not (math.isfinite(tel.home_x_m) and math.isfinite(tel.home_y_m)):
            return False
        try:
            lat, lon = self.options.origin.to_e7(tel.home_x_m, tel.home_y_m)
            self.ep.send(self.ep.mav.home_position_encode(lat, lon, round(self.options.origin.alt_m * 1000),
                                                          tel.home_x_m, tel.home_y_m, 0.0, [1.0, 0.0, 0.0, 0.0],
                                                          0.0, 0.0, 0.0))
        except (ValueError, OverflowError):
            self.ep.counters.reject("telemetry_range")
            return False
        return True

    def _send_pose(self, tel: Telemetry, boot_ms: int) -> None:
        ep, mav = self.ep, self.ep.mav
        psi = wrap_pi(tel.heading_rad)
        c, s = math.cos(psi), math.sin(psi)
        vn, ve = c * tel.u_mps - s * tel.v_mps, s * tel.u_mps + c * tel.v_mps
        ep.send(mav.attitude_encode(boot_ms, 0.0, 0.0, psi, 0.0, 0.0, tel.r_radps))
        ep.send(mav.local_position_ned_encode(boot_ms, tel.x_m, tel.y_m, 0.0, vn, ve, 0.0))
        lat, lon = self.options.origin.to_e7(tel.x_m, tel.y_m)
        alt_mm = round(self.options.origin.alt_m * 1000)
        hdg = round(math.degrees(psi) * 100) % 36000
        ep.send(mav.global_position_int_encode(boot_ms, lat, lon, alt_mm, 0, _cm(vn), _cm(ve), 0, hdg))

    def send_status_text(self, text: str, severity: Severity = Severity.INFO) -> None:
        """STATUSTEXT `text`, chunked as text_chunks says when longer than 50 bytes (id 1..65535, then 1 again).
        Called from the loop's thread and the rx thread: one text's chunks are sent together, each text its own id."""
        chunks = text_chunks(text)
        with self._text_lock:
            if len(chunks) == 1:
                self.ep.send(self.ep.mav.statustext_encode(int(severity), chunks[0]))
                return
            self._text_id = self._text_id % 65535 + 1
            for i, chunk in enumerate(chunks):
                self.ep.send(self.ep.mav.statustext_encode(int(severity), chunk, self._text_id, i))

    def stats(self) -> LinkStats:
        """The endpoint's counters, with the ground station's last heartbeat (the gcs_lost failsafe's input)."""
        return dataclasses.replace(self.ep.stats(), last_heartbeat_ns=self.gcs_last_heartbeat_ns)

    def close(self) -> None:
        if self._own:
            self.ep.close()

    # ---- rx thread ------------------------------------------------------------------------

    def _boot_ms(self, t_ns: int) -> int:
        return ((t_ns - self._t0_ns) // 1_000_000) & 0xFFFFFFFF

    def _tick(self, t_ns: int) -> None:
        self.mission.tick(t_ns)
        if t_ns < self._next_heartbeat_ns:
            return
        self._next_heartbeat_ns = t_ns + self.options.heartbeat_period_ns
        stalled = self._last_tel_ns is not None and t_ns - self._last_tel_ns > self.options.stall_ns
        self.send_heartbeat(critical=stalled)
        st = self.ep.stats()
        self._report_rejects(st.rejected, t_ns)
        total = st.rx + st.rejected_total
        drop = min(10000, round(10000 * st.rejected_total / total)) if total else 0
        last = self._last
        mv = last.battery_v * 1000 if last is not None else math.nan
        volt = round(mv) if math.isfinite(mv) and 0 <= mv < 65535 else 65535
        fl = sensor_flags(last, stalled)
        self.ep.send(
            self.ep.mav.sys_status_encode(
                fl.present, fl.enabled, fl.health, 0, min(volt, 65535), -1, -1, drop, min(st.rejected_total, 65535),
                0, 0, 0, 0
            )
        )
        if last is not None and last.mission_seq >= 0:
            self.ep.send(self.ep.mav.mission_current_encode(last.mission_seq, len(self.mission.items)))

    def _report_rejects(self, rejected: Mapping[str, int], t_ns: int) -> None:
        """STATUSTEXT WARNING when packets were refused since the last report (at most every 10 s)."""
        if t_ns < self._next_reject_report_ns:
            return
        new = {
            k: v - self._reported_rejects.get(k, 0)
            for k, v in rejected.items()
            if k in SECURITY_REJECTS and v > self._reported_rejects.get(k, 0)
        }
        if not new:
            return
        self._reported_rejects = {k: v for k, v in rejected.items() if k in SECURITY_REJECTS}
        self._next_reject_report_ns = t_ns + REJECT_REPORT_PERIOD_NS
        text = "link rejected " + ", ".join(f"{n} {k}" for k, n in sorted(new.items()))
        self.send_status_text(text, Severity.WARNING)

    def send_heartbeat(self, critical: bool = False) -> None:
        """HEARTBEAT now; `critical` (MAV_STATE_CRITICAL) says the loop stopped reporting, else the state is the
        latest telemetry's (drivers.mavlink_health.system_status: CRITICAL in a failsafe that stops or holds).
        Mode, armed state and telemetry are read once, together (the rx thread's heartbeat races the loop thread's
        send_telemetry: read field by field, one heartbeat could carry two modes or two armed states)."""
        with self._lock:
            mode, armed, last = self.mode, self.armed, self._last
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        if mode in (VehicleMode.AUTO, VehicleMode.RTL):
            base |= mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
        if mode == VehicleMode.GUIDED:
            base |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        state = system_status(last, armed, critical)
        self.ep.send(
            self.ep.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_GENERIC, base, int(mode), state
            )
        )

    def _on_message(self, m: Any, t_ns: int) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT":
            if m.type == mavlink2.MAV_TYPE_GCS:
                self.gcs_last_heartbeat_ns = t_ns
            return
        if kind in IGNORED:
            return
        if not _for_us(m, self.ep):
            self.ep.counters.reject("not_for_us")
            return
        if kind == "COMMAND_LONG":
            self._command_long(m, t_ns)
        elif kind == "COMMAND_INT":
            self._command_int(m, t_ns)
        elif kind == "SET_MODE":
            if m.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and m.custom_mode in VehicleMode._value2member_map_:
                self._queue_for_decision(m, SetModeCommand(t_ns, VehicleMode(m.custom_mode)),
                                         mavlink2.MAVLINK_MSG_ID_SET_MODE)
            else:
                self.ep.counters.reject("bad_mode")
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._position_target(m, t_ns)
        elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
            self._position_target_global(m, t_ns)
        elif kind in ParamServer.KINDS:
            self.params.handle(m)
        elif not self.mission.handle(m, t_ns):
            self.ep.counters.reject("unsupported_message")

    def _ack(self, m: Any, result: int) -> None:
        self.ep.send(self.ep.mav.command_ack_encode(m.command, result, 255, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _command_long(self, m: Any, t_ns: int) -> None:
        cmd, p1, p2 = m.command, m.param1, m.param2
        accepted, denied = mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_DENIED
        if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if p1 not in (0.0, 1.0):
                self._ack(m, denied)
                return
            self._queue_for_decision(m, ArmCommand(t_ns, arm=p1 == 1.0, force=p2 == FORCE_ARM_MAGIC))
        elif cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            mode = param_int(p2)
            if (
                not (param_int(p1, 0) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
                or mode not in VehicleMode._value2member_map_
            ):
                self._ack(m, denied)
                return
            self._queue_for_decision(m, SetModeCommand(t_ns, VehicleMode(mode)))
        elif cmd == mavlink2.MAV_CMD_DO_SET_HOME:
            self._set_home(m, t_ns, p1 == 1.0, m.param5, m.param6)
        elif cmd == mavlink2.MAV_CMD_DO_REPOSITION:     # (ArduPilot takes it as COMMAND_INT in a global frame)
            self._reposition(m, t_ns, m.param5, m.param6)
        elif cmd == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._queue_for_decision(m, SetModeCommand(t_ns, VehicleMode.RTL))     # as SET_MODE RTL
        elif cmd == mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT:
            self._ack(m, accepted if self.mission.set_current(param_int(p1), t_ns) else denied)
        elif cmd == mavlink2.MAV_CMD_GET_HOME_POSITION or (
            cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE and param_int(p1) == mavlink2.MAVLINK_MSG_ID_HOME_POSITION
        ):
            sent = self.send_home()         # (before the ack: the ack tells the GCS it has what it asked for)
            self._ack(m, accepted if sent else mavlink2.MAV_RESULT_TEMPORARILY_REJECTED)
        elif cmd in (mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mavlink2.MAV_CMD_REQUEST_MESSAGE) and (
            cmd == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
            or param_int(p1) == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        ):
            self._ack(m, accepted)
            self.ep.send(self.ep.mav.autopilot_version_encode(CAPABILITIES, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0))
        else:
            self._ack(m, mavlink2.MAV_RESULT_UNSUPPORTED)

    def _set_home(self, m: Any, t_ns: int, current: bool, lat_deg: float, lon_deg: float) -> None:
        """MAV_CMD_DO_SET_HOME: param1 1 = here, else the latitude and longitude given (degrees)."""
        if current:
            self._queue_for_decision(m, SetHomeCommand(t_ns, current=True))
        elif valid_latlon(lat_deg, lon_deg):
            x, y = self.options.origin.to_local(lat_deg, lon_deg)
            self._queue_for_decision(m, SetHomeCommand(t_ns, x, y))
        else:
            self._ack(m, mavlink2.MAV_RESULT_DENIED)

    def _command_int(self, m: Any, t_ns: int) -> None:
        if m.command == mavlink2.MAV_CMD_DO_SET_HOME:
            if m.param1 != 1.0 and m.frame not in GLOBAL_FRAMES:
                self._ack(m, mavlink2.MAV_RESULT_UNSUPPORTED)     # a position in lat/lon only
            else:
                self._set_home(m, t_ns, m.param1 == 1.0, m.x * 1e-7, m.y * 1e-7)
            return
        if m.command == mavlink2.MAV_CMD_DO_REPOSITION and m.frame in REPOSITION_FRAMES:
            self._reposition(m, t_ns, m.x * 1e-7, m.y * 1e-7)
        else:
            self._ack(m, mavlink2.MAV_RESULT_UNSUPPORTED)

def _cm(v_mps: float) -> int:
    """m/s as the int16 cm/s of GLOBAL_POSITION_INT (saturated)."""
    return max(-32768, min(32767, round(v_mps * 100))) if math.isfinite(v_mps * 100) else 0


__all__ = ["MavlinkStateSource", "MavlinkVehicleLink", "VehicleOptions", "refusal_severity", "text_chunks"]
