"""RTL end to end with real processes (python-can-remote + `riskpilot sim hil` + `riskpilot run` + a pymavlink
ground station): the vessel flies out on a mission, the ground station presses RTL (MAV_CMD_NAV_RETURN_TO_LAUNCH),
and the vessel comes back to where it armed, as HOME_POSITION said, and holds there."""

from __future__ import annotations

import math
import time

from _service_helpers import Rig
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.messages import VehicleMode
from riskpilot import rig


def _summary_modes(path) -> list[str]:
    from logs_tools.logfile import LogFile
    from logs_tools.summary import summarise

    with LogFile(path) as log:
        return [c["reason"] for c in summarise(log)["modes"]["changes"]]


def test_rtl_over_mavlink_brings_the_vessel_back_home(hil_rig: Rig):
    svc = hil_rig.service()
    gcs = rig.ScriptedGcs(hil_rig.ports.gcs)
    peer = gcs.peer
    try:
        assert peer.wait_vehicle(30.0) is not None
        since = peer.mark()
        assert peer.upload_mission([(1.5, 0.0)], frame=mavlink2.MAV_FRAME_LOCAL_NED, acceptance_radius_m=0.2,
                                   timeout_s=10.0) == mavlink2.MAV_MISSION_ACCEPTED
        f = rig.Flight()
        end = time.monotonic() + 90.0
        gcs._arm(f, end)
        gcs._engage_auto(f, end)
        assert f.armed and f.auto
        home = peer.wait("HOME_POSITION", 5.0, since)
        assert home is not None and math.hypot(home.x, home.y) < 0.1     # where it armed: the HIL's start
        x = y = math.nan
        while time.monotonic() < end:                                     # out to 0.5 m from home
            pos = peer.wait("LOCAL_POSITION_NED", 1.0, peer.mark())
            if pos is not None:
                x, y = float(pos.x), float(pos.y)
                if math.hypot(x - home.x, y - home.y) > 0.5:
                    break
        assert math.hypot(x - home.x, y - home.y) > 0.5, (x, y)
        assert peer.command_long(mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mavlink2.MAV_RESULT_ACCEPTED
        modes: list[int] = []
        while time.monotonic() < end:
            hb = peer.wait("HEARTBEAT", 1.5, peer.mark(), lambda m: m.type == mavlink2.MAV_TYPE_SURFACE_BOAT)
            if hb is None:
                continue
            if not modes or modes[-1] != hb.custom_mode:
                modes.append(int(hb.custom_mode))
            if hb.custom_mode == VehicleMode.HOLD and VehicleMode.RTL in modes:
                break
        pos = peer.wait("LOCAL_POSITION_NED", 2.0, peer.mark())
        assert pos is not None
        dist = math.hypot(pos.x - home.x, pos.y - home.y)
    finally:
        gcs.close()
        rc, _out, err = rig.stop_process(svc)
    assert rc == 0, err
    assert modes[:1] == [VehicleMode.RTL] and modes[-1] == VehicleMode.HOLD, modes
    assert dist <= 0.2 + 0.15, dist
    (log,) = hil_rig.logs()
    assert "RTL complete: home reached" in _summary_modes(log)
