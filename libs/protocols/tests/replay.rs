//! Replays the constructed serial streams in `tests/data/` through the host decoders.
//!
//! What this proves: the checked-in fixtures (which the driver crates may replay as well)
//! decode to the values listed in `tests/data/README.md`, corrupt frames included. Regenerate
//! them with `cargo test -p protocols --test replay -- --ignored` after a deliberate format
//! change, and update the README.

#![allow(clippy::unwrap_used, clippy::panic, clippy::single_range_in_vec_init)]

mod common;

use protocols::p2os::{self, HostDecoder, RobotIdentity, ServerPacket, SonarReading, StandardSip};
use protocols::scip::device::{parameters_reply, status_reply, version_reply};
use protocols::scip::{
    Command, ContinuousScan, Reply, ReplyDecoder, Request, ScipError, Status, VersionInfo,
    encode_command,
};

const SCIP_FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/scip_urg04lx_md_session.bin"
);
const P2OS_FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/p2os_p3dx_session.bin"
);

/// The commands the host sent in the SCIP fixture, in order.
fn scip_requests() -> Vec<Request> {
    ["SCIP2.0", "VV", "PP", "BM", "MD0044072501000", "QT"]
        .iter()
        .map(|l| Request::parse(l.as_bytes()).unwrap())
        .collect()
}

fn sip(x_mm: u16, moving: bool) -> StandardSip {
    StandardSip {
        moving,
        x_mm,
        theta: 1024,
        left_vel_mm_s: if moving { 250 } else { 0 },
        right_vel_mm_s: if moving { 250 } else { 0 },
        battery_dv: 128,
        flags: p2os::FLAG_MOTORS_ENABLED,
        compass: 45,
        sonars: vec![
            SonarReading {
                index: 0,
                range_mm: 1200,
            },
            SonarReading {
                index: 7,
                range_mm: 3000,
            },
        ],
        ..StandardSip::default()
    }
}

#[test]
#[ignore = "writes the fixtures; run after a deliberate format change"]
fn regenerate_fixtures() {
    let mut scip = Vec::new();
    scip.extend(status_reply(b"SCIP2.0", Status(*b"0E")));
    let info = VersionInfo {
        vendor: "Hokuyo Automatic Co.,Ltd.".into(),
        product: "SOKUIKI Sensor URG-04LX".into(),
        firmware: "3.3.00".into(),
        protocol: "SCIP 2.0".into(),
        serial: "H0612345".into(),
    };
    scip.extend(version_reply(b"VV", &info).unwrap());
    scip.extend(parameters_reply(b"PP", &common::urg_04lx()).unwrap());
    scip.extend(status_reply(b"BM", Status::OK));
    let (mut stream, ack) = ContinuousScan::start(b"MD0044072501000").unwrap();
    scip.extend(ack);
    for (i, t) in [1000u32, 1100, 1200].iter().enumerate() {
        let ranges: Vec<u32> = (0..682)
            .map(|s| {
                if s % 100 == 0 {
                    0
                } else {
                    1000 + s + 10 * i as u32
                }
            })
            .collect();
        let mut frame = stream.on_scan(*t, &ranges).unwrap().unwrap();
        if i == 1 {
            // Corrupt one data character of the second scan: its block sum no longer matches.
            frame[40] = if frame[40] == b'0' { b'1' } else { b'0' };
        }
        scip.extend(frame);
    }
    scip.extend(status_reply(b"QT", Status::OK));
    std::fs::write(SCIP_FILE, scip).unwrap();

    let mut base = Vec::new();
    base.extend(p2os::encode_sync_echo(0).unwrap());
    base.extend(p2os::encode_sync_echo(1).unwrap());
    let id = RobotIdentity {
        name: "Pioneer".into(),
        class: "P3-DX".into(),
        subclass: "sim".into(),
    };
    base.extend(id.encode().unwrap());
    for (i, x) in [100u16, 125, 150].iter().enumerate() {
        let mut packet = sip(*x, true).encode().unwrap();
        if i == 1 {
            packet[6] ^= 0x01; // a flipped bit in y: checksum error
        }
        base.extend(packet);
    }
    base.extend([0x00, 0x55, 0xFA]); // line noise
    base.extend(sip(150, false).encode().unwrap());
    std::fs::write(P2OS_FILE, base).unwrap();
}

