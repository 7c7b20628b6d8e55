//! The step-shaped navigator: mode machine, potential field, door passing, wall following,
//! stuck detector and the velocity limits.

use crate::config::NavConfig;
use crate::obstacles::{MAX_REPORTED_M, Obstacles, corridor_travel};
use geometry::{Pose2, wrap_angle};
use nalgebra::Vector2;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_6, PI};

/// The door corridor, where passing may start or continue, begins this far before the approach
/// point on the door axis.
const CORRIDOR_BEFORE_APPROACH_M: f64 = 0.5;

/// Extra half-width of the corridor that must be free toward the target to leave the wall,
/// beyond the one of the swept footprint (0.2 m: a 1.04 m wide way). Leaving only to be stuck
/// again at once wastes time: the potential field does not drive through a passage much
/// narrower than that (the repulsion of both sides holds it back), the wall follower does, in
/// its middle.
const LEAVE_CORRIDOR_MARGIN_M: f64 = 0.2;

/// The side search of a new wall follow: directions every 5 degrees on both sides of the
/// target's, out to 135 degrees from the heading (the laser's field of view)...
const SIDE_SEARCH_STEP_RAD: f64 = 5.0 * PI / 180.0;
const SIDE_SEARCH_STEPS: u32 = 36;
const SIDE_SEARCH_MAX_RAD: f64 = 135.0 * PI / 180.0;
/// ...in which the footprint must be able to travel this far (1.5 m) to count as a way round.
const SIDE_FREE_M: f64 = 1.5;

/// Wall following is left only toward a target within this angle of the heading (90 degrees):
/// the free way toward it must have been seen, and the laser is blind behind.
const LEAVE_MAX_BEARING_RAD: f64 = FRAC_PI_2;

/// Wall following follows obstacles on its side and up to this angle beyond straight ahead
/// (30 degrees), so a wall across the way (a concave corner) is followed too.
const WALL_AHEAD_RAD: f64 = FRAC_PI_6;

/// When the followed wall is lost, the robot searches for it on an arc toward the follow side at
/// this fraction of the wall-following speed...
const LOST_SPEED_FACTOR: f64 = 0.6;
/// ...with a radius this much larger than the robot radius plus the wall gap, which brings it
/// back around a convex corner at about the wall gap.
const LOST_ARC_EXTRA_M: f64 = 0.2;

/// What the robot has to reach, expressed in the robot frame of this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Target {
    /// Nothing to go to (no door estimate yet, or it was lost): the navigator stops.
    #[default]
    None,
    /// A door to pass and the goal beyond it (door-relocation publishes both).
    Door {
        /// The door centre; `theta` is the door normal pointing to the far side (the direction
        /// in which the robot must cross). The navigator derives the approach point from it.
        door: Pose2,
        /// The goal beyond the door. It must lie more than `goal_tolerance_m` past the door
        /// line, or reaching it would not mean the door was passed.
        goal: Vector2<f64>,
    },
    /// A plain goal point: potential field plus wall following, no door logic.
    Goal(Vector2<f64>),
}

impl Target {
    /// A door target whose goal lies `goal_beyond_m` beyond the door centre on its normal,
    /// where door-relocation puts it.
    pub fn door(door: Pose2, goal_beyond_m: f64) -> Target {
        Target::Door {
            door,
            goal: door.transform_point(Vector2::new(goal_beyond_m, 0.0)),
        }
    }
}

/// Everything one cycle needs besides the clock.
#[derive(Debug, Clone, Copy)]
pub struct NavInputs<'a> {
    /// Obstacle points in the ROBOT frame (base centre, x forward, y left): the representative
    /// sector points of the last 10 scans. Points arriving in the laser frame are converted with
    /// [`crate::laser_points_to_robot`] (the mount `x_RL`). Non-finite points are skipped and
    /// counted; an empty slice means free space.
    pub obstacles: &'a [Vector2<f64>],
    pub target: Target,
    /// Forward speed measured by odometry (m/s). Used to seed the rate limiters on the first
    /// cycle and after a gap in the clock, so a restarted navigator does not jerk the base.
    pub measured_v: f64,
    /// Turn rate measured by odometry (rad/s), same use.
    pub measured_w: f64,
}

/// Navigation mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Mode {
    /// Potential field toward the approach point in front of the door (or toward the plain
    /// goal of a [`Target::Goal`]).
    GoToApproach = 0,
    /// Following the door axis through the door to the goal beyond it.
    PassDoor = 1,
    /// Following the boundary of the obstacle that trapped the potential field.
    WallFollow = 2,
    /// The goal is reached; the robot is stopped until [`Navigator::reset`].
    Reached = 3,
    /// No usable target: the robot is stopped.
    Stopped = 4,
}

impl Mode {
    pub const ALL: [Mode; 5] = [
        Mode::GoToApproach,
        Mode::PassDoor,
        Mode::WallFollow,
        Mode::Reached,
        Mode::Stopped,
    ];

    /// The mode of a `#[repr(u8)]` value, e.g. read back from a `MotorCommand` sample.
    pub fn from_u8(v: u8) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| *m as u8 == v)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Mode::GoToApproach => "go_to_approach",
            Mode::PassDoor => "pass_door",
            Mode::WallFollow => "wall_follow",
            Mode::Reached => "reached",
            Mode::Stopped => "stopped",
        }
    }
}

