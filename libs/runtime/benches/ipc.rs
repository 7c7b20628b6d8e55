//! IPC benchmark (issue #9, item 4): the project's iceoryx2 ports with event wake-up against a
//! Unix domain socket carrying postcard-serialized samples, between two processes, in one run.
//!
//! ```sh
//! cargo bench -p runtime --bench ipc             # the full run (about 3 minutes), one table
//! cargo bench -p runtime --bench ipc -- --quick  # a smoke run of a few seconds
//! cargo bench -p runtime --bench ipc -- --fifo 40  # sender SCHED_FIFO 40, receiver 42
//! cargo bench -p runtime --bench ipc -- --fifo 40 --cpus 1  # and both on CPU 1, as the robot's loop
//! cargo bench -p runtime --bench ipc -- --fifo 40 --cpus 1 --wake-latency 0  # idle CPUs poll
//! cargo bench -p runtime --bench ipc -- --fifo 40 --cpus 1 --wake-latency 0 --mlockall  # as the loop
//! cargo bench -p runtime --bench ipc -- --slow-blocks 100  # 1000 samples each at 10 Hz (8 min)
//! ```
//! `cargo test -p runtime` runs the smoke mode too (this target has `test = true`, and only
//! `cargo bench` passes `--bench`), so the benchmark cannot rot.
//!
//! The binary re-executes itself as the sender (`IPC_BENCH_SENDER`, with `ROBOT_STATE_DIR` in a
//! scratch folder), which re-executes it as the receiver (`IPC_BENCH_RECEIVER` names the folder
//! of the sockets); a control socket tells the receiver what each block is and brings its
//! measurements back.
//!
//! What is measured, per message, on `CLOCK_MONOTONIC` (one machine, one clock):
//! - The sender writes the whole payload every message (a `LidarScan`, 4.6 KiB, or a
//!   `TrinocularFrame`, 900 KiB): iceoryx2 into the loaned sample (`runtime::Publisher`, which
//!   zeroes it with `loan_zeroed` first), the socket into its own message struct. Then it takes
//!   `t0` and sends: iceoryx2 `send` + event `notify`; the socket `postcard::to_slice` into a
//!   reused buffer, a length prefix and `write_all`.
//! - The receiver blocks: iceoryx2 in a WaitSet on the paired event service
//!   (`runtime::Subscriber`, which validates every sample), the socket in `read`. It takes `t1`
//!   once it holds the sample (iceoryx2: received and validated; socket: read whole and
//!   deserialized, the pixel rows borrowed from the read buffer, the best case for the socket),
//!   then reads and checks every byte of the payload and takes `t2`.
//! - Latency = `t1 - t0`; "incl. read" = `t2 - t0`.
//! - Blocks interleave A B A B (every mechanism and payload in turn, repeatedly), so the noise of
//!   a shared machine hits all of them alike. The sender paces at 10 Hz or 1 kHz without
//!   catch-up bursts.
//! - Wake-up floor: the socket carries `t0` alone (8 bytes, no serialization) to a receiver
//!   blocked in `read`, which is what waking a process through a socket costs before any
//!   payload. iceoryx2's event wakes its listener through a Unix datagram socket too (its
//!   recommended event on Linux), so below the table the bench prints this floor's p99 next to
//!   the p99 that is 10 times below the socket's frame.
//! - Ping-pong floor: a `MotorCommand` (304 bytes) there and back with both sides busy polling
//!   (no wake-up); the round trip is reported.
//!
//! Known costs of the project's ports in the iceoryx2 numbers: `publish` always notifies (a
//! syscall) even when the receiver polls, and saves the sequence reservation (a state file
//! write every 1000 samples) after the notify, so on one CPU it may delay the next message's
//! sending, not a message in flight.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![forbid(unsafe_code)]

use hdrhistogram::Histogram;
use ipc_types::{IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH, LidarScan, MAX_BEAMS, MAX_TRACE};
use ipc_types::{MotorCommand, TrinocularFrame};
use runtime::{Context, Namespace, Publisher, Shutdown, Subscriber, clock, wait_once};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

const SENDER_ENV: &str = "IPC_BENCH_SENDER";
const RECEIVER_ENV: &str = "IPC_BENCH_RECEIVER";
const NAMESPACE_ENV: &str = "IPC_BENCH_NAMESPACE";
/// Generous: the machine is shared; a block that takes this much longer than planned is reported
/// with what it got.
const WATCHDOG: Duration = Duration::from_secs(30);

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Mech {
    Iox2,
    Uds,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Payload {
    /// The send stamp alone (8 bytes, socket only): the wake-up floor of a blocking receiver.
    Stamp,
    Scan,
    Frame,
    /// Ping-pong with busy polling.
    Ping,
}

impl Mech {
    fn name(self) -> &'static str {
        match self {
            Mech::Iox2 => "iceoryx2",
            Mech::Uds => "uds+postcard",
        }
    }
    fn parse(s: &str) -> Mech {
        match s {
            "iox2" => Mech::Iox2,
            _ => Mech::Uds,
        }
    }
    fn code(self) -> &'static str {
        match self {
            Mech::Iox2 => "iox2",
            Mech::Uds => "uds",
        }
    }
}

