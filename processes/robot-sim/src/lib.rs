//! `robot-sim`: the robot emulated at its real hardware boundaries (DESIGN.md sections 1 and 8).
//!
//! In real time, it runs the `sim` world and exposes:
//! - `DIR/lidar`: a pseudo-terminal speaking SCIP 2.0 with the geometry of a Hokuyo UTM-30LX
//!   (1081 steps of 0.25 degrees over 270 degrees), but turning at 600 rpm by default (a real
//!   one turns at 2400; the world's `[lidar] scan_period_s` sets the speed): a scan every
//!   100 ms, each beam ray-cast from the pose at its own time, `MD` scan intervals honoured;
//! - `DIR/base`: a pseudo-terminal speaking P2OS as a Pioneer does (SYNC handshake, velocity
//!   commands under the base's acceleration limits, a standard SIP every 100 ms with drifting
//!   odometry, the 2 s watchdog);
//! - the frame grabber: `sim/frame_grabber` at `--frame-rate` (default 2 Hz), the three cameras
//!   of the rig (`--cameras`, deploy/config/cameras.toml) rendered from the true pose and
//!   interleaved as the three channels of one RGB frame, for `camera-capture --source sim`
//!   (see [`grabber`]: rendering runs on its own thread, so the devices never wait for it);
//! - `sim/ground_truth` (10 Hz) for evaluation, and with `--door-hint` `door/vision` (1 Hz), an
//!   observation of the target door drawn from the vision error model, for pipelines without
//!   the vision stages.
//!
//! A collision ends the run with a non-zero exit and the pose. `--corrupt-rate`, `--drop-rate`
//! and `--unplug` inject line faults, and `--nonsense-sip-rate` well-formed status packets
//! with nonsense content, so driver tests can prove recovery. There is no deadline to
//! miss: a late wake-up catches up on the physics and never skips a scan's ray casting.
#![forbid(unsafe_code)]

mod faults;
pub mod grabber;
mod pty;

use anyhow::{Context as _, Result, bail};
use faults::{Device, Unplug, parse_rate};
use geometry::Pose2;
use grabber::Grabber;
use ipc_types::{DoorObservation, GrabbedFrame, GroundTruth, Stage};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use pty::VirtualPort;
use runtime::{CommonArgs, Context, Health, Publisher, Shutdown, clock};
use sim::LineNoise;
use sim::{BaseDevice, LaserDevice, Sim, SimConfig, World};
use stages::poses::pose;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, clap::Parser)]
#[command(
    name = "robot-sim",
    version,
    about = "Emulates the robot: a SCIP 2.0 laser and a P2OS base on pseudo-terminals, in real time"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// World file (deploy/worlds/*.toml).
    #[arg(long, value_name = "FILE")]
    pub world: PathBuf,
    /// Folder for the device links `lidar` and `base` (created if missing).
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// Seed of every random draw (odometry errors, laser noise, faults): same seed, same run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Publish `door/vision` from the vision error model (1 Hz) for pipelines without vision.
    #[arg(long)]
    pub door_hint: bool,
    /// The camera rig the grabber renders (deploy/config/cameras.toml); the shipped rig
    /// without it.
    #[arg(long, value_name = "FILE")]
    pub cameras: Option<PathBuf>,
    /// Frames per second of the emulated frame grabber (0: no grabber). Each frame costs a
    /// render of the three cameras on a thread of its own.
    #[arg(long, default_value_t = 2.0, value_name = "HZ")]
    pub frame_rate: f64,
    /// Fraction of the bytes the devices send that get one bit flipped.
    #[arg(long, value_parser = parse_rate, default_value_t = 0.0, value_name = "RATE")]
    pub corrupt_rate: f64,
    /// Fraction of the bytes the devices send that are lost.
    #[arg(long, value_parser = parse_rate, default_value_t = 0.0, value_name = "RATE")]
    pub drop_rate: f64,
    /// Unplug a device for a while: `DEVICE@AT+FOR` in seconds, e.g. `lidar@5+1.5`. Repeatable.
    #[arg(long, value_name = "DEVICE@AT+FOR")]
    pub unplug: Vec<Unplug>,
    /// Fraction of the base's status packets sent with random counters and wheel speeds, in a
    /// well-formed packet with a valid checksum (a confused base firmware).
    #[arg(long, value_parser = parse_rate, default_value_t = 0.0, value_name = "RATE")]
    pub nonsense_sip_rate: f64,
    /// Make the base restart its odometry counters at (0, 0, 0) on every OPEN, as a rebooted
    /// base (or firmware that resets them on connection) would; without it they run on.
    #[arg(long)]
    pub base_resets_odometry: bool,
    /// Stop (exit 0) after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    Stopped,
    DurationReached,
    Collision { t_s: f64, pose: Pose2 },
}

