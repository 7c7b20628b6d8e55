//! One robot: every stage's step type, fed offline with what its live process received, gives
//! byte for byte what that process published (DESIGN.md section 2; issue "one robot").
//!
//! One supervised run of `deploy/sim.toml` (debug binaries, real time) to the goal beyond the
//! door, every process tapping its step's inputs and its outputs (`ROBOT_TAP_DIR`, see
//! `runtime::tap`) into the run folder. After a clean stop, each tap is replayed through the
//! stage's step type, built from the same config file the process read, and every output must
//! be the recorded one, in the same order, for the whole run:
//!
//! | stage | inputs replayed | outputs compared |
//! |---|---|---|
//! | camera-capture (`sim`) | `sim/frame_grabber` | `camera/trinocular` |
//! | door-vision | `camera/trinocular` | `door/vision` |
//! | motor-command | `motor/command`, the base's bytes (event `serial`), connections, velocity decisions | `odometry`, `motor/applied` |
//! | scan-correction | `odometry`, `lidar/scan` | `scan/sectors`, `scan/planar` |
//! | door-relocation | a restored state, `door/vision`, `scan/planar`, `odometry` | `door/estimate` |
//! | navigator | `door/estimate`, `odometry`, `door/vision`, `scan/sectors`, missed deadlines, the last stop | `motor/command` |
//!
//! Excluded from the comparison, because the process's ports or devices fill them, not its
//! step: `header.seq` (the publisher's sequence, which continues across restarts); the
//! stage's own `published` trace stamp (the publisher's clock at the send); motor-command's
//! `written` stamp (its clock once the serial write returned). Every other byte, every other
//! stamp included, must match. Not replayed: lidar-stream (its input is the sensor's stream
//! from the start-up transactions on; its decoding is replayed from recorded serial sessions in
//! `processes/lidar-stream/tests/replay.rs`) and robot-sim (the simulator itself).
//!
//! Vision only has to run when it can change what the robot does: door-relocation is replayed a
//! second time without every `door/vision` sample it received while
//! `Relocator::wants_observations` was false, and must give the same estimates; the navigator
//! (whose search counts door-vision's verdicts) likewise without those same samples, and must
//! give the same commands. This is what lets `robotctl experiment` skip rendering and
//! detection then.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Pipeline, deploy_dir};
use ipc_types::{
    AppliedCommand, DoorEstimate, DoorObservation, GrabbedFrame, LidarScan, MotorCommand, Odometry,
    PlanarScan, SectorScan, Stage, Topic, TraceEvent, TrinocularFrame,
};
use protocols::p2os::{HostDecoder, ServerPacket};
use runtime::tap::{Kind, Record, events};
use std::path::Path;
use std::time::Duration;

/// A sample as the comparison sees it: its topic and its bytes with `header.seq` zeroed and
/// the stamps the process's ports and devices write removed (see the module documentation).
#[derive(Debug, Clone, PartialEq, Eq)]
struct Out {
    topic: &'static str,
    bytes: Vec<u8>,
}

fn normalized<T: Topic + Clone>(sample: &T, stage: Stage) -> Out {
    let mut s = sample.clone();
    let h = s.header_mut();
    h.seq = 0;
    let own = |t: &ipc_types::TraceStamp| {
        t.stage == stage as u8
            && (t.event == TraceEvent::Published as u8 || t.event == TraceEvent::Written as u8)
    };
    let kept: Vec<ipc_types::TraceStamp> = h.stamps().iter().copied().filter(|t| !own(t)).collect();
    h.trace = Default::default();
    h.trace_len = kept.len() as u32;
    h.trace[..kept.len()].copy_from_slice(&kept);
    Out {
        topic: T::SERVICE,
        bytes: s.bytes().to_vec(),
    }
}

/// A step's output, filled into a zeroed sample as a publisher's loan is.
fn produced<T: Topic + Clone>(stage: Stage, fill: impl FnOnce(&mut T)) -> Out {
    let mut s = T::boxed_zeroed();
    fill(&mut s);
    normalized(&*s, stage)
}

fn sample<T: Topic>(r: &Record) -> Box<T> {
    r.sample::<T>()
        .unwrap_or_else(|| panic!("record {} {:?} is not a {}", r.name, r.kind, T::SERVICE))
}

