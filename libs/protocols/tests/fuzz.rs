//! Fuzz-style run of every decoder of both protocols on stable (no `cargo fuzz`): random bytes
//! and mutated real traffic (flipped, replaced, inserted and deleted bytes and cut-out runs, at
//! random rates, in random pieces). What must hold for every input: no panic, bounded state,
//! and recovery (a clean frame after the input decodes). Unlike the property tests, the values
//! are not checked: over a million inputs the 16-bit P2OS checksum and the 6-bit SCIP sums let
//! some damage through, as the protocols allow.
//!
//! `PROTOCOLS_FUZZ_INPUTS` sets the number of inputs per decoder (default 2000 in the test
//! suite); `PROTOCOLS_FUZZ_INPUTS=1000000 cargo test --release -p protocols --test fuzz` is the
//! million-input run.

#![allow(clippy::unwrap_used, clippy::panic)]

use protocols::p2os::{self, Command as P2osCommand, HostDecoder, RobotIdentity, StandardSip};
use protocols::scip::device::{continuous_scan_frame, status_reply, version_reply};
use protocols::scip::{self, Reply, ReplyDecoder, Request, Status, VersionInfo};

fn inputs() -> u64 {
    std::env::var("PROTOCOLS_FUZZ_INPUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000)
}

/// xorshift64*: fast, seeded, plenty for test inputs.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// `clean` damaged at a random rate, or replaced by random bytes, in random pieces.
fn mutated(rng: &mut Rng, clean: &[u8], special: &[u8]) -> Vec<Vec<u8>> {
    let mut bytes = clean.to_vec();
    match rng.below(8) {
        0 => {
            let n = rng.below(600);
            bytes = (0..n)
                .map(|_| match rng.below(3) {
                    0 => special[rng.below(special.len())],
                    1 => 0x30 + rng.below(0x40) as u8,
                    _ => rng.next() as u8,
                })
                .collect();
        }
        _ => {
            // One to a hundred damages.
            for _ in 0..1 + rng.below(100) {
                if bytes.is_empty() {
                    break;
                }
                let at = rng.below(bytes.len());
                match rng.below(5) {
                    0 => bytes[at] ^= 1 << rng.below(8),
                    1 => bytes[at] = special[rng.below(special.len())],
                    2 => bytes.insert(at, rng.next() as u8),
                    3 => {
                        bytes.remove(at);
                    }
                    _ => {
                        let end = (at + rng.below(200)).min(bytes.len());
                        bytes.drain(at..end);
                    }
                }
            }
        }
    }
    let mut pieces = Vec::new();
    while !bytes.is_empty() {
        let n = (1 + rng.below(700)).min(bytes.len());
        pieces.push(bytes.drain(..n).collect());
    }
    pieces
}

#[test]
fn scip_decoders_take_any_input_and_recover() {
    let md = b"MD0000108001000";
    let request = Request::parse(md).unwrap();
    let info = VersionInfo {
        vendor: "Hokuyo".into(),
        product: "UTM-30LX".into(),
        firmware: "1.0".into(),
        protocol: "SCIP 2.0".into(),
        serial: "H1".into(),
    };
    let mut rng = Rng(0x5C1F_F022);
    let codes: Vec<u32> = (0..1081).map(|i| 20 + (i * 7) % 6000).collect();
    let mut traffic = Vec::new();
    traffic.extend(status_reply(md, Status::OK));
    for t in 0..3 {
        traffic.extend(continuous_scan_frame(md, 0, 1000 + t, &codes).unwrap());
    }
    traffic.extend(version_reply(b"VV", &info).unwrap());
    let clean = continuous_scan_frame(md, 0, 5000, &codes).unwrap();
    let (mut checked, mut unchecked) = (ReplyDecoder::new(), ReplyDecoder::unchecked());
    let mut device = scip::CommandDecoder::new();
    for i in 0..inputs() {
        if i % 1000 == 0 {
            checked = ReplyDecoder::new();
            checked.expect(&request);
            checked.expect(&Request::new(scip::Command::Version));
        }
        for piece in mutated(&mut rng, &traffic, b"\n;0@") {
            checked.push(&piece);
            unchecked.push(&piece);
            device.push(&piece);
            while checked.next_reply().is_some() {}
            while unchecked.next_reply().is_some() {}
            while device.next_command().is_some() {}
        }
        // An LF ends whatever line the input left open; then a clean frame decodes whole. (The
        // checked decoder is told of the stream again: a `VV` reply that got through retires
        // an `MD` whose replies were all lost, as a real driver's later command would.)
        checked.expect(&request);
        for d in [&mut checked, &mut unchecked] {
            d.push(b"\n\n");
            d.push(&clean);
            let mut found = false;
            while let Some(r) = d.next_reply() {
                found |=
                    matches!(r, Ok(Reply::Scan(s)) if s.timestamp_ms == 5000 && s.is_complete());
            }
            assert!(found, "input {i}: the clean frame after it was not decoded");
        }
        device.push(b"\nBM\n");
        let mut bm = false;
        while let Some(c) = device.next_command() {
            bm |= c.request.is_ok_and(|r| r.command == scip::Command::LaserOn);
        }
        assert!(bm, "input {i}: the device decoder did not read BM after it");
    }
    eprintln!("scip: {} inputs to each of three decoders", inputs());
}

#[test]
fn p2os_decoders_take_any_input_and_recover() {
    let mut rng = Rng(0x9205_F022);
    let sip = StandardSip {
        x_mm: 1200,
        y_mm: 800,
        theta: 512,
        left_vel_mm_s: 150,
        right_vel_mm_s: 160,
        battery_dv: 130,
        ..StandardSip::default()
    };
    let mut server = Vec::new();
    server.extend(p2os::encode_sync_echo(0).unwrap());
    server.extend(RobotIdentity::default().encode().unwrap());
    for _ in 0..4 {
        server.extend(sip.encode().unwrap());
    }
    let mut client = Vec::new();
    for c in [
        P2osCommand::Sync0,
        P2osCommand::Enable(true),
        P2osCommand::Vel(200),
        P2osCommand::RotVel(-15),
        P2osCommand::Pulse,
    ] {
        client.extend(c.encode().unwrap());
    }
    let clean_sip = StandardSip {
        x_mm: 4321,
        ..sip.clone()
    }
    .encode()
    .unwrap();
    let clean_command = P2osCommand::Vel(123).encode().unwrap();
    let (mut host, mut device) = (HostDecoder::new(), p2os::CommandDecoder::new());
    for i in 0..inputs() {
        for piece in mutated(&mut rng, &server, &[0xFA, 0xFB, 0x00]) {
            host.push(&piece);
            while host.next_packet().is_some() {}
        }
        for piece in mutated(&mut rng, &client, &[0xFA, 0xFB, 0x00]) {
            device.push(&piece);
            while device.next_command().is_some() {}
        }
        // A false header's count byte (up to 255) may swallow what follows: the clean packet
        // (30 bytes) comes often enough to outlast it.
        for _ in 0..16 {
            host.push(&clean_sip);
        }
        let mut found = false;
        while let Some(p) = host.next_packet() {
            found |= matches!(p, Ok(p2os::ServerPacket::Sip(s)) if s.x_mm == 4321);
        }
        assert!(found, "input {i}: the clean SIP after it was not decoded");
        for _ in 0..64 {
            device.push(&clean_command);
        }
        let mut vel = false;
        while let Some(c) = device.next_command() {
            vel |= c == Ok(P2osCommand::Vel(123));
        }
        assert!(vel, "input {i}: the clean command after it was not decoded");
    }
    eprintln!("p2os: {} inputs to each of two decoders", inputs());
}