/// Why the navigator is in its mode this cycle: a transition's cause on the cycle it happens,
/// otherwise the steady-state reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Reason {
    /// Steady state: driving the current mode.
    Tracking = 0,
    /// No target given.
    NoTarget = 1,
    /// The target had non-finite components.
    InvalidTarget = 2,
    /// The approach point was reached: start passing.
    ApproachReached = 3,
    /// On the door axis and heading along the normal before the approach point: start passing.
    AlignedWithDoor = 4,
    /// Already at or beyond the door plane near the axis: pass (or finish passing).
    PastDoorPlane = 5,
    /// Fell off the door axis before the door plane: back to the approach point.
    LostDoorAxis = 6,
    /// The target is no longer a door: plain potential field.
    TargetChanged = 7,
    /// No progress toward the target over the stuck window.
    StuckNoProgress = 8,
    /// The resultant force stayed near zero (a potential-field minimum).
    StuckSmallForce = 9,
    /// Wall following ended: closer to the target than where it started, and the way is free.
    TargetFree = 10,
    /// Wall following ended: the followed obstacle was lost for too long.
    WallLost = 11,
    /// Wall following ended: it lasted too long; the next follow takes the other side.
    WallTimeout = 12,
    /// The goal is within tolerance.
    GoalReached = 13,
    /// The robot turned `stuck_turn_rad` without progress (dithering at a potential-field
    /// minimum).
    StuckTurning = 14,
}

impl Reason {
    pub const ALL: [Reason; 15] = [
        Reason::Tracking,
        Reason::NoTarget,
        Reason::InvalidTarget,
        Reason::ApproachReached,
        Reason::AlignedWithDoor,
        Reason::PastDoorPlane,
        Reason::LostDoorAxis,
        Reason::TargetChanged,
        Reason::StuckNoProgress,
        Reason::StuckSmallForce,
        Reason::TargetFree,
        Reason::WallLost,
        Reason::WallTimeout,
        Reason::GoalReached,
        Reason::StuckTurning,
    ];

    /// The reason of a `#[repr(u8)]` value.
    pub fn from_u8(v: u8) -> Option<Reason> {
        Reason::ALL.into_iter().find(|r| *r as u8 == v)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Reason::Tracking => "tracking",
            Reason::NoTarget => "no_target",
            Reason::InvalidTarget => "invalid_target",
            Reason::ApproachReached => "approach_reached",
            Reason::AlignedWithDoor => "aligned_with_door",
            Reason::PastDoorPlane => "past_door_plane",
            Reason::LostDoorAxis => "lost_door_axis",
            Reason::TargetChanged => "target_changed",
            Reason::StuckNoProgress => "stuck_no_progress",
            Reason::StuckSmallForce => "stuck_small_force",
            Reason::TargetFree => "target_free",
            Reason::WallLost => "wall_lost",
            Reason::WallTimeout => "wall_timeout",
            Reason::GoalReached => "goal_reached",
            Reason::StuckTurning => "stuck_turning",
        }
    }
}

/// The term that bounded the forward speed this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum SpeedLimit {
    /// The mode's cruise speed (or the force magnitude, e.g. slowing at the target).
    Cruise = 0,
    /// Turning in place: the desired direction is too far from the heading.
    TurnInPlace = 1,
    /// Stopping distance to the first point in the swept corridor ahead.
    ObstacleAhead = 2,
    /// Proximity of any obstacle (potential-field mode).
    Proximity = 3,
    /// The acceleration or braking limit.
    Acceleration = 4,
    /// The mode commands a stop.
    Stop = 5,
}

/// Which side of the robot the followed obstacle is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Side {
    Left = 0,
    Right = 1,
}

impl Side {
    fn other(self) -> Side {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }
}

/// Numbers behind the command, for logs, plots and tests. All finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// The point steered at this cycle (approach point, goal, carrot on the door axis, or a
    /// point along the followed wall), robot frame; zero when stopped.
    pub aim: Vector2<f64>,
    /// Distance to the current target (approach point or goal), 0 when there is none.
    pub dist_to_target_m: f64,
    /// Distance to the final goal, 0 when there is none.
    pub dist_to_goal_m: f64,
    /// Angle of the desired direction of motion relative to the heading.
    pub heading_error_rad: f64,
    pub force_attractive: Vector2<f64>,
    pub force_repulsive: Vector2<f64>,
    /// Free travel straight ahead (capped at [`MAX_REPORTED_M`]).
    pub front_travel_m: f64,
    /// Nearest obstacle gap within the influence range (capped at [`MAX_REPORTED_M`]).
    pub min_gap_m: f64,
    pub speed_limit: SpeedLimit,
    pub wall_side: Option<Side>,
    /// Time since the last progress toward the target.
    pub no_progress_s: f64,
    pub points_used: u32,
    pub points_rejected: u32,
}

impl Default for Diagnostics {
    fn default() -> Self {
        Diagnostics {
            aim: Vector2::zeros(),
            dist_to_target_m: 0.0,
            dist_to_goal_m: 0.0,
            heading_error_rad: 0.0,
            force_attractive: Vector2::zeros(),
            force_repulsive: Vector2::zeros(),
            front_travel_m: MAX_REPORTED_M,
            min_gap_m: MAX_REPORTED_M,
            speed_limit: SpeedLimit::Stop,
            wall_side: None,
            no_progress_s: 0.0,
            points_used: 0,
            points_rejected: 0,
        }
    }
}