impl Payload {
    fn name(self) -> &'static str {
        match self {
            Payload::Stamp => "stamp only (the wake-up floor)",
            Payload::Scan => "LidarScan",
            Payload::Frame => "TrinocularFrame",
            Payload::Ping => "MotorCommand",
        }
    }
    fn code(self) -> &'static str {
        match self {
            Payload::Stamp => "stamp",
            Payload::Scan => "scan",
            Payload::Frame => "frame",
            Payload::Ping => "ping",
        }
    }
    fn parse(s: &str) -> Payload {
        match s {
            "stamp" => Payload::Stamp,
            "scan" => Payload::Scan,
            "frame" => Payload::Frame,
            _ => Payload::Ping,
        }
    }
}

/// How many messages, in how many blocks.
#[derive(Debug, Clone, Copy)]
struct Plan {
    slow_blocks: usize,
    slow_per_block: usize,
    fast_blocks: usize,
    fast_per_block: usize,
    ping_blocks: usize,
    ping_per_block: usize,
}

impl Plan {
    /// 10 Hz: 30 blocks of 10 per mechanism and payload = 300 samples each, about 135 s in all
    /// (with 60, the p99 was the maximum: one wake-up spike decided the ratio);
    /// 1 kHz: 10 blocks of 500 = 5000 samples each, about 20 s; ping-pong: 10 x 2000.
    const FULL: Plan = Plan {
        slow_blocks: 30,
        slow_per_block: 10,
        fast_blocks: 10,
        fast_per_block: 500,
        ping_blocks: 10,
        ping_per_block: 2000,
    };
    const QUICK: Plan = Plan {
        slow_blocks: 2,
        slow_per_block: 2,
        fast_blocks: 2,
        fast_per_block: 10,
        ping_blocks: 2,
        ping_per_block: 20,
    };
}

// ---------------------------------------------------------------------------------------------
// The payload contents: a function of the message index, so the receiver checks every value.

fn range_of(i: u32, beam: usize) -> f32 {
    1.0 + ((i as usize + beam) % 1000) as f32 * 0.001
}

fn pixel_of(i: u32, camera: usize, k: usize) -> u8 {
    (i as usize + camera * 7 + k) as u8
}

fn fill_ranges(i: u32, ranges: &mut [f32]) {
    for (beam, r) in ranges.iter_mut().enumerate() {
        *r = range_of(i, beam);
    }
}

fn fill_image(i: u32, camera: usize, image: &mut [u8]) {
    for (k, px) in image.iter_mut().enumerate() {
        *px = pixel_of(i, camera, k);
    }
}

fn check_ranges(i: u32, ranges: &[f32]) {
    assert_eq!(ranges.len(), MAX_BEAMS);
    let bad = ranges
        .iter()
        .enumerate()
        .filter(|(beam, r)| **r != range_of(i, *beam))
        .count();
    assert_eq!(bad, 0, "scan {i}: {bad} ranges differ");
}

/// Reads every pixel (a sum, at memory speed) and checks the sum and a few pixels against
/// the pattern of frame `i`.
fn check_image(i: u32, camera: usize, image: &[u8]) {
    assert_eq!(image.len(), IMAGE_PIXELS);
    let sum: u64 = image
        .chunks_exact(8)
        .map(|c| {
            let w = u64::from_le_bytes(c.try_into().unwrap_or([0; 8]));
            // The eight bytes of the word, summed pairwise without overflow.
            let pairs = (w & 0x00ff_00ff_00ff_00ff) + ((w >> 8) & 0x00ff_00ff_00ff_00ff);
            let quads = (pairs & 0x0000_ffff_0000_ffff) + ((pairs >> 16) & 0x0000_ffff_0000_ffff);
            (quads & 0xffff_ffff) + (quads >> 32)
        })
        .sum();
    // The pattern runs through every byte value IMAGE_PIXELS / 256 times.
    const _: () = assert!(IMAGE_PIXELS.is_multiple_of(256));
    let want = (IMAGE_PIXELS / 256) as u64 * (0..256u64).sum::<u64>();
    assert_eq!(sum, want, "frame {i} camera {camera}: pixel sum");
    for k in [0, IMAGE_PIXELS / 2, IMAGE_PIXELS - 1] {
        assert_eq!(
            image[k],
            pixel_of(i, camera, k),
            "frame {i} camera {camera} pixel {k}"
        );
    }
}

