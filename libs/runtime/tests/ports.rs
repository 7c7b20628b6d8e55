//! Ports, WaitSet loop and heartbeat on a real iceoryx2 node, each test in its own namespace.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::{
    Heartbeat, LidarScan, MotorCommand, Odometry, ProcessState, Stage, Topic, TraceEvent,
};
use runtime::{
    Context, Deadline, Health, Namespace, Publisher, Shutdown, Subscriber, clock, wait_once,
};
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
    s.beam_dt_ns = 100_000;
    s.scan_period_ns = 100_000_000;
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

/// Once a subscriber has returned every sample, no notification is left pending: the WaitSet
/// does not wake again for what was already read.
#[test]
fn reading_every_sample_leaves_no_wake_up_pending() {
    let ctx = context("drained", None);
    let mut publisher = Publisher::<Odometry>::new(&ctx).unwrap();
    let subscriber = Subscriber::<Odometry>::new(&ctx).unwrap();
    let waitset = ctx.waitset().unwrap();
    let guard = waitset.attach_notification(subscriber.listener()).unwrap();
    for x in [1.0, 2.0, 3.0] {
        publisher.send(|o| o.v_mps = x).unwrap();
    }
    let mut woke = false;
    wait_once(&waitset, Duration::from_secs(10), |id| {
        woke |= id.has_event_from(&guard);
    })
    .unwrap();
    assert!(woke);
    let mut got = Vec::new();
    while let Some(o) = subscriber.receive().unwrap() {
        got.push(o.payload().v_mps);
    }
    assert_eq!(got, [1.0, 2.0, 3.0]);

    let mut woke_again = false;
    wait_once(&waitset, Duration::from_millis(200), |id| {
        woke_again |= id.has_event_from(&guard);
    })
    .unwrap();
    assert!(!woke_again, "a wake-up for samples already read");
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

/// The WaitSet wakes for a notification; an input's deadline restarts with every sample taken,
/// also one whose notification was consumed in a wake-up for another input (which a WaitSet
/// deadline attachment never saw: it reported this input's deadline missed), and a silent
/// input's deadline is missed.
#[test]
fn an_input_taken_in_another_inputs_wake_up_meets_its_deadline() {
    const LIMIT: Duration = Duration::from_millis(200);
    let ctx = context("deadline", None);
    let mut commands = Publisher::<MotorCommand>::new(&ctx).unwrap();
    let mut scans = Publisher::<LidarScan>::new(&ctx).unwrap();
    let command_in = Subscriber::<MotorCommand>::new(&ctx).unwrap();
    let scan_in = Subscriber::<LidarScan>::new(&ctx).unwrap();
    let waitset = ctx.waitset().unwrap();
    let command_guard = waitset.attach_notification(command_in.listener()).unwrap();
    let _scan_guard = waitset.attach_notification(scan_in.listener()).unwrap();
    let mut deadline = Deadline::new(LIMIT, clock::now_ns());
    std::thread::sleep(LIMIT / 2);

    // The command's wake-up; the scan arrives while the process is awake for it.
    commands.send(|c| c.v_mps = 0.1).unwrap();
    let mut woke_for_command = false;
    wait_once(&waitset, Duration::from_secs(10), |id| {
        woke_for_command |= id.has_event_from(&command_guard);
    })
    .unwrap();
    assert!(woke_for_command);
    scans.send(|s| valid_scan(s, 2.0)).unwrap();
    assert!(command_in.receive().unwrap().is_some());
    assert!(command_in.receive().unwrap().is_none());
    let taken_ns = clock::now_ns();
    assert!(scan_in.receive().unwrap().is_some());
    deadline.met(taken_ns);

    // Nothing more arrives: the deadline passes `LIMIT` after the scan was taken, not before.
    let watchdog = Instant::now();
    loop {
        assert!(
            watchdog.elapsed() < Duration::from_secs(10),
            "deadline never missed"
        );
        let timeout = deadline.remaining(clock::now_ns());
        wait_once(&waitset, timeout.min(Duration::from_secs(1)), |_| {}).unwrap();
        assert!(scan_in.receive().unwrap().is_none());
        let now = clock::now_ns();
        if deadline.missed(now) {
            assert!(now - taken_ns >= LIMIT.as_nanos() as u64);
            break;
        }
    }
}

/// The heartbeat has room for `MAX_COUNTERS`: the first ones are carried, a later one is still
/// counted in the process (and logged once as missing from the heartbeat).
#[test]
fn counters_beyond_the_heartbeats_room_are_still_counted() {
    const NAMES: [&str; 9] = ["c0", "c1", "c2", "c3", "c4", "c5", "c6", "c7", "c8"];
    assert_eq!(NAMES.len(), ipc_types::MAX_COUNTERS + 1);
    let ctx = context("counters", None);
    let beats = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let mut health = Health::new(&ctx).unwrap();
    for (i, name) in NAMES.iter().enumerate() {
        health.count(name, i as u64 + 1);
    }
    health.count("c8", 1);
    assert_eq!(health.counter("c8"), 10);
    health.ready().unwrap();
    let hb = beats.latest().unwrap().expect("a heartbeat");
    let carried: Vec<_> = hb.payload().counters().collect();
    let expect: Vec<(String, u64)> = NAMES[..8]
        .iter()
        .enumerate()
        .map(|(i, n)| (n.to_string(), i as u64 + 1))
        .collect();
    assert_eq!(carried, expect);
}

/// The heartbeat carries the process's name, state, counters and reason; ready clears the
/// reason of a degraded start.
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
    assert_eq!(hb.reason_text(), "");
    let counters: Vec<_> = hb.counters().collect();
    assert!(counters.contains(&("bad_frames".into(), 3)));
    assert!(counters.contains(&("missed_deadlines".into(), 1)));
    health.stopping("SIGTERM").unwrap();
    let hb = beats.latest().unwrap().expect("a stopping heartbeat");
    assert_eq!(hb.payload().state(), Some(ProcessState::Stopping));
    assert_eq!(hb.payload().reason_text(), "SIGTERM");
}
