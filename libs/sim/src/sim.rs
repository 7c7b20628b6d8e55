//! The step-shaped simulator: one robot in one world on simulated time.

use crate::config::{BaseConfig, CameraConfig, LidarConfig, OdometryConfig};
use crate::error::WorldError;
use crate::laser::{Laser, RobotAt};
use crate::vision::{VisionObservation, door_visible, observe_door};
use crate::world::{Door, ObstacleId, World};
use geometry::Pose2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::collections::VecDeque;

/// Everything the simulator needs besides the world geometry. [`SimConfig::from_world`] takes
/// the world file's values (defaults plus its override tables); a harness may change them.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub base: BaseConfig,
    pub lidar: LidarConfig,
    pub odometry: OdometryConfig,
    pub camera: CameraConfig,
    /// Longest internal integration step; a `step(dt)` is split into substeps no longer than
    /// this, so results barely depend on the caller's `dt` and a 1 m/s robot moves at most
    /// 1 cm between collision checks. Default 0.01.
    pub max_substep_s: f64,
    /// How much past motion is kept for [`Sim::pose_at`] (scans ask up to a scan period back).
    /// Default 1.0.
    pub history_s: f64,
}

impl SimConfig {
    pub fn from_world(world: &World) -> SimConfig {
        SimConfig {
            base: world.base.clone(),
            lidar: world.lidar.clone(),
            odometry: world.odometry.clone(),
            camera: world.camera.clone(),
            max_substep_s: 0.01,
            history_s: 1.0,
        }
    }

    pub fn validate(&self) -> Result<(), WorldError> {
        let origin = "simulator config";
        self.base.validate(origin)?;
        self.lidar.validate(origin)?;
        self.odometry.validate(origin)?;
        self.camera.validate(origin)?;
        let c = crate::config::Check::new(origin, "sim");
        c.positive("max_substep_s", self.max_substep_s)?;
        c.positive("history_s", self.history_s)?;
        Ok(())
    }
}

/// The systematic odometry errors of this run (drawn once from the seed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Systematic {
    /// `D_R / D_L`.
    pub ed: f64,
    /// `b_actual / b_nominal`.
    pub eb: f64,
}

/// What the base reports: its dead-reckoned pose in the odometry frame (the frame of the true
/// start pose) and its wheel speeds, from the encoders with the nominal geometry. SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryReading {
    pub t_s: f64,
    pub pose: Pose2,
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s.
    pub w: f64,
    pub left_wheel: f64,
    pub right_wheel: f64,
}

/// The robot disc touched an obstacle; the robot stays where it was before the touching move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    pub t_s: f64,
    /// True pose where the robot stopped.
    pub pose: Pose2,
    pub obstacle: ObstacleId,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutcome {
    /// The first collision during this step, if any. The robot stays put and its wheels stall;
    /// as long as the command pushes into the obstacle, every step reports it again.
    pub collision: Option<Collision>,
    /// The robot centre crossed the target door's opening, from the room outwards, during this step.
    pub crossed_door: bool,
}

/// One integration substep of the true motion: a circular arc at constant `(v, w)`.
#[derive(Debug, Clone, Copy)]
struct Motion {
    t0: f64,
    pose0: Pose2,
    v: f64,
    w: f64,
}

/// `p` moved by `ds` along an arc turning by `dth`, exactly: the chord has length
/// `ds * sinc(dth / 2)` in the direction `theta + dth / 2`.
fn arc(p: Pose2, ds: f64, dth: f64) -> Pose2 {
    let half = dth / 2.0;
    let sinc = if half.abs() < 1e-6 {
        1.0 - half * half / 6.0
    } else {
        half.sin() / half
    };
    let chord = ds * sinc;
    let dir = p.theta + half;
    Pose2::new(
        p.x + chord * dir.cos(),
        p.y + chord * dir.sin(),
        p.theta + dth,
    )
}

fn pose_in_history(history: &VecDeque<Motion>, current: Pose2, t: f64) -> Pose2 {
    pose_in_piece(history, current, history.partition_point(|m| m.t0 <= t), t)
}

/// [`pose_in_history`] once `k = history.partition_point(|m| m.t0 <= t)` is known.
fn pose_in_piece(history: &VecDeque<Motion>, current: Pose2, k: usize, t: f64) -> Pose2 {
    if k == 0 {
        return history.front().map_or(current, |m| m.pose0);
    }
    match history.get(k - 1) {
        Some(m) => {
            let tau = t - m.t0;
            arc(m.pose0, m.v * tau, m.w * tau)
        }
        None => current,
    }
}

