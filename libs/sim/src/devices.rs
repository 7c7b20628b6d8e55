//! The simulated devices at their wire boundary: a SCIP 2.0 laser and a P2OS base.
//!
//! Pure state machines: bytes from the host in, bytes to the host out, time passed in (simulated
//! seconds since the start). `robot-sim` moves their bytes over pseudo-terminals and calls
//! [`LaserDevice::on_scan`] and [`BaseDevice::sip`] on its real-time schedule; the codecs are
//! the device side of `protocols`, so the drivers meet exactly the bytes a real sensor sends.

use crate::config::{BaseConfig, LidarConfig};
use crate::sim::OdometryReading;
use geometry::Pose2;
use protocols::p2os::{self, Command as BaseCommand, RobotIdentity, StandardSip};
use protocols::scip::{
    self, Command, ContinuousScan, IncomingCommand, ScanMode, SensorParameters, SensorState,
    Status, TimeMode, VersionInfo, device,
};

/// The simulated Hokuyo: `VV`, `PP`, `II`, `BM`, `QT`, `RS`, `TM0/1/2`, `SCIP2.0`, `MD`/`MS`
/// streams and `GD`/`GS` single scans, with a 24-bit millisecond clock.
///
/// Time-adjust mode as the SCIP 2.0 spec has it: `TM0` enters it and switches the laser off
/// (stopping any stream), `TM1` answers the clock only in it, `TM2` leaves it; while in it,
/// every other command is refused with [`Status::REFUSED_IN_TIME_MODE`]. A host that left the
/// sensor in this mode finds it so on its next connection.
#[derive(Debug)]
pub struct LaserDevice {
    decoder: scip::CommandDecoder,
    params: SensorParameters,
    laser_on: bool,
    time_adjust: bool,
    stream: Option<ContinuousScan>,
    /// `GD`/`GS` lines waiting for the next complete scan.
    single: Vec<Vec<u8>>,
    /// The sensor clock starts at an arbitrary value, as a real one does.
    clock_offset_ms: u32,
    out: Vec<u8>,
    codes: Vec<u32>,
    /// Command lines that were not understood.
    pub unknown_commands: u64,
}

impl LaserDevice {
    /// The sensor clock's start of a run: an arbitrary value, different per seed, as a real
    /// sensor's is.
    pub fn clock_offset_ms(seed: u64) -> u32 {
        (seed.wrapping_mul(2_654_435_761) % u64::from(1u32 << 23)) as u32
    }

    pub fn new(cfg: &LidarConfig, clock_offset_ms: u32) -> LaserDevice {
        let res = cfg.steps_per_rev;
        // Beam i is step i: AMIN is 0, and the front step is where the angle is zero.
        let front = cfg.front_beam();
        LaserDevice {
            decoder: scip::CommandDecoder::new(),
            params: SensorParameters {
                model: "UTM-30LX(sim)".into(),
                min_range_mm: (cfg.min_range * 1000.0).round() as u32,
                max_range_mm: (cfg.max_range * 1000.0).round() as u32,
                steps_per_revolution: res,
                first_step: 0,
                last_step: cfg.beams.saturating_sub(1) as u32,
                front_step: front,
                scan_rpm: (60.0 / cfg.scan_period_s).round() as u32,
            },
            laser_on: false,
            time_adjust: false,
            stream: None,
            single: Vec::new(),
            clock_offset_ms,
            out: Vec::new(),
            codes: Vec::new(),
            unknown_commands: 0,
        }
    }

    pub fn parameters(&self) -> &SensorParameters {
        &self.params
    }

    /// The sensor clock at simulated time `t_s`.
    pub fn timestamp_ms(&self, t_s: f64) -> u32 {
        let ms = (t_s.max(0.0) * 1000.0) as u64 + u64::from(self.clock_offset_ms);
        (ms % u64::from(scip::TIMESTAMP_MODULUS)) as u32
    }

