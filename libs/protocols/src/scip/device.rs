//! Device side of SCIP 2.0: what the simulated laser needs to read commands and write replies.
//!
//! The state machine (laser on/off, streams, timing) lives in `libs/sim`; this module only
//! turns bytes into [`IncomingCommand`]s and values into reply bytes. Reply encoders take the
//! received command line as `echo`, because the sensor echoes exactly what it got.
//!
//! A typical loop: [`CommandDecoder::push`] the port bytes; for each
//! [`IncomingCommand`]: on `Err` answer [`status_reply`] with [`Status::UNKNOWN_COMMAND`];
//! on `GD`/`GS` answer [`single_scan_reply`]; on `MD`/`MS` keep a [`ContinuousScan`] (its
//! `start` gives the acknowledgement) and feed it every simulated scan.

use std::collections::VecDeque;

use super::command::{Command, RangeEncoding, Request, ScanMode, ScanRequest};
use super::host::{SensorParameters, SensorState, VersionInfo};
use super::{
    BLOCK_LEN, MAX_LINE_LEN, ScipError, Status, TIMESTAMP_MODULUS, checksum, encode_value,
};

/// Commands queued when the caller pushes without pulling; older ones are dropped.
const MAX_QUEUED: usize = 64;

/// One command line received by the device.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IncomingCommand {
    /// The line as received, without terminator: the echo of the reply. Empty for an overlong
    /// line, which is dropped.
    pub line: Vec<u8>,
    pub request: Result<Request, ScipError>,
}

/// Splits incoming bytes into command lines. Accepts LF, CR and CR LF terminators, as the
/// sensors do; empty lines are ignored.
#[derive(Debug, Default)]
pub struct CommandDecoder {
    line: Vec<u8>,
    overflow: bool,
    out: VecDeque<IncomingCommand>,
    dropped: u64,
}

impl CommandDecoder {
    pub fn new() -> CommandDecoder {
        CommandDecoder::default()
    }

    pub fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            if b == b'\n' || b == b'\r' {
                let line = std::mem::take(&mut self.line);
                if std::mem::take(&mut self.overflow) {
                    self.emit(IncomingCommand {
                        line: Vec::new(),
                        request: Err(ScipError::LineTooLong),
                    });
                } else if !line.is_empty() {
                    let request = Request::parse(&line);
                    self.emit(IncomingCommand { line, request });
                }
            } else if self.line.len() < MAX_LINE_LEN {
                self.line.push(b);
            } else {
                self.overflow = true;
            }
        }
    }

    pub fn next_command(&mut self) -> Option<IncomingCommand> {
        self.out.pop_front()
    }

    /// Commands discarded because the caller did not pull them in time.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    fn emit(&mut self, command: IncomingCommand) {
        if self.out.len() == MAX_QUEUED {
            self.out.pop_front();
            self.dropped += 1;
        }
        self.out.push_back(command);
    }
}

fn push_echo_and_status(out: &mut Vec<u8>, echo: &[u8], status: Status) {
    out.extend_from_slice(echo);
    out.push(b'\n');
    out.extend_from_slice(&status.line());
    out.push(b'\n');
}

/// Echo, status, empty line: the whole reply of `SCIP2.0`, `BM`, `QT`, `RS`, `TM0`, `TM2`,
/// the `MD`/`MS` acknowledgement, and every error reply.
pub fn status_reply(echo: &[u8], status: Status) -> Vec<u8> {
    let mut out = Vec::with_capacity(echo.len() + 6);
    push_echo_and_status(&mut out, echo, status);
    out.push(b'\n');
    out
}

/// `TM1` reply: the sensor clock as a 4-character timestamp line (taken modulo 2^24).
pub fn time_reply(echo: &[u8], timestamp_ms: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity(echo.len() + 12);
    push_echo_and_status(&mut out, echo, Status::OK);
    push_timestamp(&mut out, timestamp_ms);
    out.push(b'\n');
    out
}

