//! One closed-loop trial on simulated time: the robot of the pipeline, not a model of it.
//!
//! The simulated world (`sim`) is driven the way robot-sim drives it, in 10 ms physics steps,
//! and its devices speak their protocols: the laser's SCIP 2.0 bytes, the base's P2OS status
//! packets, the grabber's RGB frames. From those bytes on, every sample is built by the stage
//! step types the processes run (`stages`), with the shipped configs, in the pipeline's order
//! and at its rates, on simulated time and without IPC:
//!
//! - each status packet (10 Hz) -> motor-command's [`BaseControl`] -> `odometry` -> scan-correction
//!   (history), door-relocation (-> `door/estimate` -> the navigator) and the navigator;
//! - each scan, once its last beam is measured (10 Hz, per-beam timing) -> lidar-stream's
//!   [`ScanStream`] -> `lidar/scan` -> scan-correction -> `scan/sectors` (and every 10th
//!   `scan/planar` -> door-relocation) -> the navigator -> `motor/command` -> motor-command's
//!   deadman and wire velocities -> the simulated base, which drives from its next physics step;
//!   no scan within the navigator's deadline -> its stop;
//! - each camera tick (camera-capture's `rate_hz`) -> the three cameras rendered from the true
//!   pose -> `sim/frame_grabber` -> camera-capture's [`Capture`] -> `camera/trinocular` ->
//!   door-vision's detector -> `door/vision` -> door-relocation.
//!
//! Vision runs only while door-relocation can use what it sees
//! ([`Relocator::wants_observations`]: no door yet, or the door lost): its output changes
//! nothing otherwise, which `tests/tests/one_robot.rs` checks on a live run and
//! `tests/experiment.rs` here. Each frame's noise is drawn from its own position in the run's
//! stream ([`frame_rng`]), so skipping a frame changes no other. `--vision model` replaces
//! rendering and detection by the simulator's vision error model (as robot-sim's
//! `--door-hint`), for comparison; the record says which was used.
//!
//! What is idealised: every stage reacts at the instant its input is complete (the live
//! pipeline's stage latencies are what `robotctl latency` measures), and a frame is exposed at
//! the camera tick itself (robot-sim's grabber exposes at 2 Hz and camera-capture takes the
//! newest at its tick).

use anyhow::Result;
use geometry::Pose2;
use geometry::camera::Rig;
use ipc_types::{
    DoorEstimate, DoorObservation, DoorStatus, GrabbedFrame, IMAGE_HEIGHT, IMAGE_PIXELS,
    IMAGE_WIDTH, LidarScan, MotorCommand, Odometry, PlanarScan, SectorScan, Stage, Topic,
    TraceEvent, TrinocularFrame, interleave_channels,
};
use protocols::p2os::{self, HostDecoder, ServerPacket};
use rand_chacha::ChaCha8Rng;
use runtime::Deadline;
use sim::{BaseDevice, LaserDevice, PHYSICS_DT_NS, Renderer, SIP_PERIOD_NS, Sim, SimConfig, World};
use stages::camera_capture::{Capture, Ticker};
use stages::door_relocation::{ObservationOutcome, Relocator};
use stages::door_vision::DoorVision;
use stages::lidar_stream::clock::DeviceClock;
use stages::lidar_stream::{Frame, ScanGeometry, ScanStream};
use stages::motor_command::{BaseControl, velocity_commands};
use stages::navigator::{OnSectors, Outcome, Pilot, StopReason};
use stages::poses::pose2;
use stages::scan_correction::Correction;
use std::path::Path;

/// Room for one frame's draws in the grabber's stream (a frame takes about 2 million words).
const WORDS_PER_FRAME: u128 = 1 << 32;
/// A fix is of the door of the world nearest to it, if one is this near (else of no door).
const SAME_DOOR_M: f64 = 1.0;

/// Where the first door estimate and every re-acquisition come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VisionSource {
    /// Rendered frames through door-vision's detector: the robot.
    #[default]
    Detector,
    /// The simulator's vision error model (depth 10 cm, lateral 4 cm, 3 deg), no images.
    Model,
}

