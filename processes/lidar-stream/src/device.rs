//! The serial side: opening the port, the start-up sequence, and one connection's stream.

use protocols::scip::{Command, Reply, ReplyDecoder, Request, ScipError, Status, TimeMode};
use runtime::serial::{Port, PortError};
use runtime::{Health, Shutdown, clock};
use stages::lidar_stream::clock::DeviceClock;
use stages::lidar_stream::{Config, DecodedScan, Frame, FrameError, ScanGeometry, ScanStream};
use std::path::Path;
use std::time::{Duration, Instant};

/// How long one blocking read waits: bounds the reaction to SIGTERM and the heartbeat period.
pub const READ_POLL: Duration = Duration::from_millis(50);

/// Times a start-up command is sent again at once because its reply came corrupted, on top of
/// `startup_attempts` (which count replies that did not come at all): a sensor that answers is
/// there, and on a line with one bad byte in a hundred a 200-byte `PP` reply needs several.
pub const CORRUPT_RETRIES: u32 = 20;

/// Why a connection ended.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Port(#[from] PortError),
    #[error("no reply to {command} from {port} after {attempts} attempts")]
    NoReply {
        port: String,
        command: &'static str,
        attempts: u32,
    },
    #[error("{command} on {port} failed with status {status}")]
    Refused {
        port: String,
        command: &'static str,
        status: Status,
    },
    #[error("{port}: unusable sensor parameters: {reason}")]
    Parameters { port: String, reason: String },
    #[error("nothing decodable from {port} for {ms} ms")]
    Timeout { port: String, ms: u64 },
    #[error("{count} undecodable frames in a row from {port}: garbage stream")]
    Garbage { port: String, count: u32 },
    #[error("{0}")]
    Publish(#[from] runtime::Error),
    #[error("encoding {command}: {source}")]
    Encode {
        command: &'static str,
        #[source]
        source: ScipError,
    },
    #[error("shutdown requested")]
    Shutdown,
}

/// Opens the sensor's port; one read waits at most [`READ_POLL`].
pub fn open(path: &Path, baud_rate: u32) -> Result<Port, LinkError> {
    Ok(Port::open(path, baud_rate, READ_POLL)?)
}

/// What start-up learnt: the stream ready to decode, with its decoder expecting `MD`.
#[derive(Debug)]
pub struct Started {
    pub stream: ScanStream,
}

