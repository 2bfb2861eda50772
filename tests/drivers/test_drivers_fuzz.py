"""Fuzzing every parser (hypothesis): random and mutated bytes/frames never raise, and every input is counted."""

from __future__ import annotations

import math
import struct
import uuid

import can
import pytest
from _drv_common import KEY, LIMITS, ORIGIN, TIMEOUT_NS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.clock import SimClock
from drivers.can_thruster import CanThrusterDevice, CanThrusterLink, FrameError, ThrusterCodec
from drivers.mavlink_core import MavEndpoint, SafeMAVLink, Signing
from drivers.mavlink_mission import GLOBAL_FRAMES, check_item, raw_from_msg
from drivers.mavlink_nav import NavReject, odometry_to_nav
from drivers.mavlink_thruster import MavlinkThrusterDevice, MavlinkThrusterLink
from drivers.mavlink_vehicle import MavlinkStateSource, MavlinkVehicleLink, VehicleOptions

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
CODEC = ThrusterCodec()
floats_any = st.floats(allow_nan=True, allow_infinity=True, width=32)


class MemTransport:
    def __init__(self, datagrams: bool = True) -> None:
        self.datagrams = datagrams

    def read(self, timeout_s: float) -> bytes:
        return b""

    def write(self, buf: bytes) -> None:
        pass

    def close(self) -> None:
        pass


# ---- CAN ---------------------------------------------------------------------------------------


@given(st.binary(min_size=0, max_size=8))
@FUZZ
def test_can_command_decoder_rejects_or_decodes_any_payload(data: bytes) -> None:
    try:
        thrust, az, enable, counter = CODEC.decode_command(data)
    except FrameError as exc:
        assert exc.reason in ("length", "checksum", "range")
    else:
        assert math.isfinite(thrust) and abs(az) <= math.pi + 1e-3 and 0 <= counter <= 15


@given(st.floats(-400, 400), st.floats(-3.2, 3.2), st.booleans(), st.integers(0, 15),
       st.integers(0, 63), st.integers(0, 255))