fn push_timestamp(out: &mut Vec<u8>, timestamp_ms: u32) {
    let start = out.len();
    // In range after the modulo, so the encoding cannot fail.
    let _ = encode_value(timestamp_ms % TIMESTAMP_MODULUS, 4, out);
    let sum = checksum(out.get(start..).unwrap_or_default());
    out.push(sum);
    out.push(b'\n');
}

fn push_field(out: &mut Vec<u8>, key: &str, value: &str) -> Result<(), ScipError> {
    if key.is_empty()
        || !key
            .bytes()
            .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit())
    {
        return Err(ScipError::InvalidText);
    }
    if !value.bytes().all(|b| (0x20..=0x7e).contains(&b)) {
        return Err(ScipError::InvalidText);
    }
    let start = out.len();
    out.extend_from_slice(key.as_bytes());
    out.push(b':');
    out.extend_from_slice(value.as_bytes());
    let sum = checksum(out.get(start..).unwrap_or_default());
    out.push(b';');
    out.push(sum);
    out.push(b'\n');
    Ok(())
}

fn fields_reply<'a>(
    echo: &[u8],
    fields: impl IntoIterator<Item = (&'a str, &'a str)>,
) -> Result<Vec<u8>, ScipError> {
    let mut out = Vec::with_capacity(256);
    push_echo_and_status(&mut out, echo, Status::OK);
    for (key, value) in fields {
        push_field(&mut out, key, value)?;
    }
    out.push(b'\n');
    Ok(out)
}

/// `VV` reply.
pub fn version_reply(echo: &[u8], info: &VersionInfo) -> Result<Vec<u8>, ScipError> {
    fields_reply(
        echo,
        [
            ("VEND", info.vendor.as_str()),
            ("PROD", info.product.as_str()),
            ("FIRM", info.firmware.as_str()),
            ("PROT", info.protocol.as_str()),
            ("SERI", info.serial.as_str()),
        ],
    )
}

/// `PP` reply.
pub fn parameters_reply(echo: &[u8], params: &SensorParameters) -> Result<Vec<u8>, ScipError> {
    let numbers = [
        ("DMIN", params.min_range_mm),
        ("DMAX", params.max_range_mm),
        ("ARES", params.steps_per_revolution),
        ("AMIN", params.first_step),
        ("AMAX", params.last_step),
        ("AFRT", params.front_step),
        ("SCAN", params.scan_rpm),
    ]
    .map(|(k, v)| (k, v.to_string()));
    fields_reply(
        echo,
        std::iter::once(("MODL", params.model.as_str()))
            .chain(numbers.iter().map(|(k, v)| (*k, v.as_str()))),
    )
}

/// `II` reply.
pub fn state_reply(echo: &[u8], state: &SensorState) -> Result<Vec<u8>, ScipError> {
    fields_reply(
        echo,
        [
            ("MODL", state.model.as_str()),
            ("LASR", state.laser.as_str()),
            ("SCSP", state.scan_speed.as_str()),
            ("MESM", state.measurement_mode.as_str()),
            ("SBPS", state.bit_rate.as_str()),
            ("TIME", state.time.as_str()),
            ("STAT", state.status.as_str()),
        ],
    )
}

/// Timestamp line, data blocks of 64 characters each with its sum, empty line.
fn push_scan_body(
    out: &mut Vec<u8>,
    encoding: RangeEncoding,
    timestamp_ms: u32,
    ranges_mm: &[u32],
) -> Result<(), ScipError> {
    push_timestamp(out, timestamp_ms);
    let mut data = Vec::with_capacity(ranges_mm.len() * encoding.width());
    for &range in ranges_mm {
        encode_value(range, encoding.width(), &mut data)?;
    }
    for block in data.chunks(BLOCK_LEN) {
        out.extend_from_slice(block);
        out.push(checksum(block));
        out.push(b'\n');
    }
    out.push(b'\n');
    Ok(())
}

