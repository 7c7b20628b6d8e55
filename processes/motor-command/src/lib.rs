//! `motor-command`: the driver of the P2OS base (Pioneer class), DESIGN.md sections 1, 3, 4
//! and 6, around [`stages::motor_command::BaseControl`] (the deadman, the wire velocities and
//! the odometry of the status packets are decided there).
//!
//! Reads `motor/command` ([`MotorCommand`], 10 Hz from the navigator). Writes `odometry`
//! ([`Odometry`], one per status packet: 10 Hz), `motor/applied` ([`AppliedCommand`], one per
//! new command or deadman stop written to the base: 10 Hz) and `health` (10 Hz).
//!
//! Start-up on every (re)connection: `CLOSE` (a server left open ignores SYNC0), the
//! SYNC0/SYNC1/SYNC2 handshake with retries (the robot's name, class and subclass are logged),
//! `OPEN`, `ENABLE 1`.
//!
//! The loop blocks in a WaitSet on three things: the `motor/command` notification, the serial
//! port's descriptor (status packets) and an interval of `cycle_ms` (default 50 ms). Each turn
//! it
//! - takes the newest command (validated by the subscriber; expired ones are ignored and
//!   counted, `expired_commands`; speeds clamped to `max_v_mps` / `max_w_radps`,
//!   `clamped_commands`; invalid samples counted as `bad_commands`; none is obeyed longer
//!   than `max_command_validity_ms`, default 1 s, after it arrived);
//! - sends `VEL` (mm/s) and `RVEL` (deg/s) at least every cycle, at once on a new command, and
//!   `PULSE` at least every `pulse_ms` (default 500 ms; the base's watchdog is 2 s);
//! - turns every SIP into an [`Odometry`] sample ([`odometry::OdometryTracker`]: pose unwrapped
//!   from the wrapping counters, `v` and `w` from the wheel speeds and `wheelbase_m`, flags,
//!   battery), stamped with the host time of the read that completed it (`header.stamp_ns`
//!   and the `acquired` trace stamp, then `published`).
//!
//! With a tap on (`ROBOT_TAP_DIR`), each connection is the event [`CONNECTED_EVENT`], each read
//! of the port the event [`SERIAL_EVENT`] with its bytes, and each velocity decision the event
//! [`DRIVE_EVENT`], so the step can be replayed from what the base sent.
//!
//! Missed deadline, the deadman ([`deadman::Deadman`]): when the newest command's
//! `valid_until_ns` has passed, or no command came at all, zero velocity is commanded at once
//! (the WaitSet timeout is cut to the command's expiry, so the stop does not wait for the next
//! cycle), and `deadman_stops` counts each such transition. Received commands are counted
//! (`commands`).
//!
//! Trace: the obeyed command's trace gets this stage's `received` stamp when the command is
//! taken from the subscriber and `written` once the `VEL`/`RVEL` bytes are handed to the port
//! (`write_all` returned: in the kernel's tty buffer, not necessarily on the wire), and is
//! published on `motor/applied` with the velocities written, so the profiler sees the whole
//! chain from the laser read to the base. A deadman stop publishes the expired command's
//! trace with its own `written` stamp, zero velocity and `deadman = 1`. The periodic resends
//! of a command already applied publish nothing (they would repeat the chain).
//!
//! Faults: no SIP for `sip_timeout_ms` (default 500 ms), a port that vanishes or fails, or
//! `max_bad_packets_in_row` bad packets in a row end the connection: logged, counted
//! (`reconnects`, every reopening attempt; bad packets in `bad_frames`), the heartbeat
//! degraded with the reason, the command in force dropped (a new connection starts stopped),
//! and the port reopened with a back-off (100 ms doubling to 1 s) and the handshake redone.
//! While nobody talks to it, the base stops on its own watchdog (about 2 s). Every connection
//! has a new packet decoder, so no byte from before a reconnect reaches a sample.
//!
//! The `odom` frame continues across reconnects and across restarts of the process: each SIP's
//! counters and published pose ([`odometry::Continuity`]) are kept, and saved
//! (`runtime::state::JsonState`, [`STATE_KEY`]) by a thread of their own, so the loop never
//! waits on the file system (a saved state of another boot or [`STATE_FORMAT`] starts a new
//! frame); the next connection's first SIP continues them, or is anchored on
//! the last pose when the base restarted its counters (see [`odometry`]). The stop line
//! reports `odometry_saves` (a slow write skips the SIPs that came meanwhile) and
//! `max_save_us`.
//!
//! SIGTERM, SIGINT or SIGHUP: zero velocity, `ENABLE 0`, `CLOSE`, exit 0 (well within 1 s).
#![forbid(unsafe_code)]

pub mod device;

pub use stages::motor_command::{BaseControl, Config, deadman, odometry};

