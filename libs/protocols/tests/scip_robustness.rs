//! Robustness of the SCIP 2.0 decoders against random and corrupted input.
//!
//! What this proves: no byte sequence panics or wedges either decoder; a reply damaged by one
//! flipped, replaced, inserted or deleted byte is reported as an error (or, if the damage is
//! harmless, decoded as the original), never as a different value; the replies after the
//! damaged one are all decoded (except where the damage reaches into the next reply's first
//! line, see the property). 100 000 cases per property, fixed seed so CI is reproducible.
//!
//! One limit is the protocol's: text values (`VV`, `II`, the `PP` model) are guarded only by
//! the 6-bit line sum, which cannot see a character changed by +-64 or an inserted `@`; the
//! corruption property therefore compares text values blanked (numbers, structure, scans and
//! statuses are compared exactly).
//!
//! Half the `VV`, `PP` and `II` replies have their parameter lines summed with the `;`, as some
//! firmware does; the decoder accepts either form, all lines alike.

// Helpers outside `#[test]` fns are test code too: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::panic)]

mod common;

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
use protocols::scip::device::{
    parameters_reply, single_scan_reply, state_reply, status_reply, time_reply, version_reply,
};
use protocols::scip::{
    Command, CommandDecoder, ContinuousScan, RangeEncoding, Reply, ReplyDecoder, Request, Scan,
    ScanMode, ScanRequest, SensorParameters, SensorState, Status, TimeMode, VersionInfo,
};

/// 100 000 cases; `PROTOCOLS_PROPTEST_CASES` overrides it for quick local runs or long soaks.
fn config() -> Config {
    let cases = std::env::var("PROTOCOLS_PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x5C1F_2000),
        // ChaCha dominates the run time in debug builds; XorShift is plenty for test inputs.
        rng_algorithm: RngAlgorithm::XorShift,
        failure_persistence: None,
        ..Config::default()
    }
}

/// What the sensor is asked in a test session; every reply of the session answers it.
#[derive(Debug, Clone)]
enum Kind {
    Simple(Command),
    Version,
    Parameters,
    State,
    Time,
    Single(ScanRequest),
    Stream(ScanRequest),
}

fn arb_scan(continuous: bool) -> impl Strategy<Value = ScanRequest> {
    (any::<bool>(), 0u16..20, 0u16..40, 1u8..4, 0u8..3).prop_map(
        move |(two, start, len, cluster, interval)| ScanRequest {
            encoding: if two {
                RangeEncoding::TwoChar
            } else {
                RangeEncoding::ThreeChar
            },
            start_step: start,
            end_step: start + len,
            cluster,
            mode: if continuous {
                ScanMode::Continuous {
                    scan_interval: interval,
                    scans: 0,
                }
            } else {
                ScanMode::Single
            },
        },
    )
}

fn arb_kind() -> impl Strategy<Value = Kind> {
    prop_oneof![
        prop_oneof![
            Just(Command::Scip20),
            Just(Command::LaserOn),
            Just(Command::LaserOff),
            Just(Command::Reset),
            Just(Command::Time(TimeMode::Enter)),
            Just(Command::Time(TimeMode::Leave)),
        ]
        .prop_map(Kind::Simple),
        Just(Kind::Version),
        Just(Kind::Parameters),
        Just(Kind::State),
        Just(Kind::Time),
        arb_scan(false).prop_map(Kind::Single),
        arb_scan(true).prop_map(Kind::Stream),
    ]
}

fn command_of(kind: &Kind) -> Command {
    match kind {
        Kind::Simple(c) => *c,
        Kind::Version => Command::Version,
        Kind::Parameters => Command::Parameters,
        Kind::State => Command::State,
        Kind::Time => Command::Time(TimeMode::Read),
        Kind::Single(s) | Kind::Stream(s) => Command::Scan(*s),
    }
}

/// Deterministic pseudo-random values from a seed, so one `u64` drives a whole session.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) as u32
    }
}

/// The reply with each parameter line re-summed over `KEY:value;`, the `;` included, as some
/// firmware does (the encoders follow the spec and leave it out). Written here, apart from the
/// crate, so the two forms are not produced by one piece of code.
fn summed_with_semicolon(reply: &[u8]) -> Vec<u8> {
    let mut lines: Vec<Vec<u8>> = reply.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
    // Echo, status, the parameter lines, then the two empty pieces of the closing "\n\n".
    let n = lines.len();
    for line in &mut lines[2..n - 2] {
        let last = line.len() - 1;
        let sum: u32 = line[..last].iter().map(|&b| u32::from(b)).sum();
        line[last] = (sum & 0x3f) as u8 + 0x30;
    }
    lines.join(&b'\n')
}

