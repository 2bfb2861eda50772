"""CAN thruster specifics: the DBC, counter and checksum, the command timeout, and every failure being counted."""

from __future__ import annotations

import math
import struct
import uuid
from contextlib import contextmanager

import can
import pytest
from _drv_common import LIMITS, TIMEOUT_NS, free_tcp_port, wait_until
from _drv_proc import start_can_remote

from autopilot.clock import SimClock
from autopilot.messages import ThrusterFault, ThrusterLimits
from drivers.can_bus import open_bus
from drivers.can_thruster import (
    CanThrusterDevice,
    CanThrusterLink,
    FrameError,
    ThrusterCodec,
    checksum,
    load_database,
)
from drivers.config import CanConfig
from drivers.errors import BusOpenError, BusUnreachableError
from planner.errors import RiskpilotError


@contextmanager
def _pair(clock=None, limits: ThrusterLimits = LIMITS):
    """A link and a device on one virtual bus, and a third node that injects frames; all closed afterwards."""
    clock = clock or SimClock(1_000_000_000)
    ch = f"c-{uuid.uuid4().hex[:8]}"
    link = CanThrusterLink(can.Bus(interface="virtual", channel=ch), clock, limits)
    dev = CanThrusterDevice(can.Bus(interface="virtual", channel=ch), clock, TIMEOUT_NS)
    raw = can.Bus(interface="virtual", channel=ch)  # a third node: injects frames
    try:
        yield clock, link, dev, raw
    finally:
        link.close()
        dev.close()
        raw.shutdown()


def _frame(fid: int, data: bytes, **kw) -> can.Message:
    return can.Message(arbitration_id=fid, data=data, is_extended_id=False, **kw)


def _sealed_status(**values) -> bytes:
    """A THRUSTER_STATUS with any raw values (also ones encode_status would never send) and a correct checksum."""
    codec = ThrusterCodec()
    v = {"ThrustN": 1.0, "Rpm": 100, "AzimuthRad": 0.1, "TemperatureC": 30, "Fault": 0, "Enabled": 1, "Counter": 0,
         "Checksum": 0, **values}
    body = bytearray(codec.status.encode(v, strict=False))
    body[7] = checksum(0x101, bytes(body))
    return bytes(body)


def test_dbc_defines_the_two_frames_and_the_fault_table() -> None:
    db = load_database()
    assert db.version == "riskpilot-thruster-2"
    cmd, st = db.get_message_by_name("THRUSTER_CMD"), db.get_message_by_name("THRUSTER_STATUS")
    assert (cmd.frame_id, st.frame_id, cmd.length, st.length) == (0x100, 0x101, 8, 8)
    assert [s.name for s in cmd.signals] == ["ThrustN", "AzimuthRad", "Enable", "Counter", "Checksum"]
    assert cmd.get_signal_by_name("Counter").length == 4 and cmd.get_signal_by_name("Checksum").length == 8
    assert [(s.name, s.start, s.length) for s in st.signals] == [
        ("ThrustN", 0, 13), ("Rpm", 13, 13), ("AzimuthRad", 26, 13), ("TemperatureC", 39, 8), ("Fault", 47, 4),
        ("Enabled", 51, 1), ("Counter", 52, 4), ("Checksum", 56, 8)]
    for m in (cmd, st):  # the checksum is the whole of byte 7, the counter in bytes 5/6: no signal overlaps another
        bits = [b for s in m.signals for b in range(s.start, s.start + s.length)]
        assert len(bits) == len(set(bits)) and max(bits) == 63
    choices = {int(k): str(v) for k, v in st.get_signal_by_name("Fault").choices.items()}
    assert choices == {f.value: f.name for f in ThrusterFault}