/// The start-up sequence of a real driver: `QT` (stop any stream, drain), `SCIP2.0`, `TM2`
/// (leave time-adjust mode), `VV`, `PP`, `BM`, then `MD` over `AMIN..AMAX`.
pub fn start(
    port: &mut Port,
    cfg: &Config,
    health: &mut Health,
    shutdown: &Shutdown,
) -> Result<Started, LinkError> {
    let mut link = Transactor {
        port,
        cfg,
        health,
        shutdown,
        decoder: ReplyDecoder::new(),
        buf: vec![0; 8192],
        // A stream left running by a previous session may still be pouring in: its frames
        // are not this connection's bad input.
        count_bad: false,
    };
    // Stop that stream, then drop whatever was already in flight.
    match link.transact(Command::LaserOff, 1) {
        Ok(_) | Err(LinkError::NoReply { .. }) => {}
        Err(e) => return Err(e),
    }
    link.drain(Duration::from_millis(30))?;
    link.port.discard_input();
    link.decoder = ReplyDecoder::new();
    link.count_bad = true;

    let reply = link.transact(Command::Scip20, link.cfg.startup_attempts)?;
    // 0E: already in SCIP 2.0 mode (or in time-adjust mode, which refuses it with 0E too).
    link.require(&reply, "SCIP2.0", &[Status::OK, Status::ALREADY_SCIP2])?;
    // A sensor left in time-adjust mode (TM0 without TM2, by an earlier host) refuses every
    // command but TM with 0E until it gets TM2. Its QT above answered 0E too, but that reply
    // had one attempt and may be lost, so TM2 is sent every time; a sensor not in the mode
    // answers 03. It comes after SCIP2.0, so a SCIP 1.1 sensor has been switched and answers
    // it in SCIP 2.0.
    let reply = link.transact(Command::Time(TimeMode::Leave), link.cfg.startup_attempts)?;
    link.require(&reply, "TM2", &[Status::OK, Status::NOT_IN_TIME_MODE])?;
    match link.transact(Command::Version, link.cfg.startup_attempts)? {
        Reply::Version { info, .. } => tracing::info!(
            port = link.port.name(), vendor = %info.vendor, product = %info.product,
            firmware = %info.firmware, protocol = %info.protocol, serial = %info.serial, "laser identified"
        ),
        other => link.require(&other, "VV", &[Status::OK])?,
    }
    let params = match link.transact(Command::Parameters, link.cfg.startup_attempts)? {
        Reply::Parameters { params, .. } => params,
        other => {
            link.require(&other, "PP", &[])?;
            return Err(LinkError::Parameters {
                port: link.port.name().to_owned(),
                reason: "no parameters".into(),
            });
        }
    };
    let geometry = ScanGeometry::from_parameters(&params).map_err(|e| LinkError::Parameters {
        port: link.port.name().to_owned(),
        reason: e.to_string(),
    })?;
    if u32::from(geometry.last_step) < params.last_step {
        tracing::warn!(
            port = link.port.name(),
            amax = params.last_step,
            used = geometry.last_step,
            "sensor has more steps than a LidarScan holds: the last ones are not read"
        );
    }
    tracing::info!(
        port = link.port.name(), model = %params.model, dmin_mm = params.min_range_mm, dmax_mm = params.max_range_mm,
        ares = params.steps_per_revolution, amin = params.first_step, amax = params.last_step,
        afrt = params.front_step, rpm = params.scan_rpm, beams = geometry.beams(),
        scan_interval = geometry.scan_interval, publish_period_ms = geometry.publish_period_ns() / 1_000_000,
        "laser parameters"
    );
    let reply = link.transact(Command::LaserOn, link.cfg.startup_attempts)?;
    link.require(&reply, "BM", &[Status::OK, Status::ALREADY_ON])?;

    let md = geometry.request();
    let reply = link.transact(md.command, link.cfg.startup_attempts)?;
    match &reply {
        // The acknowledgement was lost but data flows: as good.
        Reply::Scan(_) => {}
        other => link.require(other, "MD", &[Status::OK])?,
    }
    let mut decoder = std::mem::take(&mut link.decoder);
    // The stream's frames must match this request.
    decoder.expect(&md);
    let clock = DeviceClock::new(cfg.clock_window(), cfg.clock_tolerance());
    let mut stream = ScanStream::new(decoder, geometry, clock);
    stream.set_min_valid_fraction(cfg.min_valid_fraction);
    Ok(Started { stream })
}

struct Transactor<'a> {
    port: &'a mut Port,
    cfg: &'a Config,
    health: &'a mut Health,
    shutdown: &'a Shutdown,
    decoder: ReplyDecoder,
    buf: Vec<u8>,
    /// Whether dropped frames count as `bad_frames` (not while the old stream drains).
    count_bad: bool,
}

impl Transactor<'_> {
    /// Sends `command` up to `attempts` times until its verified reply arrives.
    fn transact(&mut self, command: Command, attempts: u32) -> Result<Reply, LinkError> {
        let request = Request::new(command);
        let bytes = request.encode().map_err(|source| LinkError::Encode {
            command: command.name(),
            source,
        })?;
        let mut attempt = 0;
        let mut corrupt = 0;
        while attempt < attempts {
            attempt += 1;
            self.decoder.expect(&request);
            self.port.write_all(&bytes)?;
            let deadline = Instant::now() + self.cfg.reply_timeout();
            let mut ask_again = false;
            while Instant::now() < deadline && !ask_again {
                if self.shutdown.requested() {
                    return Err(LinkError::Shutdown);
                }
                let n = self.port.read(&mut self.buf)?;
                self.decoder.push(&self.buf[..n]);
                while let Some(reply) = self.decoder.next_reply() {
                    match reply {
                        Ok(r) if r.request().command.name() == command.name() => return Ok(r),
                        // Tail of an old stream, a late reply to an earlier attempt.
                        Ok(r) => tracing::debug!(
                            echo = r.request().command.name(),
                            "reply ignored during start-up"
                        ),
                        Err(e) if self.count_bad => {
                            self.health.count("bad_frames", 1);
                            let total = self.health.counter("bad_frames");
                            if total.is_power_of_two() {
                                tracing::warn!(command = command.name(), error = %e, total,
                                    "bad frame dropped during start-up");
                            }
                            // Likely the reply, damaged: ask again now (once what came with
                            // it is read), without using up an attempt.
                            if corrupt < CORRUPT_RETRIES && !ask_again {
                                corrupt += 1;
                                attempt -= 1;
                                ask_again = true;
                            }
                        }
                        Err(e) => tracing::debug!(error = %e, "old stream's frame dropped"),
                    }
                }
                let _ = self.health.tick();
            }
            tracing::debug!(command = command.name(), attempt, "no reply yet");
        }
        Err(LinkError::NoReply {
            port: self.port.name().to_owned(),
            command: command.name(),
            attempts,
        })
    }

    fn require(
        &self,
        reply: &Reply,
        command: &'static str,
        ok: &[Status],
    ) -> Result<(), LinkError> {
        let status = reply.status();
        if ok.contains(&status) {
            Ok(())
        } else {
            Err(LinkError::Refused {
                port: self.port.name().to_owned(),
                command,
                status,
            })
        }
    }

    /// Reads and drops input until the line has been quiet for `quiet`.
    fn drain(&mut self, quiet: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        let mut last = Instant::now();
        // Bounded: a device that never stops talking is dealt with by the stream's checks.
        while last.elapsed() < quiet && start.elapsed() < Duration::from_millis(500) {
            if self.port.read(&mut self.buf)? > 0 {
                last = Instant::now();
            }
        }
        Ok(())
    }
}