fn fill_scan(i: u32, s: &mut LidarScan) {
    s.device_stamp_ms = i;
    s.count = MAX_BEAMS as u32;
    s.beam_dt_ns = 25_000;
    s.scan_period_ns = 25_000_000;
    s.first_angle_rad = -2.356;
    s.angle_step_rad = 0.004363;
    s.min_range_m = 0.02;
    s.max_range_m = 30.0;
    fill_ranges(i, &mut s.range_m);
}

fn fill_frame(i: u32, f: &mut TrinocularFrame) {
    f.width = IMAGE_WIDTH as u32;
    f.height = IMAGE_HEIGHT as u32;
    f.frame_index = i as u64;
    for (camera, image) in f.image.iter_mut().enumerate() {
        fill_image(i, camera, image);
    }
}

// ---------------------------------------------------------------------------------------------
// The socket's messages: serde mirrors of the samples, every field serialized.

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct HeaderMsg {
    seq: u64,
    stamp_ns: u64,
    trace_len: u32,
    trace_dropped: u32,
    /// (t_ns, stage, event)
    trace: [(u64, u8, u8); MAX_TRACE],
}

#[derive(Debug, Serialize, Deserialize)]
struct ScanMsg<R> {
    header: HeaderMsg,
    device_stamp_ms: u32,
    count: u32,
    beam_dt_ns: u32,
    scan_period_ns: u32,
    first_angle_rad: f32,
    angle_step_rad: f32,
    min_range_m: f32,
    max_range_m: f32,
    range_m: R,
}

/// Serializes as bytes (one copy), not as a sequence of `u8` (a call per pixel): the socket's
/// best case. The wire format is the same, so the receiver borrows the rows as `&[u8]`.
#[derive(Debug)]
struct Bytes<'a>(&'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

#[derive(Debug, Serialize)]
struct FrameOut<'a> {
    header: HeaderMsg,
    width: u32,
    height: u32,
    frame_index: u64,
    image: [Bytes<'a>; 3],
}

#[derive(Debug, Deserialize)]
struct FrameIn<'a> {
    header: HeaderMsg,
    width: u32,
    height: u32,
    frame_index: u64,
    #[serde(borrow)]
    image: [&'a [u8]; 3],
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct CommandMsg {
    header: HeaderMsg,
    v_mps: f64,
    w_radps: f64,
    valid_until_ns: u64,
}

/// A length-prefixed postcard message on a stream.
fn write_msg<T: Serialize>(stream: &mut UnixStream, msg: &T, buf: &mut [u8]) -> usize {
    let len = postcard::to_slice(msg, &mut buf[4..]).unwrap().len();
    buf[..4].copy_from_slice(&(len as u32).to_le_bytes());
    write_all_spin(stream, &buf[..4 + len]);
    len
}

/// Reads one length-prefixed message into `buf`; returns its bytes.
fn read_msg<'b>(stream: &mut UnixStream, buf: &'b mut Vec<u8>) -> &'b [u8] {
    let mut len = [0u8; 4];
    read_exact_spin(stream, &mut len);
    let len = u32::from_le_bytes(len) as usize;
    if buf.len() < len {
        buf.resize(len, 0);
    }
    read_exact_spin(stream, &mut buf[..len]);
    &buf[..len]
}

/// `read_exact` that also spins on a non-blocking socket (the busy-polling ping-pong).
fn read_exact_spin(stream: &mut UnixStream, mut buf: &mut [u8]) {
    while !buf.is_empty() {
        match stream.read(buf) {
            Ok(0) => panic!("socket closed"),
            Ok(n) => buf = &mut buf[n..],
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {}
            Err(e) => panic!("socket read: {e}"),
        }
    }
}

fn write_all_spin(stream: &mut UnixStream, mut buf: &[u8]) {
    while !buf.is_empty() {
        match stream.write(buf) {
            Ok(n) => buf = &buf[n..],
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {}
            Err(e) => panic!("socket write: {e}"),
        }
    }
}

/// Room for the largest message: the frame plus its header and length prefixes.
const WIRE_BUF: usize = 3 * IMAGE_PIXELS + 64 * 1024;

// ---------------------------------------------------------------------------------------------
// The sender: this process.

struct Sender {
    scans: Publisher<LidarScan>,
    frames: Publisher<TrinocularFrame>,
    pings: Publisher<MotorCommand>,
    pongs: Subscriber<MotorCommand>,
    data: UnixStream,
    control: BufReader<UnixStream>,
    buf: Vec<u8>,
    ranges: Vec<f32>,
    images: [Vec<u8>; 3],
    _ctx: (Context, Context),
}