use anyhow::Context as _;
use deadman::Accepted;
use device::{BasePort, LinkError};
use ipc_types::{AppliedCommand, MotorCommand, Odometry, ProcessState, Stage};
use odometry::Continuity;
use protocols::p2os::{Command, HostDecoder, ServerPacket};
use runtime::serial::Port;
use runtime::state::{JsonState, JsonWriter, StateStore};
use runtime::{Context, Health, Namespace, Publisher, Shutdown, Subscriber, clock, wait_once};
use stages::motor_command::velocity_commands;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The process name: the node, the heartbeat, the state folder.
pub const PROCESS: &str = "motor-command";

/// What outlives a connection.
struct Driver<'a> {
    ctx: &'a Context,
    cfg: &'a Config,
    commands: Subscriber<MotorCommand>,
    odometry: Publisher<Odometry>,
    applied: Publisher<AppliedCommand>,
    health: Health,
    /// The step: the deadman, and the `odom` frame that outlives connections.
    base: BaseControl,
    /// Saves the `odom` frame at every SIP, off the loop.
    continuity: JsonWriter<Continuity>,
}

use runtime::tap::events::{
    CONNECTED as CONNECTED_EVENT, DRIVE as DRIVE_EVENT, RESTORE as RESTORE_EVENT,
    SERIAL as SERIAL_EVENT,
};

/// The key of the saved [`Continuity`] in the process's [`StateStore`] ...
pub const STATE_KEY: &str = "odometry.json";
/// ... and its format: raise it when [`Continuity`]'s fields or their meaning change.
pub const STATE_FORMAT: u32 = 1;

/// The saved [`Continuity`], if there is a usable one (a bad one is logged and ignored).
fn load_continuity(state: &JsonState) -> Option<Continuity> {
    let saved = state.load::<Continuity>()?;
    let dir = state.store().dir().display().to_string();
    match saved {
        Ok(c) if c.is_sane() => {
            tracing::info!(%dir, pose_odom = ?c.pose_odom, "continuing the saved odom frame");
            Some(c)
        }
        Ok(c) => {
            tracing::warn!(%dir, saved = ?c, "saved odom frame out of range: starting a new one");
            None
        }
        Err(e) => {
            tracing::warn!(%dir, reason = %e, "saved odom frame not continued: starting a new one");
            None
        }
    }
}

/// Runs the driver on `port` until SIGTERM, SIGINT or SIGHUP (see the crate documentation).
pub fn run(
    cfg: Config,
    port: PathBuf,
    namespace: Namespace,
    shutdown: Shutdown,
) -> anyhow::Result<()> {
    let ctx = Context::new(namespace, PROCESS, Some(Stage::MotorCommand), shutdown)?;
    let saved = JsonState::new(
        StateStore::new(ctx.namespace(), PROCESS),
        STATE_KEY,
        STATE_FORMAT,
        "start a new odom frame",
    );
    let continue_from = load_continuity(&saved);
    if let (Some(tap), Some(c)) = (ctx.tap(), &continue_from) {
        tap.event(
            clock::now_ns(),
            RESTORE_EVENT,
            &serde_json::to_vec(c).unwrap_or_default(),
        );
    }
    let mut driver = Driver {
        ctx: &ctx,
        cfg: &cfg,
        commands: Subscriber::new(&ctx).context("motor/command subscriber")?,
        odometry: Publisher::new(&ctx).context("odometry publisher")?,
        applied: Publisher::new(&ctx).context("motor/applied publisher")?,
        health: Health::new(&ctx)?,
        base: BaseControl::new(&cfg, continue_from),
        continuity: JsonWriter::spawn(saved).context("the state writer thread")?,
    };
    for counter in [
        "commands",
        "sips",
        "bad_frames",
        "reconnects",
        "deadman_stops",
    ] {
        driver.health.set_counter(counter, 0);
    }
    driver.health.ready()?;
    driver.health.set_state(
        ProcessState::Degraded,
        &format!("connecting to {}", port.display()),
    );
    tracing::info!(namespace = %ctx.namespace(), port = %port.display(), "motor-command running");

    let mut backoff = runtime::process::Backoff::new(
        Duration::from_millis(cfg.retry_initial_ms),
        Duration::from_millis(cfg.retry_max_ms),
    );
    let shutdown = ctx.shutdown().clone();
    while !shutdown.requested() {
        let (why, delivered) = driver.session(&port);
        match why {
            LinkError::Shutdown => break,
            LinkError::Runtime(e) => return Err(e).context("motor-command ports"),
            LinkError::Wait(e) => anyhow::bail!("waiting on the WaitSet: {e}"),
            why => {
                if delivered {
                    backoff.reset();
                }
                let delay = backoff.next_delay();
                driver.health.count("reconnects", 1);
                tracing::warn!(reason = %why, retry_in_ms = delay.as_millis() as u64,
                    reconnects = driver.health.counter("reconnects"), "base link lost; reopening");
                driver
                    .health
                    .set_state(ProcessState::Degraded, &why.to_string());
                driver.pause(delay)?;
            }
        }
    }
    driver.health.stopping("stop signal")?;
    let (saves, max_save_us) = driver
        .continuity
        .finish()
        .map_or((0, 0), |s| (s.saves, s.max_us));
    tracing::info!(
        sips = driver.health.counter("sips"),
        commands = driver.health.counter("commands"),
        deadman_stops = driver.health.counter("deadman_stops"),
        reconnects = driver.health.counter("reconnects"),
        odometry_saves = saves,
        max_save_us,
        "motor-command stopped"
    );
    Ok(())
}