/// The recorded outputs of a tap, normalized.
fn recorded(records: &[Record], stage: Stage) -> Vec<Out> {
    let mut out = Vec::new();
    for r in records.iter().filter(|r| r.kind == Kind::Output) {
        let o = match r.name.as_str() {
            n if n == TrinocularFrame::SERVICE => normalized(&*sample::<TrinocularFrame>(r), stage),
            n if n == DoorObservation::SERVICE => normalized(&*sample::<DoorObservation>(r), stage),
            n if n == Odometry::SERVICE => normalized(&*sample::<Odometry>(r), stage),
            n if n == AppliedCommand::SERVICE => normalized(&*sample::<AppliedCommand>(r), stage),
            n if n == SectorScan::SERVICE => normalized(&*sample::<SectorScan>(r), stage),
            n if n == PlanarScan::SERVICE => normalized(&*sample::<PlanarScan>(r), stage),
            n if n == DoorEstimate::SERVICE => normalized(&*sample::<DoorEstimate>(r), stage),
            n if n == MotorCommand::SERVICE => normalized(&*sample::<MotorCommand>(r), stage),
            other => panic!("unexpected output {other} in the tap of {}", stage.name()),
        };
        out.push(o);
    }
    out
}

/// Requires `replayed == live`, naming the first difference.
fn same(stage: &str, live: &[Out], replayed: &[Out]) -> usize {
    for (k, (a, b)) in live.iter().zip(replayed).enumerate() {
        assert_eq!(a.topic, b.topic, "{stage}: output {k} is on another topic");
        if a.bytes != b.bytes {
            let at = a.bytes.iter().zip(&b.bytes).position(|(x, y)| x != y);
            panic!(
                "{stage}: output {k} ({}) differs from byte {at:?} of {} (live {} outputs, replayed {})",
                a.topic,
                a.bytes.len(),
                live.len(),
                replayed.len()
            );
        }
    }
    assert_eq!(
        live.len(),
        replayed.len(),
        "{stage}: {} outputs live, {} replayed",
        live.len(),
        replayed.len()
    );
    live.len()
}

fn config<T, V, E>(file: &str, validate: impl FnOnce(T) -> Result<V, E>) -> V
where
    T: serde::de::DeserializeOwned + Default,
    E: std::fmt::Display,
{
    let path = deploy_dir().join("config").join(file);
    runtime::config::load_validated(Some(&path), validate).unwrap()
}

/// The records of one process's tap, from its only `start` on.
fn tap(dir: &Path, process: &str) -> Vec<Record> {
    let records = runtime::tap::read(&dir.join(format!("{process}.tap"))).unwrap();
    let starts = records
        .iter()
        .filter(|r| r.kind == Kind::Event && r.name == events::START)
        .count();
    assert_eq!(
        starts, 1,
        "{process} started {starts} times: no restart in this run"
    );
    records
}

fn replay_camera_capture(records: &[Record]) -> Vec<Out> {
    use stages::camera_capture::{Capture, Config};
    let mut capture = Capture::new(&config("camera-capture.toml", Config::validate));
    let mut out = Vec::new();
    for r in records.iter().filter(|r| r.kind == Kind::Input) {
        let g = sample::<GrabbedFrame>(r);
        if let Ok(c) = capture.on_grabbed(r.t_ns, &g) {
            out.push(produced(Stage::CameraCapture, |f| c.fill(f)));
        }
    }
    out
}

fn replay_door_vision(records: &[Record]) -> Vec<Out> {
    use stages::door_vision::{Config, DoorVision};
    let cfg = config("door-vision.toml", Config::validate);
    let rig = runtime::config::load_rig(Some(&deploy_dir().join("config/cameras.toml"))).unwrap();
    let mut vision = DoorVision::new(&cfg, &rig).unwrap();
    let mut out = Vec::new();
    for r in records.iter().filter(|r| r.kind == Kind::Input) {
        let frame = sample::<TrinocularFrame>(r);
        if let Ok(d) = vision.on_frame(r.t_ns, &frame) {
            out.push(produced(Stage::DoorVision, |o| d.fill(o)));
        }
    }
    out
}