    /// Bytes from the host.
    pub fn receive(&mut self, bytes: &[u8], now_s: f64) {
        self.decoder.push(bytes);
        while let Some(cmd) = self.decoder.next_command() {
            self.handle(cmd, now_s);
        }
    }

    fn reply(&mut self, bytes: Vec<u8>) {
        self.out.extend_from_slice(&bytes);
    }

    /// Whether the sensor is in time-adjust mode (between `TM0` and `TM2`).
    pub fn in_time_adjust_mode(&self) -> bool {
        self.time_adjust
    }

    fn laser_off(&mut self) {
        self.laser_on = false;
        self.stream = None;
        self.single.clear();
    }

    fn handle(&mut self, cmd: IncomingCommand, now_s: f64) {
        let echo = cmd.line;
        let request = match cmd.request {
            Ok(r) => r,
            Err(e) => {
                self.unknown_commands += 1;
                self.reply(device::status_reply(&echo, Status::refusing(&e)));
                return;
            }
        };
        if self.time_adjust && !matches!(request.command, Command::Time(_)) {
            self.reply(device::status_reply(&echo, Status::REFUSED_IN_TIME_MODE));
            return;
        }
        let encoded = match request.command {
            Command::Scip20 => Ok(device::status_reply(&echo, Status::ALREADY_SCIP2)),
            Command::Version => device::version_reply(
                &echo,
                &VersionInfo {
                    vendor: "door-pass robot-sim".into(),
                    product: "UTM-30LX (simulated)".into(),
                    firmware: env!("CARGO_PKG_VERSION").into(),
                    protocol: "SCIP 2.0".into(),
                    serial: "SIM00001".into(),
                },
            ),
            Command::Parameters => device::parameters_reply(&echo, &self.params),
            Command::State => {
                let state = SensorState {
                    model: self.params.model.clone(),
                    laser: if self.laser_on { "ON" } else { "OFF" }.into(),
                    scan_speed: format!("{}[rpm]", self.params.scan_rpm),
                    measurement_mode: "Measuring by Normal Mode".into(),
                    bit_rate: "USB only".into(),
                    time: format!("{:06X}", self.timestamp_ms(now_s)),
                    status: "Stable 000 no error.".into(),
                };
                device::state_reply(&echo, &state)
            }
            Command::LaserOn => {
                let status = if self.laser_on {
                    Status::ALREADY_ON
                } else {
                    Status::OK
                };
                self.laser_on = true;
                Ok(device::status_reply(&echo, status))
            }
            Command::LaserOff | Command::Reset => {
                self.laser_off();
                Ok(device::status_reply(&echo, Status::OK))
            }
            Command::Time(mode) => Ok(match (mode, self.time_adjust) {
                (TimeMode::Enter, true) => {
                    device::status_reply(&echo, Status::ALREADY_IN_TIME_MODE)
                }
                (TimeMode::Enter, false) => {
                    self.time_adjust = true;
                    self.laser_off();
                    device::status_reply(&echo, Status::OK)
                }
                (TimeMode::Read, true) => device::time_reply(&echo, self.timestamp_ms(now_s)),
                (TimeMode::Read, false) => device::status_reply(&echo, Status::TIME_MODE_OFF),
                (TimeMode::Leave, true) => {
                    self.time_adjust = false;
                    device::status_reply(&echo, Status::OK)
                }
                (TimeMode::Leave, false) => device::status_reply(&echo, Status::NOT_IN_TIME_MODE),
            }),
            Command::Scan(scan) => {
                if scan.end_step as u32 > self.params.last_step || scan.start_step > scan.end_step {
                    // The sensor's "end step out of range" error.
                    Ok(device::status_reply(&echo, Status(*b"04")))
                } else {
                    match scan.mode {
                        ScanMode::Continuous { .. } => match ContinuousScan::start(&echo) {
                            Ok((stream, ack)) => {
                                // MD/MS switch the laser on by themselves.
                                self.laser_on = true;
                                self.stream = Some(stream);
                                Ok(ack)
                            }
                            Err(e) => Err(e),
                        },
                        ScanMode::Single => {
                            if self.laser_on {
                                self.single.push(echo.clone());
                                return;
                            }
                            // GD with the laser off: status "10" (laser is off).
                            Ok(device::status_reply(&echo, Status(*b"10")))
                        }
                    }
                }
            }
        };
        match encoded {
            Ok(bytes) => self.reply(bytes),
            Err(_) => {
                self.unknown_commands += 1;
                self.reply(device::status_reply(&echo, Status::UNKNOWN_COMMAND));
            }
        }
    }