/// The command of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavOutput {
    /// Forward speed (m/s), in `[0, v_max_mps]`.
    pub v: f64,
    /// Turn rate (rad/s, counter-clockwise), in `[-w_max_radps, w_max_radps]`.
    pub w: f64,
    pub mode: Mode,
    pub reason: Reason,
    pub diag: Diagnostics,
}

/// Door geometry of this cycle.
#[derive(Debug, Clone, Copy)]
struct DoorFrame {
    pose: Pose2,
    approach: Vector2<f64>,
    /// Robot centre in the door frame: `s` along the normal (negative before the door), `l`
    /// across it.
    s: f64,
    l: f64,
    /// Robot heading relative to the door normal.
    heading: f64,
}

#[derive(Debug, Clone, Copy)]
struct Plan {
    goal: Vector2<f64>,
    door: Option<DoorFrame>,
}

impl Plan {
    fn new(target: &Target, cfg: &NavConfig) -> Result<Plan, Reason> {
        match *target {
            Target::None => Err(Reason::NoTarget),
            Target::Goal(g) if g.x.is_finite() && g.y.is_finite() => Ok(Plan {
                goal: g,
                door: None,
            }),
            Target::Door { door: d, goal }
                if d.is_finite()
                    && goal.x.is_finite()
                    && goal.y.is_finite()
                    && d.inverse_transform_point(goal).x > cfg.goal_tolerance_m =>
            {
                let d = Pose2::new(d.x, d.y, d.theta);
                let robot_in_door = d.inverse_transform_point(Vector2::zeros());
                Ok(Plan {
                    goal,
                    door: Some(DoorFrame {
                        pose: d,
                        approach: d.transform_point(Vector2::new(-cfg.approach_distance_m, 0.0)),
                        s: robot_in_door.x,
                        l: robot_in_door.y,
                        heading: wrap_angle(-d.theta),
                    }),
                })
            }
            _ => Err(Reason::InvalidTarget),
        }
    }

    /// The target of the potential field and of the wall follower.
    fn field_target(&self) -> Vector2<f64> {
        self.door.map_or(self.goal, |d| d.approach)
    }
}

/// Progress bookkeeping of the stuck detector.
#[derive(Debug, Clone, Copy)]
struct Progress {
    best: f64,
    t_best: f64,
    small_force_since: Option<f64>,
    /// Rotation (rad, absolute) since the last progress.
    turned: f64,
}

impl Progress {
    fn new(now: f64, dist: f64) -> Self {
        Progress {
            best: dist,
            t_best: now,
            small_force_since: None,
            turned: 0.0,
        }
    }

    /// `force` is the resultant's magnitude, `turned` the rotation of the last cycle (rad).
    fn update(
        &mut self,
        now: f64,
        dist: f64,
        force: f64,
        turned: f64,
        cfg: &NavConfig,
    ) -> Option<Reason> {
        if dist < self.best - cfg.stuck_progress_m {
            self.best = dist;
            self.t_best = now;
            self.turned = 0.0;
        }
        self.turned += turned.abs();
        if self.turned >= cfg.stuck_turn_rad {
            return Some(Reason::StuckTurning);
        }
        if force < cfg.stuck_force_min {
            let since = *self.small_force_since.get_or_insert(now);
            if now - since >= cfg.stuck_force_s {
                return Some(Reason::StuckSmallForce);
            }
        } else {
            self.small_force_since = None;
        }
        (now - self.t_best >= cfg.stuck_window_s).then_some(Reason::StuckNoProgress)
    }
}

#[derive(Debug, Clone, Copy)]
struct Follow {
    side: Side,
    /// Smallest distance to the target since following started (starts at the Bug "hit
    /// point"): the DistBug `d_min` of the leave condition.
    d_min: f64,
    t_start: f64,
    lost_since: Option<f64>,
}

/// A desired motion before the rate limits.
#[derive(Debug, Clone, Copy)]
struct Desired {
    /// Side of an active potential-field detour (+1 left, -1 right).
    detour: Option<f64>,
    v: f64,
    w: f64,
    limit: SpeedLimit,
    heading_error: f64,
    aim: Vector2<f64>,
    f_att: Vector2<f64>,
    f_rep: Vector2<f64>,
}

/// Reactive navigator. Create with [`Navigator::new`], call [`Navigator::step`] once per cycle.
/// Holds only fixed-size state; `step` does not allocate.
#[derive(Debug, Clone)]
pub struct Navigator {
    cfg: NavConfig,
    mode: Mode,
    last_now: Option<f64>,
    last_v: f64,
    last_w: f64,
    progress: Progress,
    follow: Option<Follow>,
    /// Side imposed on the next wall follow (after a timeout on the other one).
    next_side: Option<Side>,
    /// Side of the potential-field detour around a head-on obstacle while it lasts.
    detour: Option<f64>,
    obstacles: Obstacles,
    /// The first and the last time the caller commanded something else since the last step
    /// ([`Navigator::commanded`]).
    held: Option<(f64, f64)>,
}

