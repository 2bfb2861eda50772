"""When to replan, from where, and what to do with the answer: triggers, start state, acceptance.

Triggers (one request in flight; a trigger that fires meanwhile is remembered and sent next):
new goal, maneuver boundary, tracking error outside the predicted k-sigma band for longer than
the debounce, obstacles changed, periodic, and recovery (flying in AUTO without a plan).

Start state (the paper assumed perfect state knowledge; we do not): the planner starts at the
adoption point of the active plan (executor.AdoptionPoint: the reference pose there), with the
velocity and pose error the vessel is predicted to have there (today's error carried forward,
the coordinate a termination rule zeroes set to zero) and the estimator's covariance, rotated
into the reference frame, as Sigma0.  While holding, the start is the estimated pose itself.

Acceptance: EXACT and P(hit) within the risk budget -> offered to the executor for adoption at
its point; above the budget -> refused (failsafe cause risk_over_budget); TIMEOUT ->
planner_timeout (the old plan is kept); no plan -> planner_failed.  Pure apart from the
replanner it calls: no clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from autopilot.executor import AdoptionPoint, PendingPlan, PlanExecutor, Tracking
from autopilot.messages import NavState
from autopilot.records import (
    EnvelopePoint,
    ManeuverRecord,
    PlanEvent,
    PlanEventKind,
    PlanReason,
    ReferencePoint,
)
from autopilot.replan import BAND_STEP_S, PlanRequest, PlanResponse, Replanner
from planner.maneuvers import TIME, Maneuver
from planner.risk import StatState, initial_state
from planner.search import PlanResult, Status
from planner.world import Goal, Pose, World

FloatArray = NDArray[np.float64]

# Priority when several triggers are pending: the most urgent is sent.
_PRIORITY = {PlanReason.NEW_GOAL: 5, PlanReason.FAILSAFE: 4, PlanReason.OBSTACLES_CHANGED: 3,
             PlanReason.OFF_BAND: 2, PlanReason.MANEUVER_BOUNDARY: 1, PlanReason.PERIODIC: 0}


@dataclass(frozen=True)
class ReplanSettings:
    deadline_ns: int = 2_000_000_000        # planner budget per search
    lead_ns: int = 2_500_000_000            # how far ahead the adoption point lies (>= deadline + delivery)
    period_ns: int = 10_000_000_000         # periodic replanning (0: off)
    band_k_sigma: float = 3.0
    band_debounce_ns: int = 1_000_000_000
    risk_budget: float = 0.05
    max_expansions: int = 20000
    replan_at_boundaries: bool = True


def error_covariance(nav: NavState, psi_ref: float) -> FloatArray:
    """Estimator covariance over [x, y, psi, u, v, r] -> error axes [u, v, r, x_e, y_e, psi_e] in the
    reference frame of heading psi_ref: Sigma_e = T P T', T = [[0, I3], [R(psi_ref)', 0 ; 0 0 1]]."""
    if nav.covariance is None:
        return np.zeros((6, 6))
    P = np.asarray(nav.covariance, dtype=float)
    c, s = math.cos(psi_ref), math.sin(psi_ref)
    T = np.zeros((6, 6))
    T[0, 3] = T[1, 4] = T[2, 5] = 1.0
    T[3, 0], T[3, 1] = c, s
    T[4, 0], T[4, 1] = -s, c
    T[5, 2] = 1.0
    S: FloatArray = T @ P @ T.T
    return 0.5 * (S + S.T)


def plan_event(t_ns: int, req: PlanRequest, kind: PlanEventKind, result: PlanResult | None = None,
               planning_time_s: float = math.nan, detail: str = "", dt_ref_s: float = 0.5,
               start: StatState | None = None) -> PlanEvent:
    """The MCAP record of a request (and of its result when given).  The start fields are the planner's
    start state when known (`start`, after the prefix), else the request's state now."""
    st = start if start is not None else req.start
    nu = st.nu_ref + st.ebar[0:3]
    w = req.world.start
    base = dict(
        t_ns=t_ns, request_id=req.request_id, event=kind, reason=req.reason, detail=detail,
        deadline_s=req.deadline_ns * 1e-9, planning_time_s=planning_time_s,
        adopt_at_ns=-1 if req.point is None else req.t_request_ns + round(req.point.eta_s * 1e9),
        start_x_m=w.x_m, start_y_m=w.y_m, start_heading_rad=w.psi_rad,
        start_u_mps=float(nu[0]), start_v_mps=float(nu[1]), start_r_radps=float(nu[2]),
        sigma0_diag=tuple(float(v) for v in np.diag(st.Sigma)),
        sigma0=tuple(float(v) for v in np.asarray(st.Sigma, dtype=float).ravel()),
        start_pose_error=tuple(float(v) for v in st.ebar[3:6]),
        goal_x_m=req.world.goal.x_m, goal_y_m=req.world.goal.y_m, goal_radius_m=req.world.goal.radius_m,
        t0_abs_s=req.t0_abs_s,
    )
    if result is None:
        return PlanEvent(**base)  # type: ignore[arg-type]
    extra: dict[str, object] = dict(status=result.status.value, p_hit=result.p_hit, cost_s=result.cost_s,
                                    iterations=result.iterations, evaluations=result.evaluations,
                                    heuristic_weight=result.heuristic_weight)
    plan = result.plan
    if plan is not None:
        extra["code"] = plan.code()
        extra["duration_s"] = plan.duration_s
        extra["maneuvers"] = tuple(
            ManeuverRecord(m.kind, m.letter, m.termination, m.duration_s, m.start.x_m, m.start.y_m, m.start.psi_rad,
                           m.end.x_m, m.end.y_m, m.end.psi_rad, m.nu_r[0], m.nu_r[1], m.nu_r[2],
                           -1 if m.waypoint is None else m.waypoint) for m in plan.maneuvers)
        extra["reference"] = tuple(ReferencePoint(*(float(v) for v in row)) for row in plan.reference(dt_ref_s))
    if result.risk is not None:
        env = []
        for smp in result.risk.samples:
            c, s = math.cos(smp.ref[2]), math.sin(smp.ref[2])
            mx = smp.ref[0] + c * smp.ebar[3] - s * smp.ebar[4]
            my = smp.ref[1] + s * smp.ebar[3] + c * smp.ebar[4]
            env.append(EnvelopePoint(smp.t_s, float(mx), float(my), math.sqrt(max(smp.Sigma[3, 3], 0.0)),
                                     math.sqrt(max(smp.Sigma[4, 4], 0.0))))
        extra["envelope"] = tuple(env)
    return PlanEvent(**base, **extra)  # type: ignore[arg-type]