    /// True when a scan would be sent: the laser is on and a stream or a single scan waits.
    pub fn wants_scan(&self) -> bool {
        self.laser_on && (self.stream.is_some() || !self.single.is_empty())
    }

    /// One complete scan measured from `t0_s` (beam ranges in metres, 0 = no return).
    pub fn on_scan(&mut self, t0_s: f64, ranges_m: &[f64]) {
        if !self.laser_on {
            return;
        }
        let stamp = self.timestamp_ms(t0_s);
        let (min, max) = (self.params.min_range_mm, self.params.max_range_mm);
        if let Some(mut stream) = self.stream.take() {
            let req = *stream.request();
            select_codes(&req, ranges_m, min, max, &mut self.codes);
            if let Ok(Some(frame)) = stream.on_scan(stamp, &self.codes) {
                self.out.extend_from_slice(&frame);
            }
            if !stream.is_finished() {
                self.stream = Some(stream);
            }
        }
        for echo in std::mem::take(&mut self.single) {
            let Ok(request) = scip::Request::parse(&echo) else {
                continue;
            };
            let Command::Scan(req) = request.command else {
                continue;
            };
            select_codes(&req, ranges_m, min, max, &mut self.codes);
            if let Ok(bytes) = device::single_scan_reply(&echo, stamp, &self.codes) {
                self.out.extend_from_slice(&bytes);
            }
        }
    }

    /// Takes the bytes to send to the host.
    pub fn take_output(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.out)
    }
}

/// The range codes of a request: steps `start..=end`, `cluster` steps merged into their nearest
/// return (as the sensor does), millimetres clamped to the encoding; 0 = no return (a code below
/// DMIN, which the host reads as an error code).
fn select_codes(req: &scip::ScanRequest, ranges_m: &[f64], min: u32, max: u32, out: &mut Vec<u32>) {
    out.clear();
    let cluster = usize::from(req.cluster.max(1));
    let start = usize::from(req.start_step);
    let end = usize::from(req.end_step).min(ranges_m.len().saturating_sub(1));
    let top = req.encoding.max_value();
    let mut i = start;
    while i <= end && out.len() < req.points() {
        let group = &ranges_m[i..(i + cluster).min(end + 1)];
        let nearest = group
            .iter()
            .filter(|r| **r > 0.0)
            .fold(f64::INFINITY, |m, r| m.min(*r));
        let code = if nearest.is_finite() {
            let mm = (nearest * 1000.0).round() as u32;
            if mm < min || mm > max { 0 } else { mm.min(top) }
        } else {
            0
        };
        out.push(code);
        i += cluster;
    }
    out.resize(req.points(), 0);
}

/// What the base does with the commands it received.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelCommand {
    pub left_mps: f64,
    pub right_mps: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Link {
    /// Waiting for SYNC0, SYNC1, SYNC2 (the index of the next one).
    Sync(u8),
    /// Handshake done, waiting for OPEN.
    Ready,
    Open,
}