impl Navigator {
    /// A navigator in `Stopped` mode. `cfg` must have passed [`NavConfig::validate`] (both
    /// processes check it at start): with an invalid one the behaviour is unspecified, and
    /// limits that are NaN or out of order panic in the clamps.
    pub fn new(cfg: &NavConfig) -> Self {
        debug_assert!(cfg.clone().validate().is_ok(), "invalid NavConfig");
        Navigator {
            cfg: cfg.clone(),
            mode: Mode::Stopped,
            last_now: None,
            last_v: 0.0,
            last_w: 0.0,
            progress: Progress::new(0.0, f64::INFINITY),
            follow: None,
            next_side: None,
            detour: None,
            obstacles: Obstacles::default(),
            held: None,
        }
    }

    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Tells the navigator that at `now` (its clock, as for [`Navigator::step`]) the caller
    /// commanded `(v, w)` instead of its output: a stop for a stale input, a turn in place to
    /// search. The rate limiters continue from that command and its time, so when driving
    /// resumes the speed ramps up within the acceleration limit per cycle, instead of jumping
    /// back to the speed before the stop. And the held cycles do not count for the stuck
    /// detector and wall following: a robot held for longer than `stuck_window_s` is not
    /// "stuck" when it is let go, while the cycles it drove between short holds still count.
    pub fn commanded(&mut self, now: f64, v: f64, w: f64) {
        let cfg = &self.cfg;
        let now = if now.is_finite() {
            now
        } else {
            self.last_now.map_or(0.0, |t| t + cfg.period_s)
        };
        self.last_v = finite_or_zero(v).clamp(0.0, cfg.v_max_mps);
        self.last_w = finite_or_zero(w).clamp(-cfg.w_max_radps, cfg.w_max_radps);
        self.last_now = Some(now);
        self.held = Some(self.held.map_or((now, now), |(first, _)| (first, now)));
    }

    /// Moves the timers of the stuck detector and of wall following `gap` seconds later.
    fn pause_clocks(&mut self, gap: f64) {
        self.progress.t_best += gap;
        if let Some(t) = &mut self.progress.small_force_since {
            *t += gap;
        }
        if let Some(f) = &mut self.follow {
            f.t_start += gap;
            if let Some(t) = &mut f.lost_since {
                *t += gap;
            }
        }
    }

    /// Forgets the mission state (a latched `Reached`, wall following, progress) but keeps the
    /// last command for the rate limiters.
    pub fn reset(&mut self) {
        self.mode = Mode::Stopped;
        self.follow = None;
        self.next_side = None;
        self.detour = None;
        self.progress = Progress::new(0.0, f64::INFINITY);
    }

    /// One control cycle at time `now` (seconds, any monotonic origin).
    ///
    /// Missing or invalid target: `Stopped`, braking to zero within the deceleration limits.
    pub fn step(&mut self, now: f64, inputs: &NavInputs<'_>) -> NavOutput {
        let (now, dt) = self.advance_clock(now, inputs);
        if let Some((first, last)) = self.held.take() {
            // Each held command stood for one cycle.
            self.pause_clocks((last - first).max(0.0) + self.cfg.period_s);
        }
        let cfg = &self.cfg;
        let reach = self.reach_gap();
        self.obstacles.rebuild(inputs.obstacles, cfg, reach);
        let mut diag = Diagnostics {
            front_travel_m: self.obstacles.front_travel.min(MAX_REPORTED_M),
            min_gap_m: self.obstacles.min_gap.min(MAX_REPORTED_M),
            points_used: self.obstacles.used,
            points_rejected: self.obstacles.rejected,
            ..Diagnostics::default()
        };

        let plan = match Plan::new(&inputs.target, cfg) {
            Ok(plan) => plan,
            Err(reason) => {
                // A latched `Reached` survives losing the target.
                if self.mode != Mode::Reached {
                    self.mode = Mode::Stopped;
                }
                self.follow = None;
                return self.stop(dt, reason, diag);
            }
        };
        let dist_goal = plan.goal.norm();
        diag.dist_to_goal_m = dist_goal;

        if self.mode == Mode::Reached {
            return self.stop(dt, Reason::Tracking, diag);
        }
        if dist_goal < cfg.goal_tolerance_m {
            self.mode = Mode::Reached;
            self.follow = None;
            return self.stop(dt, Reason::GoalReached, diag);
        }

        let turned = finite_or_zero(inputs.measured_w) * dt;
        let reason = self.transition(now, turned, &plan, inputs.obstacles);
        // A transition may need obstacles farther out than the bins hold (into wall following).
        let reach = self.reach_gap();
        if reach > self.obstacles.reach_gap {
            self.obstacles.rebuild(inputs.obstacles, &self.cfg, reach);
        }
        let desired = match self.mode {
            Mode::PassDoor => match plan.door {
                Some(door) => self.pass_door(&plan, &door),
                None => self.field(&plan),
            },
            Mode::WallFollow => self.wall_follow(now),
            _ => self.field(&plan),
        };
        self.detour = desired.detour;

        let target = match self.mode {
            Mode::PassDoor => plan.goal,
            _ => plan.field_target(),
        };
        diag.dist_to_target_m = target.norm();
        diag.aim = desired.aim;
        diag.heading_error_rad = desired.heading_error;
        diag.force_attractive = desired.f_att;
        diag.force_repulsive = desired.f_rep;
        diag.wall_side = self.follow.map(|f| f.side);
        diag.no_progress_s = (now - self.progress.t_best).max(0.0);
        self.finish(dt, desired, reason, diag)
    }