#[test]
fn the_semicolon_form_sums_the_semicolon() {
    let spec = parameters_reply(b"PP", &common::urg_04lx()).unwrap();
    let firmware = summed_with_semicolon(&spec);
    // "DMIN:20" sums to 0x1c4 -> '4'; with the ';' (0x3b), 0x1ff -> 'o'.
    assert!(spec.windows(11).any(|w| w == b"\nDMIN:20;4\n"));
    assert!(firmware.windows(11).any(|w| w == b"\nDMIN:20;o\n"));
    assert_eq!(firmware.len(), spec.len());
    assert!(firmware.starts_with(b"PP\n00P\n") && firmware.ends_with(b"\n\n"));
}

/// Half the time (by `rng`), the firmware's form of a parameter reply.
fn some_with_semicolon(reply: Vec<u8>, rng: &mut Lcg) -> Vec<u8> {
    if rng.next().is_multiple_of(2) {
        summed_with_semicolon(&reply)
    } else {
        reply
    }
}

/// The session's bytes, reply by reply, and the value each reply must decode to. The first
/// reply of a stream is its acknowledgement.
fn session(
    kind: &Kind,
    tag: Option<String>,
    seed: u64,
    n: usize,
) -> (Request, Vec<Vec<u8>>, Vec<Reply>) {
    let request = Request {
        command: command_of(kind),
        tag: tag.clone(),
    };
    let echo = request.line().unwrap();
    let mut rng = Lcg(seed);
    let mut bytes = Vec::new();
    let mut values = Vec::new();
    let mut stream = None;
    for i in 0..n {
        let (b, v) = match kind {
            Kind::Simple(_) => {
                let status = if rng.next().is_multiple_of(4) {
                    Status(*b"0A")
                } else {
                    Status::OK
                };
                (
                    status_reply(&echo, status),
                    Reply::Status {
                        request: request.clone(),
                        status,
                    },
                )
            }
            Kind::Version => {
                let info = VersionInfo {
                    vendor: "Hokuyo Automatic Co.,Ltd.".into(),
                    product: format!("URG-{}", rng.next() % 100),
                    firmware: "3.3.00".into(),
                    protocol: "SCIP 2.0".into(),
                    serial: format!("H{}", rng.next()),
                };
                (
                    some_with_semicolon(version_reply(&echo, &info).unwrap(), &mut rng),
                    Reply::Version {
                        request: request.clone(),
                        info,
                    },
                )
            }
            Kind::Parameters => {
                let params = SensorParameters {
                    max_range_mm: rng.next() % 60000,
                    ..common::urg_04lx()
                };
                (
                    some_with_semicolon(parameters_reply(&echo, &params).unwrap(), &mut rng),
                    Reply::Parameters {
                        request: request.clone(),
                        params,
                    },
                )
            }
            Kind::State => {
                let state = SensorState {
                    model: "URG-04LX".into(),
                    laser: if rng.next().is_multiple_of(2) {
                        "ON".into()
                    } else {
                        "OFF".into()
                    },
                    scan_speed: "600[rpm]".into(),
                    measurement_mode: "Measuring by Normal Mode".into(),
                    bit_rate: "115200[bps]".into(),
                    time: format!("{:06X}", rng.next() % 0xFFFFFF),
                    status: "Stable 000 no error.".into(),
                };
                (
                    some_with_semicolon(state_reply(&echo, &state).unwrap(), &mut rng),
                    Reply::State {
                        request: request.clone(),
                        state,
                    },
                )
            }
            Kind::Time => {
                let t = rng.next() % (1 << 24);
                (
                    time_reply(&echo, t),
                    Reply::Time {
                        request: request.clone(),
                        timestamp_ms: t,
                    },
                )
            }
            Kind::Single(s) | Kind::Stream(s) => {
                if matches!(kind, Kind::Stream(_)) && i == 0 {
                    let (st, ack) = ContinuousScan::start(&echo).unwrap();
                    stream = Some(st);
                    bytes.push(ack);
                    values.push(Reply::Status {
                        request: request.clone(),
                        status: Status::OK,
                    });
                    continue;
                }
                let max = s.encoding.max_value();
                let ranges: Vec<u32> = (0..s.points()).map(|_| rng.next() % (max + 1)).collect();
                let t = rng.next() % (1 << 24);
                let scan = Scan {
                    request: *s,
                    tag: tag.clone(),
                    status: Status::OK,
                    timestamp_ms: t,
                    ranges_mm: ranges,
                    lost: Vec::new(),
                };
                match &mut stream {
                    Some(st) => {
                        // Interval 0 in the value: the generator only uses unlimited streams,
                        // whose frames all echo "00" remaining.
                        let frame = loop {
                            if let Some(f) = st.on_scan(t, &scan.ranges_mm).unwrap() {
                                break f;
                            }
                        };
                        (
                            frame,
                            Reply::Scan(Scan {
                                status: Status::SCAN_DATA,
                                ..scan
                            }),
                        )
                    }
                    None => (
                        single_scan_reply(&echo, t, &scan.ranges_mm).unwrap(),
                        Reply::Scan(scan),
                    ),
                }
            }
        };
        bytes.push(b);
        values.push(v);
    }
    (request, bytes, values)
}

