//! Host side of SCIP 2.0: the incremental reply decoder used by `lidar-stream`.

use std::collections::VecDeque;
use std::ops::Range;

use super::command::{Command, Request, ScanMode, ScanRequest, TimeMode};
use super::{BLOCK_LEN, MAX_LINE_LEN, ScipError, Status, check_summed_line, decode_value};

/// Lines kept for one reply. The longest real reply (an `MD` scan of 1440 steps in 3-character
/// encoding) has 71 lines; anything longer is garbage or a lost terminator.
pub const MAX_REPLY_LINES: usize = 128;

/// Replies and errors queued when the caller pushes without pulling; older ones are dropped.
const MAX_QUEUED: usize = 256;
/// Commands awaiting their reply in checked mode.
const MAX_PENDING: usize = 16;
/// Continuous scan streams tracked at once in checked mode.
const MAX_STREAMS: usize = 4;

/// `VV` reply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VersionInfo {
    /// `VEND`
    pub vendor: String,
    /// `PROD`
    pub product: String,
    /// `FIRM`
    pub firmware: String,
    /// `PROT`
    pub protocol: String,
    /// `SERI`
    pub serial: String,
}

/// `PP` reply: what the driver needs to turn steps into angles and codes into ranges.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SensorParameters {
    /// `MODL`
    pub model: String,
    /// `DMIN`: smaller values are error codes, not ranges.
    pub min_range_mm: u32,
    /// `DMAX`
    pub max_range_mm: u32,
    /// `ARES`: steps in a full revolution (1024 on the URG-04LX, 1440 on the UTM-30LX).
    pub steps_per_revolution: u32,
    /// `AMIN`: first measurable step.
    pub first_step: u32,
    /// `AMAX`: last measurable step.
    pub last_step: u32,
    /// `AFRT`: the step that points straight ahead.
    pub front_step: u32,
    /// `SCAN`: motor speed in revolutions per minute.
    pub scan_rpm: u32,
}

/// `II` reply: the seven fields SCIP 2.0 defines. All are required, so a reply cut short by a
/// stray empty line is rejected rather than returned with fields missing. Values are kept as
/// text because their formats differ between models.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SensorState {
    /// `MODL`
    pub model: String,
    /// `LASR`: e.g. `OFF` or `ON`.
    pub laser: String,
    /// `SCSP`: motor speed.
    pub scan_speed: String,
    /// `MESM`: measurement mode.
    pub measurement_mode: String,
    /// `SBPS`: serial bit rate.
    pub bit_rate: String,
    /// `TIME`: sensor clock.
    pub time: String,
    /// `STAT`: sensor health.
    pub status: String,
}

impl SensorState {
    /// `LASR` begins with `ON`.
    pub fn laser_on(&self) -> bool {
        self.laser.starts_with("ON")
    }
}

/// One scan of a `GD`/`GS` reply or of an `MD`/`MS` stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scan {
    /// Parameters from the echo. For continuous scans, `mode.scans` is the number of scans
    /// still to come (see [`Scan::remaining_scans`]).
    pub request: ScanRequest,
    pub tag: Option<String>,
    /// `00` for `GD`/`GS`, `99` for `MD`/`MS` data frames.
    pub status: Status,
    /// Sensor millisecond counter (24 bits, wraps; see [`super::timestamp_delta_ms`]).
    pub timestamp_ms: u32,
    /// Raw values, one per cluster from `start_step`. Values below `SensorParameters::min_range_mm`
    /// are sensor error codes (0 is typically "no echo"), not distances. A lost value is 0.
    pub ranges_mm: Vec<u32>,
    /// Values whose characters came in a data block that did not verify (a bad sum, a lost or
    /// extra character), as sorted, disjoint index ranges into `ranges_mm`: what the sensor
    /// sent for them is unknown. Empty for a complete scan.
    pub lost: Vec<Range<usize>>,
}

impl Scan {
    /// Scans still to come in a continuous stream (`None` for single scans). Always 0 for a
    /// stream started with `scans = 0` (unlimited).
    pub fn remaining_scans(&self) -> Option<u8> {
        match self.request.mode {
            ScanMode::Single => None,
            ScanMode::Continuous { scans, .. } => Some(scans),
        }
    }

    /// Values lost to damaged data blocks.
    pub fn lost_count(&self) -> usize {
        self.lost.iter().map(ExactSizeIterator::len).sum()
    }

    pub fn is_complete(&self) -> bool {
        self.lost.is_empty()
    }
}

/// A verified reply (a scan may have lost values: [`Scan::lost`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// Replies without a body (`SCIP2.0`, `BM`, `QT`, `RS`, `TM0`, `TM2`, the `MD`/`MS`
    /// acknowledgement) and every reply whose status is not success.
    Status {
        request: Request,
        status: Status,
    },
    /// `TM1` success: the sensor clock.
    Time {
        request: Request,
        timestamp_ms: u32,
    },
    Version {
        request: Request,
        info: VersionInfo,
    },
    Parameters {
        request: Request,
        params: SensorParameters,
    },
    State {
        request: Request,
        state: SensorState,
    },
    Scan(Scan),
}

impl Reply {
    /// The echoed command.
    pub fn request(&self) -> Request {
        match self {
            Reply::Status { request, .. }
            | Reply::Time { request, .. }
            | Reply::Version { request, .. }
            | Reply::Parameters { request, .. }
            | Reply::State { request, .. } => request.clone(),
            Reply::Scan(scan) => Request {
                command: Command::Scan(scan.request),
                tag: scan.tag.clone(),
            },
        }
    }

    pub fn status(&self) -> Status {
        match self {
            Reply::Status { status, .. } => *status,
            Reply::Scan(scan) => scan.status,
            _ => Status::OK,
        }
    }
}

/// An `MD`/`MS` stream the checked decoder accepts data frames for.
#[derive(Debug, Clone)]
struct Stream {
    /// The request with `scans` zeroed, so frames match whatever their remaining count.
    key: Request,
    requested: u8,
    last_remaining: u8,
}

impl Stream {
    fn new(request: &Request) -> Option<Stream> {
        let Command::Scan(scan) = request.command else {
            return None;
        };
        let ScanMode::Continuous { scans, .. } = scan.mode else {
            return None;
        };
        Some(Stream {
            key: stream_key(scan, &request.tag),
            requested: scans,
            last_remaining: scans,
        })
    }