@FUZZ
def test_can_mutated_command_is_caught_by_the_checksum(t: float, a: float, en: bool, c: int, bit: int,
                                                       _x: int) -> None:
    t = max(-327.68, min(327.67, t))
    a = max(-math.pi, min(math.pi, a))
    data = bytearray(CODEC.encode_command(t, a, en, c))
    assert CODEC.decode_command(bytes(data))[3] == c
    data[bit // 8] ^= 1 << (bit % 8)  # any single bit, the unused ones and the checksum's own included
    with pytest.raises(FrameError):
        CODEC.decode_command(bytes(data))


@pytest.fixture(scope="module")
def can_pair():
    clock = SimClock()
    ch = f"z-{uuid.uuid4().hex[:8]}"
    link = CanThrusterLink(can.Bus(interface="virtual", channel=ch), clock, LIMITS)
    dev = CanThrusterDevice(can.Bus(interface="virtual", channel=ch), clock, TIMEOUT_NS)
    yield link, dev
    link.close()
    dev.close()


frames = st.builds(
    lambda fid, ext, data, remote, err: can.Message(arbitration_id=fid if ext else fid & 0x7FF, is_extended_id=ext,
                                                    data=b"" if remote else data, is_remote_frame=remote,
                                                    is_error_frame=err),
    st.sampled_from([0x100, 0x101, 0x102, 0x0FF, 0x1FFFFFFF, 0]) | st.integers(0, 0x1FFFFFFF),
    st.booleans(), st.binary(max_size=8), st.booleans(), st.booleans())


@given(st.lists(frames, max_size=20))
@FUZZ
def test_can_receive_path_counts_every_random_frame(can_pair, batch: list[can.Message]) -> None:
    for endpoint in can_pair:
        before = endpoint.stats()
        for msg in batch:
            endpoint.listener.on_message_received(msg)
        after = endpoint.stats()
        seen = (after.rx - before.rx) + (after.rejected_total - before.rejected_total) + (
            after.bus_errors - before.bus_errors)
        assert seen == len(batch)
        assert "listener_error" not in after.rejected


# ---- MAVLink -------------------------------------------------------------------------------------


def _stack(signed: bool, datagrams: bool = True) -> MavEndpoint:
    """One endpoint carrying every MAVLink handler we have (vehicle, nav, thruster link and device)."""
    clock = SimClock(1_000_000_000)
    ep = MavEndpoint(MemTransport(datagrams), clock, 1, 1, "fuzz", signing=Signing(KEY) if signed else None)
    MavlinkVehicleLink(ep, clock, VehicleOptions(ORIGIN, params={"P": 1.0}))
    MavlinkStateSource(ep, clock, ORIGIN)
    MavlinkThrusterLink(ep, clock, LIMITS, 1, 25, own_endpoint=False)
    MavlinkThrusterDevice(ep, clock, LIMITS.max_thrust_n, TIMEOUT_NS, own_endpoint=False)
    return ep


@pytest.fixture(scope="module", params=["plain", "signed", "stream"])
def mav_stack(request):
    return _stack(request.param == "signed", datagrams=request.param != "stream")


def _valid_packets() -> list[bytes]:
    g = SafeMAVLink(None, 255, 190)
    msgs = [
        g.heartbeat_encode(6, 8, 0, 0, 0),
        g.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
        g.command_long_encode(1, 1, 176, 0, 1, 10, 0, 0, 0, 0, 0),
        g.mission_count_encode(1, 1, 2, 0),
        g.mission_item_int_encode(1, 1, 0, 6, 16, 0, 1, 0, 1, 0, 0, 423601000, -710942000, 0, 0),
        g.mission_request_list_encode(1, 1, 0),
        g.odometry_encode(1, 1, 12, 1, 2, 0, [1, 0, 0, 0], 0.1, 0, 0, 0, 0, 0.01, [0.1] * 21, [0.1] * 21),
        g.set_position_target_local_ned_encode(0, 1, 1, 1, 0x0FF8, 1, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        g.set_actuator_control_target_encode(5, 0, 1, 25, [0.5, 0.1, 1, 0, 0, 0, 0, 0]),
        g.param_request_list_encode(1, 1),
        g.gps_input_encode(0, 0, 0, 0, 0, 3, 423601000, -710942000, 0, 1, 1, 0, 0, 0, 0, 1, 1, 8),
    ]
    return [bytes(m.pack(g)) for m in msgs]


VALID = _valid_packets()


def _counted(ep: MavEndpoint) -> int:
    s = ep.stats()
    return s.rx + s.rejected_total


@given(st.binary(max_size=300))
@FUZZ
def test_mavlink_random_bytes_never_raise(mav_stack: MavEndpoint, data: bytes) -> None:
    mav_stack.feed(data, 1)
    assert "handler_error" not in mav_stack.stats().rejected
    assert "parse_error" not in mav_stack.stats().rejected


@given(st.sampled_from(range(len(VALID))), st.lists(st.tuples(st.integers(0, 300), st.integers(0, 255)),
                                                      min_size=1, max_size=6))
@FUZZ
def test_mavlink_mutated_packets_are_decoded_or_counted(mav_stack: MavEndpoint, which: int, edits) -> None:
    pkt = bytearray(VALID[which])
    for pos, val in edits:
        pkt[pos % len(pkt)] = val
    before = _counted(mav_stack)
    mav_stack.feed(bytes(pkt), 1)
    rejected = mav_stack.stats().rejected
    assert "handler_error" not in rejected and "parse_error" not in rejected, mav_stack.last_exception
    if mav_stack.transport.datagrams:
        assert _counted(mav_stack) > before  # a datagram always shows up: accepted or rejected


@given(st.builds(lambda *v: v, *([floats_any] * 9)), st.sampled_from([1, 8, 12, 20, 0, 7]),
       st.lists(floats_any, min_size=21, max_size=21))
@FUZZ
def test_odometry_parser_returns_a_finite_state_or_a_reason(vals, child: int, cov: list[float]) -> None:
    g = SafeMAVLink(None, 255, 190)
    x, y, vx, vy, r, qw, qx, qy, qz = vals
    m = g.odometry_encode(0, 1, child, x, y, 0, [qw, qx, qy, qz], vx, vy, 0, 0, 0, r, cov, cov)
    m = g.decode(bytearray(m.pack(g)))  # through the wire, as float32
    try:
        s = odometry_to_nav(m, 3)
    except NavReject as exc:
        assert exc.reason
        return
    assert all(math.isfinite(v) for v in (s.x_m, s.y_m, s.heading_rad, s.u_mps, s.v_mps, s.r_radps))
    if s.covariance is not None:
        assert all(math.isfinite(e) for row in s.covariance for e in row)


@given(st.integers(0, 65535), st.integers(0, 255), st.integers(0, 65535),
       st.lists(floats_any, min_size=4, max_size=4), st.integers(-(2**31), 2**31 - 1),
       st.integers(-(2**31), 2**31 - 1), floats_any, st.booleans(), floats_any, floats_any)
@FUZZ
def test_mission_items_are_accepted_or_refused_with_a_result(seq, frame, cmd, params, x, y, z, as_float, fx,
                                                             fy) -> None:
    g = SafeMAVLink(None, 255, 190)
    if as_float:
        m = g.mission_item_encode(1, 1, seq, frame, cmd, 0, 1, *params, fx, fy, z, 0)
    else:
        m = g.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, *params, x, y, z, 0)
    m = g.decode(bytearray(m.pack(g)))
    result = check_item(raw_from_msg(m))
    assert result in (mavlink2.MAV_MISSION_ACCEPTED, mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
                      mavlink2.MAV_MISSION_UNSUPPORTED, mavlink2.MAV_MISSION_INVALID_PARAM1,
                      mavlink2.MAV_MISSION_INVALID_PARAM5_X, mavlink2.MAV_MISSION_INVALID_PARAM6_Y)
    raw = raw_from_msg(m)
    assert struct.pack("<ii", raw.x, raw.y)  # fits the int32 wire fields
    if result == mavlink2.MAV_MISSION_ACCEPTED and as_float:
        # an accepted float item is where it says: no NaN or overflow turned into a far-away number
        scale = 1e7 if frame in GLOBAL_FRAMES else 1e4
        assert math.isfinite(m.x) and math.isfinite(m.y)
        assert abs(raw.x - m.x * scale) <= 0.5 and abs(raw.y - m.y * scale) <= 0.5


@pytest.mark.parametrize("fx, fy, result", [
    (math.nan, 1.0, mavlink2.MAV_MISSION_INVALID_PARAM5_X),
    (1.0, math.inf, mavlink2.MAV_MISSION_INVALID_PARAM6_Y),
    (-math.inf, math.nan, mavlink2.MAV_MISSION_INVALID_PARAM5_X),
    (3e5, 0.0, mavlink2.MAV_MISSION_INVALID_PARAM5_X),     # 3e9 in units of 0.1 mm: beyond int32
    (12.5, -3.25, mavlink2.MAV_MISSION_ACCEPTED),
])
def test_float_mission_item_in_a_local_frame_is_refused_when_its_position_cannot_be_carried(fx, fy, result) -> None:
    """A float MISSION_ITEM at x = NaN in LOCAL_NED used to be accepted as a waypoint 214.7 km away."""
    g = SafeMAVLink(None, 255, 190)
    m = g.mission_item_encode(1, 1, 0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_WAYPOINT, 0, 1,
                              0.0, 0.5, 0.0, math.nan, fx, fy, 0.0, 0)
    raw = raw_from_msg(g.decode(bytearray(m.pack(g))))
    assert check_item(raw) == result
    if result == mavlink2.MAV_MISSION_ACCEPTED:
        assert (raw.x, raw.y) == (125000, -32500)


COMMANDS = st.sampled_from([400, 176, 192, 520, 512, 511, 16, 0]) | st.integers(0, 65535)


@given(st.sampled_from([0, 1, 7]) | st.integers(0, 255), st.sampled_from([0, 1, 25]) | st.integers(0, 255), COMMANDS,
       st.lists(floats_any, min_size=8, max_size=8),
       st.integers(0, 0xFFFF), st.integers(0, 255))
@FUZZ
def test_well_formed_messages_with_wild_values_never_break_a_handler(mav_stack: MavEndpoint, ts, tc, cmd, f,
                                                                   mask, frame) -> None:
    g = SafeMAVLink(None, 255, 190)
    if mav_stack.signed:
        g.signing.secret_key, g.signing.sign_outgoing = KEY, True
        g.signing.timestamp = mav_stack.mav.signing.timestamp + 1
    msgs = [
        g.command_long_encode(ts, tc, cmd, 0, *f[:7]),
        g.command_int_encode(ts, tc, frame, cmd, 0, 0, *f[:4], 0, 0, f[4]),
        g.set_actuator_control_target_encode(5, ts % 2, ts, tc, f),
        g.set_position_target_local_ned_encode(0, ts, tc, frame, mask, *f[:6], 0, 0, 0, f[6], f[7]),
        g.set_mode_encode(ts, tc, cmd),
        g.actuator_output_status_encode(1, mask, f + [0.0] * 24),
        g.param_request_read_encode(ts, tc, b"P", cmd - 32768),
        g.mission_request_int_encode(ts, tc, cmd, frame % 3),
        g.mission_count_encode(ts, tc, cmd, frame % 3),
    ]
    mav_stack._reset_parser()  # a byte stream may still hold an earlier test's garbage
    before = mav_stack.stats().rx
    for m in msgs:
        mav_stack.feed(bytes(m.pack(g)), 1)
    rejected = mav_stack.stats().rejected
    assert "handler_error" not in rejected, mav_stack.last_exception
    assert mav_stack.stats().rx - before == len(msgs)


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=9, max_size=9), st.text(max_size=120),
       st.integers(-5, 2**20), st.lists(st.text(max_size=20), max_size=4), st.text(max_size=12),
       st.one_of(st.none(), st.booleans()), st.booleans())