fn scan_of(echo: &[u8], expect_continuous: bool) -> Result<ScanRequest, ScipError> {
    let request = Request::parse(echo)?;
    match request.command {
        Command::Scan(scan)
            if matches!(scan.mode, ScanMode::Continuous { .. }) == expect_continuous =>
        {
            Ok(scan)
        }
        _ => Err(ScipError::WrongCommand(if expect_continuous {
            "MD/MS"
        } else {
            "GD/GS"
        })),
    }
}

fn check_count(scan: &ScanRequest, ranges_mm: &[u32]) -> Result<(), ScipError> {
    if ranges_mm.len() != scan.points() {
        return Err(ScipError::WrongRangeCount {
            expected: scan.points(),
            actual: ranges_mm.len(),
        });
    }
    Ok(())
}

/// `GD`/`GS` reply: echo, `00P`, timestamp, data blocks, empty line. `ranges_mm` must hold
/// exactly [`ScanRequest::points`] values, each within the encoding (`GS`: at most 4095).
pub fn single_scan_reply(
    echo: &[u8],
    timestamp_ms: u32,
    ranges_mm: &[u32],
) -> Result<Vec<u8>, ScipError> {
    let scan = scan_of(echo, false)?;
    check_count(&scan, ranges_mm)?;
    let mut out = Vec::with_capacity(echo.len() + 16 + ranges_mm.len() * 4);
    push_echo_and_status(&mut out, echo, Status::OK);
    push_scan_body(&mut out, scan.encoding, timestamp_ms, ranges_mm)?;
    Ok(out)
}

/// One `MD`/`MS` data frame: the echo with its scan count replaced by `remaining`, `99b`,
/// timestamp, data blocks, empty line.
pub fn continuous_scan_frame(
    echo: &[u8],
    remaining: u8,
    timestamp_ms: u32,
    ranges_mm: &[u32],
) -> Result<Vec<u8>, ScipError> {
    let scan = scan_of(echo, true)?;
    check_count(&scan, ranges_mm)?;
    if remaining > 99 {
        return Err(ScipError::MalformedCommand {
            command: scan.name(),
            reason: "scan count above 99",
        });
    }
    let mut frame_echo = echo.to_vec();
    // A parsed MD/MS line has its two count digits at bytes 13 and 14.
    match frame_echo.get_mut(13..15) {
        Some(digits) => digits.copy_from_slice(&[b'0' + remaining / 10, b'0' + remaining % 10]),
        None => return Err(ScipError::WrongCommand("MD/MS")),
    }
    let mut out = Vec::with_capacity(echo.len() + 16 + ranges_mm.len() * 4);
    push_echo_and_status(&mut out, &frame_echo, Status::SCAN_DATA);
    push_scan_body(&mut out, scan.encoding, timestamp_ms, ranges_mm)?;
    Ok(out)
}

/// An `MD`/`MS` stream in progress on the device: it knows which scans to skip, the remaining
/// count to echo, and when the stream is over.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ContinuousScan {
    echo: Vec<u8>,
    scan: ScanRequest,
    scan_interval: u8,
    /// Frames still to send; `None` for an unlimited stream (`scans = 0`).
    left: Option<u8>,
    skip: u8,
}

impl ContinuousScan {
    /// Starts a stream for the received `MD`/`MS` line; returns the acknowledgement to send
    /// now (echo, `00P`, empty line).
    pub fn start(echo: &[u8]) -> Result<(ContinuousScan, Vec<u8>), ScipError> {
        let scan = scan_of(echo, true)?;
        let ScanMode::Continuous {
            scan_interval,
            scans,
        } = scan.mode
        else {
            return Err(ScipError::WrongCommand("MD/MS"));
        };
        let stream = ContinuousScan {
            echo: echo.to_vec(),
            scan,
            scan_interval,
            left: (scans != 0).then_some(scans),
            skip: 0,
        };
        Ok((stream, status_reply(echo, Status::OK)))
    }

    pub fn request(&self) -> &ScanRequest {
        &self.scan
    }

