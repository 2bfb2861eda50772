"""Navigation over MAVLink: local <-> geodetic conversion and ODOMETRY / GPS_INPUT / ATTITUDE to messages.

Pure functions (no I/O). The local frame is x north, y east, metres from a configured origin
(flat-earth, good to centimetres within a few kilometres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.messages import GnssFix, HeadingMeasurement, NavState, YawRateMeasurement

EARTH_RADIUS_M = 6378137.0
NAV_FRAMES = (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_FRD)
BODY_FRAMES = (mavlink2.MAV_FRAME_BODY_FRD, mavlink2.MAV_FRAME_BODY_NED)


class NavReject(Exception):
    """A navigation message that cannot be used; `reason` is the counter key."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class GeoOrigin:
    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def to_latlon(self, x_m: float, y_m: float) -> tuple[float, float]:
        lat = self.lat_deg + math.degrees(x_m / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(y_m / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))))
        return lat, lon

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        x = math.radians(lat_deg - self.lat_deg) * EARTH_RADIUS_M
        y = math.radians(lon_deg - self.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))
        return x, y

    def to_e7(self, x_m: float, y_m: float) -> tuple[int, int]:
        """lat, lon in degE7 (round, not int: int(10.7008e7) is 107007999)."""
        lat, lon = self.to_latlon(x_m, y_m)
        return round(lat * 1e7), round(lon * 1e7)


def yaw_from_quaternion(w: float, x: float, y: float, z: float) -> float:
    """Heading (rad, clockwise from north in NED) of the unit quaternion [w, x, y, z]."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw_rad: float) -> list[float]:
    return [math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)]


def _upper21(values: Any, i: int, j: int) -> float:
    """Element (i, j) of a 6x6 symmetric matrix stored as its 21-element upper triangle (row-major)."""
    if i > j:
        i, j = j, i
    return float(values[i * 6 - i * (i - 1) // 2 + (j - i)])


def upper21_from(cov: list[list[float]]) -> list[float]:
    return [float(cov[i][j]) for i in range(6) for j in range(i, 6)]


_POSE_AXES = (0, 1, 5)  # x, y, yaw in ODOMETRY's pose covariance
_TWIST_AXES = (0, 1, 5)  # vx, vy, yawspeed in its velocity covariance


def odometry_to_nav(m: Any, t_ns: int) -> NavState:
    """NavState from an ODOMETRY message (frame LOCAL_NED/FRD, child BODY_FRD or BODY_NED)."""
    if m.frame_id not in NAV_FRAMES:
        raise NavReject("odometry_frame")
    vals = [m.x, m.y, m.vx, m.vy, m.yawspeed, *m.q]
    if not all(math.isfinite(v) for v in vals):
        raise NavReject("non_finite")
    qn = math.sqrt(sum(q * q for q in m.q))
    if abs(qn - 1.0) > 0.1:
        raise NavReject("bad_quaternion")
    w, x, y, z = (q / qn for q in m.q)
    psi = yaw_from_quaternion(w, x, y, z)
    if m.child_frame_id == mavlink2.MAV_FRAME_BODY_FRD:
        u, v = float(m.vx), float(m.vy)
    elif m.child_frame_id in (mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_LOCAL_NED):
        c, s = math.cos(psi), math.sin(psi)  # world-frame velocity rotated into the body
        u, v = c * m.vx + s * m.vy, -s * m.vx + c * m.vy
    else:
        raise NavReject("odometry_child_frame")
    cov: tuple[tuple[float, ...], ...] | None = None
    if math.isfinite(m.pose_covariance[0]) and math.isfinite(m.velocity_covariance[0]):
        rows = []
        for a in range(6):
            row = []
            for b in range(6):
                if a < 3 and b < 3:
                    row.append(_upper21(m.pose_covariance, _POSE_AXES[a], _POSE_AXES[b]))
                elif a >= 3 and b >= 3:
                    row.append(_upper21(m.velocity_covariance, _TWIST_AXES[a - 3], _TWIST_AXES[b - 3]))
                else:
                    row.append(0.0)
            rows.append(tuple(row))
        if all(math.isfinite(e) for r in rows for e in r) and all(rows[k][k] >= 0.0 for k in range(6)):
            cov = tuple(rows)
    return NavState(
        t_ns=t_ns,
        x_m=float(m.x),
        y_m=float(m.y),
        heading_rad=psi,
        u_mps=u,
        v_mps=v,
        r_radps=float(m.yawspeed),
        covariance=cov,
        source_time_us=int(m.time_usec),
        reset_counter=int(m.reset_counter),
        quality_pct=int(m.quality),
    )


def valid_latlon(lat_deg: float, lon_deg: float) -> bool:
    """A latitude and longitude a point on Earth can have (degrees; NaN and infinity are not)."""
    return -90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0


def gps_input_to_fix(m: Any, origin: GeoOrigin, t_ns: int) -> GnssFix:
    if m.fix_type < 2:
        raise NavReject("no_fix")
    lat, lon = m.lat * 1e-7, m.lon * 1e-7
    if not valid_latlon(lat, lon):
        raise NavReject("range")
    x, y = origin.to_local(lat, lon)
    sd = float(m.horiz_accuracy) if m.horiz_accuracy > 0 else float("nan")
    return GnssFix(t_ns=t_ns, x_m=x, y_m=y, lat_deg=lat, lon_deg=lon, horizontal_sd_m=sd)


def attitude_to_sensors(m: Any, t_ns: int) -> tuple[HeadingMeasurement, YawRateMeasurement]:
    if not (math.isfinite(m.yaw) and math.isfinite(m.yawspeed)):
        raise NavReject("non_finite")
    return HeadingMeasurement(t_ns, float(m.yaw)), YawRateMeasurement(t_ns, float(m.yawspeed))