#[derive(Debug, Clone)]
enum Mutation {
    Flip { at: usize, bit: u8 },
    Replace { at: usize, byte: u8 },
    Insert { at: usize, byte: u8 },
    Delete { at: usize },
}

fn arb_mutation() -> impl Strategy<Value = Mutation> {
    // Positions are taken modulo the victim's length later.
    let byte = prop_oneof![any::<u8>(), Just(b'\n'), Just(b'0'), Just(b'@'), Just(b';')];
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Mutation::Flip { at, bit }),
        (any::<usize>(), byte.clone()).prop_map(|(at, byte)| Mutation::Replace { at, byte }),
        (any::<usize>(), byte).prop_map(|(at, byte)| Mutation::Insert { at, byte }),
        any::<usize>().prop_map(|at| Mutation::Delete { at }),
    ]
}

fn mutate(bytes: &mut Vec<u8>, m: &Mutation) {
    let len = bytes.len();
    match *m {
        Mutation::Flip { at, bit } => bytes[at % len] ^= 1 << bit,
        Mutation::Replace { at, byte } => bytes[at % len] = byte,
        Mutation::Insert { at, byte } => bytes.insert(at % (len + 1), byte),
        Mutation::Delete { at } => {
            bytes.remove(at % len);
        }
    }
}

/// Random bytes: a third line ends and separators (`special`), a third SCIP encoding
/// characters, a third anything. Generated from a seed because per-byte strategies dominate
/// the run time in debug builds.
fn garbage(seed: u64, len: usize, special: &[u8]) -> Vec<u8> {
    let mut x = seed | 1;
    (0..len)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let r = (x >> 8) as u8;
            match x % 3 {
                0 => special[usize::from(r) % special.len()],
                1 => 0x30 + r % 0x40,
                _ => r,
            }
        })
        .collect()
}

/// Blanks the text values the 6-bit sum cannot fully protect (see the module doc).
fn masked(reply: &Reply) -> Reply {
    match reply {
        Reply::Version { request, .. } => Reply::Version {
            request: request.clone(),
            info: VersionInfo {
                vendor: String::new(),
                product: String::new(),
                firmware: String::new(),
                protocol: String::new(),
                serial: String::new(),
            },
        },
        Reply::Parameters { request, params } => Reply::Parameters {
            request: request.clone(),
            params: SensorParameters {
                model: String::new(),
                ..params.clone()
            },
        },
        Reply::State { request, .. } => Reply::State {
            request: request.clone(),
            state: SensorState::default(),
        },
        other => other.clone(),
    }
}

/// `got` is `want`, or `want` with some of its scan values lost (and those marked lost).
fn same_or_partial(got: &Reply, want: &Reply) -> bool {
    match (got, want) {
        (Reply::Scan(g), Reply::Scan(w)) if !g.is_complete() => {
            let mut expected = w.clone();
            for run in &g.lost {
                match expected.ranges_mm.get_mut(run.clone()) {
                    Some(values) => values.fill(0),
                    None => return false,
                }
            }
            expected.lost = g.lost.clone();
            *g == expected && g.lost_count() < g.ranges_mm.len()
        }
        _ => got == want,
    }
}

fn drain(d: &mut ReplyDecoder) -> Vec<Result<Reply, protocols::scip::ScipError>> {
    std::iter::from_fn(|| d.next_reply()).collect()
}