/// The robot at the times `t0 + i * dt`, `i < n`, as [`pose_in_history`] gives them, into `out`.
///
/// A scan's 1081 beam times fall into a dozen pieces of constant `(v, w)`, so the first beam
/// of each piece takes its pose from [`pose_in_piece`] and the next ones are stepped from it by
/// the piece's constant motion over `dt` (as rotation matrices): no trigonometry per beam. The
/// steps drift from the closed form by ~1e-16 each, a few 1e-14 m over a piece.
fn poses_at_beams(
    history: &VecDeque<Motion>,
    current: Pose2,
    t0: f64,
    dt: f64,
    n: usize,
    out: &mut Vec<RobotAt>,
) {
    out.clear();
    // `k` is `history.partition_point(|m| m.t0 <= t)` for the beam's `t`: times only grow.
    let mut k = 0;
    let mut piece = None;
    let mut at = RobotAt::from_pose(current);
    // One beam step in the piece's motion: (dx, dy) in the robot frame, the turn and its
    // cosine and sine.
    let mut step = (0.0, 0.0, 0.0, 1.0, 0.0);
    for i in 0..n {
        let t = t0 + i as f64 * dt;
        while history.get(k).is_some_and(|m| m.t0 <= t) {
            k += 1;
        }
        if piece == Some(k) {
            let (dx, dy, dth, cd, sd) = step;
            at = RobotAt {
                x: at.x + at.c * dx - at.s * dy,
                y: at.y + at.s * dx + at.c * dy,
                c: at.c * cd - at.s * sd,
                s: at.s * cd + at.c * sd,
                theta: at.theta + dth,
            };
        } else {
            piece = Some(k);
            at = RobotAt::from_pose(pose_in_piece(history, current, k, t));
            step = match k.checked_sub(1).and_then(|j| history.get(j)) {
                Some(m) => {
                    let d = arc(Pose2::IDENTITY, m.v * dt, m.w * dt);
                    let dth = m.w * dt;
                    let (sd, cd) = dth.sin_cos();
                    (d.x, d.y, dth, cd, sd)
                }
                // Before the history (or without one) the robot stands still.
                None => (0.0, 0.0, 0.0, 1.0, 0.0),
            };
        }
        out.push(at);
    }
}

/// A differential-drive robot in a world, on simulated time (seconds since the start, advanced
/// only by [`Sim::step`]). Deterministic per seed: separate ChaCha8 streams feed the systematic
/// errors, the wheel slip, the laser and the vision model, so asking for more or fewer scans
/// does not change the trajectory.
#[derive(Debug, Clone)]
pub struct Sim {
    world: World,
    cfg: SimConfig,
    laser: Laser,
    t: f64,
    pose: Pose2,
    odom: Pose2,
    /// Target wheel speeds (encoder terms), from the last command.
    target: (f64, f64),
    /// Wheel speeds as the encoders see them, (left, right).
    wheels: (f64, f64),
    k_left: f64,
    k_right: f64,
    wheelbase_true: f64,
    systematic: Systematic,
    history: VecDeque<Motion>,
    rng_motion: ChaCha8Rng,
    rng_laser: ChaCha8Rng,
    rng_vision: ChaCha8Rng,
    first_collision: Option<Collision>,
    crossed: bool,
}

fn stream(seed: u64, k: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k);
    rng
}

impl Sim {
    /// The robot at the world's start pose, at rest, at time 0.
    pub fn new(world: World, seed: u64, cfg: &SimConfig) -> Result<Sim, WorldError> {
        cfg.validate()?;
        let mut rng_sys = stream(seed, 0);
        let o = &cfg.odometry;
        // Clamped so a wild draw cannot flip a wheel; with sigma <= 0.2 this is > 2.5 sigma.
        let ed = (o.ed + o.ed_sigma * rng_sys.sample::<f64, _>(StandardNormal)).clamp(0.5, 1.5);
        let eb = (o.eb + o.eb_sigma * rng_sys.sample::<f64, _>(StandardNormal)).clamp(0.5, 1.5);
        let laser = Laser::new(&cfg.lidar, world.obstacles())?;
        let start = world.robot().start;
        Ok(Sim {
            laser,
            t: 0.0,
            pose: start,
            odom: Pose2::IDENTITY,
            target: (0.0, 0.0),
            wheels: (0.0, 0.0),
            k_left: 2.0 / (ed + 1.0),
            k_right: 2.0 * ed / (ed + 1.0),
            wheelbase_true: cfg.base.wheelbase * eb,
            systematic: Systematic { ed, eb },
            history: VecDeque::with_capacity(
                (cfg.history_s / cfg.max_substep_s).ceil().min(1e5) as usize + 2,
            ),
            rng_motion: stream(seed, 1),
            rng_laser: stream(seed, 2),
            rng_vision: stream(seed, 3),
            first_collision: None,
            crossed: false,
            cfg: cfg.clone(),
            world,
        })
    }