const PHYSICS_DT_S: f64 = sim::PHYSICS_DT_NS as f64 * 1e-9;
const SIP_PERIOD_S: f64 = sim::SIP_PERIOD_NS as f64 * 1e-9;
const TRUTH_PERIOD_S: f64 = 0.1;
const HINT_PERIOD_S: f64 = 1.0;

/// One serial device: its port (absent while unplugged) and the bytes it sends.
struct Line {
    device: Device,
    link: PathBuf,
    port: Option<VirtualPort>,
    noise: LineNoise,
    lost: u64,
}

impl Line {
    fn plug(&mut self) -> Result<()> {
        let port = VirtualPort::create(&self.link)?;
        tracing::info!(device = self.device.name(), link = %self.link.display(),
            pty = %port.slave_path().display(), "device plugged in");
        self.port = Some(port);
        Ok(())
    }

    fn send(&mut self, mut bytes: Vec<u8>) {
        if bytes.is_empty() {
            return;
        }
        self.noise.apply(&mut bytes);
        if let Some(port) = &self.port {
            self.lost += port.write(&bytes) as u64;
        }
    }
}

pub fn run(args: &Args, shutdown: Shutdown) -> Result<Outcome> {
    let world = World::load(&args.world).map_err(|e| anyhow::anyhow!("{e}"))?;
    let cfg = SimConfig::from_world(&world);
    let mut sim = Sim::new(world, args.seed, &cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    std::fs::create_dir_all(&args.run_dir)
        .with_context(|| format!("creating run dir {}", args.run_dir.display()))?;

    let ctx = Context::new(
        args.common.namespace.clone(),
        "robot-sim",
        Some(Stage::RobotSim),
        shutdown,
    )?;
    let mut truth = Publisher::<GroundTruth>::new(&ctx)?;
    let mut hint = if args.door_hint {
        Some(Publisher::<DoorObservation>::new(&ctx)?)
    } else {
        None
    };
    let mut grabber = if args.frame_rate > 0.0 {
        let rig = runtime::config::load_rig(args.cameras.as_deref())?;
        let rng = Sim::auxiliary_rng(args.seed, sim::GRABBER_STREAM);
        let g = Grabber::start(&args.world, rig, sim.world().render_config().clone(), rng)?;
        Some((g, Publisher::<GrabbedFrame>::new(&ctx)?))
    } else {
        None
    };
    let mut health = Health::new(&ctx)?;

    let mut laser = LaserDevice::new(&cfg.lidar, LaserDevice::clock_offset_ms(args.seed));
    let mut base = BaseDevice::new(&cfg.base)
        .resetting_odometry(args.base_resets_odometry)
        .sending_nonsense(args.nonsense_sip_rate, args.seed ^ 0x5150);
    let mut lines = [Device::Lidar, Device::Base].map(|device| Line {
        device,
        link: args.run_dir.join(device.name()),
        port: None,
        noise: LineNoise::new(args.corrupt_rate, args.drop_rate, args.seed ^ device as u64),
        lost: 0,
    });
    for line in &mut lines {
        line.plug()?;
    }
    let mut unplugged: Vec<(Unplug, bool)> = args.unplug.iter().map(|u| (*u, false)).collect();

    let scan_period = cfg.lidar.scan_period_s;
    let scan_duration = cfg.lidar.scan_duration_s();
    let mut next_scan_t0 = 0.0;
    let mut next_sip = SIP_PERIOD_S;
    let mut next_truth = 0.0;
    let mut next_hint = 0.0;
    let mut next_frame = 0.0;
    let mut ranges = Vec::with_capacity(cfg.lidar.beams);
    let mut buf = [0u8; 4096];
    let start = Instant::now();
    health.ready()?;
    tracing::info!(world = %args.world.display(), seed = args.seed, "robot-sim running");

    let outcome = loop {
        if ctx.shutdown().requested() {
            break Outcome::Stopped;
        }
        let now = start.elapsed().as_secs_f64();
        if args.duration.is_some_and(|d| now >= d) {
            break Outcome::DurationReached;
        }

        // Unplug and replug on schedule. A replugged device has rebooted: fresh state.
        for (u, out) in &mut unplugged {
            let line = &mut lines[u.device as usize];
            if !*out && now >= u.at_s && now < u.at_s + u.for_s {
                *out = true;
                line.port = None;
                tracing::warn!(
                    device = u.device.name(),
                    for_s = u.for_s,
                    "device unplugged"
                );
                match u.device {
                    Device::Lidar => {
                        laser =
                            LaserDevice::new(&cfg.lidar, LaserDevice::clock_offset_ms(args.seed))
                    }
                    Device::Base => base.disconnect(),
                }
            } else if *out && now >= u.at_s + u.for_s {
                *out = false;
                u.at_s = f64::INFINITY;
                line.plug()?;
            }
        }

        // What the hosts sent.
        for line in &lines {
            if let Some(port) = &line.port {
                loop {
                    let n = port.read(&mut buf);
                    if n == 0 {
                        break;
                    }
                    match line.device {
                        Device::Lidar => laser.receive(&buf[..n], now),
                        Device::Base => base.receive(&buf[..n], now),
                    }
                }
            }
        }

        // Physics up to now, in fixed steps under the base's current command.
        while sim.now() + PHYSICS_DT_S <= now {
            let wheels = base.wheel_command(sim.now());
            sim.set_wheel_speeds(wheels.left_mps, wheels.right_mps);
            let step = sim.step(PHYSICS_DT_S);
            if let Some(c) = step.collision {
                // The base reports the stall before the run ends.
                base.sip(&sim.odometry(), true, BaseDevice::BATTERY_V);
                lines[Device::Base as usize].send(base.take_output());
                publish_truth(&mut truth, &sim, true)?;
                return Ok(Outcome::Collision {
                    t_s: c.t_s,
                    pose: c.pose,
                });
            }
            if step.crossed_door {
                tracing::info!(t_s = sim.now(), "robot crossed the target door line");
            }
            // Each SIP reports the odometry of its own time, as the base's 100 ms cycle does,
            // also when this loop catches up after the process was stalled.
            while sim.now() >= next_sip {
                base.sip(&sim.odometry(), false, BaseDevice::BATTERY_V);
                next_sip += SIP_PERIOD_S;
            }
        }

        // A scan is complete once its last beam is measured.
        while sim.now() >= next_scan_t0 + scan_duration {
            if laser.wants_scan() {
                sim.scan_into(next_scan_t0, &mut ranges);
                laser.on_scan(next_scan_t0, &ranges);
            }
            next_scan_t0 += scan_period;
        }
        lines[Device::Lidar as usize].send(laser.take_output());
        lines[Device::Base as usize].send(base.take_output());

        if sim.now() >= next_truth {
            publish_truth(&mut truth, &sim, false)?;
            next_truth += TRUTH_PERIOD_S;
        }
        if let Some(hint) = &mut hint
            && sim.now() >= next_hint
        {
            publish_hint(hint, &mut sim)?;
            next_hint += HINT_PERIOD_S;
        }

        if let Some((g, out)) = &mut grabber {
            if sim.now() >= next_frame {
                if !g.expose(sim.true_pose(), clock::now_ns()) {
                    health.count("frames_dropped", 1);
                }
                next_frame += 1.0 / args.frame_rate;
            }
            if g.publish_ready(out)? {
                health.count("frames", 1);
            }
        }

        health.set_counter(
            "bytes_corrupted",
            lines.iter().map(|l| l.noise.corrupted).sum(),
        );
        health.set_counter("bytes_dropped", lines.iter().map(|l| l.noise.dropped).sum());
        health.set_counter("bytes_lost", lines.iter().map(|l| l.lost).sum());
        health.set_counter("bad_commands", laser.unknown_commands + base.bad_packets);
        health.set_counter("nonsense_sips", base.nonsense_sips);
        health.tick()?;

        // Sleep until the next physics step or a host byte, whichever comes first.
        let wait_s =
            (sim.now() + PHYSICS_DT_S - start.elapsed().as_secs_f64()).clamp(0.0, PHYSICS_DT_S);
        let mut fds: Vec<PollFd<'_>> = lines
            .iter()
            .filter_map(|l| l.port.as_ref())
            .map(|p| PollFd::new(p.fd(), PollFlags::POLLIN))
            .collect();
        let timeout =
            PollTimeout::try_from((wait_s * 1000.0).ceil() as i32).unwrap_or(PollTimeout::ZERO);
        let _ = poll(&mut fds, timeout);
    };
    health.stopping("stopped")?;
    Ok(outcome)
}

fn publish_truth(truth: &mut Publisher<GroundTruth>, sim: &Sim, collision: bool) -> Result<()> {
    let odom = sim.odometry();
    let now = clock::now_ns();
    truth.send(|g| {
        g.header.stamp_ns = now;
        g.robot_in_world = pose(&sim.true_pose());
        g.door_in_world = pose(&sim.door_truth().pose);
        // The true velocity is the commanded wheel motion; the odometry's estimate of it is
        // within the slip noise, which is all evaluation needs.
        g.v_mps = odom.v;
        g.w_radps = odom.w;
        g.sim_time_ns = (sim.now() * 1e9) as u64;
        g.flags = (u32::from(collision) * GroundTruth::COLLISION)
            | (u32::from(sim.has_crossed_door()) * GroundTruth::PASSED_DOOR);
    })?;
    Ok(())
}

fn publish_hint(hint: &mut Publisher<DoorObservation>, sim: &mut Sim) -> Result<()> {
    let Some(obs) = sim.observe_door() else {
        return Ok(());
    };
    let width = sim.door_truth().width;
    let now = clock::now_ns();
    hint.send(|d| {
        stages::door_vision::fill_model_observation(
            d,
            now,
            &obs.door_in_robot,
            &obs.covariance,
            width,
        );
    })?;
    Ok(())
}

/// Exit codes: 0 stopped or duration reached, 1 error, 3 collision.
pub fn exit_code(outcome: &Result<Outcome>) -> u8 {
    match outcome {
        Ok(Outcome::Stopped | Outcome::DurationReached) => 0,
        Ok(Outcome::Collision { .. }) => 3,
        Err(_) => 1,
    }
}

/// Rejects arguments that parse but cannot work.
pub fn check(args: &Args) -> Result<()> {
    if !(args.frame_rate.is_finite() && (0.0..=30.0).contains(&args.frame_rate)) {
        bail!(
            "--frame-rate must be 0 to 30 frames per second, not {}",
            args.frame_rate
        );
    }
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration must be a positive number of seconds, not {d}");
    }
    Ok(())
}