proptest! {
    #![proptest_config(config())]

    /// Random bytes (biased towards SCIP characters and line ends), then a session of five
    /// replies with one byte of one reply corrupted, all pushed in random pieces: nothing
    /// panics, the garbage yields nothing, the damaged reply is dropped or decoded unchanged
    /// (never altered), and every other reply is decoded.
    #[test]
    fn reply_decoder_survives_garbage_and_never_yields_a_corrupted_reply(
        (gseed, glen, split) in (any::<u64>(), 0usize..128, any::<usize>()),
        kind in arb_kind(),
        tag in prop::option::of(0u32..1000),
        seed in any::<u64>(),
        victim in 0usize..4,
        mutation in arb_mutation(),
        pieces in 1usize..4,
    ) {
        let garbage = garbage(gseed, glen, b"\n;");
        let tag = tag.map(|t| format!("t{t}"));
        let (request, mut replies, values) = session(&kind, tag, seed, 5);
        let mut d = ReplyDecoder::new();
        for _ in 0..5 {
            d.expect(&request);
        }
        let cut = split % (garbage.len() + 1);
        d.push(&garbage[..cut]);
        d.push(&garbage[cut..]);
        // Ends the garbage's last line, as the sensor's next line end would.
        d.push(b"\n");
        let len = replies[victim].len();
        // A byte inserted after the victim's final LF belongs to the next reply's echo: then the
        // victim decodes unchanged and the next reply is the damaged one.
        let next_instead = matches!(mutation, Mutation::Insert { at, .. } if at % (len + 1) == len);
        // Overwriting the final LF glues that byte to the next reply's echo: no line-based
        // decoder can tell where that echo starts, so both replies are lost.
        let next_too = matches!(
            mutation,
            Mutation::Flip { at, .. } | Mutation::Replace { at, .. } if at % len == len - 1
        );
        mutate(&mut replies[victim], &mutation);
        let stream: Vec<u8> = replies.concat();
        for chunk in stream.chunks(stream.len().div_ceil(pieces)) {
            d.push(chunk);
        }
        let oks: Vec<Reply> = drain(&mut d).into_iter().filter_map(Result::ok).map(|r| masked(&r)).collect();
        let values: Vec<Reply> = values.iter().map(masked).collect();
        let mut without_victim = values.clone();
        without_victim.remove(victim);
        let mut without_next = values.clone();
        without_next.remove(victim + 1);
        let mut without_both = without_victim.clone();
        without_both.remove(victim);
        // A damaged scan may come out partial: then every value it keeps is the one sent.
        let partial = oks.iter().filter(|r| matches!(r, Reply::Scan(s) if !s.is_complete())).count();
        prop_assert!(partial <= 1, "{} partial scans from one damaged byte: {:?}", partial, oks);
        let same = |want: &[Reply]| {
            oks.len() == want.len() && oks.iter().zip(want).all(|(got, want)| same_or_partial(got, want))
        };
        prop_assert!(
            same(&values)
                || same(&without_victim)
                || ((next_instead || next_too) && same(&without_next))
                || (next_too && same(&without_both)),
            "victim {} of {:?} got {:?}", victim, values, oks
        );
    }

    /// Device side: random lines, then a command corrupted by one byte (commands carry no sum),
    /// then a clean one. Nothing panics, every accepted command is exactly what its line says,
    /// and the clean command is read.
    #[test]
    fn command_decoder_survives_garbage_and_corrupted_lines(
        (gseed, glen) in (any::<u64>(), 0usize..128),
        first in arb_kind(),
        second in arb_kind(),
        tag in prop::option::of(0u32..1000),
        mutation in arb_mutation(),
    ) {
        let garbage = garbage(gseed, glen, b"\n\r;");
        let a = Request { command: command_of(&first), tag: tag.map(|t| format!("t{t}")) };
        let b = Request::new(command_of(&second));
        let mut bytes = a.encode().unwrap();
        mutate(&mut bytes, &mutation);
        let mut d = CommandDecoder::new();
        d.push(&garbage);
        d.push(b"\n");
        d.push(&bytes);
        if !matches!(bytes.last(), Some(b'\n' | b'\r')) {
            // The terminator was destroyed, so the next line merges with this one, as on the
            // real sensor; the host times out and sends again.
            d.push(&b.encode().unwrap());
        }
        d.push(&b.encode().unwrap());
        let commands: Vec<_> = std::iter::from_fn(|| d.next_command()).collect();
        for c in &commands {
            if let Ok(r) = &c.request {
                prop_assert_eq!(&r.line().unwrap(), &c.line);
            }
        }
        prop_assert_eq!(commands.last().map(|c| c.request.clone()), Some(Ok(b)));
    }
}