fn replay_motor_command(records: &[Record]) -> Vec<Out> {
    use stages::motor_command::{BaseControl, Config};
    let cfg = config("motor-command.toml", Config::validate);
    let restored = records
        .iter()
        .find(|r| r.kind == Kind::Event && r.name == events::RESTORE)
        .map(|r| serde_json::from_slice(&r.bytes).unwrap());
    let mut base = BaseControl::new(&cfg, restored);
    let mut decoder = HostDecoder::new();
    let mut out = Vec::new();
    for r in records {
        match (r.kind, r.name.as_str()) {
            (Kind::Event, events::CONNECTED) => {
                base.connected();
                decoder = HostDecoder::new();
            }
            (Kind::Event, events::SERIAL) => {
                decoder.push(&r.bytes);
                while let Some(packet) = decoder.next_packet() {
                    if let Ok(ServerPacket::Sip(sip)) = packet
                        && let Ok(s) = base.on_sip(r.t_ns, &sip)
                    {
                        out.push(produced(Stage::MotorCommand, |o| s.fill(o)));
                    }
                }
            }
            (Kind::Event, events::DRIVE) => {
                let drive = base.drive(r.t_ns);
                if drive.completes_a_chain() {
                    // The written stamp is the process's own clock: removed from both.
                    out.push(produced(Stage::MotorCommand, |a| {
                        drive.fill_applied(a, 0);
                    }));
                }
            }
            (Kind::Input, _) => {
                base.on_command(r.t_ns, &sample::<MotorCommand>(r));
            }
            _ => {}
        }
    }
    out
}

fn replay_scan_correction(records: &[Record]) -> Vec<Out> {
    use stages::scan_correction::{Config, Correction};
    let mut correction =
        Correction::new(&config("scan-correction.toml", Config::validate)).unwrap();
    let mut out = Vec::new();
    for r in records.iter().filter(|r| r.kind == Kind::Input) {
        if r.name == Odometry::SERVICE {
            correction.on_odometry(&sample::<Odometry>(r));
            continue;
        }
        let scan = sample::<LidarScan>(r);
        if let Ok(c) = correction.on_scan(r.t_ns, &scan) {
            out.push(produced(Stage::ScanCorrection, |s| c.fill_sectors(s)));
            if c.planar_due {
                out.push(produced(Stage::ScanCorrection, |p| {
                    c.fill_planar(p);
                }));
            }
        }
    }
    out
}

/// door-relocation's replay; with `skip_unwanted`, the `door/vision` samples that arrived
/// while the relocator did not want observations are left out. Returns the outputs and the
/// exposure stamps of the observations it did not want.
fn replay_door_relocation(records: &[Record], skip_unwanted: bool) -> (Vec<Out>, Vec<u64>) {
    use stages::door_relocation::{Config, Relocator, Saved};
    let mut r = Relocator::new(&config("door-relocation.toml", Config::validate)).unwrap();
    let mut out = Vec::new();
    let mut unwanted = Vec::new();
    for rec in records {
        match (rec.kind, rec.name.as_str()) {
            (Kind::Event, events::RESTORE) => {
                let saved: Saved = serde_json::from_slice(&rec.bytes).unwrap();
                let _ = r.restore(&saved, rec.t_ns);
            }
            (Kind::Input, n) if n == DoorObservation::SERVICE => {
                let o = sample::<DoorObservation>(rec);
                if !r.wants_observations() {
                    unwanted.push(o.header.stamp_ns);
                    if skip_unwanted {
                        continue;
                    }
                }
                let _ = r.on_observation(&o);
            }
            (Kind::Input, n) if n == PlanarScan::SERVICE => {
                r.on_planar(&sample::<PlanarScan>(rec));
            }
            (Kind::Input, n) if n == Odometry::SERVICE => {
                let o = sample::<Odometry>(rec);
                if let Ok(e) = r.on_odometry(rec.t_ns, &o) {
                    out.push(produced(Stage::DoorRelocation, |s| e.fill(s)));
                }
            }
            _ => {}
        }
    }
    (out, unwanted)
}