    /// True once the last requested frame was sent (never for unlimited streams).
    pub fn is_finished(&self) -> bool {
        self.left == Some(0)
    }

    /// Offers one simulated scan (`ScanRequest::points` values). Returns the frame to send, or
    /// `None` when this scan is skipped by the scan interval or the stream is finished.
    pub fn on_scan(
        &mut self,
        timestamp_ms: u32,
        ranges_mm: &[u32],
    ) -> Result<Option<Vec<u8>>, ScipError> {
        if self.is_finished() {
            return Ok(None);
        }
        if self.skip > 0 {
            self.skip -= 1;
            return Ok(None);
        }
        let remaining = self.left.map_or(0, |n| n.saturating_sub(1));
        let frame = continuous_scan_frame(&self.echo, remaining, timestamp_ms, ranges_mm)?;
        if let Some(n) = &mut self.left {
            *n = n.saturating_sub(1);
        }
        self.skip = self.scan_interval;
        Ok(Some(frame))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scip::{Reply, ReplyDecoder, TimeMode};

    fn decode_all(decoder: &mut ReplyDecoder, bytes: &[u8]) -> Vec<Result<Reply, ScipError>> {
        decoder.push(bytes);
        std::iter::from_fn(|| decoder.next_reply()).collect()
    }

    #[test]
    fn command_decoder_accepts_lf_cr_and_crlf() {
        let mut d = CommandDecoder::new();
        d.push(b"BM\nQT\rVV\r\nMD0044072501000;x\n");
        let lines: Vec<_> = std::iter::from_fn(|| d.next_command()).collect();
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[0].request, Ok(Request::new(Command::LaserOn)));
        assert_eq!(lines[1].request, Ok(Request::new(Command::LaserOff)));
        assert_eq!(lines[2].request, Ok(Request::new(Command::Version)));
        assert_eq!(lines[3].line, b"MD0044072501000;x");
        assert_eq!(
            lines[3].request.as_ref().map(|r| r.tag.clone()),
            Ok(Some("x".to_owned()))
        );
    }

    #[test]
    fn command_decoder_drops_overlong_lines_and_recovers() {
        let mut d = CommandDecoder::new();
        d.push(&[b'A'; 1000]);
        d.push(b"\nBM\n");
        assert_eq!(
            d.next_command().map(|c| c.request),
            Some(Err(ScipError::LineTooLong))
        );
        assert_eq!(
            d.next_command().map(|c| c.request),
            Some(Ok(Request::new(Command::LaserOn)))
        );
        assert_eq!(d.next_command(), None);
    }

    #[test]
    fn status_reply_bytes() {
        assert_eq!(status_reply(b"BM", Status::OK), b"BM\n00P\n\n");
        assert_eq!(status_reply(b"XX", Status::UNKNOWN_COMMAND), b"XX\n0Ee\n\n");
    }

    #[test]
    fn time_reply_bytes() {
        // 4096 ms = 1 * 2^12 -> "0100"; sum of "0100" = 0xc1 -> 0x01 + 0x30 = '1'.
        assert_eq!(time_reply(b"TM1", 4096), b"TM1\n00P\n01001\n\n");
    }

    #[test]
    fn parameters_reply_matches_hand_computed_lines() {
        let params = SensorParameters {
            model: "URG-04LX".into(),
            min_range_mm: 20,
            max_range_mm: 5600,
            steps_per_revolution: 1024,
            first_step: 44,
            last_step: 725,
            front_step: 384,
            scan_rpm: 600,
        };
        let bytes = parameters_reply(b"PP", &params).unwrap();
        let text = String::from_utf8(bytes.clone()).unwrap();
        assert!(text.starts_with("PP\n00P\nMODL:URG-04LX;"));
        assert!(text.contains("\nDMIN:20;4\n"));
        assert!(text.contains("\nDMAX:5600;_\n"));
        assert!(text.contains("\nAMIN:44;7\n"));
        assert!(text.ends_with("\n\n"));
        let mut dec = ReplyDecoder::new();
        dec.expect(&Request::new(Command::Parameters));
        let replies = decode_all(&mut dec, &bytes);
        assert_eq!(
            replies,
            vec![Ok(Reply::Parameters {
                request: Request::new(Command::Parameters),
                params
            })]
        );
    }