    /// Largest gap at which an obstacle point can change the command in the current mode.
    fn reach_gap(&self) -> f64 {
        let cfg = &self.cfg;
        match self.mode {
            Mode::PassDoor => cfg.pass_d0_m,
            Mode::WallFollow => cfg.wall_range_m.max(cfg.d0_m),
            _ => cfg.d0_m.max(cfg.slow_gap_m),
        }
    }

    /// The clock of this cycle and the time step since the last one. Re-seeds the rate limiters
    /// from the measured velocities on the first call and after a clock gap or jump. A
    /// non-finite `now` is replaced by the last one plus a nominal period, so the timers of the
    /// stuck detector and of wall following stay meaningful.
    fn advance_clock(&mut self, now: f64, inputs: &NavInputs<'_>) -> (f64, f64) {
        let cfg = &self.cfg;
        let now = if now.is_finite() {
            now
        } else {
            self.last_now.map_or(0.0, |t| t + cfg.period_s)
        };
        let raw = self.last_now.map_or(f64::NAN, |last| now - last);
        self.last_now = Some(now);
        if raw > 0.0 && raw <= cfg.max_dt_s {
            return (now, raw);
        }
        self.last_v = finite_or_zero(inputs.measured_v).clamp(0.0, cfg.v_max_mps);
        self.last_w = finite_or_zero(inputs.measured_w).clamp(-cfg.w_max_radps, cfg.w_max_radps);
        (now, cfg.period_s)
    }

    /// Mode machine. Returns the reason of a transition taken this cycle, or `Tracking`.
    /// `turned` is the rotation measured by odometry over the last cycle (rad).
    fn transition(
        &mut self,
        now: f64,
        turned: f64,
        plan: &Plan,
        points: &[Vector2<f64>],
    ) -> Reason {
        let cfg = &self.cfg;
        let field_dist = plan.field_target().norm();
        match self.mode {
            Mode::Stopped | Mode::Reached => {
                self.enter(Mode::GoToApproach, now, field_dist);
                self.transition(now, turned, plan, points)
            }
            Mode::GoToApproach => {
                if let Some(door) = plan.door {
                    let along_axis = door.l.abs() < cfg.align_lateral_m
                        && door.heading.abs() < cfg.align_heading_rad
                        && door.s <= 0.0
                        && door.s >= -(cfg.approach_distance_m + CORRIDOR_BEFORE_APPROACH_M);
                    let why = if door.approach.norm() < cfg.approach_tolerance_m {
                        Some(Reason::ApproachReached)
                    } else if along_axis {
                        Some(Reason::AlignedWithDoor)
                    } else if door.s > 0.0 && door.l.abs() < cfg.pass_abort_lateral_m {
                        Some(Reason::PastDoorPlane)
                    } else {
                        None
                    };
                    if let Some(why) = why {
                        self.enter(Mode::PassDoor, now, plan.goal.norm());
                        return why;
                    }
                }
                let force = self.field(plan);
                let force_mag = (force.f_att + force.f_rep).norm();
                if let Some(why) = self
                    .progress
                    .update(now, field_dist, force_mag, turned, cfg)
                {
                    let side = self
                        .next_side
                        .take()
                        .unwrap_or_else(|| self.pick_side(plan, points));
                    self.enter(Mode::WallFollow, now, field_dist);
                    self.follow = Some(Follow {
                        side,
                        d_min: field_dist,
                        t_start: now,
                        lost_since: None,
                    });
                    return why;
                }
                Reason::Tracking
            }
            Mode::PassDoor => {
                let Some(door) = plan.door else {
                    self.enter(Mode::GoToApproach, now, field_dist);
                    return Reason::TargetChanged;
                };
                if (door.s < 0.0 && door.l.abs() > cfg.pass_abort_lateral_m)
                    || door.s < -(cfg.approach_distance_m + CORRIDOR_BEFORE_APPROACH_M)
                {
                    self.enter(Mode::GoToApproach, now, field_dist);
                    return Reason::LostDoorAxis;
                }
                // Force magnitude plays no part here: the carrot keeps it near 1.
                if let Some(why) =
                    self.progress
                        .update(now, plan.goal.norm(), f64::INFINITY, 0.0, cfg)
                {
                    self.enter(Mode::GoToApproach, now, field_dist);
                    return why;
                }
                Reason::Tracking
            }
            Mode::WallFollow => {
                let Some(mut follow) = self.follow else {
                    self.enter(Mode::GoToApproach, now, field_dist);
                    return Reason::Tracking;
                };
                let elapsed = now - follow.t_start;
                let d_min = follow.d_min;
                follow.d_min = d_min.min(field_dist);
                self.follow = Some(follow);
                let why = if elapsed >= cfg.wall_timeout_s {
                    self.next_side = Some(follow.side.other());
                    Some(Reason::WallTimeout)
                } else if follow
                    .lost_since
                    .is_some_and(|t| now - t >= cfg.wall_lost_s)
                {
                    Some(Reason::WallLost)
                } else if elapsed >= cfg.wall_min_s
                    && self.may_leave(plan.field_target(), d_min, points)
                {
                    Some(Reason::TargetFree)
                } else {
                    None
                };
                if let Some(why) = why {
                    self.follow = None;
                    self.enter(Mode::GoToApproach, now, field_dist);
                    return why;
                }
                Reason::Tracking
            }
        }
    }

