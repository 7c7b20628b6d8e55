//! Ports, WaitSet loop and heartbeat on a real iceoryx2 node, each test in its own namespace.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::{Heartbeat, LidarScan, MotorCommand, ProcessState, Stage, Topic, TraceEvent};
use runtime::{Context, Health, Namespace, Publisher, Shutdown, Subscriber, wait_once};
use std::time::{Duration, Instant};

fn context(tag: &str, stage: Option<Stage>) -> Context {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    let ns = Namespace::new(&format!("t-{tag}-{}-{nanos}", std::process::id())).unwrap();
    Context::new(ns, tag, stage, Shutdown::manual()).unwrap()
}

fn valid_scan(s: &mut LidarScan, range: f32) {
    s.count = 10;
    s.angle_step_rad = 0.01;
    s.max_range_m = 6.5;
    s.range_m[..10].fill(range);
}

/// An invalid sample (NaN range) is counted and skipped; the valid one after it gets through.
#[test]
fn subscriber_rejects_invalid_samples_without_crashing() {
    let ctx = context("invalid", Some(Stage::LidarStream));
    let mut publisher = Publisher::<LidarScan>::new(&ctx).unwrap();
    let subscriber = Subscriber::<LidarScan>::new(&ctx).unwrap();
    publisher.send(|s| valid_scan(s, f32::NAN)).unwrap();
    publisher.send(|s| s.count = 5000).unwrap();
    publisher.send(|s| valid_scan(s, 2.0)).unwrap();
    let got = subscriber.receive().unwrap().expect("the valid sample");
    assert_eq!(got.payload().range_m[0], 2.0);
    assert!(subscriber.receive().unwrap().is_none());
    assert_eq!(subscriber.invalid(), 2);
    assert_eq!(subscriber.last_invalid().unwrap().field, "count");
    // The publisher numbered all three and stamped its stage.
    assert_eq!(got.payload().header.seq, 2);
    assert!(
        got.payload()
            .header
            .find(Stage::LidarStream, TraceEvent::Published)
            .is_some()
    );
}

/// A failing fill sends nothing.
#[test]
fn failed_fill_sends_nothing() {
    let ctx = context("fill", None);
    let mut publisher = Publisher::<MotorCommand>::new(&ctx).unwrap();
    let subscriber = Subscriber::<MotorCommand>::new(&ctx).unwrap();
    let r = publisher.publish(|_| Err("no goal")).unwrap();
    assert_eq!(r, Err("no goal"));
    assert!(subscriber.receive().unwrap().is_none());
}

/// The WaitSet wakes for a notification, and reports a missed deadline when nothing arrives.
#[test]
fn waitset_wakes_on_data_and_reports_missed_deadlines() {
    let ctx = context("waitset", None);
    let mut publisher = Publisher::<MotorCommand>::new(&ctx).unwrap();
    let subscriber = Subscriber::<MotorCommand>::new(&ctx).unwrap();
    let waitset = ctx.waitset().unwrap();
    let guard = waitset
        .attach_deadline(subscriber.listener(), Duration::from_millis(50))
        .unwrap();

    publisher.send(|c| c.v_mps = 0.1).unwrap();
    let (mut data, mut missed) = (false, false);
    wait_once(&waitset, Duration::from_secs(10), |id| {
        data |= id.has_event_from(&guard);
        missed |= id.has_missed_deadline(&guard);
    })
    .unwrap();
    assert!(data && !missed);
    assert_eq!(subscriber.receive().unwrap().unwrap().payload().v_mps, 0.1);

    let watchdog = Instant::now();
    while !missed {
        assert!(
            watchdog.elapsed() < Duration::from_secs(10),
            "deadline never reported"
        );
        wait_once(&waitset, Duration::from_secs(10), |id| {
            missed |= id.has_missed_deadline(&guard);
        })
        .unwrap();
    }
}

/// The heartbeat carries the process's name, state, counters and reason.
#[test]
fn heartbeat_reports_state_and_counters() {
    let ctx = context("health", None);
    let beats = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let mut health = Health::new(&ctx).unwrap();
    health.count("bad_frames", 2);
    health.count("bad_frames", 1);
    health.missed_deadline("scan/sectors");
    health.set_state(ProcessState::Degraded, "laser port vanished");
    health.ready().unwrap();
    let hb = beats.latest().unwrap().expect("a heartbeat");
    let hb = hb.payload();
    assert!(hb.validate().is_ok());
    assert_eq!(hb.process_name(), "health");
    assert_eq!(hb.pid, std::process::id());
    assert_eq!(hb.state(), Some(ProcessState::Running));
    let counters: Vec<_> = hb.counters().collect();
    assert!(counters.contains(&("bad_frames".into(), 3)));
    assert!(counters.contains(&("missed_deadlines".into(), 1)));
}