/// The robot: every stage's config and the camera rig, as the processes read them.
#[derive(Debug, Clone)]
pub struct Robot {
    pub lidar: stages::lidar_stream::Config,
    pub motor: stages::motor_command::Config,
    pub camera: stages::camera_capture::Config,
    pub vision: stages::door_vision::Config,
    pub scan: stages::scan_correction::Config,
    pub relocation: stages::door_relocation::Config,
    pub navigator: stages::navigator::Config,
    pub rig: Rig,
}

impl Robot {
    /// The stages' configs from `dir` (`deploy/config`: `lidar-stream.toml`,
    /// `motor-command.toml`, ...), each checked as its process checks it, and the rig of
    /// `cameras` (`dir/cameras.toml` when not given).
    pub fn load(dir: &Path, cameras: Option<&Path>) -> Result<Robot> {
        fn file<T, V, E>(
            dir: &Path,
            name: &str,
            validate: impl FnOnce(T) -> Result<V, E>,
        ) -> Result<V>
        where
            T: serde::de::DeserializeOwned + Default,
            E: std::fmt::Display,
        {
            let path = dir.join(name);
            if !path.is_file() {
                anyhow::bail!(
                    "{}: no such config file (--config-dir names the folder of the processes' configs, deploy/config of the repository by default, relative to the current folder)",
                    path.display()
                );
            }
            Ok(runtime::config::load_validated(Some(&path), validate)?)
        }
        let cameras = cameras.map_or_else(|| dir.join("cameras.toml"), Path::to_owned);
        Ok(Robot {
            lidar: file(
                dir,
                "lidar-stream.toml",
                stages::lidar_stream::Config::validate,
            )?,
            motor: file(
                dir,
                "motor-command.toml",
                stages::motor_command::Config::validate,
            )?,
            camera: file(
                dir,
                "camera-capture.toml",
                stages::camera_capture::Config::validate,
            )?,
            vision: file(
                dir,
                "door-vision.toml",
                stages::door_vision::Config::validate,
            )?,
            scan: file(
                dir,
                "scan-correction.toml",
                stages::scan_correction::Config::validate,
            )?,
            relocation: file(
                dir,
                "door-relocation.toml",
                stages::door_relocation::Config::validate,
            )?,
            navigator: file(dir, "navigator.toml", stages::navigator::Config::validate)?,
            rig: runtime::config::load_rig(Some(&cameras))?,
        })
    }
}

/// Everything a trial needs besides the world and the seed.
#[derive(Debug, Clone)]
pub struct TrialConfig {
    pub robot: Robot,
    /// Give up after this much simulated time.
    pub time_limit_s: f64,
    /// Update the door estimate from laser holes; `false` is the paper's baseline (it sets
    /// door-relocation's `no_relocation`). A world's `[mission]` settings apply over the rest.
    pub relocation_enabled: bool,
    pub vision: VisionSource,
    /// Run vision on every camera tick, also while door-relocation ignores it (to check that
    /// skipping those frames changes nothing).
    pub every_frame: bool,
}

impl TrialConfig {
    pub fn new(robot: Robot) -> TrialConfig {
        TrialConfig {
            robot,
            time_limit_s: 300.0,
            relocation_enabled: true,
            vision: VisionSource::Detector,
            every_frame: false,
        }
    }
}

/// What a trial counts as success in a world (its `[mission]` table's `expect`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Expect {
    /// Pass the target door and reach the goal beyond it.
    #[default]
    Pass,
    /// There is no open door: search, and stop within the time limit with "no door found",
    /// or with "door closed" before a closed door that vision took for open.
    NoOpenDoor,
    /// The door found is closed: stop before it, "door closed", for good.
    DoorClosed,
}

/// A world file's `[mission]` table: what success is there, and the robot's mission settings
/// (door-relocation's `closed_door` and `[exit]`, or any key of its config file, over the
/// config folder's).
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mission {
    #[serde(default)]
    pub expect: Expect,
    #[serde(default, rename = "door-relocation")]
    pub door_relocation: toml::Table,
}

impl Mission {
    /// The `[mission]` of `world`.
    pub fn of(world: &World) -> Result<Mission, TrialError> {
        toml::Value::Table(world.mission().clone())
            .try_into()
            .map_err(|e| TrialError::Mission(format!("{}: [mission]: {e}", world.name())))
    }

