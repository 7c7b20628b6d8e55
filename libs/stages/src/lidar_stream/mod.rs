//! lidar-stream's step: from the sensor's bytes to [`LidarScan`] samples, without a port: the
//! code path the driver, the Monte-Carlo harness, the replay tests and the bench share.
//!
//! [`ScanGeometry`] turns the `PP` parameters into the `MD` request (the full range `AMIN..AMAX`,
//! no clustering, a scan interval that brings the published rate to [`PUBLISH_PERIOD_NS`]) and
//! the sample's angles, times and range limits. [`ScanStream`] takes the bytes of the stream
//! with the host time of each read, verifies every line through the checked [`ReplyDecoder`],
//! maps the sensor's timestamp with the [`DeviceClock`], and hands out one [`Frame`] per reply:
//! a verified scan, or the reason a frame was dropped. A scan whose damaged data blocks cost it
//! some beams is published with those beams flagged lost, as long as
//! [`Config::min_valid_fraction`] of them survived.

pub mod clock;
pub mod config;

pub use config::Config;

use clock::{ClockError, DeviceClock};
use ipc_types::{BeamMask, LidarScan, MAX_BEAMS, Stage, TraceEvent};
use protocols::scip::{
    Command, RangeEncoding, Reply, ReplyDecoder, Request, Scan, ScanMode, ScanRequest, ScipError,
    SensorParameters, Status,
};
use std::f64::consts::TAU;

/// The period `lidar/scan` is published at: DESIGN.md's 10 Hz control loop, whatever the
/// sensor's motor speed.
pub const PUBLISH_PERIOD_NS: u64 = ipc_types::CONTROL_PERIOD_NS;

/// Largest `MD` scan interval (one decimal digit).
const MAX_SCAN_INTERVAL: u8 = 9;

/// Parameters a driver cannot work with.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GeometryError {
    #[error("sensor parameter {key} = {value}: {reason}")]
    Parameter {
        key: &'static str,
        value: u32,
        reason: &'static str,
    },
}

/// What one scan of the sensor looks like: from its `PP` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanGeometry {
    pub params: SensorParameters,
    /// Steps `first_step..=last_step` are requested: `AMIN..=AMAX`, capped to [`MAX_BEAMS`].
    pub first_step: u16,
    pub last_step: u16,
    /// `60 s / SCAN / ARES`.
    pub beam_dt_ns: u32,
    /// `60 s / SCAN`: one revolution, also when scans are skipped.
    pub scan_period_ns: u32,
    /// Revolutions the sensor skips between two scans it sends (the `MD` scan interval):
    /// `round(SCAN * 100 ms / 60 s) - 1`, clamped to 0..=9. 0 at 600 rpm, 3 at a UTM-30LX's
    /// 2400 rpm; the sensor then sends one scan per [`PUBLISH_PERIOD_NS`].
    pub scan_interval: u8,
    /// `(AMIN - AFRT) * 2 pi / ARES`.
    pub first_angle_rad: f32,
    pub angle_step_rad: f32,
}

impl ScanGeometry {
    pub fn from_parameters(params: &SensorParameters) -> Result<ScanGeometry, GeometryError> {
        let bad = |key, value, reason| Err(GeometryError::Parameter { key, value, reason });
        let p = params;
        if p.steps_per_revolution == 0 || p.steps_per_revolution > 100_000 {
            return bad("ARES", p.steps_per_revolution, "must be 1 to 100000");
        }
        if p.scan_rpm == 0 || p.scan_rpm > 100_000 {
            return bad("SCAN", p.scan_rpm, "must be 1 to 100000 rpm");
        }
        if p.last_step > 9999 {
            return bad("AMAX", p.last_step, "beyond the 4-digit step field of MD");
        }
        if p.first_step > p.last_step {
            return bad("AMIN", p.first_step, "after AMAX");
        }
        if p.max_range_mm == 0 || p.min_range_mm >= p.max_range_mm {
            return bad("DMIN", p.min_range_mm, "must be below DMAX");
        }
        let first_step = p.first_step;
        // A sensor with more steps than a LidarScan holds is cut (the driver says so).
        let last_step = p.last_step.min(first_step + MAX_BEAMS as u32 - 1);
        let period_ns = 60_000_000_000u64 / u64::from(p.scan_rpm);
        let step_rad = TAU / f64::from(p.steps_per_revolution);
        // Revolutions per publish period, rounded: SCAN is at most 100000 rpm, no overflow.
        let per_publish =
            (u64::from(p.scan_rpm) * PUBLISH_PERIOD_NS + 30_000_000_000) / 60_000_000_000;
        let scan_interval = per_publish
            .saturating_sub(1)
            .min(u64::from(MAX_SCAN_INTERVAL)) as u8;
        Ok(ScanGeometry {
            params: p.clone(),
            // Both at most 9999, checked above.
            first_step: first_step as u16,
            last_step: last_step as u16,
            beam_dt_ns: (period_ns / u64::from(p.steps_per_revolution)).min(u64::from(u32::MAX))
                as u32,
            scan_period_ns: period_ns.min(u64::from(u32::MAX)) as u32,
            scan_interval,
            first_angle_rad: ((f64::from(first_step) - f64::from(p.front_step)) * step_rad) as f32,
            angle_step_rad: step_rad as f32,
        })
    }