class ReplanManager:
    """Owns the goal, the world and the replanning state of the loop."""

    def __init__(self, world: World, replanner: Replanner, settings: ReplanSettings, epoch_ns: int = 0) -> None:
        """`epoch_ns`: the loop clock's reading at t = 0 of the world's moving obstacles (when the loop started with
        this world); plan requests carry their start on that clock (`PlanRequest.t0_abs_s`)."""
        self.world = position_goal(world)
        self.epoch_ns = epoch_ns
        self.replanner = replanner
        self.s = settings
        self.goal_set = False
        self._next_id = 1
        self._inflight: dict[int, PlanRequest] = {}
        self._accepted: dict[int, PlanRequest] = {}
        self._wanted: PlanReason | None = None
        self._last_request_ns: int | None = None
        self._off_since_ns: int | None = None
        self.events: list[PlanEvent] = []           # drained by the loop into the recorder
        self.conditions = {"planner_failed": False, "planner_timeout": False, "risk_over_budget": False}
        self.last_p_hit = math.nan
        self.last_code = ""
        self.adopted_p_hit = math.nan
        self.refused = 0
        self.withdrawn: set[str] = set()   # conditions retry() cleared: the loop withdraws them from the failsafes

    def retry(self) -> None:
        """Forget that the planner failed or timed out: a new goal, the operator's request to fly, or a disarm
        starts afresh.  Without this a goal the planner cannot reach held planner_failed until a plan succeeded,
        and a plan is asked for only while flying, which that failsafe's HOLD prevented: every later mode request
        and arming (its pre-arm check) was refused until the service restarted."""
        for c in ("planner_failed", "planner_timeout"):
            if self.conditions[c]:
                self.conditions[c] = False
                self.withdrawn.add(c)
                self._last_request_ns = None    # the next request is a first try, not a retry after a failure

    # --- inputs ------------------------------------------------------------------------------
    def set_goal(self, x_m: float, y_m: float, radius_m: float | None = None) -> None:
        """A new goal: the circle (radius: the current goal's unless given).  The loop flies position goals
        only (position_goal): a ground station's yaw is not passed on."""
        r = self.world.goal.radius_m if radius_m is None else radius_m
        self.world = _with_goal(self.world, Goal(x_m, y_m, r))
        self.goal_set = True
        self.retry()
        self.want(PlanReason.NEW_GOAL)

    def set_world(self, world: World) -> None:
        """New obstacles / bounds (the goal is kept)."""
        self.world = _with_goal(world, self.world.goal)
        self.want(PlanReason.OBSTACLES_CHANGED)

    def want(self, reason: PlanReason) -> None:
        if self._wanted is None or _PRIORITY[reason] > _PRIORITY[self._wanted]:
            self._wanted = reason

    # --- per cycle ---------------------------------------------------------------------------
    def triggers(self, t_ns: int, ex: PlanExecutor, tr: Tracking, auto: bool) -> None:
        """Raise the triggers this cycle's tracking calls for (only in AUTO with a goal)."""
        if not (auto and self.goal_set):
            self._off_since_ns = None
            return
        retry_ok = self._last_request_ns is None or t_ns - self._last_request_ns >= max(self.s.deadline_ns, 10**9)
        if ex.holding and not tr.finished and ex.pending is None and not self._inflight and retry_ok:
            self.want(PlanReason.FAILSAFE if self._last_request_ns is not None else PlanReason.NEW_GOAL)
        if tr.boundaries and not tr.finished and self.s.replan_at_boundaries:
            self.want(PlanReason.MANEUVER_BOUNDARY)
        if not ex.holding and ex.off_band(tr.e, self.s.band_k_sigma):
            if self._off_since_ns is None:
                self._off_since_ns = t_ns
            if t_ns - self._off_since_ns >= self.s.band_debounce_ns:
                self.want(PlanReason.OFF_BAND)
                self._off_since_ns = None
        else:
            self._off_since_ns = None
        if (self.s.period_ns > 0 and self._last_request_ns is not None and not ex.holding
                and t_ns - self._last_request_ns >= self.s.period_ns):
            self.want(PlanReason.PERIODIC)

    def maybe_submit(self, t_ns: int, ex: PlanExecutor, tr: Tracking, nav: NavState | None, auto: bool) -> None:
        """Send the wanted request if none is in flight and the vessel's state is known."""
        if self._wanted is None or self.replanner.busy or nav is None or not (auto and self.goal_set):
            return
        if ex.holding:
            point = None
            pose = Pose(nav.x_m, nav.y_m, nav.heading_rad)
            nu0 = np.array([nav.u_mps, nav.v_mps, nav.r_radps])
            ebar_pose = np.zeros(3)
        else:
            point = ex.adoption_point(self.s.lead_ns * 1e-9, boundary=self._wanted == PlanReason.MANEUVER_BOUNDARY)
            if point is None:           # too close to the end of the plan: let it finish
                self._wanted = None
                return
            pose = point.pose
            g = self.world.goal
            if math.hypot(pose.x_m - g.x_m, pose.y_m - g.y_m) <= g.radius_m:
                self._wanted = None      # the plan ends in the goal region before a new one could start
                return
            if ex.plan is not None and self._wanted != PlanReason.NEW_GOAL:
                last = ex.plan.maneuvers[-1]
                end_in_goal = math.hypot(last.end.x_m - g.x_m, last.end.y_m - g.y_m) <= g.radius_m
                if point.index == len(ex.plan.maneuvers) - 1 and last.kind == "leg" and end_in_goal:
                    # on the final waypoint leg into the goal the crossing-line rule ends the plan in the goal
                    # region; a replan from a few decimetres away can only offer short trims that miss it
                    self._wanted = None
                    return
        if point is None:
            start = initial_state(nu0, ebar_pose, error_covariance(nav, pose.psi_rad))
            prefix: tuple[Maneuver, ...] = ()
        else:
            # the error now (in the current reference frame) and the estimator's covariance; the planner
            # process carries them to the adoption point through `prefix`
            start = StatState(0.0, tr.e.copy(), error_covariance(nav, float(tr.ref[2])), tr.nu_r.copy(), 1.0)
            prefix = _prefix(ex, tr, point)
        t0_abs = ((t_ns - self.epoch_ns) * 1e-9) + (0.0 if point is None else point.eta_s)
        req = PlanRequest(self._next_id, self._wanted, self.world.with_start(pose), start, t0_abs,
                          self.s.deadline_ns, point, t_ns, self.s.max_expansions, prefix=prefix)
        self._next_id += 1
        self._wanted = None
        self._last_request_ns = t_ns
        self._inflight[req.request_id] = req
        self.events.append(plan_event(t_ns, req, PlanEventKind.REQUESTED))
        self.replanner.submit(req)

    def handle(self, t_ns: int, ex: PlanExecutor, responses: list[PlanResponse]) -> PendingPlan | None:
        """Process arrived responses; return a plan to adopt at once (holding), or offer it to `ex`."""
        ready: PendingPlan | None = None
        for resp in responses:
            req = self._inflight.pop(resp.request_id, None)
            if req is None:
                continue
            r = resp.result
            if resp.dropped or r is None:
                kind = PlanEventKind.DROPPED if resp.dropped else PlanEventKind.RESULT
                self.events.append(plan_event(t_ns, req, kind, None, resp.planning_time_s, resp.error or "superseded"))
                if not resp.dropped:
                    self.conditions["planner_failed"] = True
                continue
            self.events.append(plan_event(t_ns, req, PlanEventKind.RESULT, r, resp.planning_time_s, start=resp.start))
            self.last_p_hit = r.p_hit
            if r.status is Status.TIMEOUT:
                self.conditions["planner_timeout"] = True
                continue
            if r.status is not Status.EXACT or r.plan is None:
                self.conditions["planner_failed"] = True
                continue
            self.conditions["planner_failed"] = self.conditions["planner_timeout"] = False
            if not (r.p_hit <= self.s.risk_budget):
                self.conditions["risk_over_budget"] = True
                self.refused += 1
                self.events.append(plan_event(t_ns, req, PlanEventKind.REFUSED, r, resp.planning_time_s,
                                              f"P(hit) {r.p_hit:.4f} above the budget {self.s.risk_budget:.4f}"))
                continue
            self.conditions["risk_over_budget"] = False
            if resp.band:       # the fine band (autopilot.replan.plan_band); else the planner's own samples
                pending = PendingPlan(r.plan, req.request_id, resp.band, req.point, sample_dt_s=BAND_STEP_S)
            else:
                pending = PendingPlan(r.plan, req.request_id, r.risk.samples if r.risk is not None else (), req.point)
            self._accepted = {req.request_id: req}
            self.last_code = r.plan.code()
            if req.point is None:
                ready = pending
            else:
                ex.offer(pending)
        return ready

    def adopted(self, t_ns: int, plan_id: int) -> None:
        """Log the adoption of plan `plan_id` (its request id)."""
        req = self._accepted.get(plan_id)
        if req is not None:
            self.events.append(plan_event(t_ns, req, PlanEventKind.ADOPTED, detail="adopted at its safe point"))

    def dropped(self, t_ns: int, plan_id: int) -> None:
        req = self._accepted.pop(plan_id, None)
        if req is not None:
            self.events.append(plan_event(t_ns, req, PlanEventKind.DROPPED, detail="its adoption point was passed"))


