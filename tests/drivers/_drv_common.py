"""What the driver tests share: the thruster limits and timeouts, the signing key, the geodetic origin, free
loopback ports and polling."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

from autopilot.messages import ThrusterLimits
from drivers.mavlink_nav import GeoOrigin
from riskpilot.rig import free_tcp_port, free_udp_port  # noqa: F401  (re-exported: the tests' free loopback ports)

LIMITS = ThrusterLimits(max_thrust_n=8.0, azimuth_limit_rad=math.radians(150.0), reverse_thrust=True)
TIMEOUT_NS = 300_000_000
KEY = bytes(range(32))
ORIGIN = GeoOrigin(42.3601, -71.0942, 5.0)
VESSEL_SPEED = 0.5      # m/s: the vehicle links' one ground speed (VehicleOptions.speed_mps)
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def wait_until(pred: Callable[[], Any], timeout_s: float = 2.0, step_s: float = 0.005) -> Any:
    """Poll `pred` until truthy (returns its value) or the timeout (returns the last value)."""
    end = time.monotonic() + timeout_s
    while True:
        v = pred()
        if v or time.monotonic() > end:
            return v
        time.sleep(step_s)