    /// `cfg` with this mission's door-relocation keys over it, validated.
    pub fn door_relocation(
        &self,
        cfg: &stages::door_relocation::Config,
    ) -> Result<stages::door_relocation::Config, TrialError> {
        let bad = |e: String| TrialError::Mission(format!("[mission.door-relocation]: {e}"));
        let mut table = toml::Table::try_from(cfg).map_err(|e| bad(e.to_string()))?;
        merge(&mut table, &self.door_relocation);
        let merged: stages::door_relocation::Config = toml::Value::Table(table)
            .try_into()
            .map_err(|e| bad(format!("{e}")))?;
        merged.validate().map_err(|e| bad(e.to_string()))
    }
}

/// `over`'s keys into `base`, tables merged key by key.
fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// A stop before a closed door that ends a trial once it has lasted this long, as it ends a
/// mission.
const FINAL_STOP_NS: u64 = (crate::mission::CLOSED_DOOR_S * 1e9) as u64;

/// The door estimate at one planar scan, in the world frame (through the true robot pose), for
/// the figure.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct EstimateSample {
    pub t_s: f64,
    pub door_world: [f64; 3],
    /// Position covariance in the world frame (xx, xy, yy).
    pub cov_world: [f64; 3],
    pub relocated: bool,
}

/// What happened in one trial: the record of `--json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrialRecord {
    pub seed: u64,
    pub relocation: bool,
    /// What success was in this world.
    pub expect: Expect,
    /// Where the door fixes came from.
    pub vision: VisionSource,
    pub success: bool,
    pub collision: bool,
    pub stuck: bool,
    pub passed_door: bool,
    pub time_s: f64,
    pub planar_scans: u32,
    pub relocations: u32,
    /// Estimated vs true door position when the robot crosses the door line (NaN if never).
    pub door_error_m: f64,
    /// Dead-reckoning position error at the door line (what the robot would miss by).
    pub odometry_error_m: f64,
    /// Time-averaged NEES of the door estimate (3 dof): the mean of [`TrialRecord::nees`].
    pub nees_mean: f64,
    /// The largest position standard deviation the door estimate reached.
    pub max_position_sigma_m: f64,
    /// Planar scans at which the estimate was lost (too uncertain to drive to).
    pub lost_scans: u32,
    /// When door-relocation first started its tracker from vision (NaN: never).
    pub time_to_first_fix_s: f64,
    /// Tracker starts from vision: the first fix and every re-acquisition.
    pub vision_fixes: u32,
    /// Of them, fixes on a door that is not the target: nearer to another door of the world,
    /// or farther than 1 m from every door.
    pub false_door_fixes: u32,
    /// Observations that disagreed with the candidate before them (door-relocation's
    /// confirmation rule rejected the pair).
    pub confirmations_rejected: u32,
    /// Camera frames rendered and run through the detector (or model observations drawn).
    pub vision_frames: u32,
    /// Time the navigator spent searching for a door (sweeping, exploring).
    pub search_time_s: f64,
    /// The navigator's last mode, or the reason of its last stop.
    pub final_mode: String,
    #[serde(skip)]
    pub trajectory: Vec<[f64; 2]>,
    #[serde(skip)]
    pub estimates: Vec<EstimateSample>,
    /// NEES of the door estimate at every odometry sample (10 Hz) while there is one, NaN where
    /// the covariance is singular. Kept per step so that a Monte-Carlo can average over runs at
    /// each time step before averaging over time.
    #[serde(skip)]
    pub nees: Vec<f64>,
}