    /// Commands forward speed `v` (m/s) and turn rate `w` (rad/s). The wheel speeds this asks
    /// for are scaled down together (keeping the curvature) to the wheel-speed limit; the wheels
    /// then follow under the acceleration limit. A non-finite command stops the robot.
    pub fn set_command(&mut self, v: f64, w: f64) {
        let half = self.cfg.base.wheelbase / 2.0;
        self.set_wheel_speeds(v - w * half, v + w * half);
    }

    /// Commands the wheel speeds directly (m/s, as P2OS `VEL2` does), with the same limits.
    pub fn set_wheel_speeds(&mut self, left: f64, right: f64) {
        if !(left.is_finite() && right.is_finite()) {
            self.target = (0.0, 0.0);
            return;
        }
        let max = self.cfg.base.max_wheel_speed;
        let m = left.abs().max(right.abs());
        let scale = if m > max { max / m } else { 1.0 };
        self.target = (left * scale, right * scale);
    }

    /// Advances simulated time by `dt` seconds. A non-positive or non-finite `dt` does nothing.
    pub fn step(&mut self, dt: f64) -> StepOutcome {
        let mut outcome = StepOutcome::default();
        if !(dt.is_finite() && dt > 0.0) {
            return outcome;
        }
        let n = (dt / self.cfg.max_substep_s).ceil().clamp(1.0, 1e6) as usize;
        let h = dt / n as f64;
        for _ in 0..n {
            self.substep(h, &mut outcome);
        }
        outcome
    }

    fn substep(&mut self, h: f64, outcome: &mut StepOutcome) {
        let base = &self.cfg.base;
        let (dl, dr) = (self.target.0 - self.wheels.0, self.target.1 - self.wheels.1);
        let m = dl.abs().max(dr.abs());
        let lim = base.max_wheel_accel * h;
        // Both wheels change in proportion, so a straight ramp stays straight.
        let scale = if m > lim { lim / m } else { 1.0 };
        self.wheels = (self.wheels.0 + dl * scale, self.wheels.1 + dr * scale);

        let (el, er) = (self.wheels.0 * h, self.wheels.1 * h);
        let slip_var = self.cfg.odometry.slip_var_per_m;
        let nl: f64 = self.rng_motion.sample(StandardNormal);
        let nr: f64 = self.rng_motion.sample(StandardNormal);
        let tl = el * self.k_left + nl * (slip_var * el.abs()).sqrt();
        let tr = er * self.k_right + nr * (slip_var * er.abs()).sqrt();
        let (ds, dth) = ((tl + tr) / 2.0, (tr - tl) / self.wheelbase_true);
        let candidate = arc(self.pose, ds, dth);

        let hit = self
            .world
            .obstacles()
            .disc_hit(candidate.position(), self.world.robot().radius);
        let moved = match hit {
            Some(obstacle) => {
                let c = Collision {
                    t_s: self.t + h,
                    pose: self.pose,
                    obstacle,
                };
                outcome.collision.get_or_insert(c);
                self.first_collision.get_or_insert(c);
                // The base stalls against the obstacle: the wheels and encoders stop.
                self.wheels = (0.0, 0.0);
                false
            }
            None => true,
        };
        let (v, w) = if moved { (ds / h, dth / h) } else { (0.0, 0.0) };
        self.history.push_back(Motion {
            t0: self.t,
            pose0: self.pose,
            v,
            w,
        });
        if moved {
            if self
                .world
                .crossed_door_line(self.pose.position(), candidate.position())
            {
                outcome.crossed_door = true;
                self.crossed = true;
            }
            self.pose = candidate;
            self.odom = arc(self.odom, (el + er) / 2.0, (er - el) / base.wheelbase);
        }
        self.t += h;
        let keep_from = self.t - self.cfg.history_s;
        while self.history.len() > 2 && self.history.get(1).is_some_and(|m| m.t0 < keep_from) {
            self.history.pop_front();
        }
    }

    /// Simulated time, seconds since the start.
    pub fn now(&self) -> f64 {
        self.t
    }

    /// The true pose, world frame.
    pub fn true_pose(&self) -> Pose2 {
        self.pose
    }

    /// The true pose at time `t`: interpolated along the recorded motion within the last
    /// `history_s`, extrapolated with the current wheel speeds after `now()`, the oldest
    /// recorded pose before that.
    pub fn pose_at(&self, t: f64) -> Pose2 {
        pose_in_history(&self.history, self.pose, t)
    }

    /// What the base reports now.
    pub fn odometry(&self) -> OdometryReading {
        let (l, r) = self.wheels;
        OdometryReading {
            t_s: self.t,
            pose: self.odom,
            v: (l + r) / 2.0,
            w: (r - l) / self.cfg.base.wheelbase,
            left_wheel: l,
            right_wheel: r,
        }
    }

