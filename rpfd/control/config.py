"""Profile sections ``controller`` (following) and ``safety`` (what may reach the wheels).

Every field's description is the documentation of that key (``rpfd profile --doc``).
Defaults are the Dingo's limits (docs/motion.md, "The Dingo base and its CAN protocol")
and the following set-up of the paper's public code (follow at 2.0 m, forward motion
only under 45 deg of bearing, stop beyond a maximum range).
"""

from __future__ import annotations

from pydantic import Field, ValidationInfo, field_validator

from rpfd.config import Section


# key -> the key it must not exceed (each checked once both are read: the bound comes first)
_AT_MOST = {
    "distance_settle_m": "distance_deadband_m",
    "approach_decel_mps2": "max_linear_accel_mps2",
    "lost_decel_mps2": "max_linear_accel_mps2",
    "search_angular_rads": "max_angular_rads",
}


class ControllerConfig(Section):
    """Following controller: distance, bearing, velocity and acceleration limits."""

    follow_distance_m: float = Field(2.0, gt=0, le=10.0, description="distance to keep to the person, m")
    follow_bearing_deg: float = Field(0.0, ge=-90, le=90, description="bearing to keep the person at, deg "
                                      "(0 = straight ahead, > 0 = to the left)")
    min_distance_m: float = Field(1.0, gt=0, validate_default=True, description="never drive closer than this, m: forward motion "
                                  "is limited so that the robot can brake before it")
    back_off: bool = Field(False, description="closer than min_distance_m: back away (true) or only stop "
                           "(false; safer for a base without rear sensing)")
    max_reverse_mps: float = Field(0.5, gt=0, description="backing-off speed limit, m/s")
    settle_reverse_mps: float = Field(0.0, ge=0, description="without back_off: the person standing and the "
                                      "robot closer than follow_distance_m (beyond the dead band), reverse at "
                                      "most this fast back to it, m/s (0 = never reverse; needs rear clearance)")
    max_range_m: float = Field(4.5, gt=0, description="person farther than this: stop (the estimate is "
                               "unreliable that far); resume below max_range_m - range_hysteresis_m")
    range_hysteresis_m: float = Field(0.3, ge=0, validate_default=True, description="hysteresis of the maximum-range stop, m")
    bearing_gate_deg: float = Field(45.0, gt=0, le=180, description="differential base: forward speed fades "
                                    "to zero as the bearing error reaches this, deg (turn in place first)")
    k_distance: float = Field(1.0, gt=0, description="distance gain, (m/s) per m of distance error")
    k_lateral: float = Field(1.0, gt=0, description="holonomic base: lateral gain, (m/s) per m of error")
    k_bearing: float = Field(2.5, gt=0, description="bearing gain, (rad/s) per rad of bearing error")
    velocity_feedforward: float = Field(0.8, ge=0, le=1.0, description="fraction of the person's velocity "
                                        "fed forward (0 = pure feedback)")
    distance_deadband_m: float = Field(0.1, ge=0, description="distance errors within this are ignored, m, "
                                       "full beyond twice it (continuous): no hunting around d_f")
    distance_settle_m: float = Field(0.02, ge=0, validate_default=True, description="once the robot moves to "
                                     "close a distance error beyond distance_deadband_m, it closes it to within "
                                     "this before it holds still again (hysteresis), m: it settles at d_f, not "
                                     "at d_f + deadband")
    standing_speed_mps: float = Field(0.15, ge=0, description="person speeds below this count as standing, "
                                      "fed forward in full beyond twice it (continuous): estimate noise does "
                                      "not make the robot dither")
    max_linear_mps: float = Field(1.3, gt=0, description="linear speed limit |v|, m/s (Dingo 1.3)")
    max_linear_accel_mps2: float = Field(1.0, gt=0, description="linear acceleration limit, m/s^2 (Dingo 1.0)")
    person_decel_mps2: float = Field(1.0, gt=0, description="hardest deceleration assumed of the person when "
                                     "they stop, m/s^2: the robot keeps able to stop at follow_distance_m "
                                     "from where the person would come to rest (harder = larger gap while "
                                     "walking, a harder stop than assumed overshoots the follow distance)")
    approach_decel_mps2: float = Field(0.9, gt=0, validate_default=True, description="deceleration the robot "
                                       "plans that stop with, m/s^2 (<= max_linear_accel_mps2; the margin "
                                       "below it absorbs tracking lag)")
    max_angular_rads: float = Field(4.0, gt=0, description="angular speed limit |w|, rad/s (Dingo 4.0)")
    max_angular_accel_rads2: float = Field(2.0, gt=0, description="angular acceleration limit, rad/s^2 (Dingo 2.0)")
    max_linear_jerk_mps3: float = Field(4.0, gt=0, description="linear jerk limit, m/s^3 (smoothness)")
    max_angular_jerk_rads3: float = Field(10.0, gt=0, description="angular jerk limit, rad/s^3")
    response_time_s: float = Field(0.25, gt=0, le=5.0, description="time constant with which the commanded "
                                   "velocity tracks the control law, s (larger = smoother, slower)")
    lost_decel_mps2: float = Field(0.8, gt=0, validate_default=True, description="target lost or out of range: linear deceleration "
                                   "of the ramp to a stop, m/s^2 (<= max_linear_accel_mps2)")
    prediction_horizon_s: float = Field(0.5, ge=0, le=2.0, description="a target estimate is extrapolated "
                                        "with its velocity (and the robot's odometry) for at most this long")
    keep_clear: bool = Field(True, description="keep clear of the other tracked people too: the approach "
                             "speed toward each (where they are, and where they will be clear_lookahead_s "
                             "later) is limited so that the robot can stop clear_distance_m from them; the "
                             "camera sees only ahead, so this covers people in front, not beside or behind")
    clear_distance_m: float = Field(0.8, gt=0, le=5.0, description="distance kept to people other than the "
                                    "target, m, from base_link's origin to the person's centre: half the "
                                    "robot's length, a person's radius (~0.25 m) and a margin")
    clear_lookahead_s: float = Field(0.6, ge=0, le=3.0, description="the other people's positions are also "
                                     "extrapolated this far at their tracked velocity, s: the robot yields to "
                                     "someone about to cross its path")
    depth_stop: bool = Field(True, description="depth stop: also stop before what the leg-height depth scan shows "
                             "near the robot that no track owns (tracker.obstacles: a passer-by the camera's "
                             "detector does not see, a chair): the speed along the direction of travel is limited "
                             "so that the robot can stop depth_stop_distance_m before the nearest such point within "
                             "depth_stop_corridor_m of its path (needs the scan: perception.legs with "
                             "scan_while_moving)")
    depth_stop_distance_m: float = Field(0.6, gt=0, le=3.0, description="depth stop: distance kept from base_link's "
                                         "origin to the nearest obstacle point along the direction of travel, m: half "
                                         "the robot's length and a margin (the point is a surface, not a person's "
                                         "centre as for clear_distance_m)")
    depth_stop_corridor_m: float = Field(0.4, gt=0, le=3.0, description="depth stop: obstacle points within this of "
                                         "the line of travel (either side) are in the robot's path, m: half its width "
                                         "(Dingo ~0.26) and a margin; a gap narrower than twice this (a doorway) stops "
                                         "the robot (the line is straight: a turning robot sweeps a little more)")
    occluded_sigmas: float = Field(
        2.0, ge=0, le=10.0, description="target occluded (coasting on the tracker's prediction): the approach "
        "limit of the minimum distance is planned as if the person were this many standard deviations of the "
        "prediction's added uncertainty (radial std now vs. when last seen) nearer, so the robot slows as the "
        "uncertainty grows and never drives faster toward an uncertain position")
    search: bool = Field(True, description="target lost: once stopped, turn toward the last bearing")
    search_delay_s: float = Field(1.0, ge=0, description="wait this long stopped before searching, s")
    search_timeout_s: float = Field(6.0, ge=0, description="search for at most this long, then stay stopped, s")
    search_angular_rads: float = Field(0.6, gt=0, validate_default=True, description="turn rate while searching, rad/s")

    # Cross-key checks as field validators (fields are validated in declaration order), so that the
    # error names the offending key: ``controller.min_distance_m: ...``.
    @field_validator("min_distance_m")
    @classmethod
    def _min_below_follow(cls, v: float, info: ValidationInfo) -> float:
        f = info.data.get("follow_distance_m")
        if f is not None and v >= f:
            raise ValueError(f"must be below follow_distance_m ({f})")
        return v

    @field_validator("range_hysteresis_m")
    @classmethod
    def _range_beyond_follow(cls, v: float, info: ValidationInfo) -> float:
        r, f = info.data.get("max_range_m"), info.data.get("follow_distance_m")
        if r is not None and f is not None and r - v <= f:
            raise ValueError(f"max_range_m - range_hysteresis_m ({r - v:g}) must exceed follow_distance_m ({f})")
        return v

    @field_validator(*_AT_MOST)
    @classmethod
    def _at_most(cls, v: float, info: ValidationInfo) -> float:
        bound = _AT_MOST[info.field_name]
        b = info.data.get(bound)
        if b is not None and v > b:
            raise ValueError(f"must not exceed {bound} ({b})")
        return v