/// The simulated Pioneer: SYNC handshake, OPEN/CLOSE, ENABLE, VEL/RVEL/VEL2/STOP/E_STOP and
/// PULSE, a standard SIP every 100 ms from the drifting odometry, and the base's watchdog
/// (no command for [`BaseDevice::WATCHDOG_S`]: the wheels stop). Its counters run on across
/// connections, or restart at the origin on every OPEN ([`BaseDevice::resetting_odometry`]).
#[derive(Debug)]
pub struct BaseDevice {
    decoder: p2os::CommandDecoder,
    link: Link,
    motors_enabled: bool,
    vel_mps: f64,
    rot_radps: f64,
    wheels: Option<(f64, f64)>,
    wheelbase_m: f64,
    last_command_s: f64,
    watchdog_tripped: bool,
    resets_on_open: bool,
    /// The odometry pose the counters count from; `None`: take the next SIP's (just opened).
    origin: Option<Pose2>,
    out: Vec<u8>,
    pub bad_packets: u64,
    /// The fraction of SIPs sent with nonsense content, and the draws that pick and fill them.
    nonsense: Option<(f64, rand_chacha::ChaCha8Rng)>,
    /// SIPs sent with nonsense content so far.
    pub nonsense_sips: u64,
}

impl BaseDevice {
    pub const WATCHDOG_S: f64 = 2.0;
    /// A fully charged 12 V lead-acid pack, as the simulated base reports it.
    pub const BATTERY_V: f64 = 12.8;
    /// Pioneer 2/3 `Vel2Divisor`: VEL2 units are 20 mm/s.
    const VEL2_DIVISOR_MPS: f64 = 0.020;

    pub fn new(cfg: &BaseConfig) -> BaseDevice {
        BaseDevice {
            decoder: p2os::CommandDecoder::new(),
            link: Link::Sync(0),
            motors_enabled: false,
            vel_mps: 0.0,
            rot_radps: 0.0,
            wheels: None,
            wheelbase_m: cfg.wheelbase,
            last_command_s: 0.0,
            watchdog_tripped: false,
            resets_on_open: false,
            origin: Some(Pose2::IDENTITY),
            out: Vec::new(),
            bad_packets: 0,
            nonsense: None,
            nonsense_sips: 0,
        }
    }

    /// A base that restarts its counters at (0, 0, 0) on every OPEN (`on`), as one that
    /// rebooted would, or keeps them running (the default).
    pub fn resetting_odometry(mut self, on: bool) -> BaseDevice {
        self.resets_on_open = on;
        self
    }

    /// A base whose firmware is confused: a fraction `rate` of its SIPs carry random counters
    /// and wheel speeds in a well-formed packet (a valid checksum), drawn from `seed`.
    pub fn sending_nonsense(mut self, rate: f64, seed: u64) -> BaseDevice {
        use rand::SeedableRng as _;
        self.nonsense = (rate > 0.0).then(|| (rate, rand_chacha::ChaCha8Rng::seed_from_u64(seed)));
        self
    }

    pub fn is_open(&self) -> bool {
        self.link == Link::Open
    }

    pub fn motors_enabled(&self) -> bool {
        self.motors_enabled
    }

    pub fn watchdog_tripped(&self) -> bool {
        self.watchdog_tripped
    }

    /// Bytes from the host.
    pub fn receive(&mut self, bytes: &[u8], now_s: f64) {
        self.decoder.push(bytes);
        while let Some(packet) = self.decoder.next_command() {
            match packet {
                Ok(cmd) => self.handle(cmd, now_s),
                Err(_) => self.bad_packets += 1,
            }
        }
    }

