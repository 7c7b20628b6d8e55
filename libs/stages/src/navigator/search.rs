//! Finding a door (DESIGN.md section 1): what the robot does while it knows none.
//!
//! A sweep turns the robot in place by `step_deg` at a time through a full turn, and stops
//! after each turn until door-vision has judged a frame exposed with the base at rest
//! (`settle_ms` after odometry reads it still) and seen no door in it, or judged
//! `frames_per_stop` such frames (a door seen is given the frames door-relocation needs to
//! confirm it); at most `max_stop_ms`. So the cameras see every direction in still frames. A sweep that found nothing is followed by an exploring
//! leg: `explore_distance_m` toward the most open direction in the laser's view, preferring
//! places away from where the robot swept before, driven by the potential field and wall
//! following as ever; then a new sweep. After `give_up_s` of searching the robot stops for
//! good. The search ends as soon as door-relocation has a door (the navigator calls
//! [`Search::end`]); it runs on the navigator's cycles, on odometry headings, in the odom frame.

use super::config::{EXPLORE_MIN_M, SearchConfig};
use geometry::{Pose2, wrap_angle};
use nalgebra::Vector2;
use std::f64::consts::TAU;

/// Candidate directions of an exploring leg, every 10 degrees ...
const EXPLORE_BEARINGS: usize = 36;
/// ... within the laser's field of view (the 10-scan sector points cover 270 degrees, 2.0 rad
/// either side leaves a margin): what is behind was not seen.
const EXPLORE_MAX_BEARING_RAD: f64 = 2.0;
/// A leg stops this short of the first obstacle on its way (m), and is not worth driving when
/// shorter than [`EXPLORE_MIN_M`].
const EXPLORE_CLEARANCE_M: f64 = 0.6;
/// An exploring leg is done within this of its goal (m).
const EXPLORE_REACHED_M: f64 = 0.3;
/// Free travel counts toward a direction's score up to this (m): a long view down a hall is
/// worth more than a short one, also beyond the leg's length.
const EXPLORE_VIEW_M: f64 = 6.0;
/// Sweeps remembered, to explore away from them.
const MAX_SWEEPS: usize = 32;

/// What the search asks of the robot this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SearchCommand {
    /// Stand still: a stop of the sweep, for still frames.
    Look,
    /// Turn in place at this rate (rad/s).
    Turn(f64),
    /// Drive to this point (robot frame) with the potential field and wall following.
    Explore(Vector2<f64>),
    /// Nothing found after this many seconds of searching: stand still for good.
    GaveUp { after_s: f64 },
}

/// The part of the search the robot is in, for the heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SearchStep {
    Looking,
    Turning,
    Exploring,
}

impl SearchStep {
    pub fn as_str(self) -> &'static str {
        match self {
            SearchStep::Looking => "searching: looking",
            SearchStep::Turning => "searching: turning",
            SearchStep::Exploring => "searching: exploring",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Standing still since `since_ns`; at rest since `rest_ns`, `frames` still frames judged,
    /// the last of them without a door (`empty`).
    Stop {
        since_ns: u64,
        rest_ns: Option<u64>,
        frames: u32,
        empty: bool,
    },
    /// Turned `turned` since the last stop; the heading of the last cycle.
    Turn { last_heading: f64, turned: f64 },
    /// Driving to `goal` (odom frame) since `since_ns`.
    Explore { goal: Vector2<f64>, since_ns: u64 },
}

/// The search's state: see the module documentation.
#[derive(Debug, Clone)]
pub struct Search {
    cfg: SearchConfig,
    robot_radius_m: f64,
    /// Searching since (none: not searching).
    since_ns: Option<u64>,
    phase: Phase,
    /// Turned in the current sweep.
    swept_rad: f64,
    /// Where the robot swept before (odom frame), oldest first.
    sweeps: Vec<Vector2<f64>>,
}

impl Search {
    pub fn new(cfg: &SearchConfig, robot_radius_m: f64) -> Self {
        Search {
            cfg: cfg.clone(),
            robot_radius_m,
            since_ns: None,
            phase: Phase::Stop {
                since_ns: 0,
                rest_ns: None,
                frames: 0,
                empty: false,
            },
            swept_rad: 0.0,
            sweeps: Vec::new(),
        }
    }

    /// Whether the robot is searching.
    pub fn active(&self) -> bool {
        self.since_ns.is_some()
    }