    fn enter(&mut self, mode: Mode, now: f64, dist: f64) {
        self.mode = mode;
        self.progress = Progress::new(now, dist);
        if mode != Mode::WallFollow {
            self.follow = None;
        }
    }

    /// The DistBug leave condition (Kamon and Rivlin): with `F` the free travel of the
    /// footprint straight toward the target (what the laser shows is free, up to the target),
    /// leave the wall when `d - F <= d_min - leave_margin_m`, i.e. when driving straight at
    /// the target would bring the robot closer than it has been since following started, and
    /// at least `free_check_m` (or the whole way, if shorter) is free.
    ///
    /// Plain Bug leaving (closer than the hit point, only the next metre checked) misses the
    /// way out whenever the hit point itself was the closest point of the loop the follower
    /// runs (a potential-field minimum usually is): the robot then circles the room. Looking as
    /// far as the sensors see toward the target, as DistBug does, leaves at the first place
    /// from which the way to the target is really open.
    fn may_leave(&self, target: Vector2<f64>, d_min: f64, points: &[Vector2<f64>]) -> bool {
        let cfg = &self.cfg;
        let dist = target.norm();
        if dist < 1e-9 {
            return true;
        }
        // Only where the laser looks: its 270 degrees leave a blind sector behind, where "no
        // point" means "not seen", not "free".
        if target.y.atan2(target.x).abs() > LEAVE_MAX_BEARING_RAD {
            return false;
        }
        let free = corridor_travel(
            points,
            target / dist,
            dist,
            cfg.robot_radius_m + cfg.front_margin_m + LEAVE_CORRIDOR_MARGIN_M,
        );
        free >= dist.min(cfg.free_check_m) && dist - free <= d_min - cfg.leave_margin_m
    }

    /// Side for a new wall follow. First, as the laser shows it: the direction nearest to the
    /// target's, on either side, in which the footprint can travel `SIDE_FREE_M` (or the whole
    /// way to the target): the blocking obstacle ends on that side, so going round it there is
    /// the shorter way (a row of cabinets ending against a wall on one side and leaving a gap on
    /// the other must be followed toward the gap, not round the room). Turning left means
    /// keeping the obstacle on the right. Failing that: keep the obstacle on the side away from
    /// the target, so the first turn goes toward it; if the target is nearly straight ahead,
    /// turn toward the side with more room.
    fn pick_side(&self, plan: &Plan, points: &[Vector2<f64>]) -> Side {
        let cfg = &self.cfg;
        let t = plan.field_target();
        let bearing = t.y.atan2(t.x);
        let need = t.norm().min(SIDE_FREE_M);
        let half_width = cfg.robot_radius_m + cfg.front_margin_m + LEAVE_CORRIDOR_MARGIN_M;
        let free = |a: f64| {
            // Only where the laser looks (see `may_leave`).
            let a = wrap_angle(a);
            a.abs() <= SIDE_SEARCH_MAX_RAD
                && corridor_travel(points, Vector2::new(a.cos(), a.sin()), need, half_width) >= need
        };
        for k in 1..=SIDE_SEARCH_STEPS {
            let delta = f64::from(k) * SIDE_SEARCH_STEP_RAD;
            match (free(bearing + delta), free(bearing - delta)) {
                (true, false) => return Side::Right,
                (false, true) => return Side::Left,
                _ => {}
            }
            if free(bearing + delta) {
                break;
            }
        }
        if bearing.abs() > 0.2 && bearing.abs() < PI - 0.2 {
            return if bearing > 0.0 {
                Side::Right
            } else {
                Side::Left
            };
        }
        let (left, right) = self.obstacles.room_left_right(self.obstacles.reach_gap);
        if left >= right {
            Side::Right
        } else {
            Side::Left
        }
    }

    /// Potential field toward the field target.
    fn field(&self, plan: &Plan) -> Desired {
        let cfg = &self.cfg;
        let target = plan.field_target();
        let dist = target.norm();
        let f_att = if dist > 1e-9 {
            target * (cfg.k_att * (dist / cfg.att_saturation_m).min(1.0) / dist)
        } else {
            Vector2::zeros()
        };
        let f_rep = self.obstacles.weighted_repulsion(
            cfg.k_rep,
            cfg.d0_m,
            cfg.d_min_m,
            cfg.rep_rear_weight,
        );
        let detour = self.detour_force(f_att, f_rep);
        let f_rep = f_rep + detour.map_or(Vector2::zeros(), |(_, f)| f);
        let mut d = self.drive(f_att + f_rep, cfg.v_cruise_mps, target);
        d.detour = detour.map(|(side, _)| side);
        let proximity = (self.obstacles.min_gap / cfg.slow_gap_m).clamp(cfg.min_slow_factor, 1.0);
        let v_prox = cfg.v_cruise_mps * proximity;
        if v_prox < d.v {
            d.v = v_prox;
            d.limit = SpeedLimit::Proximity;
        }
        d.f_att = f_att;
        d.f_rep = f_rep;
        d
    }