#[test]
fn scip_fixture_decodes_as_documented() {
    let bytes = std::fs::read(SCIP_FILE).unwrap();
    let mut d = ReplyDecoder::new();
    for r in scip_requests() {
        d.expect(&r);
    }
    for chunk in bytes.chunks(17) {
        d.push(chunk);
    }
    let replies: Vec<Result<Reply, ScipError>> = std::iter::from_fn(|| d.next_reply()).collect();
    assert_eq!(replies.len(), 9, "{replies:?}");
    assert_eq!(replies[0].as_ref().unwrap().status(), Status(*b"0E"));
    let Ok(Reply::Version { info, .. }) = &replies[1] else {
        panic!("{:?}", replies[1])
    };
    assert_eq!(info.product, "SOKUIKI Sensor URG-04LX");
    let Ok(Reply::Parameters { params, .. }) = &replies[2] else {
        panic!("{:?}", replies[2])
    };
    assert_eq!(
        (params.first_step, params.last_step, params.front_step),
        (44, 725, 384)
    );
    assert_eq!(replies[4].as_ref().unwrap().status(), Status::OK);
    let Ok(Reply::Scan(first)) = &replies[5] else {
        panic!("{:?}", replies[5])
    };
    assert_eq!(first.timestamp_ms, 1000);
    assert_eq!(first.ranges_mm.len(), 682);
    assert_eq!(&first.ranges_mm[..3], &[0, 1001, 1002]);
    // The damaged block (characters 0..64) costs beams 0 to 21, whose last character is in the
    // next block; the rest of the scan is what was sent.
    let Ok(Reply::Scan(second)) = &replies[6] else {
        panic!("{:?}", replies[6])
    };
    assert_eq!(second.lost, [0..22]);
    assert_eq!((second.ranges_mm[21], second.ranges_mm[22]), (0, 1032));
    let Ok(Reply::Scan(third)) = &replies[7] else {
        panic!("{:?}", replies[7])
    };
    assert_eq!((third.timestamp_ms, third.ranges_mm[1]), (1200, 1021));
    assert_eq!(
        replies[8],
        Ok(Reply::Status {
            request: Request::new(Command::LaserOff),
            status: Status::OK
        })
    );
    assert_eq!(encode_command(&Command::LaserOff, None).unwrap(), b"QT\n");
}

#[test]
fn p2os_fixture_decodes_as_documented() {
    let bytes = std::fs::read(P2OS_FILE).unwrap();
    let mut d = HostDecoder::new();
    for chunk in bytes.chunks(5) {
        d.push(chunk);
    }
    let packets: Vec<_> = std::iter::from_fn(|| d.next_packet()).collect();
    assert_eq!(packets.len(), 7, "{packets:?}");
    assert_eq!(packets[0], Ok(ServerPacket::SyncEcho(0)));
    assert_eq!(packets[1], Ok(ServerPacket::SyncEcho(1)));
    let Ok(ServerPacket::Identity(id)) = &packets[2] else {
        panic!("{:?}", packets[2])
    };
    assert_eq!(id.class, "P3-DX");
    assert_eq!(packets[3], Ok(ServerPacket::Sip(sip(100, true))));
    assert!(matches!(
        packets[4],
        Err(p2os::P2osError::BadChecksum { .. })
    ));
    assert_eq!(packets[5], Ok(ServerPacket::Sip(sip(150, true))));
    assert_eq!(packets[6], Ok(ServerPacket::Sip(sip(150, false))));
    // The corrupt SIP (36 bytes: 31 of data) and the 3 bytes of noise.
    assert_eq!(d.skipped_bytes(), 36 + 3);
}