    /// A door is known: the search ends. The places swept are remembered for a next search.
    pub fn end(&mut self) {
        self.since_ns = None;
    }

    /// door-vision judged the frame exposed at `stamp_ns`, and saw an open door in it or not:
    /// a still frame when the robot stood at rest by then.
    pub fn on_verdict(&mut self, stamp_ns: u64, saw_door: bool) {
        let settle_ns = self.cfg.settle_ms * 1_000_000;
        if let Phase::Stop {
            rest_ns: Some(rest),
            frames,
            empty,
            ..
        } = &mut self.phase
            && stamp_ns >= rest.saturating_add(settle_ns)
        {
            *frames += 1;
            *empty = !saw_door;
        }
    }

    /// The part of the search the robot is in.
    pub fn step_name(&self) -> SearchStep {
        match self.phase {
            Phase::Stop { .. } => SearchStep::Looking,
            Phase::Turn { .. } => SearchStep::Turning,
            Phase::Explore { .. } => SearchStep::Exploring,
        }
    }

    /// The exploring leg ended early (the navigator reached its goal or is stuck): sweep here.
    pub fn leg_done(&mut self, now_ns: u64) {
        if matches!(self.phase, Phase::Explore { .. }) {
            self.start_sweep(now_ns);
        }
    }

    fn start_sweep(&mut self, now_ns: u64) {
        self.swept_rad = 0.0;
        self.phase = Phase::Stop {
            since_ns: now_ns,
            rest_ns: None,
            frames: 0,
            empty: false,
        };
    }

    /// One cycle at `now_ns`: the robot at `robot` (odom frame), its measured speeds, the
    /// obstacle points around it (robot frame).
    pub fn step(
        &mut self,
        now_ns: u64,
        robot: &Pose2,
        measured_v: f64,
        measured_w: f64,
        obstacles: &[Vector2<f64>],
    ) -> SearchCommand {
        if self.since_ns.is_none() {
            self.since_ns = Some(now_ns);
            self.start_sweep(now_ns);
        }
        let searched_s = now_ns.saturating_sub(self.since_ns.unwrap_or(now_ns)) as f64 * 1e-9;
        if searched_s >= self.cfg.give_up_s {
            return SearchCommand::GaveUp {
                after_s: self.cfg.give_up_s,
            };
        }
        match self.phase {
            Phase::Stop {
                since_ns,
                mut rest_ns,
                frames,
                empty,
            } => {
                let at_rest = measured_v.abs() < self.cfg.rest_v_mps
                    && measured_w.abs() < self.cfg.rest_w_radps;
                if rest_ns.is_none() && at_rest {
                    rest_ns = Some(now_ns);
                }
                self.phase = Phase::Stop {
                    since_ns,
                    rest_ns,
                    frames,
                    empty,
                };
                let waited_ns = now_ns.saturating_sub(since_ns);
                let judged = (frames >= 1 && empty) || frames >= self.cfg.frames_per_stop;
                if !judged && waited_ns < self.cfg.max_stop_ms * 1_000_000 {
                    return SearchCommand::Look;
                }
                if self.swept_rad < TAU - 1e-6 {
                    self.phase = Phase::Turn {
                        last_heading: robot.theta,
                        turned: 0.0,
                    };
                    return SearchCommand::Turn(self.cfg.turn_w_radps);
                }
                // A full sweep found nothing: explore.
                if self.sweeps.len() == MAX_SWEEPS {
                    self.sweeps.remove(0);
                }
                self.sweeps.push(robot.position());
                match self.explore_goal(robot, obstacles) {
                    Some(goal) => {
                        self.phase = Phase::Explore {
                            goal,
                            since_ns: now_ns,
                        };
                        SearchCommand::Explore(robot.inverse_transform_point(goal))
                    }
                    // Boxed in: sweep again where it stands.
                    None => {
                        self.start_sweep(now_ns);
                        SearchCommand::Look
                    }
                }
            }
            Phase::Turn {
                last_heading,
                turned,
            } => {
                let turned = turned + wrap_angle(robot.theta - last_heading).abs();
                if turned < self.cfg.step_deg.to_radians() {
                    self.phase = Phase::Turn {
                        last_heading: robot.theta,
                        turned,
                    };
                    return SearchCommand::Turn(self.cfg.turn_w_radps);
                }
                self.swept_rad += turned;
                self.phase = Phase::Stop {
                    since_ns: now_ns,
                    rest_ns: None,
                    frames: 0,
                    empty: false,
                };
                SearchCommand::Look
            }
            Phase::Explore { goal, since_ns } => {
                let local = robot.inverse_transform_point(goal);
                let timed_out =
                    now_ns.saturating_sub(since_ns) >= self.cfg.explore_timeout_ms * 1_000_000;
                if timed_out || local.norm() < EXPLORE_REACHED_M {
                    self.start_sweep(now_ns);
                    return SearchCommand::Look;
                }
                SearchCommand::Explore(local)
            }
        }
    }