    fn handle(&mut self, cmd: BaseCommand, now_s: f64) {
        match self.link {
            Link::Sync(step) => {
                let expected = match step {
                    0 => BaseCommand::Sync0,
                    1 => BaseCommand::Sync1,
                    _ => BaseCommand::Sync2,
                };
                if cmd == expected {
                    if let Ok(echo) = p2os::encode_sync_echo(step) {
                        self.out.extend_from_slice(&echo);
                    }
                    if step == 2 {
                        let id = RobotIdentity {
                            name: "sim-pioneer".into(),
                            class: "Pioneer".into(),
                            subclass: "P3DX-SH".into(),
                        };
                        if let Ok(bytes) = id.encode() {
                            self.out.extend_from_slice(&bytes);
                        }
                        self.link = Link::Ready;
                    } else {
                        self.link = Link::Sync(step + 1);
                    }
                } else if cmd == BaseCommand::Sync0 {
                    // A host restarting the handshake.
                    if let Ok(echo) = p2os::encode_sync_echo(0) {
                        self.out.extend_from_slice(&echo);
                    }
                    self.link = Link::Sync(1);
                }
            }
            Link::Ready | Link::Open => {
                self.last_command_s = now_s;
                self.watchdog_tripped = false;
                match cmd.as_connected() {
                    BaseCommand::Open => {
                        self.link = Link::Open;
                        if self.resets_on_open {
                            self.origin = None;
                        }
                    }
                    BaseCommand::Close => self.close(),
                    BaseCommand::Enable(on) => {
                        self.motors_enabled = on;
                        if !on {
                            self.stop();
                        }
                    }
                    BaseCommand::Vel(mm_s) => {
                        self.vel_mps = f64::from(mm_s) / 1000.0;
                        self.wheels = None;
                    }
                    BaseCommand::RotVel(deg_s) => {
                        self.rot_radps = f64::from(deg_s).to_radians();
                        self.wheels = None;
                    }
                    BaseCommand::Vel2 { left, right } => {
                        self.wheels = Some((
                            f64::from(left) * Self::VEL2_DIVISOR_MPS,
                            f64::from(right) * Self::VEL2_DIVISOR_MPS,
                        ));
                    }
                    BaseCommand::Stop | BaseCommand::EStop => self.stop(),
                    _ => {}
                }
            }
        }
    }

    fn stop(&mut self) {
        self.vel_mps = 0.0;
        self.rot_radps = 0.0;
        self.wheels = None;
    }

    fn close(&mut self) {
        self.stop();
        self.motors_enabled = false;
        self.link = Link::Sync(0);
    }

    /// The host vanished (port closed): the base stops and waits for a new handshake.
    pub fn disconnect(&mut self) {
        self.close();
        self.decoder = p2os::CommandDecoder::new();
    }

    /// The wheel speeds the base drives at `now_s`: zero unless open with motors enabled and a
    /// command newer than the watchdog time.
    pub fn wheel_command(&mut self, now_s: f64) -> WheelCommand {
        if self.link == Link::Open && now_s - self.last_command_s > Self::WATCHDOG_S {
            if !self.watchdog_tripped
                && (self.vel_mps != 0.0 || self.rot_radps != 0.0 || self.wheels.is_some())
            {
                self.watchdog_tripped = true;
            }
            self.stop();
        }
        if self.link != Link::Open || !self.motors_enabled {
            return WheelCommand {
                left_mps: 0.0,
                right_mps: 0.0,
            };
        }
        let (left_mps, right_mps) = self.wheels.unwrap_or_else(|| {
            let half = self.rot_radps * self.wheelbase_m / 2.0;
            (self.vel_mps - half, self.vel_mps + half)
        });
        WheelCommand {
            left_mps,
            right_mps,
        }
    }

    /// The standard SIP of the current odometry, when the server is open.
    pub fn sip(&mut self, odom: &OdometryReading, stalled: bool, battery_v: f64) {
        if self.link != Link::Open {
            return;
        }
        let units_per_rad = f64::from(p2os::THETA_UNITS_PER_REV) / std::f64::consts::TAU;
        let origin = *self.origin.get_or_insert(odom.pose);
        let counted = origin.relative(&odom.pose);
        let mut sip = StandardSip {
            moving: odom.left_wheel != 0.0 || odom.right_wheel != 0.0,
            x_mm: p2os::wrap_position_mm((counted.x * 1000.0).round() as i64),
            y_mm: p2os::wrap_position_mm((counted.y * 1000.0).round() as i64),
            theta: p2os::wrap_theta((counted.theta * units_per_rad).round() as i64),
            left_vel_mm_s: (odom.left_wheel * 1000.0).round() as i16,
            right_vel_mm_s: (odom.right_wheel * 1000.0).round() as i16,
            battery_dv: (battery_v * 10.0).round().clamp(0.0, 255.0) as u8,
            left_stall: stalled,
            right_stall: stalled,
            flags: if self.motors_enabled {
                p2os::FLAG_MOTORS_ENABLED
            } else {
                0
            },
            ..StandardSip::default()
        };
        if let Some((rate, rng)) = &mut self.nonsense {
            use rand::Rng as _;
            if rng.random_bool(*rate) {
                sip.x_mm = p2os::wrap_position_mm(rng.random::<i64>());
                sip.y_mm = p2os::wrap_position_mm(rng.random::<i64>());
                sip.theta = p2os::wrap_theta(rng.random::<i64>());
                sip.left_vel_mm_s = rng.random();
                sip.right_vel_mm_s = rng.random();
                self.nonsense_sips += 1;
            }
        }
        if let Ok(bytes) = sip.encode() {
            self.out.extend_from_slice(&bytes);
        }
    }