    pub fn beams(&self) -> usize {
        usize::from(self.last_step - self.first_step) + 1
    }

    /// The continuous, unlimited `MD` request over the range, skipping
    /// [`scan_interval`](Self::scan_interval) revolutions between scans.
    pub fn scan_request(&self) -> ScanRequest {
        ScanRequest {
            encoding: RangeEncoding::ThreeChar,
            start_step: self.first_step,
            end_step: self.last_step,
            cluster: 1,
            mode: ScanMode::Continuous {
                scan_interval: self.scan_interval,
                scans: 0,
            },
        }
    }

    /// Time between two scans the sensor sends: `(scan_interval + 1)` revolutions.
    pub fn publish_period_ns(&self) -> u64 {
        (u64::from(self.scan_interval) + 1) * u64::from(self.scan_period_ns)
    }

    pub fn request(&self) -> Request {
        Request::new(Command::Scan(self.scan_request()))
    }

    /// Time from a scan's first beam to its last.
    pub fn measured_for_ns(&self) -> u64 {
        (self.beams() as u64 - 1) * u64::from(self.beam_dt_ns)
    }
}

/// Why a frame of the stream was dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error(transparent)]
    Protocol(#[from] ScipError),
    #[error(transparent)]
    Clock(#[from] ClockError),
    #[error("sensor reports status {0} in the scan stream")]
    Status(Status),
    #[error("scan has {actual} ranges, {expected} requested")]
    Count { expected: usize, actual: usize },
    #[error("only {valid} of {beams} beams survived the line (at least {min} needed)")]
    TooFewBeams {
        valid: usize,
        beams: usize,
        min: usize,
    },
}

impl FrameError {
    /// Whether the frame itself verified (the sensor is there and talking) and was dropped for
    /// what it says: too few beams left, a clock jump, a beam count not asked for. A line that
    /// sends only these is not garbage. An error status is not: a sensor that reports only
    /// errors is reopened (its start-up redone), as before.
    pub fn decoded(&self) -> bool {
        !matches!(self, FrameError::Protocol(_) | FrameError::Status(_))
    }
}

/// One verified scan, with its host times.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecodedScan {
    pub scan: Scan,
    /// Host time of the first beam (the mapped device timestamp).
    pub stamp_ns: u64,
    /// Host time of the read that completed the frame.
    pub acquired_ns: u64,
}

/// One reply of the stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Frame {
    Scan(DecodedScan),
    /// A dropped frame: counted as a bad frame by the driver, never published.
    Bad(FrameError),
    /// Anything else that verified (the `MD` acknowledgement, a late start-up reply).
    Other(Reply),
}

/// The `MD` stream of one connection. Make a new one per connection, so nothing received
/// before a reconnect can leak into a scan.
#[derive(Debug)]
pub struct ScanStream {
    decoder: ReplyDecoder,
    geometry: ScanGeometry,
    clock: DeviceClock,
    rx_ns: u64,
    /// Fewer surviving beams than this drop the scan.
    min_valid: usize,
}

impl ScanStream {
    /// `decoder` must expect the geometry's request (the driver's start-up decoder does).
    /// Values above the sensor's `DMAX` are taken as line damage ([`ReplyDecoder::limit_values`]).
    pub fn new(
        mut decoder: ReplyDecoder,
        geometry: ScanGeometry,
        clock: DeviceClock,
    ) -> ScanStream {
        decoder.limit_values(geometry.params.max_range_mm);
        let mut stream = ScanStream {
            decoder,
            geometry,
            clock,
            rx_ns: 0,
            min_valid: 0,
        };
        stream.set_min_valid_fraction(Config::default().min_valid_fraction);
        stream
    }