    /// The echo has no sum, so a corrupt remaining count is caught only by its being
    /// impossible: it must be 0 for unlimited streams and must decrease otherwise.
    fn accepts(&self, remaining: u8) -> bool {
        if self.requested == 0 {
            remaining == 0
        } else {
            remaining < self.last_remaining
        }
    }
}

fn stream_key(scan: ScanRequest, tag: &Option<String>) -> Request {
    Request {
        command: Command::Scan(scan.with_remaining(0)),
        tag: tag.clone(),
    }
}

/// Incremental SCIP 2.0 reply decoder: [`push`](Self::push) bytes as they arrive, then pull
/// with [`next_reply`](Self::next_reply).
///
/// Each error stands for one dropped reply (or garbage run); the driver counts them. A scan whose
/// echo, status and timestamp verify but some data blocks do not is still a reply, with the
/// values of those blocks marked lost ([`Scan::lost`]): on a noisy line a bad block costs ~21
/// beams, not the scan. After garbage, an overlong line or a lost terminator the decoder resumes
/// at the next reply that verifies.
///
/// The echo line carries no sum, so a corrupt echo could describe a different command. In
/// checked mode ([`ReplyDecoder::new`]) the driver registers every command it sends with
/// [`expect`](Self::expect) and replies whose echo matches none are rejected; this is what
/// keeps a damaged echo from passing as a valid reply. [`ReplyDecoder::unchecked`] accepts any
/// echo (for replaying recorded streams).
///
/// Limits of the protocol, not of this decoder:
/// - Two commands outstanding at once whose lines differ in one byte (`TM0`/`TM2`, two `GD`
///   with neighbouring steps, tags `a1`/`a2`) cannot be told apart if that byte is damaged;
///   give concurrent commands tags that differ in at least two characters, or wait for each
///   reply.
/// - Text values (`VV`, `II`, the `PP` model) are guarded by the 6-bit sum only, which misses a
///   character changed by +-64 or an inserted `@`: treat them as informational. Numbers,
///   status codes, timestamps and ranges are checked further (digits only, capitals and
///   digits, the encoding range, exact block lengths) and do not have this gap.
#[derive(Debug)]
pub struct ReplyDecoder {
    line: Vec<u8>,
    line_overflow: bool,
    lines: VecDeque<Vec<u8>>,
    /// `Some(k)`: the reply is damaged; only lines from index `k` may start a valid reply.
    resume_at: Option<usize>,
    window_overflowed: bool,
    out: VecDeque<Result<Reply, ScipError>>,
    dropped: u64,
    checked: bool,
    /// Scan values above this cannot come from the sensor (see [`Self::limit_values`]).
    max_value: u32,
    pending: VecDeque<Request>,
    streams: VecDeque<Stream>,
}

impl Default for ReplyDecoder {
    fn default() -> Self {
        ReplyDecoder::new()
    }
}

impl ReplyDecoder {
    /// A decoder that only accepts replies to commands registered with [`expect`](Self::expect).
    pub fn new() -> ReplyDecoder {
        ReplyDecoder {
            line: Vec::with_capacity(MAX_LINE_LEN),
            line_overflow: false,
            lines: VecDeque::new(),
            resume_at: None,
            window_overflowed: false,
            out: VecDeque::new(),
            dropped: 0,
            checked: true,
            max_value: u32::MAX,
            pending: VecDeque::new(),
            streams: VecDeque::new(),
        }
    }

    /// A decoder that accepts replies with any well-formed echo.
    pub fn unchecked() -> ReplyDecoder {
        ReplyDecoder {
            checked: false,
            ..ReplyDecoder::new()
        }
    }

    /// Registers a command just sent, so its reply (and, for `MD`/`MS`, its data frames) is
    /// accepted. Replies come in command order; a reply to a later command retires the earlier
    /// ones whose replies were lost.
    pub fn expect(&mut self, request: &Request) {
        if self.pending.len() == MAX_PENDING {
            self.pending.pop_front();
        }
        self.pending.push_back(request.clone());
    }

    /// Scan values above `max` are impossible: the sensor's `DMAX`, when it sends nothing above
    /// it (error codes are below `DMIN`). A data block holding one is damaged, and all its
    /// values are lost: the 6-bit sum misses two bit errors that cancel, and a flipped high bit
    /// of a range is the commonest of them that shows.
    pub fn limit_values(&mut self, max: u32) {
        self.max_value = max;
    }

    /// Forgets partial input, queued output and expectations (e.g. after reopening the port).
    pub fn reset(&mut self) {
        *self = ReplyDecoder {
            checked: self.checked,
            dropped: self.dropped,
            max_value: self.max_value,
            ..ReplyDecoder::new()
        };
    }