def test_command_round_trips_and_any_flipped_bit_fails_the_checksum() -> None:
    codec = ThrusterCodec()
    data = codec.encode_command(-2.34, 1.5708, True, 13)
    assert codec.decode_command(data) == (pytest.approx(-2.34), pytest.approx(1.5708), True, 13)
    assert data[7] == checksum(0x100, data)
    for bit in range(56):  # every payload bit (the checksum byte itself excluded)
        bad = bytearray(data)
        bad[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(FrameError) as e:
            codec.decode_command(bytes(bad))
        assert e.value.reason == "checksum"
    with pytest.raises(FrameError, match="length"):
        codec.decode_command(data[:7])


def test_status_codec_clips_to_the_wire_range() -> None:
    codec = ThrusterCodec()
    st, counter = codec.decode_status(codec.encode_status(1e6, -1e9, 0.5, 500.0, ThrusterFault.STALL, True, 21), 7)
    assert (st.thrust_n, st.rpm, st.temperature_c, st.fault, st.t_ns) == (40.95, -8192, 215, ThrusterFault.STALL, 7)
    assert counter == 21 & 0xF


@pytest.mark.parametrize("values", [
    (40.95, 8190.0, math.pi, 215.0, ThrusterFault.OK, True, 15),            # every value at its top
    (-40.96, -8192.0, -math.pi, -40.0, ThrusterFault.UNDERVOLTAGE, False, 0),  # ... and at its bottom
    (8.0, 1697.0, 2.618, 85.0, ThrusterFault.OVERTEMP, False, 9),           # the built-in thruster at full thrust
    (-0.01, 2.0, -0.001, 20.0, ThrusterFault.AZIMUTH_FAULT, True, 1),       # one step of each resolution
])
def test_status_round_trips_at_the_range_edges_and_any_flipped_bit_fails_the_checksum(values) -> None:
    codec = ThrusterCodec()
    thrust, rpm, az, temp, fault, enabled, counter = values
    data = codec.encode_status(*values)
    st, got_counter = codec.decode_status(data, 5)
    # resolution: 0.01 N, 2 rpm, 0.001 rad, 1 degC
    assert st.thrust_n == pytest.approx(thrust, abs=0.005) and st.rpm == pytest.approx(rpm, abs=1.0)
    assert st.azimuth_rad == pytest.approx(az, abs=0.0005) and st.temperature_c == temp
    assert (st.fault, st.enabled, got_counter, st.t_ns) == (fault, enabled, counter, 5)
    assert data[7] == checksum(0x101, data)
    for bit in range(64):  # every bit, the checksum byte's own included
        bad = bytearray(data)
        bad[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(FrameError) as e:
            codec.decode_status(bytes(bad), 5)
        assert e.value.reason == "checksum"
    with pytest.raises(FrameError, match="length"):
        codec.decode_status(data[:7], 5)


def test_the_status_frame_carries_this_vessels_thruster_with_margin() -> None:
    """The narrowed status (layout 2) still holds the thruster of the built-in and the deployed vessel, and the rpm
    the HIL simulator reports at full thrust, with at least 4x to spare."""
    import tomllib
    from pathlib import Path

    from _drv_common import REPO

    from autopilot.config import builtin_text
    from hil_sim.vessel_io import ThermalParams

    codec = ThrusterCodec()
    for text in (builtin_text("vessel.toml"), (Path(REPO) / "deploy" / "vessel.toml").read_text(encoding="utf-8")):
        max_thrust_n = tomllib.loads(text)["thruster"]["max_thrust_n"]
        assert max_thrust_n == 8.0
        assert codec.wire_max_status_thrust_n >= 5 * max_thrust_n
        rpm = ThermalParams().rpm_per_sqrt_n * math.sqrt(max_thrust_n)  # 1697 rpm
        assert codec.wire_max_rpm >= 4 * rpm
        assert codec.wire_max_status_thrust_n <= codec.wire_max_thrust_n  # the command can still ask for more


def test_reverse_is_refused_without_reverse_thrust() -> None:
    with _pair(limits=ThrusterLimits(8.0, math.pi, reverse_thrust=False)) as (_, link, dev, raw):
        c = link.command(-3.0, 0.0, True)
        assert c.thrust_n == 0.0 and c.limited


def test_device_stops_exactly_after_the_timeout_on_a_sim_clock() -> None:
    with _pair() as (clock, link, dev, raw):
        link.command(4.0, 0.3, True)
        assert wait_until(lambda: dev.stats().rx == 1)
        assert dev.setpoint().thrust_n == pytest.approx(4.0)
        clock.advance_ns(TIMEOUT_NS)
        assert dev.setpoint().thrust_n == pytest.approx(4.0) and not dev.timed_out  # at the limit: still on
        clock.advance_ns(1)
        sp = dev.setpoint()
        assert (sp.thrust_n, sp.enable, sp.azimuth_rad) == (0.0, False, pytest.approx(0.3))
        assert dev.timeouts == 1
        dev.send_status(0.0, 0.0, 0.3, 30.0)
        st = wait_until(link.status)
        assert st.fault == ThrusterFault.CMD_TIMEOUT and not st.enabled
        link.command(1.0, 0.0, True)  # commands resume: obeyed again
        assert wait_until(lambda: dev.setpoint().thrust_n == pytest.approx(1.0))
        assert dev.timeouts == 1


def test_repeated_counter_is_stale_and_a_gap_is_counted() -> None:
    with _pair() as (_, link, dev, raw):
        codec = ThrusterCodec()
        raw.send(_frame(0x100, codec.encode_command(1.0, 0.0, True, 5)))
        raw.send(_frame(0x100, codec.encode_command(2.0, 0.0, True, 5)))  # same counter: stale
        raw.send(_frame(0x100, codec.encode_command(3.0, 0.0, True, 9)))  # 3 frames lost
        st = wait_until(lambda: (s := dev.stats()).rx + s.rejected_total >= 3 and s)
        assert st.rx == 2 and st.rejected == {"counter_stale": 1}
        assert dev.counter_gaps == 1 and dev.setpoint().thrust_n == pytest.approx(3.0)


def test_malformed_and_foreign_frames_are_counted_by_reason() -> None:
    with _pair() as (_, link, dev, raw):
        codec = ThrusterCodec()
        good = codec.encode_command(1.0, 0.0, True, 1)
        raw.send(_frame(0x100, good[:7] + bytes([good[7] ^ 0xFF])))
        raw.send(_frame(0x100, good[:6]))
        raw.send(_frame(0x1FF, good))
        raw.send(can.Message(arbitration_id=0x100, data=good, is_extended_id=True))
        raw.send(_frame(0x100, b"", is_remote_frame=True))
        raw.send(can.Message(is_error_frame=True))
        raw.send(_frame(0x100, good))
        st = wait_until(lambda: (s := dev.stats()).rx >= 1 and s)
        assert st.rejected == {"checksum": 1, "length": 1, "foreign": 3}
        assert st.bus_errors == 1 and st.rx == 1
        raw.send(_frame(0x101, b"\x00" * 7))
        raw.send(_frame(0x101, _sealed_status(Fault=15)))  # fault code 15: not in the table
        raw.send(_frame(0x101, b"\x00" * 8))  # the checksum of an all-zero frame is not 0
        lst = wait_until(lambda: (s := link.stats()).rejected_total >= 9 and s)
        assert lst.rejected == {"length": 1, "fault_code": 1, "checksum": 1, "foreign": 6} and link.status() is None
        assert lst.bus_errors == 1


def test_a_listener_exception_is_counted_and_reception_goes_on(monkeypatch: pytest.MonkeyPatch) -> None:
    with _pair() as (_, link, dev, raw):
        calls = {"n": 0}
        real = link.codec.decode_status

        def flaky(data, t_ns):
            calls["n"] += 1
            if calls["n"] == 1:
                raise RuntimeError("bug in a handler")
            return real(data, t_ns)

        monkeypatch.setattr(link.codec, "decode_status", flaky)
        dev.send_status(1.0, 10.0, 0.0, 20.0)
        dev.send_status(2.0, 20.0, 0.0, 20.0)
        st = wait_until(link.status)
        assert st is not None and st.thrust_n == 2.0
        assert link.stats().rejected == {"decode": 1}


class FlakyBus(can.BusABC):
    """A virtual bus whose recv raises on the first `fail` calls (a bad adapter)."""

    def __init__(self, channel: str, fail: int) -> None:
        self._inner = can.Bus(interface="virtual", channel=channel)
        self.fail = fail
        super().__init__(channel=channel)

    def _recv_internal(self, timeout):
        if self.fail > 0:
            self.fail -= 1
            raise can.CanOperationError("adapter hiccup")
        return self._inner.recv(timeout), False

    def send(self, msg, timeout=None):
        self._inner.send(msg, timeout)

    def shutdown(self) -> None:
        self._inner.shutdown()
        super().shutdown()


def test_bus_receive_errors_are_counted_and_do_not_kill_the_receive_thread() -> None:
    ch = f"f-{uuid.uuid4().hex[:8]}"
    clock = SimClock()
    link = CanThrusterLink(FlakyBus(ch, fail=5), clock, LIMITS)
    dev = CanThrusterDevice(can.Bus(interface="virtual", channel=ch), clock, TIMEOUT_NS)
    try:
        assert wait_until(lambda: link.stats().bus_errors == 5)
        dev.send_status(1.5, 10.0, 0.0, 20.0)
        st = wait_until(link.status)
        assert st is not None and st.thrust_n == 1.5
        assert isinstance(link.listener.last_exception, can.CanOperationError)
    finally:
        link.close()
        dev.close()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_python_can_notifier_dies_without_on_error() -> None:
    """Pins the python-can 4.6 behaviour that the CAN endpoints run their own receive loop for (ECOSYSTEM 2.1)."""

    class Raising(can.Listener):
        def __init__(self) -> None:
            self.n = 0

        def on_message_received(self, msg: can.Message) -> None:
            self.n += 1
            raise RuntimeError("boom")

    ch = f"n-{uuid.uuid4().hex[:8]}"
    rx, tx = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    lis = Raising()
    notifier = can.Notifier(rx, [lis], timeout=0.02)
    try:
        tx.send(_frame(1, b"a"))
        assert wait_until(lambda: notifier.exception is not None)
        tx.send(_frame(1, b"b"))
        wait_until(lambda: lis.n > 1, 0.3)
        assert lis.n == 1  # the second frame was never delivered
    finally:
        notifier.stop()
        rx.shutdown()
        tx.shutdown()


def test_send_on_a_dead_bus_is_counted_not_raised() -> None:
    with _pair() as (_, link, dev, raw):
        link.bus.shutdown()
        c = link.command(1.0, 0.0, True)
        assert not c.sent and c.thrust_n == 1.0
        assert link.stats().bus_errors == 1 and link.stats().tx == 0


def test_a_bus_that_cannot_be_opened_is_one_clear_error() -> None:
    with pytest.raises(BusOpenError) as e:
        open_bus(CanConfig("socketcan", "can0", 500_000, 0.3))
    assert isinstance(e.value, RiskpilotError)
    assert "socketcan" in str(e.value) and "can0" in str(e.value)
    with pytest.raises(BusOpenError) as e:  # nothing listens there: not reachable (now), which open_bus says
        open_bus(CanConfig("remote", "ws://127.0.0.1:1/", 0, 0.3))
    assert isinstance(e.value, BusUnreachableError) and str(e.value).startswith("cannot reach CAN bus")


def test_losing_the_remote_bus_server_is_counted_and_close_still_works() -> None:
    port = free_tcp_port()
    server = start_can_remote(port, "lost")
    link = CanThrusterLink.open(CanConfig("remote", f"ws://127.0.0.1:{port}/", 0, 0.3), SimClock(), LIMITS)
    try:
        assert link.command(1.0, 0.0, True).sent
        server.kill()
        server.wait()
        assert wait_until(lambda: not link.command(1.0, 0.0, True).sent, 2.0)
        assert wait_until(lambda: link.stats().bus_errors >= 2, 2.0)  # failed sends and the dead receive path
    finally:
        link.close()  # must not raise although the server is gone
        if server.poll() is None:
            server.kill()
    assert link.closed


# ---- THRUSTER_STATUS integrity on the autopilot side: checksum and rolling counter -------------------------------


def test_a_good_status_stream_is_taken_frame_by_frame() -> None:
    with _pair() as (clock, link, dev, raw):
        for i in range(40):  # the counter wraps twice
            assert dev.send_status(0.1 * i, 10.0 * i, 0.0, 20.0)
            assert wait_until(lambda i=i: link.stats().rx == i + 1), i
            st = link.status()
            assert st is not None and st.thrust_n == pytest.approx(0.1 * i) and st.rpm == pytest.approx(10.0 * i)
        s = link.stats()
        assert (s.rx, s.rejected, link.counter_gaps) == (40, {}, 0)


def test_a_status_with_a_bad_checksum_is_rejected_and_counted() -> None:
    codec = ThrusterCodec()
    with _pair() as (clock, link, dev, raw):
        good = codec.encode_status(2.0, 800.0, 0.2, 30.0, ThrusterFault.OK, True, 3)
        for i in range(3):
            bad = bytearray(good)
            bad[i] ^= 0x10  # a flipped bit in the thrust / rpm / azimuth
            raw.send(_frame(0x101, bytes(bad)))
        raw.send(_frame(0x101, good[:7] + bytes([(good[7] + 1) & 0xFF])))  # the checksum itself wrong
        s = wait_until(lambda: (s := link.stats()).rejected_total >= 4 and s)
        assert (s.rejected, s.rx, s.last_rx_ns, link.status()) == ({"checksum": 4}, 0, None, None)
        raw.send(_frame(0x101, good))
        st = wait_until(link.status)
        assert st is not None and st.thrust_n == pytest.approx(2.0) and link.stats().rx == 1


def test_a_frozen_status_stream_is_stale_and_the_status_ages_into_thruster_lost() -> None:
    """A controller that keeps repeating its last frame (same counter): every repeat is rejected, status() keeps the
    time of the last good frame, so its age grows and the loop's thruster_lost failsafe fires."""
    from autopilot.failsafe import FailsafeConfig
    from autopilot.failsafe_conditions import link_conditions

    codec = ThrusterCodec()
    with _pair() as (clock, link, dev, raw):
        fs = FailsafeConfig()
        assert dev.send_status(1.0, 600.0, 0.0, 25.0)  # counter 0 (the device's first)
        first = wait_until(link.status)
        assert first is not None
        frozen = codec.encode_status(1.0, 600.0, 0.0, 25.0, ThrusterFault.OK, True, 1)
        raw.send(_frame(0x101, frozen))  # the next counter: taken
        assert wait_until(lambda: link.stats().rx == 2)
        t_good = link.status().t_ns
        ages = []
        for n in range(1, 11):  # then the same frame again and again, 0.1 s apart
            clock.advance_ns(100_000_000)
            raw.send(_frame(0x101, frozen))
            assert wait_until(lambda n=n: link.stats().rejected.get("counter_stale", 0) == n), n
            st = link.status()
            assert st is not None and st.t_ns == t_good
            ages.append(clock.now_ns() - st.t_ns)
        assert ages == [100_000_000 * n for n in range(1, 11)]
        s = link.stats()
        assert (s.rx, s.rejected, s.last_rx_ns) == (2, {"counter_stale": 10}, t_good)
        cond = link_conditions(fs, clock.now_ns(), None, None, link.status().t_ns, None)
        assert cond["thruster_lost"] and ages[-1] > fs.thruster_lost_s * 1e9
        # the controller comes back to life (counter moves on): fresh again
        raw.send(_frame(0x101, codec.encode_status(1.5, 700.0, 0.0, 25.0, ThrusterFault.OK, True, 2)))
        assert wait_until(lambda: link.stats().rx == 3)
        assert link.status().t_ns == clock.now_ns() and link.status().thrust_n == pytest.approx(1.5)
        assert not link_conditions(fs, clock.now_ns(), None, None, link.status().t_ns, None)["thruster_lost"]


def test_a_rogue_ok_frame_does_not_overwrite_a_fault() -> None:
    """The thruster reports OVERTEMP, disabled; another node sends 'Fault=0, Enabled=1' frames: the old layout, a
    wrong checksum, and a well-formed one repeating the thruster's counter. None of them clears the fault."""
    codec = ThrusterCodec()
    with _pair() as (clock, link, dev, raw):
        assert dev.send_status(0.0, 0.0, 0.1, 90.0, fault=ThrusterFault.OVERTEMP, enabled=False)  # counter 0
        st = wait_until(link.status)
        assert st is not None and st.fault == ThrusterFault.OVERTEMP and not st.enabled
        # layout 1 (riskpilot-thruster-1): 1 N, 1000 rpm, 0.1 rad, 30 degC, Fault=0 in bits 56-59, Enabled=1 in bit 60
        old_layout = struct.pack("<hhhBB", 100, 1000, 1000, 70, 0x10)
        rogue_ok = bytearray(codec.encode_status(3.0, 1000.0, 0.1, 30.0, ThrusterFault.OK, True, 1))
        rogue_ok[7] ^= 0x01                                                  # a near-miss checksum
        replay = codec.encode_status(3.0, 1000.0, 0.1, 30.0, ThrusterFault.OK, True, 0)  # the thruster's counter
        for data in (old_layout, bytes(rogue_ok), replay):
            raw.send(_frame(0x101, data))
        s = wait_until(lambda: (s := link.stats()).rejected_total >= 3 and s)
        assert s.rejected == {"checksum": 2, "counter_stale": 1} and s.rx == 1
        st = link.status()
        assert st is not None and st.fault == ThrusterFault.OVERTEMP and not st.enabled and st.temperature_c == 90
        assert dev.send_status(0.0, 0.0, 0.1, 80.0, fault=ThrusterFault.OVERTEMP, enabled=False)  # counter 1: taken
        assert wait_until(lambda: link.stats().rx == 2)
        assert link.status().temperature_c == 80 and link.status().fault == ThrusterFault.OVERTEMP


def test_a_status_counter_jump_is_taken_and_counted_as_lost_frames() -> None:
    codec = ThrusterCodec()
    with _pair() as (clock, link, dev, raw):
        for c in (4, 5, 9, 10, 4):  # 3 lost, then 9 lost (10 -> 4 wraps)
            raw.send(_frame(0x101, codec.encode_status(float(c), 0.0, 0.0, 20.0, ThrusterFault.OK, True, c)))
        assert wait_until(lambda: link.stats().rx == 5)
        assert link.counter_gaps == 2 and link.stats().rejected == {} and link.status().thrust_n == 4.0