    /// The symmetric deadlock of the potential field: an obstacle straight between the robot and
    /// the target pushes exactly against the attraction and the robot stops in front of it. When
    /// the repulsion is within `detour_cone_rad` of straight against the attraction, a sideways
    /// force `detour_gain * |repulsion along the attraction|` is added, toward the side the
    /// repulsion already leans to (left when it does not lean), and that side is kept while the
    /// deadlock lasts, so noise cannot make the robot dither. Returns the side sign (+1 left)
    /// and the force.
    fn detour_force(
        &self,
        f_att: Vector2<f64>,
        f_rep: Vector2<f64>,
    ) -> Option<(f64, Vector2<f64>)> {
        let cfg = &self.cfg;
        let att = f_att.norm();
        if att < 1e-9 || cfg.detour_gain <= 0.0 {
            return None;
        }
        let dir = f_att / att;
        let against = -f_rep.dot(&dir);
        let across = dir.x * f_rep.y - dir.y * f_rep.x;
        if against <= 0.0 || across.abs() > against * cfg.detour_cone_rad.tan() {
            return None;
        }
        let side = self.detour.unwrap_or(if across < 0.0 { -1.0 } else { 1.0 });
        Some((
            side,
            Vector2::new(-dir.y, dir.x) * (side * cfg.detour_gain * against),
        ))
    }

    /// Door passing: pure pursuit of a carrot on the door axis toward the goal, plus a
    /// sideways-only, short-range repulsion, so the jambs centre the robot but cannot stop it
    /// (with 0.1-0.2 m clearance per side the full-range field would push it back out of the
    /// door).
    fn pass_door(&self, plan: &Plan, door: &DoorFrame) -> Desired {
        let cfg = &self.cfg;
        // On the axis until the carrot would pass the goal, then the goal itself.
        let carrot_s = door.s + cfg.pass_lookahead_m;
        let carrot = if carrot_s < door.pose.inverse_transform_point(plan.goal).x {
            door.pose.transform_point(Vector2::new(carrot_s, 0.0))
        } else {
            plan.goal
        };
        let to_carrot = carrot.norm();
        let scale = (plan.goal.norm() / cfg.att_saturation_m).min(1.0);
        let f_att = if to_carrot > 1e-9 {
            carrot * (cfg.k_att * scale / to_carrot)
        } else {
            Vector2::zeros()
        };
        let (s, c) = door.pose.theta.sin_cos();
        let across = Vector2::new(-s, c);
        let push = self
            .obstacles
            .repulsion(cfg.k_rep, cfg.pass_d0_m, cfg.d_min_m)
            .dot(&across);
        let max_push = cfg.pass_max_push * cfg.k_att;
        let f_rep = across * push.clamp(-max_push, max_push);
        let mut d = self.drive(f_att + f_rep, cfg.pass_speed_mps, carrot);
        d.f_att = f_att;
        d.f_rep = f_rep;
        d
    }

    /// Boundary following with the obstacle kept `wall_gap_m` away on the follow side.
    fn wall_follow(&mut self, now: f64) -> Desired {
        let cfg = &self.cfg;
        let Some(mut follow) = self.follow else {
            return self.stopped_desired();
        };
        // The followed obstacle is on the follow side or nearly straight ahead (a concave
        // corner). What is on the other side is not ours: in a passage narrower than twice the
        // wall gap the opposite wall is as near as the followed one, and a follower that takes
        // the nearest point anywhere hops over to it and turns back the way it came.
        let turn = match follow.side {
            Side::Right => 1.0,
            Side::Left => -1.0,
        };
        // Angles measured toward the follow side (positive = on it). What is ahead is followed
        // only when it blocks (nearer than half the wall gap and than the side obstacle):
        // rounding a convex corner into a passage with a wall ahead across it, the corner is
        // ours, not that wall (the stopping-distance bound keeps the robot off it anyway).
        let side = self
            .obstacles
            .nearest_where(cfg.wall_range_m, |a| -turn * a >= 0.0);
        let ahead = self.obstacles.nearest_where(0.5 * cfg.wall_gap_m, |a| {
            (-turn * a) < 0.0 && -turn * a >= -WALL_AHEAD_RAD
        });
        let nearest = match (side, ahead) {
            (Some(s), Some(a)) if a.gap < s.gap => Some(a),
            (None, a) => a,
            (s, _) => s,
        };
        let opposite = self.obstacles.nearest_where(cfg.wall_range_m, |a| {
            -turn * a < -WALL_AHEAD_RAD && -turn * a > -(PI - WALL_AHEAD_RAD)
        });
        let d = match nearest {
            Some(bin) => {
                follow.lost_since = None;
                let n = bin.point / bin.range;
                // Tangent: the normal turned by +90 deg (obstacle on the right) or -90 deg.
                let t = Vector2::new(-n.y, n.x) * turn;
                // In a passage narrower than twice the wall gap, keep to its middle.
                let gap_goal = opposite.map_or(cfg.wall_gap_m, |o| {
                    cfg.wall_gap_m.min(0.5 * (bin.gap + o.gap.max(0.0)))
                });
                let beta = (cfg.wall_gain_radpm * (bin.gap - gap_goal)).clamp(-1.0, 1.0);
                let u = t * beta.cos() + n * beta.sin();
                let mut d = self.drive(u, cfg.wall_speed_mps, u * (bin.range.max(0.5)));
                d.f_att = u;
                d
            }
            None => {
                // Wall lost (e.g. around a convex corner): arc toward the follow side to find it.
                follow.lost_since.get_or_insert(now);
                let v = cfg.wall_speed_mps * LOST_SPEED_FACTOR;
                let radius = cfg.robot_radius_m + cfg.wall_gap_m + LOST_ARC_EXTRA_M;
                let w = (-turn * v / radius).clamp(-cfg.w_max_radps, cfg.w_max_radps);
                let mut d = self.stopped_desired();
                d.v = v.min(self.front_limit());
                d.w = w;
                d.limit = if d.v < v {
                    SpeedLimit::ObstacleAhead
                } else {
                    SpeedLimit::Cruise
                };
                d.aim = Vector2::new(radius, -turn * radius);
                d
            }
        };
        self.follow = Some(follow);
        d
    }

