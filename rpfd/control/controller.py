"""The following controller: keep the target person at a desired distance and bearing.

Input: the latest :class:`rpfd.types.TargetEstimate` (base_link at the frame's time;
``vx, vy`` = the person's ground velocity expressed in base_link axes), the clock
``now`` (same clock as ``TargetEstimate.t``) and optionally the wheel odometry.
Output: a :class:`rpfd.types.Twist`. Call :meth:`FollowController.update` every
control tick with the latest estimate (repeating the same estimate is expected: it
is extrapolated, see below); ``None`` or ``found == False`` means the target is lost.

**Prediction.** An estimate is moved into odom with the robot pose at its time
(odometry history, linear interpolation), extrapolated at constant velocity for
``a = min(now - t, prediction_horizon_s)`` and brought back into base_link with the
current pose::

    p_odom = T(t) p_base,   p_odom(now) = p_odom + a v_odom,   p = T(now)^-1 p_odom(now)

**Differential base** (feedback linearisation of range d and bearing theta of the
person relative to the robot, robot speed v, yaw rate w, person velocity (vpx, vpy))::

    d' = (x (vpx - v) + y vpy) / d                            (range rate)
    theta' = (x vpy - y (vpx - v)) / d^2 - w                  (bearing rate)
    w* = k_bearing (theta - beta) + f (x vpy - y (vpx - v)) / d^2
    v* = g(theta - beta) [k_distance db(d - d_f) + f (x vpx + y vpy) / d]

with f the velocity feed-forward fraction, ``db(e) = e clip((|e| - b) / b, 0, 1)`` a dead band
of width b = ``distance_deadband_m`` without bias beyond 2b, the person velocity banded the
same way by ``standing_speed_mps``, and ``g`` fading from 1 (on bearing) to 0
at ``bearing_gate_deg`` (turn in place first; the public code only moves forward
under 45 deg).

**Dead band hysteresis.** The distance band b holds while the robot is settled. An error that
reaches 2b (where both bands agree: no jump), or stays beyond b for 0.3 s (a real error, not
a noisy frame), engages the narrow band ``distance_settle_m``: the error is closed to within
it, then b applies again. So the robot settles at d_f, not at d_f + b.

**Braking for a stopping person.** The person's stop point if they braked now at
``person_decel_mps2`` (a_p), from the state of the last estimate (its own position, not the
extrapolated one: a person who began braking after the frame stops no nearer)::

    p_stop = p + v_p |v_p| / (2 a_p)

The robot's speed toward p_stop is limited so that, braking at ``approach_decel_mps2`` (a)
after its reaction time tau, it stops at d_f from p_stop::

    v tau + v^2 / (2 a) <= |p_stop| - d_f,    tau = max(0, a + a_0)^2 / (2 j a) + 0.06 s

(a_0 = the robot's acceleration now: the jerk-limited swing to -a is its dead time; 0.06 s
for tracking and the wheels' speed loop). While the limit binds, or the robot's speed is
within 0.1 m/s of it, the tracker follows it closely (time constant 0.05 s, still jerk- and
acceleration-limited) with the limit's own deceleration fed forward; on a holonomic base only
along the braking direction. Walking at a steady speed V this keeps a gap of about
V (tau + estimate age) + V^2 (1/(2a) - 1/(2 a_p)) beyond d_f; a person who stops no harder
than a_p does not bring the robot inside d_f. Without ``back_off`` the robot never reverses,
unless ``settle_reverse_mps`` > 0: then, the person standing, a residual overshoot (estimate
noise) is backed out at most that fast.

**Holonomic base** (Dingo-O): with the person wanted at ``p* = d_f (cos beta, sin beta)``
and ``e = p - p*`` split along the line of sight (radial r, tangential t)::

    v* = k_distance e_r u_r + k_lateral e_t u_t + f v_p,   w* as above (keeps the camera on the person)

(strafing and turning both reduce the bearing error; they push the same way).

**Minimum distance.** The approach speed along the line of sight is limited so that
the robot can stop, with reaction time tau and deceleration a, before ``min_distance_m``::

    v tau + v^2 / (2 a) <= d - d_min   =>   v <= -a tau + sqrt((a tau)^2 + 2 a (d - d_min))

and is never positive closer than ``min_distance_m`` (negative down to
``-max_reverse_mps`` with ``back_off``).

**Keeping clear of other people** (``keep_clear``). Every other tracked person j of the frame
(:class:`rpfd.types.Bystander`) is moved into odom and extrapolated as the target is; toward where
they are, q_j, and where they will be ``clear_lookahead_s`` later, the robot's velocity is limited
the same way, with d_c = ``clear_distance_m``::

    v . u_j <= -a tau + sqrt((a tau)^2 + 2 a (|q_j| - d_c)),   u_j = q_j / |q_j|

(a differential base scales its forward or reverse speed; a holonomic one removes the excess
along u_j, and stops if that breaks another's limit). Moving toward someone already inside d_c
brakes at once, as inside ``min_distance_m`` of the target. The camera looks ahead: people
beside or behind the robot are not tracked, and are not kept clear of.

**Depth stop** (``depth_stop``). What the leg-height depth scan shows near the robot that no track
owns (:class:`rpfd.types.Obstacle`: a passer-by's legs the detector misses, furniture; made by
:mod:`rpfd.tracking.obstacles`): its nearest point q is moved into odom with the pose at its frame's
time, on at its velocity (legs clusters: their centroid's motion; surfaces stand) as the other people
are, and back into base_link now; a moving one is also checked where it will be ``clear_lookahead_s``
later. With e the direction of the desired
velocity (a differential base: +-x), a point is in the robot's path when it lies ahead within
``depth_stop_corridor_m`` (w) of the line of travel, and then the speed along e is limited, with
d_s = ``depth_stop_distance_m``, as for the minimum distance::

    |q x e| <= w,  q . e > 0:    |v| <= -a tau + sqrt((a tau)^2 + 2 a (q . e - d_s))

(the direction is kept: the robot slows, and stops d_s short of it; mode ``depth_stop``). Moving
toward such a point faster than that limit allows by more than 0.1 m/s (already nearer than d_s, or
seen too late for the planned stop: a passer-by stepping in from beside the robot) brakes at once,
at the full deceleration without the jerk limit. The target's own legs are not obstacles
(the tracker's target track owns them), nor are other tracked people's (keep_clear has them).

**Occluded target** (``TargetEstimate.state == "occluded"``: the tracker coasts the person's track
unseen, its covariance C growing). The robot keeps following the prediction, but plans the minimum
distance from a nearer person: with sigma_r = sqrt(u^T C u) the radial std of the estimate
(u = p / |p|) and sigma_0 the radial std when the person was last seen, the gap d - d_min of the
approach limit shrinks by::

    m = k sqrt(max(sigma_r^2 - sigma_0^2, 0)),       k = occluded_sigmas

(only the uncertainty the occlusion added: a seen estimate is followed as before). The limit only
ever lowers the speed toward the person, so the robot slows as the uncertainty grows, and stops
approaching once the plausible positions reach the minimum distance; it never drives faster
toward an uncertain position. The follow-distance law and its braking envelope for a stopping
person keep tracking the prediction, the best estimate: the minimum distance is the safety
limit, the follow distance a set point (planning the set point from the nearer position too held
the robot back behind every short occlusion, +1 cm mean distance error on the sim main job, with
no gain in clearance: the approach limit already binds first). Keeping clear of the other people
applies as always.

**Smoothing.** The desired twist is tracked through a jerk- and acceleration-limited
filter (per linear vector and angular axis)::

    a* = clip((v* - v) / response_time, |a| <= min(a_max, sqrt(2 j_max |v* - v|))),   a += clip(a* - a, |.| <= j_max dt),   v += a dt

**Lost target / beyond range**: v* = 0, w* = 0 reached at ``lost_decel_mps2``; once
stopped (lost only) and after ``search_delay_s``, turn toward the last bearing at
``search_angular_rads`` for at most ``search_timeout_s``, then stay stopped.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from dataclasses import dataclass

import numpy as np

from rpfd.control.config import ControllerConfig
from rpfd.types import Bystander, Obstacle, Odometry, Pose2D, TargetEstimate, Twist


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _soft_band(e: float, band: float) -> float:
    """Continuous dead band without bias: 0 for |e| <= band, e for |e| >= 2 band, linear in between."""
    if band <= 0.0:
        return e
    return e * min(1.0, max(0.0, (abs(e) - band) / band))


def _soft_band_vec(v: np.ndarray, band: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if band <= 0.0 or n == 0.0:
        return v
    return v * min(1.0, max(0.0, (n - band) / band))


def _radial_std(est: TargetEstimate) -> float | None:
    """Std of the estimate's position along its line of sight, sqrt(u^T C u), u = p / |p| (None without
    a finite covariance)."""
    if est.cov is None:
        return None
    C = np.asarray(est.cov, dtype=float)
    d = math.hypot(float(est.x), float(est.y))
    if C.shape != (2, 2) or not np.all(np.isfinite(C)) or d < 1e-6:
        return None
    u = np.array([float(est.x), float(est.y)]) / d
    return math.sqrt(max(float(u @ C @ u), 0.0))


def odom_pts_to_base(p: np.ndarray, pose: Pose2D) -> np.ndarray:
    """Points (n, 2) in odom -> base_link at ``pose``."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx, dy = p[:, 0] - pose.x, p[:, 1] - pose.y
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def _along_lateral(q: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points (n, 2) along the unit direction e, and their distance from the line through 0 along e."""
    along = q @ e
    lateral = np.abs(q[:, 0] * e[1] - q[:, 1] * e[0])
    return along, lateral


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


@dataclass
class ControllerInfo:
    """What the controller decided this tick (logged by the daemon)."""

    mode: str = "idle"  # idle, following, occluded, yielding, depth_stop, too_close, out_of_range, lost, searching
    distance: float | None = None
    bearing: float | None = None
    desired: Twist | None = None
    target_age_s: float | None = None
    yield_to: int | None = None  # track id of the other person the speed was limited for (keep_clear)
    obstacle_m: float | None = None  # depth stop: distance along the path to the obstacle the speed was limited for


_BRAKE_TAU_S = 0.05  # tracking time constant while braking (the envelope's deceleration is fed forward), s
_BRAKE_LAG_S = 0.06  # counted in the braking distance besides the jerk-limited onset: tracking lag and the
#                      wheels' own speed loop, s
_ENGAGE_S = 0.3  # a distance error beyond the dead band this long is real (noise flickers): close it, s
_BRAKE_MARGIN_MPS = 0.1  # the robot's speed within this of the braking envelope: track it closely, m/s


class _JerkLimited:
    """Velocity tracker with acceleration and jerk limits (vector or scalar axis)."""

    def __init__(self, dim: int):
        self.v = np.zeros(dim)
        self.a = np.zeros(dim)

    def reset(self) -> None:
        self.v[:] = 0.0
        self.a[:] = 0.0

    def step(self, v_des: np.ndarray, dt: float, tau: float, a_max: float, j_max: float,
             v_max: float, a_ff: np.ndarray | None = None) -> np.ndarray:
        if dt <= 0.0:
            return self.v.copy()
        dv = v_des - self.v
        n = float(np.linalg.norm(dv))
        if n <= 1e-9 and float(np.linalg.norm(self.a)) <= j_max * dt:  # landed (within rounding): exactly
            self.v, self.a = np.array(v_des, dtype=float), np.zeros_like(self.a)
            return self.v.copy()
        # |a| <= sqrt(2 j |dv|) (less one jerk step: the acceleration is cut at the step's end, not its start):
        # the acceleration can fade to zero, within the jerk limit, by the set point; |a| >= a_floor near it, so
        # the set point is reached in finite time instead of exponentially
        a_floor = min(0.1 * a_max, 0.5 * j_max * dt, n / dt)  # the last step lands exactly, within the jerk limit
        a_land = max(math.sqrt(2.0 * j_max * n) - j_max * dt, a_floor)
        if j_max * dt >= a_max:
            # no effective jerk limit (a hard brake): one step can swing the whole acceleration, so landing
            # only needs a dt <= |dv| (the formula above would cut it to a_floor)
            a_land = max(a_land, min(a_max, n / dt))
        if a_ff is not None:
            # a moving set point (the braking profile): its own acceleration fed forward, the lag fed back, the
            # feedback within the landing rule below relative to the set point (it is not overshot)
            a_des = _clip_norm(a_ff + _clip_norm(dv / max(tau, dt), a_land), a_max)
        else:
            mag = min(max(n / max(tau, dt), a_floor), a_land, a_max)
            a_des = dv * (mag / n) if n > 0 else np.zeros_like(dv)
        da = _clip_norm(a_des - self.a, j_max * dt)
        self.a = _clip_norm(self.a + da, a_max)
        self.v = _clip_norm(self.v + self.a * dt, v_max)
        return self.v.copy()


class FollowController:
    """Person-following controller for a differential (``"diff"``) or holonomic base."""

    def __init__(self, cfg: ControllerConfig, base: str = "diff"):
        if base not in ("diff", "holonomic"):
            raise ValueError(f"base must be 'diff' or 'holonomic', got {base!r}")
        self.cfg, self.base = cfg, base
        self._lin = _JerkLimited(2)
        self._ang = _JerkLimited(1)
        self._odom_hist: deque[tuple[float, Pose2D]] = deque(maxlen=256)
        self.info = ControllerInfo()
        self.reset()

    def reset(self) -> None:
        self._lin.reset()
        self._ang.reset()
        self._odom_hist.clear()
        self._last_now: float | None = None
        self._est_t: float | None = None  # time of the estimate held
        self._p_odom: np.ndarray | None = None
        self._v_odom = np.zeros(2)
        self._occluded = False  # the estimate held is a prediction of the person unseen
        self._margin = 0.0  # occluded target: the person is planned this much nearer (module docstring), m
        self._sigma_seen: float | None = None  # radial std of the last estimate of the person seen, m
        self._last_bearing = 0.0
        self._out_of_range = False
        self._stopped_since: float | None = None
        self._search_started: float | None = None
        self._lost = True
        self._engaged = {"r": False, "t": False}  # distance-band hysteresis, radial and tangential
        self._beyond_since: dict[str, float | None] = {"r": None, "t": None}  # error beyond the band since
        self._braking: np.ndarray | None = None  # braking profile's acceleration while it limits the speed
        self._brake_dir: np.ndarray | None = None  # holonomic: toward the person's stop point
        self._others: list[tuple[int, float, np.ndarray, np.ndarray]] = []  # (track id, t, p_odom, v_odom)
        self._others_src: object = None  # the list they were converted from (it repeats between frames)
        self._obstacles = np.zeros((0, 2))  # depth stop: nearest points of the unowned scan clusters, odom
        self._obstacles_src: object = None
        self.info = ControllerInfo()

    # ---- target bookkeeping ------------------------------------------------------------------
    def _pose_at(self, t: float) -> Pose2D:
        h = self._odom_hist
        if not h:
            return Pose2D()
        times = [x[0] for x in h]
        i = bisect_left(times, t)
        if i <= 0:
            return h[0][1]
        if i >= len(h):
            return h[-1][1]
        (t0, p0), (t1, p1) = h[i - 1], h[i]
        s = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        return Pose2D(p0.x + s * (p1.x - p0.x), p0.y + s * (p1.y - p0.y), p0.yaw + s * _wrap(p1.yaw - p0.yaw))

    def _to_odom(self, est: TargetEstimate | Bystander) -> tuple[np.ndarray, np.ndarray]:
        """A person seen in base_link at ``est.t`` -> (position, velocity) in odom, with the robot pose
        then (a non-finite velocity counts as standing)."""
        pose = self._pose_at(est.t)
        v = np.array([est.vx or 0.0, est.vy or 0.0], dtype=float)
        if not np.all(np.isfinite(v)):
            v = np.zeros(2)
        return np.array(pose.to_odom(float(est.x), float(est.y))), pose.rotation() @ v

    def _in_base_now(self, p_odom: np.ndarray, v_odom: np.ndarray, t: float, now: float, pose: Pose2D,
                     look: float = 0.0) -> np.ndarray:
        """That person extrapolated to ``now`` (at most ``prediction_horizon_s``) plus ``look`` s, in
        base_link at ``pose``."""
        a = min(max(now - t, 0.0), self.cfg.prediction_horizon_s) + look
        q = p_odom + a * v_odom
        return np.array(pose.to_base(float(q[0]), float(q[1])))

    def _accept(self, target: TargetEstimate) -> None:
        self._p_odom, self._v_odom = self._to_odom(target)
        self._est_t = target.t
        sigma = _radial_std(target)
        self._occluded = target.occluded
        if not target.occluded:
            self._sigma_seen, self._margin = sigma, 0.0
        elif sigma is not None:
            s0 = self._sigma_seen if self._sigma_seen is not None else 0.0
            self._margin = self.cfg.occluded_sigmas * math.sqrt(max(sigma * sigma - s0 * s0, 0.0))

    def _accept_others(self, others) -> None:
        """Other people into odom with the robot pose at their frame's time (as the target)."""
        self._others_src = others
        self._others = [(int(b.track_id), float(b.t), *self._to_odom(b)) for b in others
                        if math.isfinite(b.x) and math.isfinite(b.y)]

    def _accept_obstacles(self, obstacles) -> None:
        """Obstacles into odom with the robot pose at their frame's time: (t, x, y, vx, vy) rows."""
        self._obstacles_src = obstacles
        rows = []
        for o in obstacles:
            if not (math.isfinite(o.x) and math.isfinite(o.y)):
                continue
            pose = self._pose_at(o.t)
            v = pose.rotation() @ np.array([o.vx, o.vy], dtype=float)
            if not np.all(np.isfinite(v)):
                v = np.zeros(2)
            rows.append((float(o.t), *pose.to_odom(float(o.x), float(o.y)), float(v[0]), float(v[1])))
        self._obstacles = np.array(rows, dtype=float).reshape(-1, 5)

    def _obstacles_at(self, now: float, pose: Pose2D, look: float) -> np.ndarray:
        """The obstacles' nearest points in base_link now, moved on at their velocity (at most
        ``prediction_horizon_s`` past their frame) plus ``look`` s."""
        o = self._obstacles
        a = np.clip(now - o[:, 0], 0.0, self.cfg.prediction_horizon_s) + look
        return odom_pts_to_base(o[:, 1:3] + a[:, None] * o[:, 3:5], pose)

    def _depth_stop(self, v_des: np.ndarray, pose: Pose2D, now: float) -> tuple[np.ndarray, float | None, bool]:
        """Limit the speed along the direction of travel before the obstacles in the path (module docstring,
        "Depth stop"). Returns the limited velocity, the distance along the path to the obstacle it was
        limited for (or None) and whether the robot is moving toward one already nearer than d_s."""
        c = self.cfg
        v = np.array(v_des, dtype=float)
        if self.base != "holonomic":
            v[1] = 0.0
        if len(self._obstacles) == 0:
            return v, None, False
        q_now = self._obstacles_at(now, pose, 0.0)
        q = q_now
        if c.clear_lookahead_s > 0 and np.any(self._obstacles[:, 3:5]):
            q = np.vstack([q_now, self._obstacles_at(now, pose, c.clear_lookahead_s)])
        inside = False
        v_now = np.array(self._lin.v, dtype=float)
        s_now = float(np.linalg.norm(v_now))
        if s_now > 0.01:
            # brake at once when moving toward a point nearer than d_s, or one the planned stop no longer
            # clears (it appeared late: from beside the path, out of the field of view)
            along, lateral = _along_lateral(q, v_now / s_now)
            hit = (along > 0.0) & (lateral <= c.depth_stop_corridor_m)
            if np.any(hit):
                inside = s_now > self._stopping_speed(float(along[hit].min()) - c.depth_stop_distance_m) + _BRAKE_MARGIN_MPS
        speed = float(np.linalg.norm(v))
        if speed <= 1e-9:
            return v, None, inside
        along, lateral = _along_lateral(q, v / speed)
        ahead = (along > 0.0) & (lateral <= c.depth_stop_corridor_m)
        if not np.any(ahead):
            return v, None, inside
        nearest = float(along[ahead].min())
        limit = self._stopping_speed(nearest - c.depth_stop_distance_m)
        if speed <= limit + 1e-9:
            return v, None, inside
        return v * (limit / speed), nearest, inside

    def _predicted(self, now: float, pose: Pose2D) -> tuple[np.ndarray, np.ndarray, float]:
        t_est = self._est_t if self._est_t is not None else now
        p = self._in_base_now(self._p_odom, self._v_odom, t_est, now, pose)
        v_base = pose.rotation().T @ self._v_odom
        return p, v_base, now - t_est

    def _stop_point(self, pose: Pose2D) -> np.ndarray:
        """Where the person would come to rest (base_link now) if they braked at ``person_decel_mps2`` from
        the state of the last estimate: ``p_stop = p + v |v| / (2 a_p)`` (the estimate's own position, not the
        extrapolated one: a person who started braking after the frame stops no nearer than this)."""
        v = _soft_band_vec(self._v_odom, self.cfg.standing_speed_mps)
        p = self._p_odom + v * (float(np.linalg.norm(v)) / (2.0 * self.cfg.person_decel_mps2))
        return np.array(pose.to_base(float(p[0]), float(p[1])))

    def _brake_limit(self, gap: float, accel: float, recede: float) -> tuple[float, float]:
        """Largest speed toward the person's stop point from which the robot, braking at
        ``approach_decel_mps2`` after its reaction time, stops ``gap`` m on (0 for gap <= 0), and the
        acceleration of that profile as the robot rides it (for the tracker's feed-forward)::

            v tau + v^2 / (2 a) <= gap  =>  v_lim = -a tau + sqrt((a tau)^2 + 2 a gap),
            dv_lim/dt = (dv_lim/dgap) (dgap/dt) = a (recede - v_lim) / (v_lim + a tau)   (capped at 0)

        ``accel`` = the robot's current acceleration toward the stop point (it must be undone first),
        ``recede`` = how fast the stop point moves away (the person's speed along the line to it, as if they
        kept their speed: a person braking at ``person_decel_mps2`` holds it still)."""
        c = self.cfg
        a = c.approach_decel_mps2
        tau = self._brake_reaction_s(accel)
        if gap <= 0.0:
            return 0.0, 0.0
        v = -a * tau + math.sqrt((a * tau) ** 2 + 2.0 * a * gap)
        return v, min(0.0, a * (recede - v) / (v + a * tau))

    def _brake_reaction_s(self, accel: float) -> float:
        """Equivalent dead time before the robot decelerates at ``approach_decel_mps2``: the jerk-limited swing
        of the acceleration from ``accel`` to -a (a ramp from a0 to -a at jerk j loses (a + a0)^2 / (2 j) of
        speed against a step, i.e. (a + a0)^2 / (2 j a) of time), plus tracking and wheel lag."""
        c = self.cfg
        a = c.approach_decel_mps2
        return max(0.0, a + accel) ** 2 / (2.0 * c.max_linear_jerk_mps3 * a) + _BRAKE_LAG_S

    def _settle_reverse(self, vp_banded: np.ndarray) -> float:
        """Reverse speed allowed without back_off: ``settle_reverse_mps`` while the person stands, else 0."""
        return self.cfg.settle_reverse_mps if not np.any(vp_banded) else 0.0

    def _band(self, key: str, e: float) -> float:
        """Distance dead band with hysteresis. Not engaged, errors within b = ``distance_deadband_m`` are
        ignored (soft band, continuous). Engaged once the error reaches 2 b (where both bands agree: no jump)
        or has stayed beyond b for ``_ENGAGE_S`` (a real error, not a noisy frame); engaged, the error is
        closed to within ``distance_settle_m``, then the wide band applies again."""
        c = self.cfg
        b = c.distance_deadband_m
        now = self._last_now if self._last_now is not None else 0.0
        if abs(e) <= b:
            self._beyond_since[key] = None
        elif self._beyond_since[key] is None:
            self._beyond_since[key] = now
        if self._engaged[key]:
            if abs(e) <= c.distance_settle_m:
                self._engaged[key] = False
        elif abs(e) >= 2.0 * b or (self._beyond_since[key] is not None and now - self._beyond_since[key] >= _ENGAGE_S):
            self._engaged[key] = True
        return _soft_band(e, c.distance_settle_m if self._engaged[key] else b)

    # ---- control laws --------------------------------------------------------------------------
    def _approach_limit(self, d: float) -> float:
        """Largest approach speed along the line of sight from which the robot stops before d_min (from
        the nearest plausible position of an occluded person)."""
        return self._stopping_speed(d - self._margin - self.cfg.min_distance_m)

    def _stopping_speed(self, gap: float) -> float:
        """Largest speed from which the robot, after its reaction time, stops within ``gap`` m (0 if gap <= 0)::

            v tau + v^2 / (2 a) <= gap,   a = lost_decel_mps2,   tau = response_time_s + a_max / j_max
        """
        c = self.cfg
        a = c.lost_decel_mps2
        tau = c.response_time_s + c.max_linear_accel_mps2 / c.max_linear_jerk_mps3
        if gap <= 0.0:
            return 0.0
        return -a * tau + math.sqrt((a * tau) ** 2 + 2.0 * a * gap)

    def _others_at(self, now: float, pose: Pose2D, look: float):
        """(track id, base_link position, range) of every other person, extrapolated ``look`` s past now."""
        for tid, t, p_odom, v_odom in self._others:
            q = self._in_base_now(p_odom, v_odom, t, now, pose, look)
            r = float(np.hypot(q[0], q[1]))
            if r > 1e-6:
                yield tid, q, r

    def _keep_clear(self, v_des: np.ndarray, pose: Pose2D, now: float) -> tuple[np.ndarray, int | None, bool]:
        """Limit the velocity toward every other person (see the module docstring, "Keeping clear").

        Returns the limited velocity, the track id of the person it was limited most for (or None) and
        whether the robot is inside ``clear_distance_m`` of someone while moving toward them."""
        c = self.cfg
        v = np.array(v_des, dtype=float)
        holo = self.base == "holonomic"
        if not holo:
            v[1] = 0.0
        cut, who, inside = 0.0, None, False
        looks = (0.0, c.clear_lookahead_s) if c.clear_lookahead_s > 0 else (0.0,)
        for look in looks:
            for tid, q, r in self._others_at(now, pose, look):
                u = q / r
                if look == 0.0 and r < c.clear_distance_m and float(self._lin.v @ u) > 0.01:
                    inside = True
                limit = self._stopping_speed(r - c.clear_distance_m)
                excess = float(v @ u) - limit
                if excess <= 1e-9:
                    continue
                before = float(np.linalg.norm(v))
                if holo:
                    v = v - excess * u
                elif abs(u[0]) > 1e-3:
                    v[0] = limit / u[0]  # v u_x <= limit, ahead (u_x > 0) or behind (u_x < 0)
                reduced = before - float(np.linalg.norm(v))
                if reduced > cut:
                    cut, who = reduced, tid
        if holo:  # one projection may undo another (people on opposite sides): then stop
            for look in looks:
                for tid, q, r in self._others_at(now, pose, look):
                    if float(v @ q) / r > self._stopping_speed(r - c.clear_distance_m) + 1e-6:
                        return np.zeros(2), tid, inside
        return v, who, inside

    def _law_diff(self, p: np.ndarray, vp: np.ndarray, d: float, theta: float,
                  p_stop: np.ndarray) -> tuple[np.ndarray, float, str]:
        c = self.cfg
        vp = _soft_band_vec(vp, c.standing_speed_mps)
        x, y = float(p[0]), float(p[1])
        v_now = float(self._lin.v[0])
        beta = math.radians(c.follow_bearing_deg)
        e_th = _wrap(theta - beta)
        f = c.velocity_feedforward
        w = c.k_bearing * e_th + f * (x * vp[1] - y * (vp[0] - v_now)) / (d * d)
        gate = math.radians(c.bearing_gate_deg)
        cg = math.cos(min(gate, math.pi))
        g = max(0.0, (math.cos(e_th) - cg) / (1.0 - cg)) if abs(e_th) < gate else 0.0
        v_radial_person = (x * vp[0] + y * vp[1]) / d
        v = g * (c.k_distance * self._band("r", d - c.follow_distance_m) + f * v_radial_person)
        # brake in time for a stopping person: the approach to their stop point obeys the braking profile
        ds = float(np.hypot(p_stop[0], p_stop[1]))
        cs = float(p_stop[0]) / ds if ds > 1e-6 else 1.0
        if cs > 1e-3:
            v_brake, a_brake = self._brake_limit(ds - c.follow_distance_m,
                                                 float(self._lin.a[0]) * cs, float(vp @ p_stop) / ds)
            v_brake /= cs
            if v_brake < max(v, v_now + _BRAKE_MARGIN_MPS):  # the envelope binds, or the robot is already near it
                # track closely; feed the envelope's deceleration forward while it is the set point
                self._braking = np.array([a_brake / cs if v_brake <= v else 0.0, 0.0])
                v = min(v, v_brake)
        mode = "following"
        cos_th = math.cos(theta)
        if d < c.min_distance_m:
            mode = "too_close"
            v = min(v, 0.0) if c.back_off else 0.0
            if c.back_off:
                v = min(v, -c.k_distance * (c.min_distance_m - d))
        else:
            if cos_th > 1e-3:
                v = min(v, self._approach_limit(d) / cos_th)
            if not c.back_off:
                v = max(v, -self._settle_reverse(vp))
        v = max(v, -c.max_reverse_mps)
        return np.array([v, 0.0]), w, mode

    def _law_holo(self, p: np.ndarray, vp: np.ndarray, d: float, theta: float,
                  p_stop: np.ndarray) -> tuple[np.ndarray, float, str]:
        c = self.cfg
        vp = _soft_band_vec(vp, c.standing_speed_mps)
        x, y = float(p[0]), float(p[1])
        beta = math.radians(c.follow_bearing_deg)
        f = c.velocity_feedforward
        vr_prev = self._lin.v
        w = c.k_bearing * _wrap(theta - beta) + f * (x * (vp[1] - vr_prev[1]) - y * (vp[0] - vr_prev[0])) / (d * d)
        u_r = p / d
        u_t = np.array([-u_r[1], u_r[0]])
        e = p - c.follow_distance_m * np.array([math.cos(beta), math.sin(beta)])
        e_r = self._band("r", float(e @ u_r))
        e_t = self._band("t", float(e @ u_t))
        v = (c.k_distance * e_r) * u_r + (c.k_lateral * e_t) * u_t + f * vp
        # brake in time for a stopping person: the speed toward their stop point obeys the braking profile
        ds = float(np.hypot(p_stop[0], p_stop[1]))
        if ds > 1e-6:
            u_s = p_stop / ds
            v_brake, a_brake = self._brake_limit(ds - c.follow_distance_m,
                                                 float(self._lin.a @ u_s), float(vp @ u_s))
            excess = float(v @ u_s) - v_brake
            if excess > 0.0 or float(self._lin.v @ u_s) + _BRAKE_MARGIN_MPS > v_brake:
                v, self._braking = v - max(excess, 0.0) * u_s, (a_brake if excess >= 0.0 else 0.0) * u_s
                self._brake_dir = u_s
        # split into approach (along u_r) and the rest; the approach obeys the minimum distance
        v_app = float(v @ u_r)
        v_rest = v - v_app * u_r
        mode = "following"
        if d < c.min_distance_m:
            mode = "too_close"
            # closer than allowed: back away (if enabled), never approach
            v_app = -min(c.max_reverse_mps, c.k_distance * (c.min_distance_m - d)) if c.back_off else 0.0
        else:
            v_app = min(v_app, self._approach_limit(d))
            if not c.back_off:
                v_app = max(v_app, -self._settle_reverse(vp))
        v_app = max(v_app, -c.max_reverse_mps)
        return v_rest + v_app * u_r, w, mode

    # ---- the tick ------------------------------------------------------------------------------
    def update(self, target: TargetEstimate | None, now: float, odom: Odometry | None = None,
               others: list[Bystander] | tuple = (), obstacles: list[Obstacle] | tuple = ()) -> Twist:
        """One tick: ``target`` the latest estimate (repeated between frames), ``others`` the other
        tracked people of the same frame (:class:`rpfd.types.Bystander`, repeated likewise), ``obstacles``
        what the frame's depth scan shows that no track owns (:class:`rpfd.types.Obstacle`, the depth stop)."""
        c = self.cfg
        dt = 0.0 if self._last_now is None else min(max(now - self._last_now, 0.0), 0.2)
        self._last_now = now
        pose = odom.pose if odom is not None else Pose2D()
        if odom is not None:
            if self._odom_hist and now < self._odom_hist[-1][0]:
                self._odom_hist.clear()  # clock went backwards: history is meaningless
            self._odom_hist.append((now, Pose2D(pose.x, pose.y, pose.yaw)))
        elif self._odom_hist:
            self._odom_hist.clear()

        if others is not self._others_src:
            self._accept_others(others)
        if obstacles is not self._obstacles_src:
            self._accept_obstacles(obstacles)
        found = target is not None and target.found and math.isfinite(float(target.x)) and math.isfinite(
            float(target.y))
        if found and target.t != self._est_t:
            self._accept(target)
        if found and self._est_t is not None and now - self._est_t > c.prediction_horizon_s + 0.5:
            found = False  # the same estimate repeated far too long: treat as lost

        lin_max, a_lin, j_lin = c.max_linear_mps, c.max_linear_accel_mps2, c.max_linear_jerk_mps3
        ang_max, a_ang, j_ang = c.max_angular_rads, c.max_angular_accel_rads2, c.max_angular_jerk_rads3
        tau = c.response_time_s
        tau_lin = None  # the linear filter's own time constant, when it must differ (keep_clear's brake)
        a_ff = None
        info = ControllerInfo()
        if found:
            p, vp, age = self._predicted(now, pose)
            d = float(np.hypot(p[0], p[1]))
            theta = math.atan2(p[1], p[0]) if d > 1e-6 else 0.0
            info.distance, info.bearing, info.target_age_s = d, theta, age
            self._last_bearing = theta
            self._lost = False
            self._search_started = None
            if self._out_of_range and d < c.max_range_m - c.range_hysteresis_m:
                self._out_of_range = False
            elif d > c.max_range_m:
                self._out_of_range = True
            self._braking, self._brake_dir = None, None
            if d < 1e-3:
                v_des, w_des, mode = np.zeros(2), 0.0, "too_close"
            elif self._out_of_range:
                v_des, w_des, mode = np.zeros(2), 0.0, "out_of_range"
                a_lin, a_ang = c.lost_decel_mps2, min(a_ang, c.max_angular_accel_rads2)
            elif self.base == "holonomic":
                v_des, w_des, mode = self._law_holo(p, vp, d, theta, self._stop_point(pose))
            else:
                v_des, w_des, mode = self._law_diff(p, vp, d, theta, self._stop_point(pose))
            if mode == "following" and self._occluded:
                mode = "occluded"
            if self._braking is not None and mode in ("following", "occluded"):
                # riding the braking profile: track it closely (still acceleration- and jerk-limited); on a
                # holonomic base only along the braking direction, sideways at the usual response (the error
                # scaled so), so that sideways noise does not take the acceleration budget of the braking
                tau_b = min(tau, _BRAKE_TAU_S)
                if self.base == "holonomic" and self._brake_dir is not None:
                    u = self._brake_dir
                    dv = np.asarray(v_des, dtype=float) - self._lin.v
                    dv_perp = dv - float(dv @ u) * u
                    v_des = np.asarray(v_des, dtype=float) - dv_perp * (1.0 - tau_b / tau)
                tau, a_ff = tau_b, self._braking
            if mode == "too_close" and d > 1e-3 and float(self._lin.v @ (p / d)) > 0.01:
                # still closing in on a person inside min_distance: brake now, smoothness comes second
                j_lin = 1e9
                tau = min(tau, 0.05)
        else:
            self._lost = True
            self._engaged = {"r": False, "t": False}
            self._beyond_since = {"r": None, "t": None}
            v_des, w_des, mode = np.zeros(2), 0.0, "lost"
            a_lin = c.lost_decel_mps2
            moving = float(np.linalg.norm(self._lin.v)) > 0.01 or abs(float(self._ang.v[0])) > 0.01
            if c.search and self._est_t is not None:
                if self._search_started is not None:
                    if now - self._search_started <= c.search_timeout_s:
                        w_des, mode = math.copysign(c.search_angular_rads, self._last_bearing or 1.0), "searching"
                    else:
                        mode = "lost"
                elif not moving:
                    if self._stopped_since is None:
                        self._stopped_since = now
                    if now - self._stopped_since >= c.search_delay_s:
                        self._search_started = now
                        w_des, mode = math.copysign(c.search_angular_rads, self._last_bearing or 1.0), "searching"
                else:
                    self._stopped_since = None
        if mode != "lost" and mode != "searching":
            self._stopped_since = None

        if c.keep_clear and self._others:
            v_des, info.yield_to, inside = self._keep_clear(v_des, pose, now)
            if info.yield_to is not None and mode in ("following", "occluded"):
                mode = "yielding"
            if inside:  # moving toward somebody already inside clear_distance_m: brake now (linear only)
                j_lin, tau_lin = 1e9, min(tau, 0.05)
        if c.depth_stop:
            v_des, info.obstacle_m, inside = self._depth_stop(v_des, pose, now)
            if info.obstacle_m is not None and mode in ("following", "occluded", "yielding"):
                mode = "depth_stop"
            if inside:  # moving toward an obstacle already nearer than depth_stop_distance_m: brake now
                j_lin, tau_lin = 1e9, min(tau, 0.05)
        if self.base != "holonomic":
            v_des = np.array([float(v_des[0]), 0.0])
        v_des = _clip_norm(np.asarray(v_des, dtype=float), lin_max)
        w_des = float(np.clip(w_des, -ang_max, ang_max))
        if a_ff is not None and self.base != "holonomic":
            a_ff = np.array([float(a_ff[0]), 0.0])
        v = self._lin.step(v_des, dt, tau if tau_lin is None else tau_lin, a_lin, j_lin, lin_max, a_ff)
        w = self._ang.step(np.array([w_des]), dt, tau, a_ang, j_ang, ang_max)
        info.mode, info.desired = mode, Twist(float(v_des[0]), float(v_des[1]), w_des)
        self.info = info
        return Twist(float(v[0]), float(v[1]) if self.base == "holonomic" else 0.0, float(w[0]))