impl Driver<'_> {
    /// One connection: open, handshake, run the loop. Returns why it ended and whether status
    /// packets flowed.
    fn session(&mut self, path: &Path) -> (LinkError, bool) {
        let mut port = match device::open(path, self.cfg.baud_rate) {
            Ok(p) => p,
            Err(e) => return (e, false),
        };
        let shutdown = self.ctx.shutdown().clone();
        let identity = match device::handshake(
            &mut port,
            self.cfg.sync_timeout(),
            self.cfg.sync_attempts,
            &mut self.health,
            &shutdown,
        ) {
            Ok(id) => id,
            Err(e) => return (e, false),
        };
        tracing::info!(port = port.name(), name = %identity.name, class = %identity.class,
            subclass = %identity.subclass, "base connected");
        let mut sips = 0;
        let why = match port
            .send(&Command::Open)
            .and_then(|()| port.send(&Command::Enable(true)))
        {
            Ok(()) => self.drive(&mut port, &mut sips),
            Err(e) => e,
        };
        // Whatever ended the connection, the base must not keep the last command.
        let _ = port.stop_base();
        if matches!(why, LinkError::Shutdown) {
            tracing::info!(
                port = port.name(),
                "base stopped, motors disabled, connection closed"
            );
        }
        (why, sips > 0)
    }

    /// The loop of one connection (see the crate documentation).
    fn drive(&mut self, port: &mut Port, sips: &mut u64) -> LinkError {
        let cfg = self.cfg;
        let waitset = match self.ctx.waitset() {
            Ok(w) => w,
            Err(e) => return e.into(),
        };
        let Some(readiness) = port.readiness() else {
            return port.closed().into();
        };
        let attach = |what: &str, e: &dyn std::fmt::Debug| {
            LinkError::Wait(format!("attaching {what}: {e:?}"))
        };
        let _command_guard = match waitset.attach_notification(self.commands.listener()) {
            Ok(g) => g,
            Err(e) => return attach(self.commands.service(), &e),
        };
        let port_guard = match waitset.attach_notification(&readiness) {
            Ok(g) => g,
            Err(e) => return attach(port.name(), &e),
        };
        let _cycle_guard = match waitset.attach_interval(cfg.cycle()) {
            Ok(g) => g,
            Err(e) => return attach("the cycle interval", &e),
        };
        let mut decoder = HostDecoder::new();
        // A new connection starts stopped and continues the odom frame of the last SIP.
        self.ctx.tap_event(clock::now_ns(), CONNECTED_EVENT, &[]);
        self.base.connected();
        let mut buf = vec![0u8; 4096];
        let mut last_sip = Instant::now();
        let mut last_pulse = Instant::now();
        let mut bad_in_row = 0u32;
        let shutdown = self.ctx.shutdown().clone();
        loop {
            let now_ns = clock::now_ns();
            // Wake exactly when the command in force expires.
            let timeout = self
                .base
                .expires_in_ns(now_ns)
                .map_or(cfg.cycle(), |ns| Duration::from_nanos(ns).min(cfg.cycle()))
                .max(Duration::from_micros(200));
            let mut readable = false;
            if let Err(e) = wait_once(&waitset, timeout, |id| {
                readable |= id.has_event_from(&port_guard)
            }) {
                return e.into();
            }
            if shutdown.requested() {
                return LinkError::Shutdown;
            }

            // Status packets.
            if readable {
                let n = match port.read(&mut buf) {
                    Ok(n) => n,
                    Err(e) => return e.into(),
                };
                let rx_ns = clock::now_ns();
                self.ctx.tap_event(rx_ns, SERIAL_EVENT, &buf[..n]);
                decoder.push(&buf[..n]);
                while let Some(packet) = decoder.next_packet() {
                    match packet {
                        Ok(ServerPacket::Sip(sip)) => {
                            let odometry = match self.base.on_sip(rx_ns, &sip) {
                                Ok(o) => o,
                                Err(why) => {
                                    // A valid checksum around what no base can do: never
                                    // published; in a row, the link is reopened.
                                    self.health.count("implausible_sips", 1);
                                    let total = self.health.counter("implausible_sips");
                                    if total.is_power_of_two() {
                                        tracing::warn!(reason = %why, total,
                                            left_mm_s = sip.left_vel_mm_s,
                                            right_mm_s = sip.right_vel_mm_s,
                                            x_mm = sip.x_mm, y_mm = sip.y_mm,
                                            theta = sip.theta,
                                            "implausible status packet dropped");
                                    }
                                    self.health.set_state(
                                        ProcessState::Degraded,
                                        &format!("implausible status packet: {why}"),
                                    );
                                    bad_in_row += 1;
                                    if bad_in_row >= cfg.max_bad_packets_in_row {
                                        return LinkError::Garbage {
                                            port: port.name().to_owned(),
                                            count: bad_in_row,
                                        };
                                    }
                                    continue;
                                }
                            };
                            if let Err(e) = self.odometry.send(|s| odometry.fill(s)) {
                                return e.into();
                            }
                            if let Some(c) = self.base.continuity() {
                                self.continuity.offer(c);
                            }
                            *sips += 1;
                            if *sips == 1 {
                                tracing::info!("status packets flowing");
                            }
                            if *sips == 1 || bad_in_row > 0 {
                                self.health.set_state(ProcessState::Running, "");
                            }
                            self.health.count("sips", 1);
                            bad_in_row = 0;
                            last_sip = Instant::now();
                        }
                        Ok(other) => tracing::debug!(?other, "packet ignored"),
                        Err(e) => {
                            self.health.count("bad_frames", 1);
                            let total = self.health.counter("bad_frames");
                            if total.is_power_of_two() {
                                tracing::warn!(reason = %e, total, "bad packet dropped");
                            }
                            bad_in_row += 1;
                            if bad_in_row >= cfg.max_bad_packets_in_row {
                                return LinkError::Garbage {
                                    port: port.name().to_owned(),
                                    count: bad_in_row,
                                };
                            }
                        }
                    }
                }
            }

            // Commands, drained on every wake (that also consumes their notification).
            if let Err(e) =
                take_commands(self.ctx, &self.commands, &mut self.base, &mut self.health)
            {
                return e.into();
            }
            self.health
                .set_counter("bad_commands", self.commands.invalid());

            // The velocities: every cycle, at once on news.
            let now_ns = clock::now_ns();
            self.ctx.tap_event(now_ns, DRIVE_EVENT, &[]);
            let drive = self.base.drive(now_ns);
            if drive.stopped_now {
                self.health.count("deadman_stops", 1);
                tracing::warn!(
                    total = self.health.counter("deadman_stops"),
                    "command expired: deadman stop"
                );
            }
            if drive.send {
                if let Err(e) = velocity_commands(drive.v_mps, drive.w_radps)
                    .iter()
                    .try_for_each(|c| port.send(c))
                {
                    return e;
                }
                let written_ns = clock::now_ns();
                if drive.completes_a_chain()
                    && let Err(e) = self.applied.send(|a| {
                        drive.fill_applied(a, written_ns);
                    })
                {
                    return e.into();
                }
            }
            if last_pulse.elapsed() >= cfg.pulse() {
                if let Err(e) = port.send(&Command::Pulse) {
                    return e;
                }
                last_pulse = Instant::now();
            }

            if last_sip.elapsed() > cfg.sip_timeout() {
                return LinkError::Timeout {
                    port: port.name().to_owned(),
                    ms: cfg.sip_timeout_ms,
                };
            }
            if let Err(e) = self.health.tick() {
                return e.into();
            }
        }
    }

    /// Sleeps `delay` in heartbeat-sized steps, so the process stays visibly alive and
    /// stoppable; commands that arrive meanwhile are drained and never obeyed later.
    fn pause(&mut self, delay: Duration) -> anyhow::Result<()> {
        let end = Instant::now() + delay;
        let shutdown = self.ctx.shutdown().clone();
        while !shutdown.requested() {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            std::thread::sleep(left.min(Duration::from_millis(20)));
            while self.commands.receive()?.is_some() {
                self.health.count("commands", 1);
            }
            self.health.tick()?;
        }
        Ok(())
    }
}

/// Hands every received command to the step; the newest counts.
fn take_commands(
    ctx: &Context,
    commands: &Subscriber<MotorCommand>,
    base: &mut BaseControl,
    health: &mut Health,
) -> Result<(), runtime::Error> {
    while let Some(c) = commands.receive()? {
        let received_ns = clock::now_ns();
        ctx.tap_input(received_ns, c.payload());
        health.count("commands", 1);
        match base.on_command(received_ns, c.payload()) {
            Accepted::Yes => {}
            Accepted::Clamped => health.count("clamped_commands", 1),
            Accepted::Expired => health.count("expired_commands", 1),
        }
    }
    Ok(())
}