/// What the stream loop reports per verified scan.
pub trait ScanSink {
    fn scan(&mut self, stream: &ScanStream, scan: &DecodedScan) -> Result<(), LinkError>;
    fn bad_frame(&mut self, why: &FrameError);
    /// Once per loop turn: the heartbeat.
    fn tick(&mut self) -> Result<(), LinkError>;
}

/// Reads the stream until the link fails or shutdown is requested. Returns why it ended; a
/// shutdown ends it with `Err(LinkError::Shutdown)`.
pub fn stream(
    port: &mut Port,
    started: Started,
    cfg: &Config,
    shutdown: &Shutdown,
    sink: &mut impl ScanSink,
) -> LinkError {
    let Started { mut stream } = started;
    let mut buf = vec![0u8; 16 * 1024];
    // Last frame that decoded: a scan, even one dropped for too few beams, or another reply.
    let mut last_decoded = Instant::now();
    let mut bad_in_row = 0u32;
    loop {
        if shutdown.requested() {
            return LinkError::Shutdown;
        }
        let n = match port.read(&mut buf) {
            Ok(n) => n,
            Err(e) => return e.into(),
        };
        if n > 0 {
            let rx_ns = clock::now_ns();
            let resets = stream.clock().resets();
            stream.push(&buf[..n], rx_ns);
            while let Some(frame) = stream.next_frame() {
                match frame {
                    Frame::Scan(scan) => {
                        if stream.clock().resets() > resets {
                            tracing::warn!("laser clock jumped: offset estimate restarted");
                        }
                        if let Err(e) = sink.scan(&stream, &scan) {
                            return e;
                        }
                        bad_in_row = 0;
                        last_decoded = Instant::now();
                    }
                    Frame::Bad(why) => {
                        sink.bad_frame(&why);
                        if why.decoded() {
                            bad_in_row = 0;
                            last_decoded = Instant::now();
                            continue;
                        }
                        bad_in_row += 1;
                        if bad_in_row >= cfg.max_bad_frames_in_row {
                            return LinkError::Garbage {
                                port: port.name().to_owned(),
                                count: bad_in_row,
                            };
                        }
                    }
                    Frame::Other(reply) => {
                        last_decoded = Instant::now();
                        tracing::debug!(
                            echo = reply.request().command.name(),
                            "reply ignored in the stream"
                        );
                    }
                }
            }
        }
        if last_decoded.elapsed() > cfg.scan_timeout() {
            return LinkError::Timeout {
                port: port.name().to_owned(),
                ms: cfg.scan_timeout_ms,
            };
        }
        if let Err(e) = sink.tick() {
            return e;
        }
    }
}

/// Best effort on the way out: stop the stream and the laser.
pub fn stop(port: &mut Port) {
    if let Ok(bytes) = Request::new(Command::LaserOff).encode() {
        let _ = port.write_all(&bytes);
    }
}
