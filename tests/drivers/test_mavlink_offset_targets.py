"""SET_POSITION_TARGET_LOCAL_NED given as an offset from the vessel, over real MAVLink/UDP on 127.0.0.1 from a plain
pymavlink (mavutil) ground station to the onboard loop flying in the lockstep simulator.  LOCAL_OFFSET_NED, BODY_NED
and BODY_OFFSET_NED were refused as unsupported frames; as Rover's handle_set_position_target_local_ned they are an
offset from where the vessel is, north and east or, in the body frames, forward and to starboard rotated by its
heading.  The loop measures the offset from its estimate of the last control cycle, the one it reports in telemetry
(autopilot.loop, GcsCommands.command), when it takes the goal on its own thread."""

from __future__ import annotations

import math

import pytest
from _drv_loop import bridge_to_loop, queued
from _drv_mavutil import MavutilGcs
from _drv_vehicle import udpin_vehicle
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.messages import ArmCommand, GoalCommand, SetModeCommand, VehicleMode
from hil_sim.lockstep import Mission, run_mission, waves_config

MASK = 0x0FF8       # position only
# (sim time s, frame, x, y): each sent from the ground station at its time, taken by the loop in the next cycle
TARGETS = [(10.0, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, 0.8, 0.4), (13.0, mavlink2.MAV_FRAME_BODY_NED, 1.0, 0.0),
           (16.0, mavlink2.MAV_FRAME_BODY_OFFSET_NED, 0.25, 0.5)]
END_S = 19.0


def test_offset_targets_are_measured_from_the_loops_estimate_and_rotated_by_its_heading(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAVLINK20", "1")
    vehicle, port = udpin_vehicle()
    try:
        gcs = MavutilGcs(port, 255)
        try:
            want: list[tuple[float, float]] = []
            heading: list[float] = []
            goals: list[tuple[float, float]] = []

            def goal_now(m: Mission) -> None:
                g = m.autopilot.manager.world.goal
                goals.append((g.x_m, g.y_m))

            def send(frame: int, x: float, y: float):
                def inject(m: Mission) -> None:
                    goal_now(m)                       # the goal the previous target set
                    s = m.autopilot.last.state        # the estimate the next cycle measures the offset from
                    psi = s.heading_rad if frame != mavlink2.MAV_FRAME_LOCAL_OFFSET_NED else 0.0
                    c, sn = math.cos(psi), math.sin(psi)
                    want.append((s.x_m + c * x - sn * y, s.y_m + sn * x + c * y))
                    heading.append(s.heading_rad)
                    gcs.mav.set_position_target_local_ned_send(0, 1, 1, frame, MASK, x, y, 0, 0, 0, 0, 0, 0, 0, 0, 0)
                    assert queued(vehicle), "the vehicle link did not queue the target"
                return inject

            script = [(2.5, ArmCommand(0, True)), (3.0, GoalCommand(0, 1.0, 1.5)),
                      (3.0, SetModeCommand(0, VehicleMode.GUIDED))]
            r = run_mission("two-islands", waves_config("none", 3), 3, max_time_s=END_S, script=script,
                            stop_at_goal=False,
                            injections=[(0.0, bridge_to_loop(vehicle)), *[(t, send(*a)) for t, *a in TARGETS],
                                        (END_S - 0.5, goal_now),
                                        *[(k * 0.25, lambda m: gcs.drain()) for k in range(round(END_S * 4))]])
            assert not r.collided
            assert "HOLD->GUIDED: ground station" in r.modes
            assert all(abs(math.sin(h)) > 0.3 for h in heading[1:]), heading      # (so the rotation matters)
            assert len(goals) == len(want) + 1
            for got, wanted in zip(goals[1:], want, strict=True):
                assert got == pytest.approx(wanted, abs=1e-6)
            gcs.drain()
            echoes = [m for m in gcs.seen if m.get_type() == "POSITION_TARGET_LOCAL_NED"]     # each target's, once
            assert [e.coordinate_frame for e in echoes] == [f for _, f, _, _ in TARGETS]
            assert [(e.x, e.y) for e in echoes] == [pytest.approx((x, y)) for _, _, x, y in TARGETS]     # as sent
            assert "position_target_unsupported" not in vehicle.stats().rejected
        finally:
            gcs.close()
    finally:
        vehicle.close()