    /// Replies or errors discarded because the caller did not pull them in time.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    pub fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            if b == b'\n' {
                let line = std::mem::take(&mut self.line);
                if std::mem::take(&mut self.line_overflow) {
                    self.damage(ScipError::LineTooLong);
                } else {
                    self.on_line(line);
                }
            } else if self.line.len() < MAX_LINE_LEN {
                self.line.push(b);
            } else {
                self.line_overflow = true;
            }
        }
    }

    /// The next reply or error, oldest first.
    pub fn next_reply(&mut self) -> Option<Result<Reply, ScipError>> {
        self.out.pop_front()
    }

    fn emit(&mut self, item: Result<Reply, ScipError>) {
        if self.out.len() == MAX_QUEUED {
            self.out.pop_front();
            self.dropped += 1;
        }
        self.out.push_back(item);
    }

    fn damage(&mut self, error: ScipError) {
        self.emit(Err(error));
        self.resume_at = Some(self.lines.len());
    }

    fn on_line(&mut self, line: Vec<u8>) {
        if line.is_empty() {
            self.finish();
            return;
        }
        if self.lines.len() == MAX_REPLY_LINES {
            // Slide instead of discarding until the next empty line: a valid reply right
            // after the garbage must still be found.
            self.lines.pop_front();
            if !self.window_overflowed {
                self.window_overflowed = true;
                self.emit(Err(ScipError::ReplyTooLong {
                    max: MAX_REPLY_LINES,
                }));
            }
            self.resume_at = Some(self.resume_at.map_or(0, |k| k.saturating_sub(1)));
        }
        self.lines.push_back(line);
    }

    fn finish(&mut self) {
        self.window_overflowed = false;
        if self.lines.is_empty() {
            // Stray empty lines (e.g. the tail of a dropped reply) carry nothing.
            self.resume_at = None;
            return;
        }
        let lines: Vec<Vec<u8>> = self.lines.drain(..).collect();
        // `from` is where the next reply starts when `known_start`, else where to look for one.
        let (mut from, mut known_start) = match self.resume_at.take() {
            Some(k) => (k, false),
            None => (0, true),
        };
        while from < lines.len() {
            let found = if known_start {
                match self.accept(&lines[from..]) {
                    Ok(accepted) => Some((from, accepted)),
                    Err(e) => {
                        self.emit(Err(e));
                        None
                    }
                }
            } else {
                // A reply whose terminator was lost merges with the next one: the next one
                // starts at an echo line and verifies.
                let mut found = None;
                for k in from..lines.len() {
                    let starts_with_echo = Request::parse(&lines[k]).is_ok();
                    if starts_with_echo && let Ok(accepted) = self.accept(&lines[k..]) {
                        found = Some((k, accepted));
                        break;
                    }
                }
                if found.is_none() {
                    return;
                }
                found
            };
            match found {
                Some((at, (reply, Some(used)))) => {
                    self.emit(Ok(reply));
                    // What follows a reply whose end is known starts the next one.
                    from = at + used;
                    known_start = true;
                }
                Some((at, (reply, None))) => {
                    self.emit(Ok(reply));
                    from = at + 1;
                    known_start = false;
                }
                None => {
                    from += 1;
                    known_start = false;
                }
            }
        }
    }

    /// The reply that starts at `lines[0]`, and how many lines it takes if that is known (see
    /// [`parse_reply`]).
    fn accept(&mut self, lines: &[Vec<u8>]) -> Result<(Reply, Option<usize>), ScipError> {
        let (reply, used) = parse_reply(lines, self.max_value)?;
        self.check_echo(&reply)?;
        Ok((reply, used))
    }

    /// Checked mode: the echo must match a command sent. Mutates the expectations only on
    /// success, so trying several candidate suffixes is harmless.
    fn check_echo(&mut self, reply: &Reply) -> Result<(), ScipError> {
        if !self.checked {
            return Ok(());
        }
        if let Reply::Scan(scan) = reply
            && let ScanMode::Continuous {
                scans: remaining, ..
            } = scan.request.mode
        {
            let key = stream_key(scan.request, &scan.tag);
            if let Some(i) = self.streams.iter().position(|s| s.key == key) {
                let Some(stream) = self.streams.get_mut(i) else {
                    return Err(ScipError::UnexpectedEcho);
                };
                if !stream.accepts(remaining) {
                    return Err(ScipError::UnexpectedEcho);
                }
                stream.last_remaining = remaining;
                if stream.requested != 0 && remaining == 0 {
                    self.streams.remove(i);
                }
                return Ok(());
            }
            // The acknowledgement was lost: the first data frame starts the stream.
            let found = self
                .pending
                .iter()
                .enumerate()
                .find_map(|(i, p)| Stream::new(p).filter(|s| s.key == key).map(|s| (i, s)));
            let Some((i, mut stream)) = found else {
                return Err(ScipError::UnexpectedEcho);
            };
            if !stream.accepts(remaining) {
                return Err(ScipError::UnexpectedEcho);
            }
            self.pending.drain(..=i);
            stream.last_remaining = remaining;
            if !(stream.requested != 0 && remaining == 0) {
                self.add_stream(stream);
            }
            return Ok(());
        }
        let request = reply.request();
        let i = self
            .pending
            .iter()
            .position(|p| *p == request)
            .ok_or(ScipError::UnexpectedEcho)?;
        self.pending.drain(..=i);
        match request.command {
            Command::LaserOff | Command::Reset => self.streams.clear(),
            Command::Scan(_) if reply.status().is_ok() => {
                if let Some(stream) = Stream::new(&request) {
                    self.streams.retain(|s| s.key != stream.key);
                    self.add_stream(stream);
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn add_stream(&mut self, stream: Stream) {
        if self.streams.len() == MAX_STREAMS {
            self.streams.pop_front();
        }
        self.streams.push_back(stream);
    }
}

/// Parses the reply that starts at `lines[0]` (the lines up to the empty line). Also returns how
/// many of the lines the reply takes when that is known: all of them for a reply without scan
/// data; for a scan, the lines up to its last data block when every line up to it has its exact
/// length (what follows, e.g. the next frame after a lost terminator, is another reply), or all
/// of them when the damaged lines still add up to the scan's layout; `None` when the end of a
/// damaged scan is not known.
fn parse_reply(lines: &[Vec<u8>], max_value: u32) -> Result<(Reply, Option<usize>), ScipError> {
    let whole = Some(lines.len());
    let (echo, rest) = lines.split_first().ok_or(ScipError::MissingLine("echo"))?;
    let request = Request::parse(echo)?;
    let (status_line, body) = rest.split_first().ok_or(ScipError::MissingLine("status"))?;
    let status = Status::parse_line(status_line)?;
    // Body lines are numbered from 2 in errors: 0 is the echo, 1 the status.
    let ok = status.is_ok();
    match request.command {
        Command::Version if ok => {
            let fields = parse_fields(body)?;
            let info = VersionInfo {
                vendor: field(&fields, "VEND")?,
                product: field(&fields, "PROD")?,
                firmware: field(&fields, "FIRM")?,
                protocol: field(&fields, "PROT")?,
                serial: field(&fields, "SERI")?,
            };
            Ok((Reply::Version { request, info }, whole))
        }
        Command::Parameters if ok => {
            let fields = parse_fields(body)?;
            let params = SensorParameters {
                model: field(&fields, "MODL")?,
                min_range_mm: number(&fields, "DMIN")?,
                max_range_mm: number(&fields, "DMAX")?,
                steps_per_revolution: number(&fields, "ARES")?,
                first_step: number(&fields, "AMIN")?,
                last_step: number(&fields, "AMAX")?,
                front_step: number(&fields, "AFRT")?,
                scan_rpm: number(&fields, "SCAN")?,
            };
            Ok((Reply::Parameters { request, params }, whole))
        }
        Command::State if ok => {
            let fields = parse_fields(body)?;
            let state = SensorState {
                model: field(&fields, "MODL")?,
                laser: field(&fields, "LASR")?,
                scan_speed: field(&fields, "SCSP")?,
                measurement_mode: field(&fields, "MESM")?,
                bit_rate: field(&fields, "SBPS")?,
                time: field(&fields, "TIME")?,
                status: field(&fields, "STAT")?,
            };
            Ok((Reply::State { request, state }, whole))
        }
        Command::Time(TimeMode::Read) if ok => {
            let (line, tail) = body
                .split_first()
                .ok_or(ScipError::MissingLine("timestamp"))?;
            if !tail.is_empty() {
                return Err(ScipError::TrailingLines(tail.len()));
            }
            let timestamp_ms = parse_timestamp(line, 2)?;
            Ok((
                Reply::Time {
                    request,
                    timestamp_ms,
                },
                whole,
            ))
        }
        Command::Scan(scan) => match (scan.mode, status) {
            (ScanMode::Single, Status::OK) | (ScanMode::Continuous { .. }, Status::SCAN_DATA) => {
                let (scan, used) = parse_scan(scan, request.tag, status, body, max_value)?;
                // The echo and the status line come first.
                Ok((Reply::Scan(scan), used.map(|n| n + 2)))
            }
            _ => no_body(Reply::Status { request, status }, body).map(|r| (r, whole)),
        },
        _ => no_body(Reply::Status { request, status }, body).map(|r| (r, whole)),
    }
}

fn no_body(reply: Reply, body: &[Vec<u8>]) -> Result<Reply, ScipError> {
    if body.is_empty() {
        Ok(reply)
    } else {
        Err(ScipError::TrailingLines(body.len()))
    }
}

fn parse_timestamp(line: &[u8], index: usize) -> Result<u32, ScipError> {
    let content = check_summed_line(line, index)?;
    if content.len() != 4 {
        return Err(ScipError::BadTimestampLine);
    }
    decode_value(content)
}

/// A scan's data blocks, block by block: a block that does not verify costs only the values
/// it carries (see [`Scan::lost`]); the scan is an error only when its timestamp line fails or
/// no value survives. Returns the scan and the body lines it takes (see [`parse_reply`]).
///
/// Which block a line is decides which beams its values are, so a line is used only where its
/// place is clear. Bit errors and lost bytes can cut a line in two (a character read as LF)
/// or join two (a lost or damaged LF), but they do not move the lines around it: a line of a
/// block's exact length is taken as that block if every line before it has its exact length
/// and verifies (the prefix), or if the damaged lines between, taken as the blocks their
/// lengths allow, still come to the scan's block count. A frame whose last line is there but
/// whose lines do not add up (a loss of whole lines) gives nothing. Everything else is lost,
/// never guessed. What remains is the protocol's own limit: damage that keeps every length
/// and every 6-bit sum (two bit errors that cancel in one block, or a lost line made up by an
/// inserted one) is not seen.
fn parse_scan(
    request: ScanRequest,
    tag: Option<String>,
    status: Status,
    body: &[Vec<u8>],
    max_value: u32,
) -> Result<(Scan, Option<usize>), ScipError> {
    let (ts_line, lines) = body
        .split_first()
        .ok_or(ScipError::MissingLine("timestamp"))?;
    let timestamp_ms = parse_timestamp(ts_line, 2)?;
    if lines.is_empty() {
        return Err(ScipError::MissingLine("data"));
    }
    let layout = BlockLayout::new(request.data_len());
    // Each line verified once, on its own, wherever it goes. Body lines are numbered from 3 in
    // errors: 0 is the echo, 1 the status, 2 the time.
    let checked: Vec<Result<&[u8], ScipError>> = lines
        .iter()
        .enumerate()
        .map(|(k, l)| data_line(l, k + 3))
        .collect();
    let sound: Vec<bool> = checked.iter().map(Result::is_ok).collect();
    let placed = layout.place(lines, &sound);
    let mut data = vec![b'0'; layout.data_len];
    let mut verified = vec![false; layout.blocks];
    let mut first_error = None;
    for (block, line) in placed.lines.iter().enumerate() {
        let Some(k) = *line else {
            // Not placed: damaged, or its place is not certain.
            first_error.get_or_insert(ScipError::DataLengthMismatch {
                expected: layout.data_len,
                actual: lines.iter().map(|l| l.len().saturating_sub(1)).sum(),
            });
            continue;
        };
        match &checked[k] {
            Ok(content) => {
                data[block * BLOCK_LEN..][..content.len()].copy_from_slice(content);
                verified[block] = true;
            }
            Err(e) => {
                first_error.get_or_insert_with(|| e.clone());
            }
        }
    }
    let width = request.encoding.width();
    let blocks_of = |i: usize| (i * width / BLOCK_LEN, (i * width + width - 1) / BLOCK_LEN);
    // A value the sensor cannot send damns the blocks that carry it.
    for (i, chars) in data.chunks_exact(width).enumerate() {
        let (first, last) = blocks_of(i);
        if verified[first] && verified[last] && decode_value(chars).is_ok_and(|v| v > max_value) {
            verified[first] = false;
            verified[last] = false;
            first_error.get_or_insert(ScipError::ValueTooLarge {
                value: decode_value(chars).unwrap_or_default(),
                width,
            });
        }
    }
    let mut ranges_mm = Vec::with_capacity(request.points());
    let mut lost: Vec<Range<usize>> = Vec::new();
    for (i, chars) in data.chunks_exact(width).enumerate() {
        let (first, last) = blocks_of(i);
        if verified[first] && verified[last] {
            ranges_mm.push(decode_value(chars)?);
            continue;
        }
        ranges_mm.push(0);
        match lost.last_mut() {
            Some(run) if run.end == i => run.end = i + 1,
            _ => lost.push(i..i + 1),
        }
    }
    if lost.first().is_some_and(|run| run.len() == ranges_mm.len()) {
        return Err(first_error.unwrap_or(ScipError::MissingLine("data")));
    }
    let scan = Scan {
        request,
        tag,
        status,
        timestamp_ms,
        ranges_mm,
        lost,
    };
    // The timestamp line comes first.
    Ok((scan, placed.used.map(|n| n + 1)))
}

/// A data line's content, if its sum matches and every character is an encoding character.
/// The character check catches a flipped bit 6 or 7, which the 6-bit sum cannot see; such a
/// line may hold other damage the sum missed, so all of it is refused.
fn data_line(line: &[u8], index: usize) -> Result<&[u8], ScipError> {
    let content = check_summed_line(line, index)?;
    match content.iter().find(|c| !(0x30..=0x6f).contains(*c)) {
        Some(&byte) => Err(ScipError::InvalidEncodingChar { byte }),
        None => Ok(content),
    }
}

/// How a scan's data characters are cut into blocks: `BLOCK_LEN` each, the last one shorter.
struct BlockLayout {
    data_len: usize,
    blocks: usize,
}

/// Where the data lines of one scan go.
struct Placement {
    /// Per block, the index of the line that is certainly that block, if one is.
    lines: Vec<Option<usize>>,
    /// Lines the scan takes, when known (see [`parse_reply`]).
    used: Option<usize>,
}

impl BlockLayout {
    fn new(data_len: usize) -> BlockLayout {
        BlockLayout {
            data_len,
            blocks: data_len.div_ceil(BLOCK_LEN),
        }
    }

    /// Characters of line `block`, its sum included. Lines past the last block (another
    /// frame's, after a lost terminator) are taken as full blocks.
    fn line_len(&self, block: usize) -> usize {
        if block + 1 < self.blocks || block >= self.blocks {
            BLOCK_LEN + 1
        } else {
            self.data_len - BLOCK_LEN * (self.blocks - 1) + 1
        }
    }

    /// `sound[k]`: line `k` verifies on its own.
    fn place(&self, lines: &[Vec<u8>], sound: &[bool]) -> Placement {
        // (block, line) of every line with its block's exact length.
        let mut exact: Vec<(usize, usize)> = Vec::with_capacity(self.blocks);
        // How many of `exact` come before the first damaged line. A line of the right length
        // that does not verify ends it too: it may be the head of one line joined to the tail
        // of a later one, by a loss of whole lines' worth of bytes.
        let mut prefix = None;
        let mut block = 0;
        let mut k = 0;
        while let Some(line) = lines.get(k) {
            let want = self.line_len(block);
            let len = line.len();
            if len == want {
                if !sound.get(k).copied().unwrap_or(false) {
                    prefix.get_or_insert(exact.len());
                }
                exact.push((block, k));
                block += 1;
                k += 1;
                continue;
            }
            prefix.get_or_insert(exact.len());
            k += 1;
            if len < want {
                // A block that lost characters, or the pieces of one that a damaged character
                // cut: pieces that add up to at most one block are one block.
                let mut total = len;
                while let Some(next) = lines.get(k) {
                    if total + 1 + next.len() > want {
                        break;
                    }
                    total += 1 + next.len();
                    k += 1;
                }
                block += 1;
            } else {
                // Blocks joined by a lost LF, or a block with an extra character: as many
                // blocks as come nearest its length.
                let mut span = want;
                block += 1;
                loop {
                    let longer = span + 1 + self.line_len(block);
                    if longer.abs_diff(len) >= span.abs_diff(len) {
                        break;
                    }
                    span = longer;
                    block += 1;
                }
            }
        }
        let consistent = block == self.blocks;
        let mut prefix = prefix.unwrap_or(exact.len());
        // The frame's last line is here, but the lines before it do not add up: whole lines
        // were lost (or made) somewhere, and a join that happened to verify could have shifted
        // every line after it. Nothing of the damaged frame is placed then.
        let ends_here = lines
            .last()
            .is_some_and(|l| l.len() == self.line_len(self.blocks - 1));
        if !consistent && prefix < self.blocks && ends_here {
            prefix = 0;
        }
        let mut placed = vec![None; self.blocks];
        for (i, &(b, line)) in exact.iter().enumerate() {
            if (i < prefix || consistent)
                && let Some(slot) = placed.get_mut(b)
            {
                *slot = Some(line);
            }
        }
        let used = if prefix >= self.blocks {
            Some(self.blocks)
        } else if consistent {
            Some(lines.len())
        } else {
            None
        };
        Placement {
            lines: placed,
            used,
        }
    }
}

/// `KEY:value;sum` lines. The SCIP 2.0 spec sums `KEY:value` without the `;` (`DMIN:20;4`),
/// but the firmware of some models sums it with the `;` (`DMIN:20;o`); Hokuyo's own library
/// accepts both, and so does this, provided every line of the reply uses the same one. Taking
/// either sum line by line would let a single damaged character through: `;` is 0x3b, -5
/// modulo 64, so a digit changed by +-5 (`1024` -> `6024`) moves a line from one sum to the
/// other. The structural checks below (the `;`, the capitals-and-digits key, the printable
/// value, digits-only numbers) are unchanged.
fn parse_fields(body: &[Vec<u8>]) -> Result<Vec<(String, String)>, ScipError> {
    // Whether the sums include the `;`: set by the first line, required of the others.
    let mut with_semicolon = None;
    body.iter()
        .enumerate()
        .map(|(i, line)| {
            let (&found, rest) = line.split_last().ok_or(ScipError::BadParameterLine)?;
            let content = rest.strip_suffix(b";").ok_or(ScipError::BadParameterLine)?;
            let (without, with) = (super::checksum(content), super::checksum(rest));
            let matched = if found == without {
                Some(false)
            } else if found == with {
                Some(true)
            } else {
                None
            };
            let convention = *with_semicolon.get_or_insert(matched.unwrap_or(false));
            if matched != Some(convention) {
                return Err(ScipError::BadChecksum {
                    line: i + 2,
                    expected: if convention { with } else { without },
                    found,
                });
            }
            let colon = content
                .iter()
                .position(|&b| b == b':')
                .ok_or(ScipError::BadParameterLine)?;
            let (key, value) = content.split_at(colon);
            let value = value.get(1..).unwrap_or_default();
            // Capitals and digits only: a lower-case letter is a digit with bit 6 flipped.
            if key.is_empty()
                || !key
                    .iter()
                    .all(|&b| b.is_ascii_uppercase() || b.is_ascii_digit())
            {
                return Err(ScipError::BadParameterLine);
            }
            if !value.iter().all(|&b| (0x20..=0x7e).contains(&b)) {
                return Err(ScipError::InvalidText);
            }
            // Both checked ASCII above.
            let key = String::from_utf8(key.to_vec()).map_err(|_| ScipError::InvalidText)?;
            let value = String::from_utf8(value.to_vec()).map_err(|_| ScipError::InvalidText)?;
            Ok((key, value))
        })
        .collect()
}

fn field(fields: &[(String, String)], key: &'static str) -> Result<String, ScipError> {
    fields
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.clone())
        .ok_or(ScipError::MissingParameter(key))
}

fn number(fields: &[(String, String)], key: &'static str) -> Result<u32, ScipError> {
    let value = field(fields, key)?;
    // Digits only (no sign, no spaces): `parse` alone would accept "+20".
    if value.is_empty() || !value.bytes().all(|b| b.is_ascii_digit()) {
        return Err(ScipError::BadParameterValue { key });
    }
    value
        .parse()
        .map_err(|_| ScipError::BadParameterValue { key })
}

#[cfg(test)]
mod tests {
    // Lost beams are lists of ranges, one range long as often as not.
    #![allow(clippy::single_range_in_vec_init)]
    use super::*;
    use crate::scip::device::{continuous_scan_frame, single_scan_reply, status_reply};
    use crate::scip::{RangeEncoding, TimeMode};

    fn drain(d: &mut ReplyDecoder) -> Vec<Result<Reply, ScipError>> {
        std::iter::from_fn(|| d.next_reply()).collect()
    }

    fn gd() -> Request {
        Request::parse(b"GD0000000401").unwrap()
    }

    fn gd_bytes(ts: u32) -> Vec<u8> {
        single_scan_reply(b"GD0000000401", ts, &[100, 200, 300, 400, 500]).unwrap()
    }

    #[test]
    fn decodes_a_hand_written_reply_split_anywhere() {
        // GS 0000..0001: values 1234 ("CB") and 4095 ("oo"); block "CBoo" sums to 0x163 ->
        // 0x23 + 0x30 = 'S'. Timestamp "0000" sums to 0xc0 -> '0'.
        let bytes = b"GS0000000101\n00P\n00000\nCBooS\n\n";
        for split in 0..bytes.len() {
            let mut d = ReplyDecoder::unchecked();
            d.push(&bytes[..split]);
            d.push(&bytes[split..]);
            let replies = drain(&mut d);
            let [Ok(Reply::Scan(scan))] = replies.as_slice() else {
                panic!("{replies:?}")
            };
            assert_eq!(scan.request.encoding, RangeEncoding::TwoChar);
            assert_eq!(scan.ranges_mm, vec![1234, 4095]);
            assert_eq!(scan.timestamp_ms, 0);
        }
    }

    #[test]
    fn a_scan_with_one_bad_line_sum_is_an_error_not_data() {
        let mut bytes = gd_bytes(9);
        // The data block is the fourth line; corrupt its sum character.
        let line_starts: Vec<usize> = std::iter::once(0)
            .chain(
                bytes
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| **b == b'\n')
                    .map(|(i, _)| i + 1),
            )
            .collect();
        let sum_at = line_starts[4] - 2;
        bytes[sum_at] = if bytes[sum_at] == b'0' { b'1' } else { b'0' };
        let mut d = ReplyDecoder::new();
        d.expect(&gd());
        d.expect(&gd());
        d.push(&bytes);
        d.push(&gd_bytes(10));
        let replies = drain(&mut d);
        assert!(
            matches!(replies[0], Err(ScipError::BadChecksum { line: 3, .. })),
            "{replies:?}"
        );
        let Ok(Reply::Scan(scan)) = &replies[1] else {
            panic!("{replies:?}")
        };
        assert_eq!(scan.timestamp_ms, 10);
        assert_eq!(replies.len(), 2);
    }

    #[test]
    fn a_lost_terminator_loses_no_reply() {
        let mut bytes = gd_bytes(1);
        bytes.pop(); // the empty line's LF
        bytes.extend(gd_bytes(2));
        let mut d = ReplyDecoder::new();
        d.expect(&gd());
        d.expect(&gd());
        d.push(&bytes);
        let stamps: Vec<u32> = drain(&mut d)
            .into_iter()
            .map(|r| match r {
                Ok(Reply::Scan(s)) if s.is_complete() => s.timestamp_ms,
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(stamps, [1, 2]);
    }

    /// A 1081-beam `MD` frame (51 data lines, the last one 43 characters) damaged one way,
    /// then a clean frame: which beams the damaged one loses.
    fn damaged_md(damage: impl FnOnce(&mut Vec<u8>, &[usize])) -> Vec<Result<Reply, ScipError>> {
        let echo = b"MD0000108001000";
        let codes: Vec<u32> = (0..1081).map(|i| 100 + 7 * i).collect();
        let mut bytes = continuous_scan_frame(echo, 0, 1, &codes).unwrap();
        // Start of each line: echo 0, status 1, timestamp 2, data blocks from 3.
        let starts: Vec<usize> = std::iter::once(0)
            .chain(
                bytes
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| **b == b'\n')
                    .map(|(i, _)| i + 1),
            )
            .collect();
        damage(&mut bytes, &starts);
        bytes.extend(continuous_scan_frame(echo, 0, 2, &codes).unwrap());
        let mut d = ReplyDecoder::new();
        d.expect(&Request::parse(echo).unwrap());
        d.push(&bytes);
        let replies = drain(&mut d);
        for r in &replies {
            if let Ok(Reply::Scan(s)) = r {
                for (i, &v) in s.ranges_mm.iter().enumerate() {
                    let lost = s.lost.iter().any(|run| run.contains(&i));
                    assert_eq!(v, if lost { 0 } else { codes[i] }, "beam {i}");
                }
            }
        }
        replies
    }

    /// The lost beams of each reply (`None` for an error).
    fn lost(replies: &[Result<Reply, ScipError>]) -> Vec<Option<Vec<Range<usize>>>> {
        replies
            .iter()
            .map(|r| match r {
                Ok(Reply::Scan(s)) => Some(s.lost.clone()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_damaged_data_block_costs_only_its_beams() {
        // Block 10 holds characters 640..704: beams 213 (639..642, which starts in block 9) to
        // 234 (702..705, which runs into block 11).
        let block10 = Some(vec![213..235]);
        let flipped = damaged_md(|b, at| b[at[13] + 5] ^= 0x04);
        assert_eq!(lost(&flipped), [block10.clone(), Some(vec![])]);
        let dropped = damaged_md(|b, at| {
            b.remove(at[13] + 5);
        });
        assert_eq!(lost(&dropped), [block10.clone(), Some(vec![])]);
        let inserted = damaged_md(|b, at| b.insert(at[13] + 5, b'A'));
        assert_eq!(lost(&inserted), [block10.clone(), Some(vec![])]);
        // 'J' with bit 6 flipped is an LF: the block comes in two pieces.
        let split = damaged_md(|b, at| b[at[13] + 5] = b'\n');
        assert_eq!(lost(&split), [block10, Some(vec![])]);
        // A lost LF joins blocks 10 and 11: beams 213 to 255 (765..768, the last one of block 11).
        let joined = damaged_md(|b, at| {
            b.remove(at[14] - 1);
        });
        assert_eq!(lost(&joined), [Some(vec![213..256]), Some(vec![])]);
        // Two places: the lines between are placed because the damage adds up to the layout.
        let two = damaged_md(|b, at| {
            b[at[40] + 1] ^= 0x01;
            b.remove(at[4] + 3);
        });
        assert_eq!(lost(&two), [Some(vec![21..43, 789..811]), Some(vec![])]);
        // The last block (characters 3200..3243): beams 1066 (3198..3201, also in block 49) to 1080.
        let last = damaged_md(|b, at| b[at[53] + 2] ^= 0x02);
        assert_eq!(lost(&last), [Some(vec![1066..1081]), Some(vec![])]);
    }

    /// A loss of a whole line's worth of bytes from the middle of line 13 (block 10) joins its
    /// head to the tail of block 11 in a line of exactly a block's length: every later line
    /// would sit one block early. Nothing of that frame is used; the next one is whole.
    #[test]
    fn a_loss_of_whole_lines_costs_the_frame_not_a_shift() {
        for lines in [1, 2] {
            let replies = damaged_md(|b, at| {
                b.drain(at[13] + 20..at[13] + 20 + 66 * lines);
            });
            assert_eq!(lost(&replies), [None, Some(vec![])], "{lines} lines");
        }
        // The same loss at the end of a line: the lines that follow are whole and verify.
        let replies = damaged_md(|b, at| {
            b.drain(at[13]..at[14]);
        });
        assert_eq!(lost(&replies), [None, Some(vec![])]);
    }

    #[test]
    fn damage_outside_the_data_loses_the_frame_only() {
        // Echo, status and timestamp lines: the frame cannot be trusted at all.
        for line in 0..3 {
            let replies = damaged_md(|b, at| b[at[line] + 1] ^= 0x01);
            assert_eq!(lost(&replies), [None, Some(vec![])], "line {line}");
        }
        // The terminator overwritten: this frame is whole, the next one's echo is damaged.
        let replies = damaged_md(|b, _| {
            let n = b.len();
            b[n - 1] = b'M';
        });
        assert_eq!(lost(&replies), [Some(vec![]), None]);
        // The terminator lost: both frames are whole.
        let replies = damaged_md(|b, _| {
            b.pop();
        });
        assert_eq!(lost(&replies), [Some(vec![]), Some(vec![])]);
    }

    #[test]
    fn garbage_and_overlong_lines_are_errors_then_decoding_resumes() {
        let mut d = ReplyDecoder::unchecked();
        d.push(&[0xAA; 1000]);
        d.push(b"\n");
        d.push(b"noise\nmore noise\n");
        d.push(&status_reply(b"BM", Status::OK));
        let replies = drain(&mut d);
        assert_eq!(replies[0], Err(ScipError::LineTooLong));
        assert_eq!(
            replies.last(),
            Some(&Ok(Reply::Status {
                request: Request::new(Command::LaserOn),
                status: Status::OK
            }))
        );
    }

    #[test]
    fn endless_lines_without_terminator_slide_the_window() {
        let mut d = ReplyDecoder::unchecked();
        for _ in 0..1000 {
            d.push(b"xyz\n");
        }
        d.push(&status_reply(b"QT", Status::OK));
        let replies = drain(&mut d);
        assert_eq!(
            replies[0],
            Err(ScipError::ReplyTooLong {
                max: MAX_REPLY_LINES
            })
        );
        assert_eq!(replies.len(), 2);
        assert!(replies[1].is_ok());
        assert!(d.lines.is_empty());
    }

    #[test]
    fn error_status_replies_are_values() {
        let mut d = ReplyDecoder::new();
        let md = Request::parse(b"MD0000000401000").unwrap();
        d.expect(&md);
        // "0A" sums to 0x71 -> 0x31 + 0x30 = 'a'.
        d.push(b"MD0000000401000\n0Aa\n\n");
        assert_eq!(
            drain(&mut d),
            vec![Ok(Reply::Status {
                request: md,
                status: Status(*b"0A")
            })]
        );
    }

    #[test]
    fn md_frames_need_a_matching_stream_and_a_falling_count() {
        let md = Request::parse(b"MD0000000401003").unwrap();
        let frame = |remaining| {
            continuous_scan_frame(b"MD0000000401003", remaining, 5, &[1, 2, 3, 4, 5]).unwrap()
        };
        let mut d = ReplyDecoder::new();
        d.push(&frame(2));
        assert_eq!(drain(&mut d), vec![Err(ScipError::UnexpectedEcho)]);
        d.expect(&md);
        // The acknowledgement was lost: the first frame still starts the stream.
        d.push(&frame(2));
        d.push(&frame(2)); // repeated count: impossible, rejected
        d.push(&frame(0));
        d.push(&frame(0)); // after the last frame the stream is over
        let replies = drain(&mut d);
        assert!(matches!(&replies[0], Ok(Reply::Scan(s)) if s.remaining_scans() == Some(2)));
        assert_eq!(replies[1], Err(ScipError::UnexpectedEcho));
        assert!(matches!(&replies[2], Ok(Reply::Scan(s)) if s.remaining_scans() == Some(0)));
        assert_eq!(replies[3], Err(ScipError::UnexpectedEcho));
    }

    #[test]
    fn laser_off_ends_streams() {
        let md = Request::parse(b"MD0000000401000").unwrap();
        let qt = Request::new(Command::LaserOff);
        let frame = continuous_scan_frame(b"MD0000000401000", 0, 5, &[1, 2, 3, 4, 5]).unwrap();
        let mut d = ReplyDecoder::new();
        d.expect(&md);
        d.push(&status_reply(b"MD0000000401000", Status::OK));
        d.push(&frame);
        d.expect(&qt);
        d.push(&status_reply(b"QT", Status::OK));
        d.push(&frame);
        let replies = drain(&mut d);
        assert_eq!(replies.len(), 4);
        assert!(replies[..3].iter().all(Result::is_ok));
        assert_eq!(replies[3], Err(ScipError::UnexpectedEcho));
    }

    #[test]
    fn structural_checks_catch_what_the_six_bit_sum_cannot() {
        let good = gd_bytes(3);
        let data_line = good.split(|&b| b == b'\n').nth(3).unwrap().to_vec();
        // Inserting '@' (0x40, a multiple of 64) keeps the sum; the length check catches it.
        let mut with_at = data_line.clone();
        with_at.insert(1, b'@');
        // Flipping bit 6 keeps the sum; the character range check catches it.
        let mut flipped = data_line.clone();
        flipped[0] ^= 0x40;
        for bad_line in [with_at, flipped] {
            let bytes = [
                b"GD0000000401\n00P\n".as_slice(),
                &good[17..23],
                &bad_line,
                b"\n\n",
            ]
            .concat();
            let mut d = ReplyDecoder::unchecked();
            d.push(&bytes);
            let replies = drain(&mut d);
            assert_eq!(replies.len(), 1);
            assert!(replies[0].is_err(), "{replies:?}");
        }
    }

    #[test]
    fn tm1_and_status_only_replies() {
        let mut d = ReplyDecoder::new();
        let tm0 = Request::new(Command::Time(TimeMode::Enter));
        d.expect(&tm0);
        d.push(b"TM0\n00P\n\n");
        assert_eq!(
            drain(&mut d),
            vec![Ok(Reply::Status {
                request: tm0,
                status: Status::OK
            })]
        );
        let mut d = ReplyDecoder::unchecked();
        d.push(b"TM1\n00P\n\n");
        assert_eq!(
            drain(&mut d),
            vec![Err(ScipError::MissingLine("timestamp"))]
        );
        d.push(b"BM\n00P\nextra\n\n");
        assert_eq!(drain(&mut d), vec![Err(ScipError::TrailingLines(1))]);
    }

    /// Fields of a `VV` reply, each line's sum given explicitly.
    fn vv_reply(sums: [u8; 5]) -> Vec<u8> {
        let lines = ["VEND:a", "PROD:b", "FIRM:c", "PROT:d", "SERI:e"];
        let mut out = b"VV\n00P\n".to_vec();
        for (line, sum) in lines.iter().zip(sums) {
            out.extend_from_slice(line.as_bytes());
            out.push(b';');
            out.push(sum);
            out.push(b'\n');
        }
        out.push(b'\n');
        out
    }

    #[test]
    fn parameter_lines_with_bad_sums_are_rejected() {
        // Sums by hand. Without the ';': "VEND:a" = 0x56+0x45+0x4e+0x44+0x3a+0x61 = 0x1c8 ->
        // 0x08 + 0x30 = '8'; "PROD:b" = 0x1d1 -> 'A'; "FIRM:c" = 0x1cb -> ';'; "PROT:d" =
        // 0x1e3 -> 'S'; "SERI:e" = 0x1d2 -> 'B'. With the ';' (0x3b) each is 0x3b more:
        // 0x203 -> '3', 0x20c -> '<', 0x206 -> '6', 0x21e -> 'N', 0x20d -> '='.
        let without = *b"8A;SB";
        let with = *b"3<6N=";
        for sums in [without, with] {
            let mut d = ReplyDecoder::unchecked();
            d.push(&vv_reply(sums));
            let replies = drain(&mut d);
            assert!(
                matches!(&replies[..], [Ok(Reply::Version { info, .. })] if info.serial == "e"),
                "{sums:?}: {replies:?}"
            );
        }
        // A sum that is neither, on any line, loses the reply; so does a line summed the other
        // way than the first (one damaged character can do that).
        for line in 0..5 {
            for (base, other) in [
                (without, b'P'),
                (with, b'P'),
                (without, with[line]),
                (with, without[line]),
            ] {
                let mut sums = base;
                sums[line] = other;
                let mut d = ReplyDecoder::unchecked();
                d.push(&vv_reply(sums));
                let replies = drain(&mut d);
                // A first line summed the other way sets the rule; the second breaks it.
                let bad_line = if line == 0 && other != b'P' {
                    3
                } else {
                    line + 2
                };
                assert!(
                    matches!(
                        &replies[..],
                        [Err(ScipError::BadChecksum { line: l, .. })] if *l == bad_line
                    ),
                    "line {line} of {base:?} set to {other}: {replies:?}"
                );
            }
        }
        // The damage the mixed rule is there for: "ARES:1024;\\" (spec sum) with the '1'
        // changed to '6' (+5) carries the with-';' sum of "ARES:6024".
        assert_eq!(super::super::checksum(b"ARES:1024"), b'\\');
        assert_eq!(super::super::checksum(b"ARES:6024;"), b'\\');
        let mut d = ReplyDecoder::unchecked();
        d.push(b"PP\n00P\nMODL:X;0\nDMIN:20;5\n\n");
        let replies = drain(&mut d);
        assert!(
            matches!(replies[0], Err(ScipError::BadChecksum { .. })),
            "{replies:?}"
        );
    }
}
