"""A stand-in thruster controller for benches and cross-process tests: obeys commands, echoes status.

    python -m drivers.fake_thruster --interface remote --channel ws://127.0.0.1:54701/ [--rate-hz 50]
    python -m drivers.fake_thruster --mavlink udpin:127.0.0.1:14560 [--max-thrust-n 8]

It runs until stdin reaches end of file (or --duration-s passes), printing "ready" once the bus
is open (a CAN bus that cannot be reached yet is waited for, said on stderr) and a final line
"rx=N rejected=... timeouts=K" on exit.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading

from autopilot.clock import MonotonicClock
from drivers.can_thruster import CanThrusterDevice
from drivers.config import CAN_INTERFACES, CanConfig
from drivers.errors import DriverError
from drivers.mavlink_link import open_mavlink_thruster_device
from drivers.mavlink_thruster import MavlinkThrusterDevice

RPM_PER_SQRT_N = 600.0  # echo model: rpm ~ sqrt(thrust)


def echo_once(dev: CanThrusterDevice | MavlinkThrusterDevice) -> None:
    """Report the setpoint in force as the actual state (an ideal actuator)."""
    sp = dev.setpoint()
    rpm = math.copysign(RPM_PER_SQRT_N * math.sqrt(abs(sp.thrust_n)), sp.thrust_n)
    dev.send_status(sp.thrust_n, rpm, sp.azimuth_rad, 25.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m drivers.fake_thruster", description=__doc__.splitlines()[0])
    ap.add_argument("--interface", default="virtual", choices=CAN_INTERFACES)
    ap.add_argument("--channel", default="riskpilot")
    ap.add_argument("--rate-hz", type=float, default=50.0)
    ap.add_argument("--timeout-s", type=float, default=0.3, help="command timeout")
    ap.add_argument("--duration-s", type=float, default=0.0, help="0: until stdin closes")
    ap.add_argument("--mavlink", default="", help="speak MAVLink on this url instead of CAN")
    ap.add_argument("--max-thrust-n", type=float, default=8.0, help="MAVLink: thrust at controls[0] = 1")
    ap.add_argument("--signing-key-file", default="", help="MAVLink: sign with this key")
    args = ap.parse_args(argv)
    clock = MonotonicClock()
    dev: CanThrusterDevice | MavlinkThrusterDevice
    try:
        if args.mavlink:
            dev = open_mavlink_thruster_device(args.mavlink, clock, args.max_thrust_n, int(args.timeout_s * 1e9),
                                               signing_key_file=args.signing_key_file)
        else:
            dev = CanThrusterDevice.open(CanConfig(args.interface, args.channel, 0, args.timeout_s), clock)
    except DriverError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    if args.duration_s <= 0:

        def wait_eof() -> None:
            sys.stdin.read()
            stop.set()

        threading.Thread(target=wait_eof, name="stdin-eof", daemon=True).start()
    if isinstance(dev, CanThrusterDevice) and not dev.bus_up:     # the bus cannot be reached yet: "ready" waits
        print(f"waiting for the bus: {dev.down_reason}", file=sys.stderr, flush=True)
        while not dev.bus_up and not stop.wait(0.05):
            pass
    print("ready", flush=True)
    period_ns = int(1e9 / args.rate_hz)
    t_next = clock.now_ns()
    t_end = t_next + int(args.duration_s * 1e9) if args.duration_s > 0 else None
    while not stop.is_set() and (t_end is None or clock.now_ns() < t_end):
        echo_once(dev)
        t_next += period_ns
        clock.sleep_until_ns(t_next)
    st = dev.stats()
    dev.close()
    print(f"rx={st.rx} rejected={dict(st.rejected)} timeouts={dev.timeouts}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