/// The measurements of one (mechanism, payload, rate).
struct Series {
    wire_bytes: usize,
    sent: u64,
    received: u64,
    latency: Histogram<u64>,
    with_read: Histogram<u64>,
}

impl Series {
    fn new() -> Series {
        let h = || Histogram::new_with_bounds(1, 120_000_000_000, 3).unwrap();
        Series {
            wire_bytes: 0,
            sent: 0,
            received: 0,
            latency: h(),
            with_read: h(),
        }
    }
}

fn ctx(ns: &str, tag: &str) -> Context {
    Context::new(Namespace::new(ns).unwrap(), tag, None, Shutdown::manual()).unwrap()
}

impl Sender {
    fn send_block(&mut self, mech: Mech, payload: Payload, hz: f64, n: usize, s: &mut Series) {
        let period = Duration::from_secs_f64(1.0 / hz);
        self.command(&format!("run {} {} {n}", mech.code(), payload.code()));
        let mut next = Instant::now();
        for i in 0..n as u32 {
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            }
            s.wire_bytes = self.send_one(mech, payload, i);
            s.sent += 1;
            next += period;
            let now = Instant::now();
            if now > next + period {
                // Late (a loaded machine): no burst to catch up.
                next = now;
            }
        }
        self.collect(s);
    }

    /// Writes the whole payload, takes t0, sends. Returns the bytes on the wire.
    fn send_one(&mut self, mech: Mech, payload: Payload, i: u32) -> usize {
        match (mech, payload) {
            (Mech::Iox2, Payload::Scan) => {
                self.scans
                    .send(|scan| {
                        fill_scan(i, scan);
                        scan.header.stamp_ns = clock::now_ns();
                    })
                    .unwrap();
                size_of::<LidarScan>()
            }
            (Mech::Iox2, Payload::Frame) => {
                self.frames
                    .send(|frame| {
                        fill_frame(i, frame);
                        frame.header.stamp_ns = clock::now_ns();
                    })
                    .unwrap();
                size_of::<TrinocularFrame>()
            }
            (Mech::Uds, Payload::Scan) => {
                fill_ranges(i, &mut self.ranges);
                let msg = ScanMsg {
                    header: HeaderMsg {
                        seq: i as u64,
                        stamp_ns: clock::now_ns(),
                        ..Default::default()
                    },
                    device_stamp_ms: i,
                    count: MAX_BEAMS as u32,
                    beam_dt_ns: 25_000,
                    scan_period_ns: 25_000_000,
                    first_angle_rad: -2.356,
                    angle_step_rad: 0.004363,
                    min_range_m: 0.02,
                    max_range_m: 30.0,
                    range_m: self.ranges.as_slice(),
                };
                write_msg(&mut self.data, &msg, &mut self.buf) + 4
            }
            (Mech::Uds, Payload::Frame) => {
                for (camera, image) in self.images.iter_mut().enumerate() {
                    fill_image(i, camera, image);
                }
                let [a, b, c] = &self.images;
                let msg = FrameOut {
                    header: HeaderMsg {
                        seq: i as u64,
                        stamp_ns: clock::now_ns(),
                        ..Default::default()
                    },
                    width: IMAGE_WIDTH as u32,
                    height: IMAGE_HEIGHT as u32,
                    frame_index: i as u64,
                    image: [Bytes(a), Bytes(b), Bytes(c)],
                };
                write_msg(&mut self.data, &msg, &mut self.buf) + 4
            }
            (Mech::Uds, Payload::Stamp) => {
                write_all_spin(&mut self.data, &clock::now_ns().to_le_bytes());
                8
            }
            (Mech::Iox2, Payload::Stamp) => unreachable!("the wake-up floor is the socket's"),
            (_, Payload::Ping) => unreachable!("ping-pong has its own loop"),
        }
    }

    fn ping_block(&mut self, mech: Mech, n: usize, s: &mut Series) {
        self.command(&format!("pong {} ping {n}", mech.code()));
        if mech == Mech::Uds {
            self.data.set_nonblocking(true).unwrap();
        }
        for i in 0..n as u64 {
            let t0 = clock::now_ns();
            match mech {
                Mech::Iox2 => {
                    self.pings
                        .send(|m| {
                            m.header.stamp_ns = t0;
                            m.valid_until_ns = i;
                        })
                        .unwrap();
                    loop {
                        if let Some(pong) = self.pongs.receive().unwrap() {
                            assert_eq!(pong.payload().valid_until_ns, i);
                            break;
                        }
                    }
                    s.wire_bytes = size_of::<MotorCommand>();
                }
                Mech::Uds => {
                    let msg = CommandMsg {
                        header: HeaderMsg {
                            stamp_ns: t0,
                            ..Default::default()
                        },
                        valid_until_ns: i,
                        ..Default::default()
                    };
                    s.wire_bytes = write_msg(&mut self.data, &msg, &mut self.buf) + 4;
                    let mut rx = std::mem::take(&mut self.buf);
                    let pong: CommandMsg = postcard::from_bytes(read_msg(&mut self.data, &mut rx))
                        .expect("pong message");
                    self.buf = rx;
                    assert_eq!(pong.valid_until_ns, i);
                }
            }
            let rtt = clock::now_ns() - t0;
            s.sent += 1;
            s.received += 1;
            s.latency.record(rtt.max(1)).unwrap();
            s.with_read.record(rtt.max(1)).unwrap();
        }
        if mech == Mech::Uds {
            self.data.set_nonblocking(false).unwrap();
        }
        let done = self.line();
        assert!(done.starts_with("done"), "receiver: {done}");
    }

    /// Sends a block's command and waits until the receiver waits for it.
    fn command(&mut self, cmd: &str) {
        writeln!(self.control.get_mut(), "{cmd}").unwrap();
        let ready = self.line();
        assert_eq!(ready, "ready", "receiver: {ready}");
    }

    fn line(&mut self) -> String {
        let mut line = String::new();
        self.control.read_line(&mut line).unwrap();
        line.trim_end().to_owned()
    }

    /// The receiver's measurements of the block: `done N lat,lat,... read,read,...`.
    fn collect(&mut self, s: &mut Series) {
        let line = self.line();
        let mut parts = line.split(' ');
        assert_eq!(parts.next(), Some("done"), "receiver: {line}");
        let got: u64 = parts.next().unwrap().parse().unwrap();
        s.received += got;
        for (h, list) in [
            (&mut s.latency, parts.next()),
            (&mut s.with_read, parts.next()),
        ] {
            for v in list.unwrap_or("").split(',').filter(|v| !v.is_empty()) {
                h.record(v.parse::<u64>().unwrap().max(1)).unwrap();
            }
        }
    }
}