def _prefix(ex: PlanExecutor, tr: Tracking, point: AdoptionPoint) -> tuple[Maneuver, ...]:
    """The rest of the active plan from now to `point`: the current maneuver from its reference now (its own
    termination rule if the point is at or beyond its end, else timed), the maneuvers in between, and the
    point's maneuver up to the point."""
    assert ex.plan is not None and tr.maneuver is not None
    ms = ex.plan.maneuvers
    out: list[Maneuver] = []
    for k in range(ex.index, point.index + 1):
        m = ms[k]
        t_from = tr.local_s if k == ex.index else 0.0
        t_to = point.tau_s if k == point.index else m.duration_s
        ends = k < point.index or point.boundary
        start = Pose(float(tr.ref[0]), float(tr.ref[1]), float(tr.ref[2])) if k == ex.index else m.start
        out.append(replace(m, duration_s=max(t_to - t_from, 0.0), start=start,
                           termination=m.termination if ends else TIME))
    return tuple(out)


def _with_goal(world: World, goal: Goal) -> World:
    return replace(world, goal=goal)


def position_goal(world: World) -> World:
    """`world` with its goal's arrival heading dropped (the circle kept).  The onboard loop flies position goals
    only: an arrival alignment is a turn in place ('d', 'f'), a velocity-only trim without position feedback,
    and in waves the vessel drifts off the goal circle while it turns (docs/planner.md, "Onboard: position
    goals only")."""
    g = world.goal
    return world if not g.has_heading else replace(world, goal=Goal(g.x_m, g.y_m, g.radius_m))