    /// A scan keeps at least this fraction of its beams (those of the data blocks that
    /// verified) or is dropped ([`Config::min_valid_fraction`]).
    pub fn set_min_valid_fraction(&mut self, fraction: f64) {
        let beams = self.geometry.beams() as f64;
        self.min_valid = ((fraction.clamp(0.0, 1.0) * beams).ceil() as usize).max(1);
    }

    /// A stream on a fresh checked decoder that expects the geometry's request.
    pub fn expecting(geometry: ScanGeometry, clock: DeviceClock) -> ScanStream {
        let mut decoder = ReplyDecoder::new();
        decoder.expect(&geometry.request());
        ScanStream::new(decoder, geometry, clock)
    }

    pub fn geometry(&self) -> &ScanGeometry {
        &self.geometry
    }

    pub fn clock(&self) -> &DeviceClock {
        &self.clock
    }

    /// Bytes of one read, completed at host time `rx_ns`. Pull the frames it completed with
    /// [`ScanStream::next_frame`] before the next push: they are stamped with this read's time.
    pub fn push(&mut self, bytes: &[u8], rx_ns: u64) {
        self.rx_ns = rx_ns;
        self.decoder.push(bytes);
    }

    pub fn next_frame(&mut self) -> Option<Frame> {
        let reply = self.decoder.next_reply()?;
        Some(match reply {
            Err(e) => Frame::Bad(e.into()),
            Ok(Reply::Scan(scan)) if scan.status == Status::SCAN_DATA => self.scan(scan),
            Ok(Reply::Status { status, request })
                if matches!(request.command, Command::Scan(_)) && !status.is_ok() =>
            {
                Frame::Bad(FrameError::Status(status))
            }
            Ok(other) => Frame::Other(other),
        })
    }

    fn scan(&mut self, scan: Scan) -> Frame {
        let expected = self.geometry.beams();
        if scan.ranges_mm.len() != expected {
            return Frame::Bad(FrameError::Count {
                expected,
                actual: scan.ranges_mm.len(),
            });
        }
        let valid = expected - scan.lost_count().min(expected);
        if valid < self.min_valid {
            return Frame::Bad(FrameError::TooFewBeams {
                valid,
                beams: expected,
                min: self.min_valid,
            });
        }
        match self.clock.observe(
            scan.timestamp_ms,
            self.geometry.measured_for_ns(),
            self.rx_ns,
        ) {
            Ok(stamp_ns) => Frame::Scan(DecodedScan {
                scan,
                stamp_ns,
                acquired_ns: self.rx_ns,
            }),
            Err(e) => Frame::Bad(e.into()),
        }
    }
}

impl DecodedScan {
    /// Writes the sample in place (the loaned, zeroed shared-memory sample): the header's stamp
    /// and `acquired` trace stamp, the geometry, and the ranges in metres. Codes below `DMIN`
    /// (the sensor's error codes) become 0, "no return" (so would codes above `DMAX`, but the
    /// decoder takes those as line damage); beams lost on the line are 0 and flagged in `lost`.
    pub fn fill(&self, geometry: &ScanGeometry, out: &mut LidarScan) {
        out.header.stamp_ns = self.stamp_ns;
        out.header
            .stamp(Stage::LidarStream, TraceEvent::Acquired, self.acquired_ns);
        out.device_stamp_ms = self.scan.timestamp_ms;
        let n = self.scan.ranges_mm.len().min(MAX_BEAMS);
        out.count = n as u32;
        out.beam_dt_ns = geometry.beam_dt_ns;
        out.scan_period_ns = geometry.scan_period_ns;
        out.first_angle_rad = geometry.first_angle_rad;
        out.angle_step_rad = geometry.angle_step_rad;
        let (min_mm, max_mm) = (geometry.params.min_range_mm, geometry.params.max_range_mm);
        out.min_range_m = min_mm as f32 / 1000.0;
        out.max_range_m = max_mm as f32 / 1000.0;
        for (r, &code) in out.range_m[..n].iter_mut().zip(&self.scan.ranges_mm) {
            *r = if code < min_mm || code > max_mm {
                0.0
            } else {
                code as f32 / 1000.0
            };
        }
        out.lost.clear();
        for run in &self.scan.lost {
            let run = run.start.min(n)..run.end.min(n);
            out.range_m[run.clone()].fill(0.0);
            out.lost.insert_range(run);
        }
        out.lost_beams = out.lost.count();
    }
}