    #[test]
    fn version_and_state_round_trip() {
        let info = VersionInfo {
            vendor: "Hokuyo Automatic Co.,Ltd.".into(),
            product: "SOKUIKI Sensor URG-04LX".into(),
            firmware: "3.3.00,06/10/04(Jun.10,2006)".into(),
            protocol: "SCIP 2.0".into(),
            serial: "H0612345".into(),
        };
        let state = SensorState {
            model: "URG-04LX".into(),
            laser: "ON".into(),
            scan_speed: "600[rpm]".into(),
            measurement_mode: "Measuring by Normal Mode".into(),
            bit_rate: "115200[bps]".into(),
            time: "0059A7".into(),
            status: "Stable 000 no error.".into(),
        };
        let mut bytes = version_reply(b"VV;v", &info).unwrap();
        bytes.extend(state_reply(b"II", &state).unwrap());
        let mut dec = ReplyDecoder::new();
        dec.expect(&Request::with_tag(Command::Version, "v"));
        dec.expect(&Request::new(Command::State));
        let replies = decode_all(&mut dec, &bytes);
        assert_eq!(replies.len(), 2);
        assert_eq!(
            replies[0],
            Ok(Reply::Version {
                request: Request::with_tag(Command::Version, "v"),
                info
            })
        );
        let Ok(Reply::State { state: decoded, .. }) = &replies[1] else {
            panic!("{:?}", replies[1])
        };
        assert_eq!(decoded, &state);
        assert!(decoded.laser_on());
        assert!(
            version_reply(
                b"VV",
                &VersionInfo {
                    vendor: "a\nb".into(),
                    ..decoded_info()
                }
            )
            .is_err()
        );
    }

    fn decoded_info() -> VersionInfo {
        VersionInfo {
            vendor: String::new(),
            product: String::new(),
            firmware: String::new(),
            protocol: String::new(),
            serial: String::new(),
        }
    }

    #[test]
    fn gd_reply_bytes_are_hand_checkable() {
        // GD 0000..0002, cluster 1: three values, one block.
        let bytes = single_scan_reply(b"GD0000000201", 4096, &[1234, 5432, 0]).unwrap();
        // 1234 = 0*4096 + 19*64 + 18 -> "0CB"; 5432 -> "1Dh"; 0 -> "000".
        // Block "0CB1Dh000" sums to 0x222 -> 0x22 + 0x30 = 'R'. Timestamp 4096 -> "01001".
        assert_eq!(bytes, b"GD0000000201\n00P\n01001\n0CB1Dh000R\n\n");
        let mut dec = ReplyDecoder::unchecked();
        let replies = decode_all(&mut dec, &bytes);
        let Ok(Reply::Scan(scan)) = &replies[0] else {
            panic!("{replies:?}")
        };
        assert_eq!(scan.ranges_mm, vec![1234, 5432, 0]);
        assert_eq!(scan.timestamp_ms, 4096);
        assert_eq!(scan.remaining_scans(), None);
    }

    #[test]
    fn long_scans_split_into_64_character_blocks() {
        let ranges: Vec<u32> = (0..682).map(|i| 20 + i * 7).collect();
        let bytes = single_scan_reply(b"GD0044072501", 1, &ranges).unwrap();
        let lines: Vec<&[u8]> = bytes.split(|&b| b == b'\n').collect();
        // echo, status, timestamp, 31 full blocks and one of 62, then the empty line (which
        // `split` turns into two empty pieces).
        let data_lines = &lines[3..lines.len() - 2];
        assert_eq!(data_lines.len(), 2046usize.div_ceil(64));
        for line in &data_lines[..data_lines.len() - 1] {
            assert_eq!(line.len(), 65);
            assert_eq!(line[64], checksum(&line[..64]));
        }
        assert_eq!(data_lines.last().unwrap().len(), 2046 % 64 + 1);
        let mut dec = ReplyDecoder::unchecked();
        let replies = decode_all(&mut dec, &bytes);
        let Ok(Reply::Scan(scan)) = &replies[0] else {
            panic!("{replies:?}")
        };
        assert_eq!(scan.ranges_mm, ranges);
    }