/// `--fifo PRIO`, `--cpus LIST` and `--wake-latency US` (SCHED_FIFO, CPU affinity and the PM QoS
/// wake-up latency bound, through `runtime::realtime`, as the robot's control loop runs): the
/// launcher passes them on as `ROBOT_RT_FIFO`, `ROBOT_RT_CPUS` and `ROBOT_RT_WAKE_LATENCY_US`,
/// best-effort.
fn realtime_from_env() {
    // Logs what was applied or refused, on stderr.
    let _log = runtime::logging::init(runtime::logging::LogFormat::Text);
    let settings = runtime::realtime::Settings::from_env().unwrap();
    runtime::realtime::apply(&settings).unwrap();
}

fn fifo_priority() -> Option<u8> {
    std::env::var(runtime::realtime::ENV_FIFO)
        .ok()
        .map(|p| p.parse().unwrap())
}

fn one_cpu() -> bool {
    std::env::var(runtime::realtime::ENV_CPUS).is_ok_and(|c| !c.contains(','))
}

fn run_sender(dir: &Path, plan: Plan, quick: bool) -> ExitCode {
    realtime_from_env();
    let ns = format!("ipcb-{}", std::process::id());
    let data_path = dir.join("data.sock");
    let control_path = dir.join("control.sock");
    let data_listener = UnixListener::bind(&data_path).unwrap();
    let control_listener = UnixListener::bind(&control_path).unwrap();
    let c = ctx(&ns, "ipc-bench-sender");
    let pong_ns = format!("{ns}-pong");
    let c_pong = ctx(&pong_ns, "ipc-bench-sender");
    let scans = Publisher::<LidarScan>::new(&c).unwrap();
    let frames = Publisher::<TrinocularFrame>::new(&c).unwrap();
    let pings = Publisher::<MotorCommand>::new(&c).unwrap();
    let pongs = Subscriber::<MotorCommand>::new(&c_pong).unwrap();
    let mut receiver = Command::new(std::env::current_exe().unwrap());
    receiver
        .env_remove(SENDER_ENV)
        .env(RECEIVER_ENV, dir)
        .env(NAMESPACE_ENV, &ns);
    if let Some(prio) = fifo_priority() {
        // A downstream stage runs above its upstream one (lidar-stream 40, scan-correction 42 in
        // deploy/robot.toml), so that on one CPU a notification preempts the sender at once.
        receiver.env(runtime::realtime::ENV_FIFO, (prio + 2).to_string());
    }
    let mut child = receiver.spawn().unwrap();
    let (control, _) = control_listener.accept().unwrap();
    let (data, _) = data_listener.accept().unwrap();
    let mut sender = Sender {
        scans,
        frames,
        pings,
        pongs,
        data,
        control: BufReader::new(control),
        buf: vec![0; WIRE_BUF],
        ranges: vec![0.0; MAX_BEAMS],
        images: std::array::from_fn(|_| vec![0; IMAGE_PIXELS]),
        _ctx: (c, c_pong),
    };
    let hello = sender.line();
    assert_eq!(hello, "hello", "receiver: {hello}");

    let started = Instant::now();
    let mut results: BTreeMap<(u32, Payload, Mech), Series> = BTreeMap::new();
    for (hz, blocks, per_block) in [
        (10.0, plan.slow_blocks, plan.slow_per_block),
        (1000.0, plan.fast_blocks, plan.fast_per_block),
    ] {
        for _ in 0..blocks {
            for (mech, payload) in [
                (Mech::Uds, Payload::Stamp),
                (Mech::Iox2, Payload::Scan),
                (Mech::Uds, Payload::Scan),
                (Mech::Iox2, Payload::Frame),
                (Mech::Uds, Payload::Frame),
            ] {
                let s = results
                    .entry((hz as u32, payload, mech))
                    .or_insert_with(Series::new);
                sender.send_block(mech, payload, hz, per_block, s);
            }
        }
    }
    // Busy polling needs a CPU per side: on one CPU the poller above starves the other.
    let ping_blocks = if one_cpu() { 0 } else { plan.ping_blocks };
    for _ in 0..ping_blocks {
        for mech in [Mech::Iox2, Mech::Uds] {
            let s = results
                .entry((0, Payload::Ping, mech))
                .or_insert_with(Series::new);
            sender.ping_block(mech, plan.ping_per_block, s);
        }
    }
    writeln!(sender.control.get_mut(), "quit").unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "receiver: {status}");

    print_table(&results, started.elapsed(), quick);
    for ((_, payload, mech), s) in &results {
        // Safe overflow may drop iceoryx2 samples of a receiver that fell behind (the newest is
        // always kept); the socket never drops.
        assert!(
            s.received > 0,
            "{} {}: nothing received",
            mech.name(),
            payload.name()
        );
        if *mech == Mech::Uds {
            assert_eq!(s.received, s.sent, "the socket lost messages");
        }
    }
    ExitCode::SUCCESS
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

