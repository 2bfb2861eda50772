"""Driver codec throughput: CAN thruster frames (cantools) and MAVLink messages, signed and unsigned.

Run: python bench/bench_drivers.py [--seconds 0.3]
Prints one line per case: messages (or frames) per second encoded (built + packed, signed when
stated; best of 3 runs) and decoded. MAVLink decoding goes through our endpoint's parser
(SafeMAVLink.parse_buffer, one datagram at a time, signature checked), so the figure is what the
rx thread pays per message.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from autopilot.clock import MonotonicClock
from drivers.can_thruster import ThrusterCodec
from drivers.mavlink_core import SafeMAVLink
from drivers.mavlink_nav import quaternion_from_yaw

KEY = bytes(range(32))


def rate(fn: Callable[[], object], seconds: float) -> float:
    """Calls per second of `fn`, best of 3 runs of about `seconds` each."""
    clock = MonotonicClock()
    best = 0.0
    for _ in range(3):
        n, t0 = 0, clock.now_ns()
        end = t0 + int(seconds * 1e9)
        while True:
            for _ in range(100):
                fn()
            n += 100
            t = clock.now_ns()
            if t >= end:
                break
        best = max(best, n / ((t - t0) / 1e9))
    return best


def can_cases(seconds: float) -> list[tuple[str, float, float, int]]:
    codec = ThrusterCodec()
    cmd = codec.encode_command(3.21, -0.5, True, 7)
    st = codec.encode_status(3.2, 1200, -0.5, 31, 0, True, 1)  # type: ignore[arg-type]
    counter = iter(range(10**12))
    return [
        ("CAN THRUSTER_CMD (cantools + counter + checksum)",
         rate(lambda: codec.encode_command(3.21, -0.5, True, next(counter)), seconds),
         rate(lambda: codec.decode_command(cmd), seconds), 8),
        ("CAN THRUSTER_STATUS (cantools + counter + checksum)",
         rate(lambda: codec.encode_status(3.2, 1200, -0.5, 31, 0, True, 1), seconds),  # type: ignore[arg-type]
         rate(lambda: codec.decode_status(st, 0), seconds), 8),
    ]


def _mav(signed: bool, sysid: int) -> SafeMAVLink:
    m = SafeMAVLink(None, sysid, 1)
    if signed:
        m.signing.secret_key, m.signing.sign_outgoing, m.signing.timestamp = KEY, True, 10**12
    return m


def mavlink_cases(seconds: float) -> list[tuple[str, float, float, int]]:
    out = []
    nan21 = [float("nan")] + [0.0] * 20
    builders: dict[str, Callable[[SafeMAVLink], object]] = {
        "HEARTBEAT": lambda m: m.heartbeat_encode(11, 0, 129, 10, 4),
        "ODOMETRY": lambda m: m.odometry_encode(123, 1, 12, 1.0, 2.0, 0.0, quaternion_from_yaw(0.3), 0.2, 0.0,
                                                0.0, 0.0, 0.0, 0.01, [0.1] * 21, nan21, 0, 0, 100),
        "SET_ACTUATOR_CONTROL_TARGET": lambda m: m.set_actuator_control_target_encode(
            1, 0, 1, 25, [0.4, 0.1, 1.0, 0, 0, 0, 0, 0]),
        "ACTUATOR_OUTPUT_STATUS": lambda m: m.actuator_output_status_encode(1, 0x3F, [3.2, 0.1, 1200, 31, 0, 1]
                                                                            + [0.0] * 26),
    }
    for signed in (False, True):
        for name, build in builders.items():
            tx = _mav(signed, 255)
            enc = rate(lambda build=build, tx=tx: build(tx).pack(tx), seconds)  # build + pack (+ sign)
            # decode: a fresh stream of distinct packets (signed ones must carry rising timestamps)
            packets = [bytes(build(tx).pack(tx)) for _ in range(20000)]
            rx = _mav(signed, 1)
            it = iter(packets)

            def dec(rx: SafeMAVLink = rx, it=it) -> object:
                return rx.parse_buffer(next(it))

            clock = MonotonicClock()
            t0 = clock.now_ns()
            for _ in range(len(packets)):
                dec()
            dec_rate = len(packets) / ((clock.now_ns() - t0) / 1e9)
            assert not rx.sig_rejects, rx.sig_rejects
            out.append((f"MAVLink {name}{' signed' if signed else ''}", enc, dec_rate, len(packets[0])))
    return out


def link_cases(seconds: float) -> list[str]:
    """End to end through our links: the per-cycle cost the control loop pays, and receive capacity."""
    import math
    import uuid

    import can

    from autopilot.messages import ThrusterLimits
    from drivers.can_thruster import CanThrusterDevice, CanThrusterLink
    from drivers.mavlink_core import MavEndpoint, Signing, UdpTransport
    from drivers.mavlink_thruster import MavlinkThrusterLink

    clock = MonotonicClock()
    limits = ThrusterLimits(8.0, math.pi, True)
    lines = []
    ch = f"bench-{uuid.uuid4().hex[:6]}"
    link = CanThrusterLink(can.Bus(interface="virtual", channel=ch), clock, limits)
    dev = CanThrusterDevice(can.Bus(interface="virtual", channel=ch), clock, 300_000_000)
    r = rate(lambda: link.command(2.5, 0.3, True), seconds)
    n_sent = link.stats().tx
    end = clock.now_ns() + 2_000_000_000
    while dev.stats().rx + dev.stats().rejected_total < n_sent and clock.now_ns() < end:
        clock.sleep_until_ns(clock.now_ns() + 10_000_000)
    st = dev.stats()
    lines.append(f"CAN link.command() on a virtual bus: {r:,.0f}/s ({1e6 / r:.1f} us per call); "
                 f"device received {st.rx:,}/{n_sent:,}, rejected {st.rejected_total}")
    link.close()
    dev.close()
    for signed in (False, True):
        sig = Signing(KEY) if signed else None
        rx = MavEndpoint(UdpTransport("udpin", "127.0.0.1", 0), clock, 1, 25, "rx", signing=sig).start()
        tx = MavEndpoint(UdpTransport("udpout", "127.0.0.1", rx.transport.local_port), clock, 1, 1, "tx",
                         signing=sig)
        mlink = MavlinkThrusterLink(tx, clock, limits, 1, 25)
        r = rate(lambda mlink=mlink: mlink.command(2.5, 0.3, True), seconds / 3)
        lines.append(f"MAVLink link.command() over UDP{' signed' if signed else ''}: {r:,.0f}/s "
                     f"({1e6 / r:.1f} us per call)")
        mlink.close()
        rx.close()
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.3, help="per encode run (best of 3)")
    args = ap.parse_args()
    for name, enc, dec, nbytes in can_cases(args.seconds) + mavlink_cases(args.seconds):
        print(f"{name}: {nbytes} B, encode {enc:,.0f}/s, decode {dec:,.0f}/s")
    for line in link_cases(args.seconds):
        print(line)


if __name__ == "__main__":
    main()