    pub fn take_output(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocols::p2os::{HostDecoder, ServerPacket};
    use protocols::scip::{Reply, ReplyDecoder, Request};
    use std::f64::consts::FRAC_PI_2;

    fn sync(base: &mut BaseDevice) {
        for c in [
            BaseCommand::Sync0,
            BaseCommand::Sync1,
            BaseCommand::Sync2,
            BaseCommand::Open,
            BaseCommand::Enable(true),
        ] {
            base.receive(&c.encode().unwrap(), 0.0);
        }
    }

    #[test]
    fn base_handshake_then_velocity_then_watchdog() {
        let mut base = BaseDevice::new(&BaseConfig::default());
        assert_eq!(base.wheel_command(0.0).left_mps, 0.0);
        sync(&mut base);
        let mut host = HostDecoder::new();
        host.push(&base.take_output());
        let packets: Vec<_> = std::iter::from_fn(|| host.next_packet())
            .map(Result::unwrap)
            .collect();
        assert_eq!(packets[0], ServerPacket::SyncEcho(0));
        assert_eq!(packets[1], ServerPacket::SyncEcho(1));
        assert!(matches!(&packets[2], ServerPacket::Identity(id) if id.class == "Pioneer"));
        assert!(base.is_open() && base.motors_enabled());

        base.receive(&BaseCommand::Vel(300).encode().unwrap(), 0.5);
        base.receive(&BaseCommand::RotVel(0).encode().unwrap(), 0.5);
        let w = base.wheel_command(1.0);
        assert!((w.left_mps - 0.3).abs() < 1e-9 && (w.right_mps - 0.3).abs() < 1e-9);
        // No command for more than 2 s: the base's own watchdog stops it.
        let w = base.wheel_command(2.6);
        assert_eq!((w.left_mps, w.right_mps), (0.0, 0.0));
        assert!(base.watchdog_tripped());

        base.receive(
            &BaseCommand::Vel2 { left: 5, right: -5 }.encode().unwrap(),
            3.0,
        );
        let w = base.wheel_command(3.0);
        assert!((w.left_mps - 0.1).abs() < 1e-9 && (w.right_mps + 0.1).abs() < 1e-9);
        base.receive(&BaseCommand::Close.encode().unwrap(), 3.1);
        assert!(!base.is_open());
        assert_eq!(base.wheel_command(3.1).left_mps, 0.0);
    }

    #[test]
    fn a_resetting_base_counts_from_where_it_was_opened() {
        let reading = |x: f64, y: f64, theta: f64| OdometryReading {
            t_s: 0.0,
            pose: Pose2::new(x, y, theta),
            v: 0.0,
            w: 0.0,
            left_wheel: 0.0,
            right_wheel: 0.0,
        };
        let sips = |bytes: &[u8]| {
            let mut host = HostDecoder::new();
            host.push(bytes);
            std::iter::from_fn(|| host.next_packet())
                .filter_map(|p| match p {
                    Ok(ServerPacket::Sip(s)) => Some((s.x_mm, s.y_mm, s.theta)),
                    _ => None,
                })
                .collect::<Vec<_>>()
        };
        // Opened at (2, 1) heading a quarter turn, then 0.1 m ahead: the counters read the
        // origin, then 100 mm along their own x. Reopened there: the origin again.
        let run = |mut b: BaseDevice| {
            sync(&mut b);
            b.take_output();
            b.sip(&reading(2.0, 1.0, FRAC_PI_2), false, 12.0);
            b.sip(&reading(2.0, 1.1, FRAC_PI_2), false, 12.0);
            let mut out = b.take_output();
            b.receive(&BaseCommand::Close.encode().unwrap(), 0.0);
            sync(&mut b);
            b.take_output();
            b.sip(&reading(2.0, 1.1, FRAC_PI_2), false, 12.0);
            out.extend(b.take_output());
            sips(&out)
        };
        let cfg = BaseConfig::default();
        assert_eq!(
            run(BaseDevice::new(&cfg).resetting_odometry(true)),
            [(0, 0, 0), (100, 0, 0), (0, 0, 0)]
        );
        // A base that keeps its counters reports the pose it dead-reckons.
        assert_eq!(
            run(BaseDevice::new(&cfg)),
            [(2000, 1000, 1024), (2000, 1100, 1024), (2000, 1100, 1024)]
        );
    }

    #[test]
    fn base_ignores_commands_before_the_handshake() {
        let mut base = BaseDevice::new(&BaseConfig::default());
        base.receive(&BaseCommand::Enable(true).encode().unwrap(), 0.0);
        base.receive(&BaseCommand::Vel(500).encode().unwrap(), 0.0);
        assert_eq!(base.wheel_command(0.1).left_mps, 0.0);
        base.receive(&[0xFA, 0xFB, 0x03, 0x00, 0x00, 0x01], 0.0); // bad checksum
        assert_eq!(base.bad_packets, 1);
    }

    #[test]
    fn pp_geometry_matches_the_beams_cast() {
        // The angles a driver computes from PP, (step - AFRT) * 360 / ARES, are the angles
        // the simulator casts its beams at, for any steps_per_rev the config accepts (the
        // last: a URG-04LX, AMIN 44 and AFRT 384 of 1024, (44 - 384) * 360 / 1024 degrees).
        for (steps_per_rev, beams, first) in [
            (1440, 1081, -135.0),
            (720, 541, -135.0),
            (1024, 682, -119.531_25),
        ] {
            let cfg = LidarConfig {
                steps_per_rev,
                beams,
                first_angle_deg: first,
                ..LidarConfig::default()
            };
            let p = LaserDevice::new(&cfg, 0).parameters().clone();
            assert_eq!(p.steps_per_revolution, steps_per_rev);
            assert_eq!(p.last_step - p.first_step + 1, beams as u32);
            for i in [0, beams / 2, beams - 1] {
                let step = p.first_step + i as u32;
                let from_pp = (f64::from(step) - f64::from(p.front_step)) * std::f64::consts::TAU
                    / f64::from(p.steps_per_revolution);
                assert!(
                    (from_pp - cfg.beam_angle_rad(i)).abs() < 1e-12,
                    "{steps_per_rev} steps, beam {i}"
                );
            }
        }
    }

    fn say(laser: &mut LaserDevice, line: &[u8]) -> Vec<u8> {
        laser.receive(line, 0.0);
        laser.take_output()
    }

    /// A bad tag is refused as a sensor does: "0G" when longer than 16 characters, "0H" for a
    /// character outside the spec's set (sums by hand: 0x77 -> 'g', 0x78 -> 'h'); any other
    /// line it cannot parse is "0E".
    #[test]
    fn bad_tags_and_unknown_lines_get_the_spec_statuses() {
        let cfg = LidarConfig::default();
        let mut laser = LaserDevice::new(&cfg, 4096);
        let l = &mut laser;
        assert_eq!(
            say(l, b"BM;01234567890123456\n"),
            b"BM;01234567890123456\n0Gg\n\n"
        );
        assert_eq!(say(l, b"BM;a-b\n"), b"BM;a-b\n0Hh\n\n");
        assert_eq!(say(l, b"XX\n"), b"XX\n0Ee\n\n");
        assert_eq!(l.unknown_commands, 3);
        assert_eq!(say(l, b"BM;a.b\n"), b"BM;a.b\n00P\n\n");
    }

    #[test]
    fn time_adjust_mode_refuses_other_commands_until_tm2() {
        let cfg = LidarConfig::default();
        let mut laser = LaserDevice::new(&cfg, 4096);
        let l = &mut laser;
        // Outside the mode: TM2 and TM1 are refused with their own statuses (sums by hand:
        // "03" 0x63 -> 'S', "04" 0x64 -> 'T'), and an MD stream starts.
        assert_eq!(say(l, b"TM2\n"), b"TM2\n03S\n\n");
        assert_eq!(say(l, b"TM1\n"), b"TM1\n04T\n\n");
        assert_eq!(say(l, b"MD0000000101000\n"), b"MD0000000101000\n00P\n\n");
        assert!(l.wants_scan());
        // TM0 enters the mode and stops the stream; TM0 again is "02" (0x62 -> 'R').
        assert_eq!(say(l, b"TM0\n"), b"TM0\n00P\n\n");
        assert!(l.in_time_adjust_mode() && !l.wants_scan());
        assert_eq!(say(l, b"TM0\n"), b"TM0\n02R\n\n");
        // In the mode TM1 gives the clock (4096 ms at t = 0 -> "0100", sum '1') and everything
        // else is refused with "0E" (0x75 -> 'e').
        assert_eq!(say(l, b"TM1;a\n"), b"TM1;a\n00P\n01001\n\n");
        for line in [
            "QT",
            "SCIP2.0",
            "VV",
            "PP",
            "BM",
            "RS",
            "MD0000000101000",
            "XX",
        ] {
            assert_eq!(
                say(l, format!("{line}\n").as_bytes()),
                format!("{line}\n0Ee\n\n").as_bytes(),
                "{line}"
            );
        }
        assert!(!l.wants_scan());
        // TM2 leaves it; commands work again.
        assert_eq!(say(l, b"TM2\n"), b"TM2\n00P\n\n");
        assert!(!l.in_time_adjust_mode());
        assert_eq!(say(l, b"QT\n"), b"QT\n00P\n\n");
        assert_eq!(say(l, b"TM2\n"), b"TM2\n03S\n\n");
    }

    #[test]
    fn laser_clusters_keep_the_nearest_return_and_gd_needs_the_laser() {
        let cfg = LidarConfig::default();
        let mut laser = LaserDevice::new(&cfg, 0);
        let gd = Request::parse(b"GD0000000402").unwrap();
        let mut host = ReplyDecoder::new();
        host.expect(&gd);
        laser.receive(b"GD0000000402\n", 0.0);
        host.push(&laser.take_output());
        let reply = host.next_reply().unwrap().unwrap();
        assert!(matches!(reply, Reply::Status { status, .. } if status == Status(*b"10")));

        let bm = Request::parse(b"BM").unwrap();
        host.expect(&bm);
        laser.receive(b"BM\n", 0.0);
        host.expect(&gd);
        laser.receive(b"GD0000000402\n", 0.0);
        assert!(laser.wants_scan());
        let mut ranges = vec![0.0; cfg.beams];
        ranges[..5].copy_from_slice(&[1.0, 0.5, 0.0, 9.0, 0.01]);
        laser.on_scan(0.0, &ranges);
        host.push(&laser.take_output());
        let replies: Vec<_> = std::iter::from_fn(|| host.next_reply())
            .map(Result::unwrap)
            .collect();
        let Some(Reply::Scan(scan)) = replies.last() else {
            panic!("{replies:?}")
        };
        // Steps 0-4 in clusters of 2: nearest of (1.0, 0.5), of (none, 9 m beyond DMAX), of (1 cm below DMIN).
        assert_eq!(scan.ranges_mm, vec![500, 0, 0]);
    }
}