    #[test]
    fn single_scan_rejects_wrong_counts_and_overflow() {
        assert_eq!(
            single_scan_reply(b"GD0000000201", 0, &[1, 2]),
            Err(ScipError::WrongRangeCount {
                expected: 3,
                actual: 2
            })
        );
        assert_eq!(
            single_scan_reply(b"GS0000000001", 0, &[4096]),
            Err(ScipError::ValueTooLarge {
                value: 4096,
                width: 2
            })
        );
        assert!(matches!(
            single_scan_reply(b"MD0000000001000", 0, &[1]),
            Err(ScipError::WrongCommand(_))
        ));
    }

    #[test]
    fn md_stream_sequence_counts_down_and_skips() {
        // 3 scans, skip 1 between sends, 2 points.
        let (mut stream, ack) = ContinuousScan::start(b"MD0000000101103").unwrap();
        assert_eq!(ack, b"MD0000000101103\n00P\n\n");
        let mut frames = Vec::new();
        for t in 0..8 {
            if let Some(f) = stream.on_scan(t * 100, &[100, 200]).unwrap() {
                frames.push(f);
            }
        }
        assert!(stream.is_finished());
        assert_eq!(frames.len(), 3);
        let echo_of = |f: &Vec<u8>| f.split(|&b| b == b'\n').next().unwrap().to_vec();
        assert_eq!(echo_of(&frames[0]), b"MD0000000101102");
        assert_eq!(echo_of(&frames[1]), b"MD0000000101101");
        assert_eq!(echo_of(&frames[2]), b"MD0000000101100");
        assert!(frames[0].starts_with(b"MD0000000101102\n99b\n"));

        let mut dec = ReplyDecoder::new();
        let request = Request::parse(b"MD0000000101103").unwrap();
        dec.expect(&request);
        let mut all = ack.clone();
        for f in &frames {
            all.extend_from_slice(f);
        }
        let replies = decode_all(&mut dec, &all);
        assert_eq!(replies.len(), 4);
        assert_eq!(
            replies[0],
            Ok(Reply::Status {
                request: request.clone(),
                status: Status::OK
            })
        );
        let stamps: Vec<(u32, Option<u8>)> = replies[1..]
            .iter()
            .map(|r| match r {
                Ok(Reply::Scan(s)) => (s.timestamp_ms, s.remaining_scans()),
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(stamps, vec![(0, Some(2)), (200, Some(1)), (400, Some(0))]);
    }

    #[test]
    fn unlimited_stream_echoes_zero_remaining_forever() {
        let (mut stream, _) = ContinuousScan::start(b"MS0000000001000;t").unwrap();
        for t in 0..5 {
            let frame = stream.on_scan(t, &[7]).unwrap().unwrap();
            assert!(frame.starts_with(b"MS0000000001000;t\n99b\n"));
        }
        assert!(!stream.is_finished());
    }

    #[test]
    fn unexpected_echo_is_rejected_in_checked_mode() {
        let mut dec = ReplyDecoder::new();
        let replies = decode_all(&mut dec, b"BM\n00P\n\n");
        assert_eq!(replies, vec![Err(ScipError::UnexpectedEcho)]);
        dec.expect(&Request::new(Command::Time(TimeMode::Read)));
        let replies = decode_all(&mut dec, &time_reply(b"TM1", 77));
        assert_eq!(
            replies,
            vec![Ok(Reply::Time {
                request: Request::new(Command::Time(TimeMode::Read)),
                timestamp_ms: 77
            })]
        );
    }
}
