//! The simulated world the door-passing stack runs against when there is no robot
//! (DESIGN.md sections 1, 4, 5 and 7).
//!
//! - [`World`]: a world file (`deploy/worlds/*.toml`), parsed with `deny_unknown_fields` then
//!   validated; every error names the file, the entry (`door[1]`) and the reason.
//! - [`Sim`]: a differential-drive robot in a world on simulated time. `set_command(v, w)` ->
//!   wheel speeds under speed and acceleration limits; `step(dt)` integrates the true motion
//!   (with wheel slip and the UMBmark systematic errors `Ed`, `Eb` of [`OdometryConfig`]) and
//!   the encoder odometry, and reports collisions of the robot disc with any obstacle (heights
//!   do not matter) and the crossing of the target door.
//! - [`Laser`]: 2D ray casting in the scan plane (obstacles taller than the laser's height),
//!   each beam from the laser pose at its own time (beam `i` at `t0 + i * 0.1 s / 1440`), so
//!   scans carry the motion distortion the scan-correction stage removes. Gaussian range noise,
//!   rare spurious short returns, 0 for no return within `max_range`.
//! - [`Renderer`] ([`render`]): the trinocular rig's three 8-bit gray images of the world from
//!   the true pose (textured walls, door trims, leaves and lintels, floor, ceiling, boxes,
//!   cylinders, exposure variation, blur, sensor noise), and [`door_fully_visible`], the
//!   ground truth of whether a door can be seen whole.
//! - [`vision`]: the door observation error model (depth 10 cm, lateral 4 cm, 3 deg; `P0` in
//!   the robot frame) standing in for the trinocular detector.
//!
//! Pure and step-shaped: no I/O except [`World::load`], no clock (time advances only through
//! [`Sim::step`]), no IPC. Deterministic per seed (ChaCha8 streams). Used by `robot-sim` (which
//! wraps it in the SCIP/P2OS device emulation and publishes `sim/ground_truth` at 10 Hz) and by
//! the in-process experiment harness (`robotctl experiment`); it reads and writes no topics
//! itself and has no deadlines: a caller that falls behind simply steps later.
//!
//! # World files
//!
//! TOML; lengths in metres, angles in degrees (keys ending `_deg`), times in seconds (`_s`).
//!
//! | table | keys |
//! |-------|------|
//! | top level | `name` |
//! | `[robot]` | `start = [x, y, theta_deg]`, `radius`; optional `wheelbase` (0.33), `max_wheel_speed` (1.0 m/s), `max_wheel_accel` (0.5 m/s^2) |
//! | `[[wall]]` | `from = [x, y]`, `to = [x, y]`, `height` |
//! | `[[door]]` | `jambs = [[x, y], [x, y]]`, `height`, `open` (true), `target` (false) |
//! | `[[cylinder]]` | `center = [x, y]`, `radius`, `height` |
//! | `[[box]]` | axis-aligned, `min = [x, y]`, `max = [x, y]`, `height` |
//! | `[lidar]`, `[odometry]`, `[camera]` | optional overrides: see [`LidarConfig`], [`OdometryConfig`], [`CameraConfig`] (the vision error model) |
//! | `[mission]` | optional, for the experiment harness (not read here): `expect` and the robot's mission settings, see `robotctl experiment` |
//! | `[render]` | optional image renderer overrides, see [`RenderConfig`]: `noise_sigma` (2.0 gray levels), `blur_sigma_px` (0.7), `exposure_sigma` (0.08), `camera_exposure_sigma` (0.02), `gain_spread` (0.03), `ceiling_height` (the tallest wall), `trim_width` (0.07), `trim_contrast` ([15, 50]), `leaf_contrast` ([30, 60]), `baseboard_height` (0.08), `texture_amplitude` (0.04), `shading` (0.15), `falloff_per_m` (0.02), `scene_seed` (0) |
//!
//! A door lies on a wall (both jambs within 1 cm of it); the wall between the jambs is removed,
//! so a jamb is where a wall piece ends (no posts). A closed door (`open = false`) is a leaf
//! segment across the opening, of the door's height. Walls are zero-thickness segments; two
//! rooms share a wall. A door's pose ([`Door::pose`]) is the centre of the opening with its
//! normal pointing out of the room, i.e. away from the side of the robot's start.
//!
//! Rejected, with the entry named: unknown keys, missing keys and syntax errors (with the line);
//! non-finite numbers; non-positive sizes and heights; walls shorter than 1 cm; empty boxes;
//! jambs closer than 0.1 m; two openings overlapping on one wall; a door on no wall; no target
//! door or more than one; a robot disc touching an obstacle, wall or closed door at the start;
//! sensor parameters out of range.
//!
//! Collisions use every obstacle whatever its height; the laser sees only those taller than its
//! scan plane (so an obstacle lower than 0.3 m is invisible to it but still solid).
#![forbid(unsafe_code)]

mod config;
pub mod devices;
mod error;
mod laser;
mod line;
pub mod render;
mod sim;
pub mod vision;
mod world;

pub use config::{BaseConfig, CameraConfig, LidarConfig, OdometryConfig, RenderConfig};
pub use devices::{BaseDevice, LaserDevice, WheelCommand};
pub use error::{WorldError, WorldErrorKind};
pub use laser::Laser;
pub use line::LineNoise;
pub use render::{RenderError, Renderer, door_fully_visible, door_in_robot};
pub use sim::{Collision, OdometryReading, Sim, SimConfig, StepOutcome, Systematic};
pub use vision::VisionObservation;
/// The physics step (ns) of the simulated robot: what robot-sim and the Monte-Carlo harness
/// step [`Sim`] by.
pub const PHYSICS_DT_NS: u64 = 10_000_000;
/// The simulated base's status packet (SIP) period (ns).
pub const SIP_PERIOD_NS: u64 = 100_000_000;
/// The frame grabber's random stream (exposure, sensor noise) among a run's auxiliary streams
/// ([`Sim::auxiliary_rng`]).
pub const GRABBER_STREAM: u64 = 1;

pub use world::{
    BoxObstacle, Circle, Cylinder, DOOR_ON_WALL_TOLERANCE, Door, MIN_DOOR_WIDTH, MIN_WALL_LENGTH,
    ObstacleId, Obstacles, RobotSpec, Segment, Wall, World, point_segment_distance_sq,
};