    /// The dead-reckoned pose in the world frame (the odometry pose from the true start), for
    /// evaluation: its distance to [`Sim::true_pose`] is the odometry drift.
    pub fn dead_reckoning_pose(&self) -> Pose2 {
        self.world.robot().start.compose(&self.odom)
    }

    /// A scan whose first beam is measured at `t0`; beam `i` at `t0 + i * beam_dt` from the
    /// true pose at that time ([`Sim::pose_at`]). Ask for it once `now() >= t0 + scan duration`
    /// (as the real device delivers a scan after measuring it); later beams are extrapolated.
    pub fn scan_into(&mut self, t0: f64, out: &mut Vec<f64>) {
        let (n, dt) = (self.laser.config().beams, self.laser.config().beam_dt_s());
        poses_at_beams(
            &self.history,
            self.pose,
            t0,
            dt,
            n,
            self.laser.robot_poses_mut(),
        );
        self.laser.cast_scan(&mut self.rng_laser, out);
    }

    /// [`Sim::scan_into`] into a new vector.
    pub fn scan(&mut self, t0: f64) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.laser.config().beams);
        self.scan_into(t0, &mut out);
        out
    }

    /// The target door: centre pose in the world frame, normal pointing out of the room.
    pub fn door_truth(&self) -> &Door {
        self.world.target()
    }

    /// The true target door pose in the robot frame.
    pub fn door_in_robot(&self) -> Pose2 {
        self.pose.relative(&self.world.target().pose)
    }

    /// A vision observation of the target door, if it is open (a detector reports only open
    /// doors) and in the camera's field of view and range now.
    pub fn observe_door(&mut self) -> Option<VisionObservation> {
        let door = self.door_in_robot();
        (self.world.target().open && door_visible(&door, &self.cfg.camera))
            .then(|| observe_door(&door, &self.cfg.camera, &mut self.rng_vision))
    }

    /// True when the straight move of the robot centre between two world poses crosses the
    /// target door's opening outwards.
    pub fn crossed_door_line(&self, from: &Pose2, to: &Pose2) -> bool {
        self.world.crossed_door_line(from.position(), to.position())
    }

    /// True once the robot has passed the target door.
    pub fn has_crossed_door(&self) -> bool {
        self.crossed
    }

    /// The first collision of the run.
    pub fn first_collision(&self) -> Option<Collision> {
        self.first_collision
    }

    pub fn systematic(&self) -> Systematic {
        self.systematic
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    pub fn laser(&self) -> &Laser {
        &self.laser
    }

    /// A fresh random stream derived from the run's seed for a caller's own use (stream 4 and
    /// up are free), so a harness stays deterministic per seed too.
    pub fn auxiliary_rng(seed: u64, stream_id: u64) -> ChaCha8Rng {
        stream(seed, stream_id.saturating_add(4))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laser::reference_scan;
    use std::path::Path;

    /// The simulator's scans (poses stepped along each motion piece, culled casting) against
    /// the straightforward scan (every beam from [`Sim::pose_at`], a linear cast) with the same
    /// laser random stream, while driving every deployed world with changing commands, starting
    /// and stopping: the same beams return, with ranges equal to 1e-9 m.
    #[test]
    fn scans_match_the_reference_scan_along_a_run() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds");
        let mut worlds = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "toml") {
                continue;
            }
            let world = World::load(&path).unwrap();
            let cfg = SimConfig::from_world(&world);
            let mut sim = Sim::new(world, 5, &cfg).unwrap();
            let (mut fast, mut slow) = (Vec::new(), Vec::new());
            let mut worst: f64 = 0.0;
            for k in 0..40 {
                let (v, w) = match k % 8 {
                    0..=2 => (0.3, 0.0),
                    3 | 4 => (0.2, 0.6),
                    5 => (0.0, -1.5),
                    _ => (0.0, 0.0),
                };
                sim.set_command(v, w);
                // Scans measured while stepping, ahead of `now` (extrapolated), and behind it.
                let t0 = sim.now() + [0.0, -0.05, 0.03][k % 3];
                sim.step(0.1);
                let mut rng = sim.rng_laser.clone();
                reference_scan(&sim.laser, t0, |t| sim.pose_at(t), &mut rng, &mut slow);
                sim.scan_into(t0, &mut fast);
                assert_eq!(fast.len(), slow.len());
                for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
                    assert_eq!(
                        *a == 0.0,
                        *b == 0.0,
                        "{} scan {k} beam {i}: {a} vs {b}",
                        path.display()
                    );
                    worst = worst.max((a - b).abs());
                }
                // The random stream advanced exactly as the reference's did.
                assert_eq!(rng.random::<u64>(), sim.rng_laser.clone().random::<u64>());
            }
            assert!(
                worst < 1e-9,
                "{}: worst range difference {worst}",
                path.display()
            );
            worlds += 1;
        }
        assert!(worlds >= 4);
    }
}