fn print_table(results: &BTreeMap<(u32, Payload, Mech), Series>, took: Duration, quick: bool) {
    let fifo = fifo_priority()
        .map(|p| format!(", SCHED_FIFO {p} -> {} (best-effort)", p + 2))
        .unwrap_or_default();
    let cpus = std::env::var(runtime::realtime::ENV_CPUS)
        .map(|c| format!(", both on CPU {c}"))
        .unwrap_or_default();
    let wake = std::env::var(runtime::realtime::ENV_WAKE_LATENCY)
        .map(|us| format!(", wake-up latency <= {us} us (best-effort)"))
        .unwrap_or_default();
    let locked = std::env::var(runtime::realtime::ENV_MLOCKALL)
        .map(|_| ", memory locked (best-effort)")
        .unwrap_or_default();
    println!(
        "\nIPC benchmark{}: two processes{fifo}{cpus}{wake}{locked}, {:.0} s; latency in microseconds (ping-pong: round trip)\n",
        if quick {
            " (quick smoke run: too few samples to mean anything)"
        } else {
            ""
        },
        took.as_secs_f64()
    );
    println!(
        "| mechanism | payload | bytes | rate | count | lost | p50 | p99 | p99.9 | max | p99 incl. read | UDS/iox2 p99 |"
    );
    println!("|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for ((hz, payload, mech), s) in results {
        let rate = if *payload == Payload::Ping {
            "ping-pong, busy poll".to_owned()
        } else {
            format!("{hz} Hz")
        };
        let ratio = if *mech == Mech::Uds {
            results
                .get(&(*hz, *payload, Mech::Iox2))
                .map(|iox| {
                    format!(
                        "{:.1}",
                        s.latency.value_at_quantile(0.99) as f64
                            / iox.latency.value_at_quantile(0.99).max(1) as f64
                    )
                })
                .unwrap_or_default()
        } else {
            String::new()
        };
        let h = &s.latency;
        println!(
            "| {} | {} | {} | {rate} | {} | {} | {} | {} | {} | {} | {} | {ratio} |",
            if *payload == Payload::Stamp {
                "uds"
            } else {
                mech.name()
            },
            payload.name(),
            s.wire_bytes,
            h.len(),
            s.sent - s.received,
            us(h.value_at_quantile(0.5)),
            us(h.value_at_quantile(0.99)),
            us(h.value_at_quantile(0.999)),
            us(h.max()),
            us(s.with_read.value_at_quantile(0.99)),
        );
    }
    // iceoryx2's listener is woken through a socket as well: it pays about this floor too.
    let p99 = |hz, payload, mech| {
        results
            .get(&(hz, payload, mech))
            .map(|s: &Series| s.latency.value_at_quantile(0.99))
    };
    for hz in [10, 1000] {
        if let (Some(floor), Some(frame)) = (
            p99(hz, Payload::Stamp, Mech::Uds),
            p99(hz, Payload::Frame, Mech::Uds),
        ) {
            println!(
                "\n{hz} Hz: a wake-up alone has a p99 of {} us; a p99 10 times below the socket's frame means {} us or less",
                us(floor),
                us(frame / 10)
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The receiver: the same binary, re-executed.

fn run_receiver(dir: &Path) -> ExitCode {
    realtime_from_env();
    let ns = std::env::var(NAMESPACE_ENV).unwrap();
    let mut control = UnixStream::connect(dir.join("control.sock")).unwrap();
    let mut data = UnixStream::connect(dir.join("data.sock")).unwrap();
    let c = ctx(&ns, "ipc-bench-receiver");
    let c_pong = ctx(&format!("{ns}-pong"), "ipc-bench-receiver");
    let scans = Subscriber::<LidarScan>::new(&c).unwrap();
    let frames = Subscriber::<TrinocularFrame>::new(&c).unwrap();
    let pings = Subscriber::<MotorCommand>::new(&c).unwrap();
    let mut pongs = Publisher::<MotorCommand>::new(&c_pong).unwrap();
    let scan_ws = c.waitset().unwrap();
    let _scan_guard = scan_ws.attach_notification(scans.listener()).unwrap();
    let frame_ws = c.waitset().unwrap();
    let _frame_guard = frame_ws.attach_notification(frames.listener()).unwrap();
    let mut buf = vec![0u8; WIRE_BUF];
    writeln!(control, "hello").unwrap();
    let mut lines = BufReader::new(control.try_clone().unwrap()).lines();
    while let Some(Ok(line)) = lines.next() {
        let parts: Vec<&str> = line.split(' ').collect();
        if parts[0] == "quit" {
            break;
        }
        let (mech, payload, n) = (
            Mech::parse(parts[1]),
            Payload::parse(parts[2]),
            parts[3].parse::<usize>().unwrap(),
        );
        let mut lat = Vec::with_capacity(n);
        let mut read = Vec::with_capacity(n);
        let mut got = 0usize;
        let deadline = Instant::now() + WATCHDOG + Duration::from_secs(n as u64 / 10);
        writeln!(control, "ready").unwrap();
        let last = n as u32 - 1;
        match (mech, payload) {
            (Mech::Iox2, Payload::Scan) => {
                let mut done = false;
                while !done && Instant::now() < deadline {
                    wait_once(&scan_ws, Duration::from_secs(1), |_| {}).unwrap();
                    while let Some(sample) = scans.receive().unwrap() {
                        let t1 = clock::now_ns();
                        let scan = sample.payload();
                        check_ranges(scan.device_stamp_ms, scan.ranges());
                        let t2 = clock::now_ns();
                        lat.push(t1 - scan.header.stamp_ns);
                        read.push(t2 - scan.header.stamp_ns);
                        got += 1;
                        done |= scan.device_stamp_ms == last;
                    }
                }
            }
            (Mech::Iox2, Payload::Frame) => {
                let mut done = false;
                while !done && Instant::now() < deadline {
                    wait_once(&frame_ws, Duration::from_secs(1), |_| {}).unwrap();
                    while let Some(sample) = frames.receive().unwrap() {
                        let t1 = clock::now_ns();
                        let frame = sample.payload();
                        let i = frame.frame_index as u32;
                        for (camera, image) in frame.image.iter().enumerate() {
                            check_image(i, camera, image);
                        }
                        let t2 = clock::now_ns();
                        lat.push(t1 - frame.header.stamp_ns);
                        read.push(t2 - frame.header.stamp_ns);
                        got += 1;
                        done |= i == last;
                    }
                }
            }
            (Mech::Uds, Payload::Stamp) => {
                for _ in 0..n {
                    let mut stamp = [0u8; 8];
                    read_exact_spin(&mut data, &mut stamp);
                    let t1 = clock::now_ns();
                    let t0 = u64::from_le_bytes(stamp);
                    lat.push(t1 - t0);
                    read.push(t1 - t0);
                    got += 1;
                }
            }
            (Mech::Iox2, Payload::Stamp) => unreachable!("the wake-up floor is the socket's"),
            (Mech::Uds, Payload::Scan) => {
                for _ in 0..n {
                    let bytes = read_msg(&mut data, &mut buf);
                    let scan: ScanMsg<Vec<f32>> = postcard::from_bytes(bytes).unwrap();
                    let t1 = clock::now_ns();
                    check_ranges(scan.device_stamp_ms, &scan.range_m);
                    let t2 = clock::now_ns();
                    lat.push(t1 - scan.header.stamp_ns);
                    read.push(t2 - scan.header.stamp_ns);
                    got += 1;
                }
            }
            (Mech::Uds, Payload::Frame) => {
                for _ in 0..n {
                    let bytes = read_msg(&mut data, &mut buf);
                    let frame: FrameIn<'_> = postcard::from_bytes(bytes).unwrap();
                    let t1 = clock::now_ns();
                    assert_eq!(
                        (frame.width, frame.height),
                        (IMAGE_WIDTH as u32, IMAGE_HEIGHT as u32)
                    );
                    for (camera, image) in frame.image.iter().enumerate() {
                        check_image(frame.frame_index as u32, camera, image);
                    }
                    let t2 = clock::now_ns();
                    lat.push(t1 - frame.header.stamp_ns);
                    read.push(t2 - frame.header.stamp_ns);
                    got += 1;
                }
            }
            (Mech::Iox2, Payload::Ping) => {
                while got < n && Instant::now() < deadline {
                    if let Some(ping) = pings.receive().unwrap() {
                        let (stamp, i) = (
                            ping.payload().header.stamp_ns,
                            ping.payload().valid_until_ns,
                        );
                        drop(ping);
                        pongs
                            .send(|m| {
                                m.header.stamp_ns = stamp;
                                m.valid_until_ns = i;
                            })
                            .unwrap();
                        got += 1;
                    }
                }
            }
            (Mech::Uds, Payload::Ping) => {
                data.set_nonblocking(true).unwrap();
                let mut out = vec![0u8; 1024];
                for _ in 0..n {
                    let ping: CommandMsg =
                        postcard::from_bytes(read_msg(&mut data, &mut buf)).unwrap();
                    write_msg(&mut data, &ping, &mut out);
                    got += 1;
                }
                data.set_nonblocking(false).unwrap();
            }
        }
        let list = |v: &[u64]| v.iter().map(u64::to_string).collect::<Vec<_>>().join(",");
        writeln!(control, "done {got} {} {}", list(&lat), list(&read)).unwrap();
    }
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    if let Some(dir) = std::env::var_os(RECEIVER_ENV) {
        return run_receiver(Path::new(&dir));
    }
    // `cargo bench` passes --bench; `cargo test` (this target has test = true) passes nothing:
    // then, or with --quick or IPC_BENCH_QUICK=1, a smoke run.
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick")
        || std::env::var_os("IPC_BENCH_QUICK").is_some()
        || !args.iter().any(|a| a == "--bench");
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
    };
    if let Some(dir) = std::env::var_os(SENDER_ENV) {
        let mut plan = if quick { Plan::QUICK } else { Plan::FULL };
        // More 10 Hz samples: of the default 300, only three lie above the p99.
        if let Some(n) = flag("--slow-blocks") {
            plan.slow_blocks = n.parse().expect("--slow-blocks takes a count of blocks");
        }
        return run_sender(Path::new(&dir), plan, quick);
    }
    // The launcher: a scratch folder for the sockets and the ports' state files (sequence
    // reservations), removed afterwards.
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    for var in runtime::realtime::ENV_VARS {
        cmd.env_remove(var);
    }
    for (name, var) in [
        ("--fifo", runtime::realtime::ENV_FIFO),
        ("--cpus", runtime::realtime::ENV_CPUS),
        ("--wake-latency", runtime::realtime::ENV_WAKE_LATENCY),
    ] {
        if let Some(value) = flag(name) {
            cmd.env(var, value)
                .env(runtime::realtime::ENV_MODE, "best-effort");
        }
    }
    if args.iter().any(|a| a == "--mlockall") {
        cmd.env(runtime::realtime::ENV_MLOCKALL, "1")
            .env(runtime::realtime::ENV_MODE, "best-effort");
    }
    let status = cmd
        .args(&args[1..])
        .env(SENDER_ENV, dir.path())
        .env(runtime::state::ENV, dir.path().join("state"))
        .status()
        .unwrap();
    if status.success() {
        ExitCode::SUCCESS
    } else {
        eprintln!("ipc bench: the sender failed: {status}");
        ExitCode::FAILURE
    }
}