class SafetyConfig(Section):
    """Safety: timeouts and stop conditions, hard limits on every command sent to the wheels."""

    perception_timeout_s: float = Field(0.25, gt=0, le=5.0, description="no fresh target estimate (found or "
                                        "not) for this long = stale perception: stop")
    command_timeout_s: float = Field(0.5, gt=0, le=5.0, description="no fresh controller command for this "
                                     "long: stop")
    depth_timeout_s: float | None = Field(1.0, gt=0, le=10.0, description="with the close-range path on "
                                          "(perception.legs), once depth images have arrived, or from the first "
                                          "frame when the source promises depth (source.realsense.depth, depth_path, "
                                          "the pixel world): none for this long = stale depth: stop (the depth stop "
                                          "and the legs are blind); null = off")
    max_linear_mps: float = Field(1.3, gt=0, description="hard limit on |(vx, vy)|, m/s; never exceeded")
    max_angular_rads: float = Field(4.0, gt=0, description="hard limit on |wz|, rad/s")
    max_linear_accel_mps2: float = Field(1.0, gt=0, description="hard limit on the change of linear velocity "
                                         "between ticks, m/s^2 (stops are exempt: zero is sent at once)")
    max_angular_accel_rads2: float = Field(2.0, gt=0, description="hard limit on the change of wz, rad/s^2")
    holonomic_lateral: bool = Field(True, description="holonomic base: allow vy (false = vy always 0)")