/// Errors that stop a trial before it starts.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    #[error("world: {0}")]
    World(#[from] sim::WorldError),
    #[error("stage config: {0}")]
    Config(#[from] stages::ConfigError),
    #[error("camera rig: {0}")]
    Render(#[from] sim::RenderError),
    #[error("laser: {0}")]
    Laser(String),
    #[error("mission: {0}")]
    Mission(String),
}

fn pose_array(p: &Pose2) -> [f64; 3] {
    [p.x, p.y, p.theta]
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// The grabber's random stream positioned at frame `tick` of the run of `seed`: each frame
/// draws its exposure and noise from its own part of the stream, whatever other frames were
/// rendered.
pub fn frame_rng(seed: u64, tick: u64) -> ChaCha8Rng {
    let mut rng = Sim::auxiliary_rng(seed, sim::GRABBER_STREAM);
    rng.set_word_pos(u128::from(tick) * WORDS_PER_FRAME);
    rng
}

/// One topic of the harness: a sample written in place as a publisher's loan is (zeroed,
/// filled, then the publisher's sequence number and `published` stamp).
#[derive(Debug)]
struct Port<T: Topic> {
    sample: Box<T>,
    seq: u64,
    stage: Stage,
}

impl<T: Topic> Port<T> {
    fn new(stage: Stage) -> Self {
        Port {
            sample: T::boxed_zeroed(),
            seq: 0,
            stage,
        }
    }

    fn publish(&mut self, t_ns: u64, fill: impl FnOnce(&mut T)) -> &T {
        self.sample.clear();
        fill(&mut self.sample);
        let header = self.sample.header_mut();
        header.seq = self.seq;
        header.stamp(self.stage, TraceEvent::Published, t_ns);
        self.seq += 1;
        &self.sample
    }
}

/// The samples of the run, one buffer per topic.
#[derive(Debug)]
struct Ports {
    odometry: Port<Odometry>,
    scan: Port<LidarScan>,
    sectors: Port<SectorScan>,
    planar: Port<PlanarScan>,
    estimate: Port<DoorEstimate>,
    command: Port<MotorCommand>,
    grabbed: Port<GrabbedFrame>,
    frame: Port<TrinocularFrame>,
    door: Port<DoorObservation>,
}

impl Ports {
    fn new() -> Ports {
        Ports {
            odometry: Port::new(Stage::MotorCommand),
            scan: Port::new(Stage::LidarStream),
            sectors: Port::new(Stage::ScanCorrection),
            planar: Port::new(Stage::ScanCorrection),
            estimate: Port::new(Stage::DoorRelocation),
            command: Port::new(Stage::Navigator),
            grabbed: Port::new(Stage::RobotSim),
            frame: Port::new(Stage::CameraCapture),
            door: Port::new(Stage::DoorVision),
        }
    }
}

/// The stages of the pipeline, one step type each.
#[derive(Debug)]
struct Stages {
    base: BaseControl,
    base_packets: HostDecoder,
    scans: ScanStream,
    correction: Correction,
    relocator: Relocator,
    pilot: Pilot,
    ticker: Ticker,
    capture: Capture,
    vision: Option<DoorVision>,
    nav_deadline: Deadline,
}

/// The simulated devices and what the harness keeps of the run.
#[derive(Debug)]
struct Run<'a> {
    cfg: &'a TrialConfig,
    seed: u64,
    sim: Sim,
    laser: LaserDevice,
    base: BaseDevice,
    renderer: Option<Renderer>,
    images: Vec<u8>,
    stages: Stages,
    ports: Ports,
    record: TrialRecord,
    nees_sum: f64,
    /// The world's door (index) the tracker took at its last fix.
    tracked_door: Option<usize>,
    /// Camera ticks so far (the next frame's place in the grabber's stream).
    frame_tick: u64,
    expect: Expect,
    /// The navigator's last outcome, and since when (scan stamps).
    last_outcome: Option<(Outcome, u64)>,
}

pub fn run_trial(world: &World, seed: u64, cfg: &TrialConfig) -> Result<TrialRecord, TrialError> {
    let mut run = Run::start(world, seed, cfg)?;
    run.drive();
    Ok(run.finish())
}

impl<'a> Run<'a> {
    fn start(world: &World, seed: u64, cfg: &'a TrialConfig) -> Result<Run<'a>, TrialError> {
        let robot = &cfg.robot;
        let sim_cfg = SimConfig::from_world(world);
        let sim = Sim::new(world.clone(), seed, &sim_cfg)?;

        // The laser: lidar-stream's geometry of the sensor's parameters, then its MD request.
        let mut laser = LaserDevice::new(&sim_cfg.lidar, LaserDevice::clock_offset_ms(seed));
        let geometry = ScanGeometry::from_parameters(laser.parameters())
            .map_err(|e| TrialError::Laser(e.to_string()))?;
        let md = geometry
            .request()
            .encode()
            .map_err(|e| TrialError::Laser(e.to_string()))?;
        laser.receive(&md, 0.0);
        let clock = DeviceClock::new(robot.lidar.clock_window(), robot.lidar.clock_tolerance());
        let scans = ScanStream::expecting(geometry, clock);

        // The base: motor-command's handshake, then its first connection.
        let mut base = BaseDevice::new(&sim_cfg.base);
        for c in [
            p2os::Command::Sync0,
            p2os::Command::Sync1,
            p2os::Command::Sync2,
            p2os::Command::Open,
            p2os::Command::Enable(true),
        ] {
            if let Ok(bytes) = c.encode() {
                base.receive(&bytes, 0.0);
            }
        }
        let mut base_control = BaseControl::new(&robot.motor, None);
        base_control.connected();

        let mission = Mission::of(world)?;
        let mut relocation = mission.door_relocation(&robot.relocation)?;
        relocation.no_relocation = !cfg.relocation_enabled;
        let (renderer, vision) = match cfg.vision {
            VisionSource::Detector => (
                Some(Renderer::new(world, &robot.rig, world.render_config())?),
                Some(DoorVision::new(&robot.vision, &robot.rig)?),
            ),
            VisionSource::Model => (None, None),
        };
        let stages = Stages {
            base: base_control,
            base_packets: HostDecoder::new(),
            scans,
            correction: Correction::new(&robot.scan)?,
            relocator: Relocator::new(&relocation)?,
            pilot: Pilot::new(&robot.navigator),
            ticker: Ticker::new(&robot.camera),
            capture: Capture::new(&robot.camera),
            vision,
            nav_deadline: Deadline::new(robot.navigator.deadline(), 0),
        };
        Ok(Run {
            cfg,
            seed,
            sim,
            laser,
            base,
            renderer,
            images: vec![0; 3 * IMAGE_PIXELS],
            stages,
            ports: Ports::new(),
            expect: mission.expect,
            last_outcome: None,
            record: TrialRecord {
                seed,
                relocation: cfg.relocation_enabled,
                expect: mission.expect,
                vision: cfg.vision,
                success: false,
                collision: false,
                stuck: false,
                passed_door: false,
                time_s: 0.0,
                planar_scans: 0,
                relocations: 0,
                door_error_m: f64::NAN,
                odometry_error_m: f64::NAN,
                nees_mean: f64::NAN,
                max_position_sigma_m: 0.0,
                lost_scans: 0,
                time_to_first_fix_s: f64::NAN,
                vision_fixes: 0,
                false_door_fixes: 0,
                confirmations_rejected: 0,
                vision_frames: 0,
                search_time_s: 0.0,
                final_mode: String::new(),
                trajectory: Vec::new(),
                estimates: Vec::new(),
                nees: Vec::new(),
            },
            nees_sum: 0.0,
            tracked_door: None,
            frame_tick: 0,
        })
    }

    /// Physics steps until the goal is reached, a collision, or the time limit.
    fn drive(&mut self) {
        let lidar = self.sim.config().lidar.clone();
        let scan_period_ns = (lidar.scan_period_s * 1e9).round() as u64;
        let scan_duration_ns = (lidar.scan_duration_s() * 1e9).round() as u64;
        let limit_ns = (self.cfg.time_limit_s * 1e9) as u64;
        let mut ranges = Vec::with_capacity(lidar.beams);
        let (mut t_ns, mut next_sip_ns, mut next_scan_t0_ns) = (0u64, SIP_PERIOD_NS, 0u64);
        loop {
            // The base drives under the command it last received, as in robot-sim.
            let wheels = self.base.wheel_command(self.sim.now());
            self.sim.set_wheel_speeds(wheels.left_mps, wheels.right_mps);
            let step = self.sim.step(seconds(PHYSICS_DT_NS));
            t_ns += PHYSICS_DT_NS;
            if t_ns.is_multiple_of(SIP_PERIOD_NS) {
                let p = self.sim.true_pose();
                self.record.trajectory.push([p.x, p.y]);
            }
            if step.collision.is_some() {
                self.record.collision = true;
                return;
            }
            if step.crossed_door && !self.record.passed_door {
                self.passed_door();
            }
            if t_ns >= next_sip_ns {
                self.base
                    .sip(&self.sim.odometry(), false, BaseDevice::BATTERY_V);
                next_sip_ns += SIP_PERIOD_NS;
                let bytes = self.base.take_output();
                self.on_base_bytes(t_ns, &bytes);
            }
            while t_ns >= next_scan_t0_ns + scan_duration_ns {
                if self.laser.wants_scan() {
                    self.sim.scan_into(seconds(next_scan_t0_ns), &mut ranges);
                    self.laser.on_scan(seconds(next_scan_t0_ns), &ranges);
                }
                next_scan_t0_ns += scan_period_ns;
            }
            let bytes = self.laser.take_output();
            self.on_laser_bytes(t_ns, &bytes);
            if self.stages.nav_deadline.missed(t_ns) {
                let stop = self.stages.pilot.on_missed_deadline(t_ns);
                let command = self.ports.command.publish(t_ns, |c| stop.fill(c));
                self.stages.base.on_command(t_ns, command);
            }
            // Frames once the base reports (camera-capture starts after robot-sim).
            if next_sip_ns > SIP_PERIOD_NS && self.stages.ticker.due(t_ns) {
                self.camera_tick(t_ns);
            }
            self.send_velocity(t_ns);
            if let Some(success) = self.ended(t_ns) {
                self.record.success = success && !self.record.collision;
                return;
            }
            if t_ns >= limit_ns {
                self.record.stuck = true;
                return;
            }
        }
    }

    /// Whether the trial is over at `t_ns`, and then whether it succeeded: the navigator
    /// reached the goal, gave up its search, or has stood before a closed door for 5 s.
    fn ended(&self, t_ns: u64) -> Option<bool> {
        let (outcome, since) = self.last_outcome?;
        match outcome {
            Outcome::Driving(navigation::Mode::Reached) => {
                Some(self.expect == Expect::Pass && self.record.passed_door)
            }
            Outcome::Stopped(StopReason::NoDoorFound { .. }) => {
                Some(self.expect == Expect::NoOpenDoor)
            }
            Outcome::Stopped(StopReason::DoorClosed) if t_ns - since >= FINAL_STOP_NS => Some(
                matches!(self.expect, Expect::DoorClosed | Expect::NoOpenDoor)
                    && !self.record.passed_door,
            ),
            _ => None,
        }
    }

    /// The door estimate against the truth as the robot crosses the door line.
    fn passed_door(&mut self) {
        self.record.passed_door = true;
        let est = &self.ports.estimate.sample;
        if est.status().is_some_and(|s| s != DoorStatus::Unknown) {
            let at = self.sim.pose_at(seconds(est.header.stamp_ns));
            let door = at.compose(&pose2(&est.door_in_robot));
            self.record.door_error_m =
                (door.position() - self.sim.door_truth().pose.position()).norm();
        }
        self.record.odometry_error_m =
            (self.sim.dead_reckoning_pose().position() - self.sim.true_pose().position()).norm();
    }

    /// Status packets from the base, read at `t_ns`.
    fn on_base_bytes(&mut self, t_ns: u64, bytes: &[u8]) {
        self.stages.base_packets.push(bytes);
        while let Some(packet) = self.stages.base_packets.next_packet() {
            let Ok(ServerPacket::Sip(sip)) = packet else {
                continue;
            };
            // The simulated base sends what it can do; an implausible packet is dropped, as
            // motor-command drops it.
            let Ok(state) = self.stages.base.on_sip(t_ns, &sip) else {
                continue;
            };
            let odometry = self.ports.odometry.publish(t_ns, |o| state.fill(o));
            self.stages.correction.on_odometry(odometry);
            self.stages.pilot.on_odometry(odometry);
            if let Ok(e) = self.stages.relocator.on_odometry(t_ns, odometry) {
                let estimate = self.ports.estimate.publish(t_ns, |s| e.fill(s));
                self.stages.pilot.on_estimate(estimate);
            }
            self.nees_now();
        }
    }

    /// NEES of the door estimate against the truth of the door it tracks (the world's door
    /// nearest to the fix it started from: a false fix is judged against the door it took), in
    /// the robot frame of the odometry sample just taken (the true pose now).
    fn nees_now(&mut self) {
        let (Some(tracker), Some(door)) = (
            self.stages.relocator.tracker(),
            self.tracked_door
                .and_then(|i| self.sim.world().doors().get(i)),
        ) else {
            return;
        };
        let est = tracker.door();
        let robot = self.sim.true_pose();
        let truth = robot.relative(&door.pose);
        let e = relocation::align_normal(&truth, &est).difference(&est);
        let nees = match tracker.covariance().try_inverse() {
            Some(inv) => {
                let d2 = (e.transpose() * inv * e)[(0, 0)];
                self.nees_sum += d2;
                d2
            }
            None => f64::NAN,
        };
        self.record.nees.push(nees);
    }

    /// Laser bytes read at `t_ns`: each verified scan through the control loop.
    fn on_laser_bytes(&mut self, t_ns: u64, bytes: &[u8]) {
        let Run {
            sim,
            stages,
            ports,
            record,
            last_outcome,
            ..
        } = self;
        stages.scans.push(bytes, t_ns);
        while let Some(frame) = stages.scans.next_frame() {
            let Frame::Scan(decoded) = frame else {
                continue;
            };
            let geometry = stages.scans.geometry();
            let scan = ports.scan.publish(t_ns, |s| decoded.fill(geometry, s));

            let Ok(c) = stages.correction.on_scan(t_ns, scan) else {
                continue;
            };
            if c.planar_due {
                let planar = ports.planar.publish(t_ns, |p| {
                    c.fill_planar(p);
                });
                let out = stages.relocator.on_planar(planar);
                if out.skipped.is_none() {
                    planar_record(record, &stages.relocator, sim, t_ns);
                }
            }
            let sectors = ports.sectors.publish(t_ns, |s| c.fill_sectors(s));
            match stages.pilot.on_sectors(t_ns, sectors) {
                OnSectors::Command(command) => {
                    stages.nav_deadline.met(t_ns);
                    let outcome = command.decision.outcome;
                    if matches!(outcome, Outcome::Searching(_)) {
                        record.search_time_s += seconds(ipc_types::CONTROL_PERIOD_NS);
                    }
                    if last_outcome.is_none_or(|(o, _)| o != outcome) {
                        *last_outcome = Some((outcome, t_ns));
                        record.final_mode = outcome.to_string();
                    }
                    let sample = ports.command.publish(t_ns, |m| command.fill(m));

                    stages.base.on_command(t_ns, sample);
                }
                OnSectors::Stale { .. } => {}
            }
        }
    }

    /// A camera tick at `t_ns`: a door observation, when door-relocation can use one.
    fn camera_tick(&mut self, t_ns: u64) {
        let tick = self.frame_tick;
        self.frame_tick += 1;
        let wanted = self.stages.relocator.wants_observations();
        if !(wanted || self.cfg.every_frame) {
            return;
        }
        let observation = match self.cfg.vision {
            VisionSource::Detector => self.detect(t_ns, tick),
            VisionSource::Model => self.model_observation(t_ns),
        };
        let Some(o) = observation else {
            return;
        };
        self.record.vision_frames += 1;
        self.stages.pilot.on_observation(&o);
        match self.stages.relocator.on_observation(&o) {
            Ok(ObservationOutcome::Initialised | ObservationOutcome::Reinitialised) => {
                self.record.vision_fixes += 1;
                if self.record.time_to_first_fix_s.is_nan() {
                    self.record.time_to_first_fix_s = seconds(t_ns);
                }
                let at = self.sim.pose_at(seconds(o.header.stamp_ns));
                let fix = at.compose(&pose2(&o.door_in_robot)).position();
                let doors = self.sim.world().doors();
                self.tracked_door = (0..doors.len()).min_by(|&a, &b| {
                    let d = |i: usize| (doors[i].pose.position() - fix).norm();
                    d(a).total_cmp(&d(b))
                });
                let of_target = self.tracked_door.is_some_and(|i| {
                    doors[i].target && (doors[i].pose.position() - fix).norm() <= SAME_DOOR_M
                });
                if !of_target {
                    self.record.false_door_fixes += 1;
                }
            }
            Ok(ObservationOutcome::Replaced) => self.record.confirmations_rejected += 1,
            _ => {}
        }
    }

    /// The three cameras rendered from the true pose at `t_ns`, grabbed, captured and detected.
    fn detect(&mut self, t_ns: u64, tick: u64) -> Option<DoorObservation> {
        let renderer = self.renderer.as_mut()?;
        let mut rng = frame_rng(self.seed, tick);
        let (a, rest) = self.images.split_at_mut(IMAGE_PIXELS);
        let (b, c) = rest.split_at_mut(IMAGE_PIXELS);
        renderer
            .render(self.sim.true_pose(), &mut rng, [a, b, c])
            .ok()?;
        let images = &self.images;
        let grabbed = self.ports.grabbed.publish(t_ns, |g| {
            g.header.stamp_ns = t_ns;
            g.width = IMAGE_WIDTH as u32;
            g.height = IMAGE_HEIGHT as u32;
            g.frame_index = tick;
            let (a, rest) = images.split_at(IMAGE_PIXELS);
            let (b, c) = rest.split_at(IMAGE_PIXELS);
            interleave_channels([a, b, c], &mut g.rgb);
        });
        let captured = self.stages.capture.on_grabbed(t_ns, grabbed).ok()?;
        let frame = self.ports.frame.publish(t_ns, |f| captured.fill(f));
        let detected = self.stages.vision.as_mut()?.on_frame(t_ns, frame).ok()?;
        let door = self.ports.door.publish(t_ns, |d| detected.fill(d));
        Some(*door)
    }

    /// The simulator's vision error model at `t_ns` (`Sim::observe_door`, which robot-sim's
    /// `--door-hint` publishes once a second), here at every camera frame.
    fn model_observation(&mut self, t_ns: u64) -> Option<DoorObservation> {
        let obs = self.sim.observe_door()?;
        let width = self.sim.door_truth().width;
        let door = self.ports.door.publish(t_ns, |d| {
            stages::door_vision::fill_model_observation(
                d,
                t_ns,
                &obs.door_in_robot,
                &obs.covariance,
                width,
            );
        });
        Some(*door)
    }

    /// motor-command's velocities at `t_ns`: at once on a new command or a deadman stop, and
    /// every cycle, in the wire's units, to the simulated base.
    fn send_velocity(&mut self, t_ns: u64) {
        let drive = self.stages.base.drive(t_ns);
        if !drive.send {
            return;
        }
        for c in velocity_commands(drive.v_mps, drive.w_radps) {
            if let Ok(bytes) = c.encode() {
                self.base.receive(&bytes, self.sim.now());
            }
        }
    }

    fn finish(mut self) -> TrialRecord {
        self.record.time_s = self.sim.now();
        (self.record.planar_scans, self.record.relocations) = self.stages.relocator.planar_counts();
        let n = self.record.nees.iter().filter(|e| e.is_finite()).count();
        if n > 0 {
            self.record.nees_mean = self.nees_sum / n as f64;
        }
        self.record
    }
}

/// What a planar scan left in the tracker, for the record and the figure.
fn planar_record(record: &mut TrialRecord, relocator: &Relocator, sim: &Sim, t_ns: u64) {
    let Some(tracker) = relocator.tracker() else {
        return;
    };
    record.max_position_sigma_m = record.max_position_sigma_m.max(tracker.position_sigma_m());
    if tracker.status() == relocation::DoorStatus::Lost {
        record.lost_scans += 1;
    }
    let at = relocator
        .newest_odometry()
        .map_or_else(|| sim.true_pose(), |(stamp, _)| sim.pose_at(seconds(stamp)));
    let door_world = at.compose(&tracker.door());
    let j = at.j2_compose();
    let c = j * tracker.covariance() * j.transpose();
    let (_, relocations) = relocator.planar_counts();
    record.estimates.push(EstimateSample {
        t_s: seconds(t_ns),
        door_world: pose_array(&door_world),
        cov_world: [c[(0, 0)], c[(0, 1)], c[(1, 1)]],
        relocated: relocations > 0,
    });
}

/// The position covariance ellipse of an estimate sample: semi-axes for `k` sigma and the angle.
pub fn ellipse(cov: &[f64; 3], k: f64) -> (f64, f64, f64) {
    let m = nalgebra::Matrix2::new(cov[0], cov[1], cov[1], cov[2]);
    let eig = m.symmetric_eigen();
    let (l0, l1) = (eig.eigenvalues[0].max(0.0), eig.eigenvalues[1].max(0.0));
    let v = eig.eigenvectors.column(0);
    (k * l0.sqrt(), k * l1.sqrt(), v[1].atan2(v[0]))
}