    /// Maps a desired direction-and-magnitude `f` (robot frame) to `(v, w)` before the rate
    /// limits: the heading error drives `w`; `v` is `cruise` times the forward component of `f`
    /// (relative to a unit attraction), zero when turning in place, and bounded by the stopping
    /// distance ahead.
    fn drive(&self, f: Vector2<f64>, cruise: f64, aim: Vector2<f64>) -> Desired {
        let cfg = &self.cfg;
        let mag = f.norm();
        let mut heading_error = if mag > 1e-9 { f.y.atan2(f.x) } else { 0.0 };
        // Hysteresis for a direction right behind: keep turning the way we already turn, or the
        // sign of the error flips with noise and the robot dithers.
        if heading_error.abs() > PI - 0.5 && self.last_w.abs() > 1e-3 {
            heading_error = heading_error.abs() * self.last_w.signum();
        }
        let w = (cfg.k_w * heading_error).clamp(-cfg.w_max_radps, cfg.w_max_radps);
        let (mut v, mut limit) = if heading_error.abs() >= cfg.turn_in_place_rad {
            (0.0, SpeedLimit::TurnInPlace)
        } else {
            (
                cruise * (f.x / cfg.k_att).clamp(0.0, 1.0),
                SpeedLimit::Cruise,
            )
        };
        let v_front = self.front_limit();
        if v_front < v {
            v = v_front;
            limit = SpeedLimit::ObstacleAhead;
        }
        Desired {
            detour: None,
            v,
            w,
            limit,
            heading_error,
            aim,
            f_att: Vector2::zeros(),
            f_rep: Vector2::zeros(),
        }
    }

    /// Largest speed from which the robot stops before the first point ahead, accounting one
    /// period of latency: `v T + v^2 / 2a <= travel - stop_gap`.
    fn front_limit(&self) -> f64 {
        let cfg = &self.cfg;
        let room = self.obstacles.front_travel - cfg.stop_gap_m;
        if room <= 0.0 {
            return 0.0;
        }
        if !room.is_finite() {
            return cfg.v_max_mps;
        }
        let (a, t) = (cfg.decel_mps2, cfg.period_s);
        (a * (-t + (t * t + 2.0 * room / a).sqrt())).min(cfg.v_max_mps)
    }

    fn stopped_desired(&self) -> Desired {
        Desired {
            detour: None,
            v: 0.0,
            w: 0.0,
            limit: SpeedLimit::Stop,
            heading_error: 0.0,
            aim: Vector2::zeros(),
            f_att: Vector2::zeros(),
            f_rep: Vector2::zeros(),
        }
    }

    fn stop(&mut self, dt: f64, reason: Reason, diag: Diagnostics) -> NavOutput {
        let desired = self.stopped_desired();
        self.finish(dt, desired, reason, diag)
    }

    /// Applies the acceleration limits and the hard limits, and remembers the command.
    fn finish(
        &mut self,
        dt: f64,
        desired: Desired,
        reason: Reason,
        mut diag: Diagnostics,
    ) -> NavOutput {
        let cfg = &self.cfg;
        let v_target = finite_or_zero(desired.v).clamp(0.0, cfg.v_max_mps);
        let w_target = finite_or_zero(desired.w).clamp(-cfg.w_max_radps, cfg.w_max_radps);
        let v = v_target.clamp(
            self.last_v - cfg.decel_mps2 * dt,
            self.last_v + cfg.accel_mps2 * dt,
        );
        let w = w_target.clamp(
            self.last_w - cfg.alpha_radps2 * dt,
            self.last_w + cfg.alpha_radps2 * dt,
        );
        let v = finite_or_zero(v).clamp(0.0, cfg.v_max_mps);
        let w = finite_or_zero(w).clamp(-cfg.w_max_radps, cfg.w_max_radps);
        diag.speed_limit = if (v - v_target).abs() > 1e-12 {
            SpeedLimit::Acceleration
        } else {
            desired.limit
        };
        self.last_v = v;
        self.last_w = w;
        NavOutput {
            v,
            w,
            mode: self.mode,
            reason,
            diag,
        }
    }
}

fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enums_round_trip_through_u8() {
        for (i, m) in Mode::ALL.into_iter().enumerate() {
            assert_eq!(m as usize, i);
            assert_eq!(Mode::from_u8(m as u8), Some(m));
        }
        for (i, r) in Reason::ALL.into_iter().enumerate() {
            assert_eq!(r as usize, i);
            assert_eq!(Reason::from_u8(r as u8), Some(r));
        }
        assert_eq!(Mode::from_u8(5), None);
        assert_eq!(Reason::from_u8(15), None);
        let names: std::collections::HashSet<_> = Reason::ALL.iter().map(|r| r.as_str()).collect();
        assert_eq!(names.len(), Reason::ALL.len());
    }
}