@FUZZ
def test_telemetry_with_any_values_never_raises_into_the_loop(mav_stack: MavEndpoint, f, text: str, seq: int,
                                                              failsafes: list[str], action: str, prearm: bool | None,
                                                              flag: bool) -> None:
    from autopilot.messages import Severity, StatusText, Telemetry

    (veh,) = [h.__self__ for h in mav_stack._handlers if isinstance(getattr(h, "__self__", None),
                                                                     MavlinkVehicleLink)]
    veh.send_telemetry(Telemetry(1, *f[:6], p_hit=f[6], plan_duration_s=f[7], thrust_n=f[8], plan=text,
                                 status_texts=(StatusText(text, Severity.WARNING),), status_texts_dropped=seq,
                                 mission_seq=seq, reached_seq=seq, battery_v=f[0], failsafes=tuple(failsafes),
                                 failsafe_action=action, prearm_ok=prearm, bounds=flag, armed=flag,
                                 logging_ok=None if prearm is None else not prearm))
    veh._next_heartbeat_ns = 0
    veh._tick(2)


@given(st.binary(max_size=300))
@FUZZ
def test_a_serial_stream_resynchronises_after_garbage(data: bytes) -> None:
    ep = _stack(signed=False, datagrams=False)
    g = SafeMAVLink(None, 255, 190)
    ep.feed(data, 1)
    before = ep.stats().rx
    for _ in range(20):
        ep.feed(bytes(g.heartbeat_encode(6, 8, 0, 0, 0).pack(g)), 1)
    assert ep.stats().rx - before >= 5  # garbage can swallow at most one maximal packet's worth