    /// The goal (odom frame) of an exploring leg from `robot`: among directions in the laser's
    /// view, the one with the longest free travel for the robot's disc (counted up to 6 m) and
    /// whose leg (up to `explore_distance_m`, stopping short of the first obstacle) ends
    /// farthest from every place swept.
    fn explore_goal(&self, robot: &Pose2, obstacles: &[Vector2<f64>]) -> Option<Vector2<f64>> {
        let max = self.cfg.explore_distance_m;
        let mut best: Option<(f64, Vector2<f64>)> = None;
        for k in 0..EXPLORE_BEARINGS {
            let bearing = wrap_angle(k as f64 * TAU / EXPLORE_BEARINGS as f64);
            if bearing.abs() > EXPLORE_MAX_BEARING_RAD {
                continue;
            }
            let dir = Vector2::new(bearing.cos(), bearing.sin());
            let free = free_travel(obstacles, &dir, self.robot_radius_m) - EXPLORE_CLEARANCE_M;
            let reach = free.min(max);
            if reach < EXPLORE_MIN_M {
                continue;
            }
            let goal = robot.transform_point(dir * reach);
            let novelty = self
                .sweeps
                .iter()
                .map(|s| (goal - s).norm())
                .fold(f64::INFINITY, f64::min);
            let score = free.min(EXPLORE_VIEW_M) + novelty.min(EXPLORE_VIEW_M);
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, goal));
            }
        }
        best.map(|(_, g)| g)
    }
}