/// The navigator's replay, without the `door/vision` samples exposed at `skipped` stamps.
fn replay_navigator(records: &[Record], skipped: &[u64]) -> Vec<Out> {
    use stages::navigator::{Config, OnSectors, Pilot};
    let mut pilot = Pilot::new(&config("navigator.toml", Config::validate));
    let mut out = Vec::new();
    for r in records {
        match (r.kind, r.name.as_str()) {
            (Kind::Event, events::DEADLINE) => {
                let stop = pilot.on_missed_deadline(r.t_ns);
                out.push(produced(Stage::Navigator, |m| stop.fill(m)));
            }
            (Kind::Event, events::STOP) => {
                let stop = pilot.stop(r.t_ns);
                out.push(produced(Stage::Navigator, |m| stop.fill(m)));
            }
            (Kind::Input, n) if n == DoorEstimate::SERVICE => {
                pilot.on_estimate(&sample::<DoorEstimate>(r));
            }
            (Kind::Input, n) if n == Odometry::SERVICE => {
                pilot.on_odometry(&sample::<Odometry>(r));
            }
            (Kind::Input, n) if n == DoorObservation::SERVICE => {
                let o = sample::<DoorObservation>(r);
                if !skipped.contains(&o.header.stamp_ns) {
                    pilot.on_observation(&o);
                }
            }
            (Kind::Input, _) => {
                let s = sample::<SectorScan>(r);
                if let OnSectors::Command(c) = pilot.on_sectors(r.t_ns, &s) {
                    out.push(produced(Stage::Navigator, |m| c.fill(m)));
                }
            }
            _ => {}
        }
    }
    out
}

/// The supervised pipeline to the goal, then every stage's tap through its step type.
#[test]
fn every_stage_replayed_offline_gives_what_its_process_published() {
    let _serial = common::serial();
    let mut p = Pipeline::start_tapped("one");
    p.wait_for(
        "the robot to pass the door (GroundTruth PASSED_DOOR)",
        common::WATCHDOG,
        |p| p.passed_door,
    );
    p.wait_for(
        "the navigator to report the goal reached",
        Duration::from_secs(30),
        |p| {
            p.last_beat("navigator")
                .is_some_and(|(_, hb)| hb.reason_text() == "reached")
                .then_some(())
        },
    );
    p.stop(Duration::from_secs(10));
    let dir = p.tap_dir();

    let mut figures = Vec::new();
    let records = tap(&dir, "camera-capture");
    let n = same(
        "camera-capture",
        &recorded(&records, Stage::CameraCapture),
        &replay_camera_capture(&records),
    );
    figures.push(("camera-capture", n));
    let records = tap(&dir, "door-vision");
    let n = same(
        "door-vision",
        &recorded(&records, Stage::DoorVision),
        &replay_door_vision(&records),
    );
    figures.push(("door-vision", n));
    let records = tap(&dir, "motor-command");
    let n = same(
        "motor-command",
        &recorded(&records, Stage::MotorCommand),
        &replay_motor_command(&records),
    );
    figures.push(("motor-command", n));
    let records = tap(&dir, "scan-correction");
    let n = same(
        "scan-correction",
        &recorded(&records, Stage::ScanCorrection),
        &replay_scan_correction(&records),
    );
    figures.push(("scan-correction", n));
    let records = tap(&dir, "door-relocation");
    let live = recorded(&records, Stage::DoorRelocation);
    let (all, unwanted) = replay_door_relocation(&records, false);
    let n = same("door-relocation", &live, &all);
    figures.push(("door-relocation", n));
    let (wanted_only, _) = replay_door_relocation(&records, true);
    same(
        "door-relocation without the observations it did not want",
        &live,
        &wanted_only,
    );
    let records = tap(&dir, "navigator");
    let live = recorded(&records, Stage::Navigator);
    let n = same("navigator", &live, &replay_navigator(&records, &[]));
    figures.push(("navigator", n));
    same(
        "navigator without the observations door-relocation did not want",
        &live,
        &replay_navigator(&records, &unwanted),
    );

    println!("\n== one robot ({})", p.ns);
    for (stage, n) in &figures {
        println!("{stage:<16} {n:>6} outputs replayed, byte-identical");
    }
    println!(
        "door-relocation and navigator: the same outputs without the {} door/vision samples door-relocation did not want",
        unwanted.len()
    );
    for (stage, n) in &figures {
        assert!(*n > 0, "{stage} published nothing");
    }
    assert!(
        !unwanted.is_empty(),
        "no observation arrived while tracking"
    );
}