/// An all-zero sample, as the publisher's loan hands it out (for replay tests and tools).
pub fn blank_scan() -> Box<LidarScan> {
    Box::new(LidarScan {
        header: ipc_types::Header::default(),
        device_stamp_ms: 0,
        count: 0,
        beam_dt_ns: 0,
        scan_period_ns: 0,
        first_angle_rad: 0.0,
        angle_step_rad: 0.0,
        min_range_m: 0.0,
        max_range_m: 0.0,
        range_m: [0.0; MAX_BEAMS],
        lost_beams: 0,
        lost: BeamMask::default(),
    })
}

/// The parameters of the simulated UTM-30LX (robot-sim's `PP` reply), for tests and the bench.
pub fn utm30lx_parameters() -> SensorParameters {
    SensorParameters {
        model: "UTM-30LX(sim)".into(),
        min_range_mm: 20,
        max_range_mm: 6500,
        steps_per_revolution: 1440,
        first_step: 0,
        last_step: 1080,
        front_step: 540,
        scan_rpm: 600,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic, clippy::single_range_in_vec_init)]
    use super::*;
    use ipc_types::Topic;
    use protocols::scip::device::{continuous_scan_frame, status_reply};
    use std::time::Duration;

    fn stream() -> ScanStream {
        let g = ScanGeometry::from_parameters(&utm30lx_parameters()).unwrap();
        ScanStream::expecting(
            g,
            DeviceClock::new(Duration::from_secs(10), Duration::from_millis(5)),
        )
    }

    #[test]
    fn geometry_of_the_utm30lx() {
        let g = ScanGeometry::from_parameters(&utm30lx_parameters()).unwrap();
        assert_eq!(g.beams(), 1081);
        // 60 s / 600 rpm / 1440 steps = 69444.4 ns; 60 s / 600 = 100 ms.
        assert_eq!(g.beam_dt_ns, 69_444);
        assert_eq!(g.scan_period_ns, 100_000_000);
        // (0 - 540) * 2 pi / 1440 = -3 pi / 4.
        assert!((f64::from(g.first_angle_rad) + 0.75 * std::f64::consts::PI).abs() < 1e-6);
        assert!((f64::from(g.angle_step_rad) - 0.25f64.to_radians()).abs() < 1e-7);
        assert_eq!(g.scan_interval, 0);
        assert_eq!(g.publish_period_ns(), 100_000_000);
        assert_eq!(g.request().line().unwrap(), b"MD0000108001000");
        let mut p = utm30lx_parameters();
        p.min_range_mm = 7000;
        assert!(ScanGeometry::from_parameters(&p).is_err());
        let mut p = utm30lx_parameters();
        p.last_step = 4000;
        let g = ScanGeometry::from_parameters(&p).unwrap();
        assert_eq!(g.beams(), MAX_BEAMS);
    }

    #[test]
    fn a_fast_sensor_is_asked_for_one_scan_per_publish_period() {
        // A real UTM-30LX turns at 2400 rpm: 25 ms a revolution. Skipping 3 revolutions
        // between scans gives one scan per 100 ms; the beams keep the real rotation speed,
        // 60 s / 2400 / 1440 = 17361.1 ns apart.
        let p = SensorParameters {
            scan_rpm: 2400,
            ..utm30lx_parameters()
        };
        let g = ScanGeometry::from_parameters(&p).unwrap();
        assert_eq!(g.scan_interval, 3);
        assert_eq!(g.scan_period_ns, 25_000_000);
        assert_eq!(g.beam_dt_ns, 17_361);
        assert_eq!(g.publish_period_ns(), 100_000_000);
        // MD, start 0000, end 1080, cluster 01, interval 3, scans 00 (unlimited).
        assert_eq!(g.request().line().unwrap(), b"MD0000108001300");
        // Rounded to the nearest whole number of revolutions, within the one-digit field.
        for (rpm, interval) in [
            (1, 0),
            (600, 0),
            (899, 0),
            (900, 1),
            (1200, 1),
            (3000, 4),
            (6000, 9),
            (100_000, 9),
        ] {
            let p = SensorParameters {
                scan_rpm: rpm,
                ..utm30lx_parameters()
            };
            let g = ScanGeometry::from_parameters(&p).unwrap();
            assert_eq!(g.scan_interval, interval, "{rpm} rpm");
        }
    }

    #[test]
    fn hand_built_frames_give_exact_samples() {
        let mut s = stream();
        let echo = s.geometry().request().line().unwrap();
        let mut codes: Vec<u32> = (0..1081).map(|i| 1000 + i).collect();
        codes[0] = 0; // no echo
        codes[1] = 19; // below DMIN: an error code
        codes[2] = 20; // exactly DMIN: a range
        codes[3] = 6500; // exactly DMAX: a range
        s.push(&status_reply(&echo, Status::OK), 1);
        let frame = continuous_scan_frame(&echo, 0, 1000, &codes).unwrap();
        let rx = 10_000_000_000;
        s.push(&frame, rx);
        assert!(matches!(s.next_frame(), Some(Frame::Other(_))));
        let Some(Frame::Scan(d)) = s.next_frame() else {
            panic!("no scan")
        };
        assert_eq!(s.next_frame(), None);
        let mut out = blank_scan();
        d.fill(s.geometry(), &mut out);
        assert!(out.validate().is_ok());
        assert_eq!(out.count, 1081);
        assert_eq!(out.device_stamp_ms, 1000);
        // First observation: the first beam is 1080 beam periods before the read.
        assert_eq!(out.header.stamp_ns, rx - 1080 * 69_444);
        assert_eq!(
            out.header.find(Stage::LidarStream, TraceEvent::Acquired),
            Some(rx)
        );
        assert_eq!(&out.range_m[..5], &[0.0, 0.0, 0.02, 6.5, 1.004]);
        assert_eq!(out.range_m[1080], 2.08);
        assert_eq!(out.lost_beams, 0);
        // Above DMAX the sensor sends nothing: such a value is line damage, and its data block
        // (characters 0..64: beams 0 to 21) is lost.
        codes[3] = 6501;
        s.push(
            &continuous_scan_frame(&echo, 0, 1100, &codes).unwrap(),
            rx + 100_000_000,
        );
        let Some(Frame::Scan(d)) = s.next_frame() else {
            panic!("no scan")
        };
        d.fill(s.geometry(), &mut out);
        assert_eq!(d.scan.lost, [0..22]);
        assert_eq!(
            (out.lost_beams, out.range_m[3], out.range_m[22]),
            (22, 0.0, 1.022)
        );
    }

    #[test]
    fn a_bad_data_line_costs_its_beams_and_a_bad_header_the_scan() {
        let mut s = stream();
        let echo = s.geometry().request().line().unwrap();
        let codes = vec![1500u32; 1081];
        let frame = |t| continuous_scan_frame(&echo, 0, t, &codes).unwrap();
        // Echo 16 bytes, status 4, timestamp 6: byte 200 is in data block 2 (characters
        // 128..192), which carries beams 42 (126..129, also in block 1) to 63.
        let mut bad_data = frame(1000);
        bad_data[200] ^= 0x01;
        let mut bad_stamp = frame(1100);
        bad_stamp[22] ^= 0x01;
        s.push(&bad_data, 1_000_000_000);
        s.push(&bad_stamp, 1_100_000_000);
        s.push(&frame(1200), 1_200_000_000);
        let frames: Vec<Frame> = std::iter::from_fn(|| s.next_frame()).collect();
        assert_eq!(frames.len(), 3, "{frames:?}");
        let Frame::Scan(partial) = &frames[0] else {
            panic!("{frames:?}")
        };
        let mut out = blank_scan();
        partial.fill(s.geometry(), &mut out);
        assert!(out.validate().is_ok());
        assert_eq!(out.lost_beams, 22);
        for i in 0..1081 {
            let lost = (42..64).contains(&i);
            assert_eq!(out.lost.contains(i), lost, "beam {i}");
            assert_eq!(out.range_m[i], if lost { 0.0 } else { 1.5 }, "beam {i}");
        }
        assert!(matches!(frames[1], Frame::Bad(FrameError::Protocol(_))));
        assert!(matches!(&frames[2], Frame::Scan(d) if d.scan.is_complete()));
    }

    #[test]
    fn a_scan_with_too_few_beams_left_is_dropped() {
        let mut s = stream();
        s.set_min_valid_fraction(0.5);
        let echo = s.geometry().request().line().unwrap();
        let codes = vec![1500u32; 1081];
        let mut frame = continuous_scan_frame(&echo, 0, 1000, &codes).unwrap();
        // Damage one character in each of the first 26 data blocks (66 bytes apart): 26 * 64
        // = 1664 characters, beams 0..555 lost, 526 of 1081 left, below half.
        for block in 0..26 {
            frame[26 + 66 * block + 10] ^= 0x01;
        }
        s.push(&frame, 1_000_000_000);
        assert!(matches!(
            s.next_frame(),
            Some(Frame::Bad(FrameError::TooFewBeams {
                valid: 526,
                beams: 1081,
                min: 541
            }))
        ));
    }
}