/// How far a disc of `radius` can travel from the origin along the unit `dir` before it meets
/// one of `points` (infinite when none is in its way).
fn free_travel(points: &[Vector2<f64>], dir: &Vector2<f64>, radius: f64) -> f64 {
    points
        .iter()
        .filter_map(|p| {
            let along = p.dot(dir);
            let across = (p.x * dir.y - p.y * dir.x).abs();
            (along > 0.0 && across < radius)
                .then(|| along - (radius * radius - across * across).sqrt())
        })
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_disc_travels_until_a_point_is_in_its_way() {
        let points = [Vector2::new(3.0, 0.2), Vector2::new(1.0, 2.0)];
        let t = free_travel(&points, &Vector2::new(1.0, 0.0), 0.3);
        assert!((t - (3.0 - (0.09f64 - 0.04).sqrt())).abs() < 1e-12, "{t}");
        assert!(free_travel(&points, &Vector2::new(-1.0, 0.0), 0.3).is_infinite());
    }

    /// In an empty room the first sweep turns a full turn in steps, standing still for a still
    /// frame at each stop; then it explores straight ahead (nothing in the way), and gives up
    /// after `give_up_s`.
    #[test]
    fn a_sweep_then_an_exploring_leg_then_giving_up() {
        let cfg = SearchConfig {
            give_up_s: 60.0,
            ..SearchConfig::default()
        };
        let mut s = Search::new(&cfg, 0.3);
        let mut robot = Pose2::IDENTITY;
        let (mut t, mut stops, mut explored) = (0u64, 0, None);
        let mut last = None;
        while t < 70_000 * MS {
            let cmd = s.step(t, &robot, 0.0, 0.0, &[]);
            match cmd {
                SearchCommand::Look => {
                    if last != Some(SearchCommand::Look) {
                        stops += 1;
                    }
                    // door-vision at 10 Hz here, for a short test, seeing no door
                    if t.is_multiple_of(100 * MS) {
                        s.on_verdict(t, false);
                    }
                }
                SearchCommand::Turn(w) => {
                    assert_eq!(w, 0.8);
                    robot.theta = wrap_angle(robot.theta + w * 0.1);
                }
                SearchCommand::Explore(goal) => {
                    explored.get_or_insert((t, goal));
                    break;
                }
                SearchCommand::GaveUp { .. } => break,
            }
            last = Some(cmd);
            t += 100 * MS;
        }
        // 360 / 40 = 9 turns, a stop before each and one after the last
        assert_eq!(stops, 10);
        let (_, goal) = explored.expect("explores after the sweep");
        assert!((goal.norm() - 3.0).abs() < 1e-9, "{goal:?}");
        assert_eq!(s.step_name(), SearchStep::Exploring);
        assert_eq!(
            s.step(61_000 * MS, &robot, 0.0, 0.0, &[]),
            SearchCommand::GaveUp { after_s: 60.0 }
        );
    }

    /// A stop waits for frames exposed after the base came to rest (plus the settling time),
    /// not for frames taken while it still turned: one without a door, or as many as a door
    /// seen needs to be confirmed. Without frames it moves on after `max_stop_ms`.
    #[test]
    fn a_stop_counts_still_frames_only() {
        let mut s = Search::new(&SearchConfig::default(), 0.3);
        let robot = Pose2::IDENTITY;
        // still turning: not at rest
        assert_eq!(s.step(0, &robot, 0.0, 0.3, &[]), SearchCommand::Look);
        s.on_verdict(50 * MS, false);
        assert_eq!(s.step(100 * MS, &robot, 0.0, 0.0, &[]), SearchCommand::Look);
        // at rest from 100 ms: a frame at 250 ms is not still yet, 300 ms and 1300 ms are; the
        // one at 300 ms saw a door, so the stop waits for the second
        s.on_verdict(250 * MS, false);
        s.on_verdict(300 * MS, true);
        assert_eq!(s.step(400 * MS, &robot, 0.0, 0.0, &[]), SearchCommand::Look);
        s.on_verdict(1300 * MS, true);
        assert_eq!(
            s.step(1400 * MS, &robot, 0.0, 0.0, &[]),
            SearchCommand::Turn(0.8)
        );
        // the next stop: a still frame without a door ends it
        let mut t = 1500 * MS;
        let mut heading = 0.0;
        while let SearchCommand::Turn(_) = s.step(t, &Pose2::new(0.0, 0.0, heading), 0.0, 0.5, &[])
        {
            heading += 0.05;
            t += 100 * MS;
        }
        let robot = Pose2::new(0.0, 0.0, heading);
        assert_eq!(s.step(t, &robot, 0.0, 0.0, &[]), SearchCommand::Look);
        s.on_verdict(t + 200 * MS, false);
        assert_eq!(
            s.step(t + 300 * MS, &robot, 0.0, 0.0, &[]),
            SearchCommand::Turn(0.8)
        );
        // the next stop gets no frame: it ends after max_stop_ms
        let mut t = t + 400 * MS;
        while let SearchCommand::Turn(_) = s.step(t, &Pose2::new(0.0, 0.0, heading), 0.0, 0.5, &[])
        {
            heading += 0.05;
            t += 100 * MS;
        }
        let stop_at = t;
        let robot = Pose2::new(0.0, 0.0, heading);
        while s.step(t, &robot, 0.0, 0.0, &[]) == SearchCommand::Look {
            t += 100 * MS;
        }
        assert_eq!(t - stop_at, 4000 * MS);
    }

    /// The exploring leg avoids the wall in front, and after a second sweep elsewhere it
    /// heads away from the places swept.
    #[test]
    fn exploring_goes_where_it_is_open_and_new() {
        let s = Search::new(&SearchConfig::default(), 0.3);
        // A wall 1 m ahead across the view: the open directions are to the sides.
        let wall: Vec<Vector2<f64>> = (-40..=40)
            .map(|k| Vector2::new(1.0, f64::from(k) * 0.05))
            .collect();
        let goal = s.explore_goal(&Pose2::IDENTITY, &wall).unwrap();
        assert!(
            goal.x < 1.0 && goal.y.abs() > 2.0,
            "beside the wall, not through it: {goal:?}"
        );
        let mut s = s;
        s.sweeps.push(Vector2::new(-2.0, 0.0));
        let goal = s.explore_goal(&Pose2::IDENTITY, &[]).unwrap();
        assert!(goal.x > 1.5, "away from the sweep behind: {goal:?}");
        // boxed in: no leg
        let ring: Vec<Vector2<f64>> = (0..72)
            .map(|k| {
                let a = f64::from(k) * TAU / 72.0;
                Vector2::new(0.8 * a.cos(), 0.8 * a.sin())
            })
            .collect();
        assert!(s.explore_goal(&Pose2::IDENTITY, &ring).is_none());
    }
}
