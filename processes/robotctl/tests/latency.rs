//! Proves that `robotctl latency` reconstructs the control loop's stage, hop and chain
//! latencies, its period and the missed deadlines from what other processes publish: this test
//! process publishes `motor/applied` samples with known traces (and `health` heartbeats with a
//! growing `missed_deadlines` counter) in a namespace of its own, while
//! `robotctl latency --duration 1 --json F --perfetto P` runs as a child process, then checks
//! the JSON report's figures against the hand-computed ones and that the trace file is a
//! Chrome trace-event JSON with one complete event per stage and sample.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::*;
use runtime::{Context, Namespace, Publisher, clock, topic_ports};
use serde_json::Value;
use std::process::Command;
use std::time::{Duration, Instant};

const MS: u64 = 1_000_000;
const US: u64 = 1_000;
const SAMPLES: u64 = 5;

fn unique_namespace(tag: &str) -> Namespace {
    testkit::unique_namespace("rc-latency", tag)
}

/// Sample `k`: scans 100 ms apart, except the fourth 104 ms after the third; navigator 2 ms
/// (3 ms for the last sample), every other delay fixed.
fn fill(a: &mut AppliedCommand, base_ns: u64, k: u64) {
    let t0 = base_ns + k * 100 * MS + if k >= 3 { 4 * MS } else { 0 };
    let nav = if k == SAMPLES - 1 { 3_000 } else { 2_000 } * US;
    let stamps = [
        (Stage::LidarStream, TraceEvent::Acquired, 0),
        (Stage::LidarStream, TraceEvent::Published, 100 * US),
        (Stage::ScanCorrection, TraceEvent::Received, 150 * US),
        (Stage::ScanCorrection, TraceEvent::Published, 1_150 * US),
        (Stage::Navigator, TraceEvent::Received, 1_200 * US),
        (Stage::Navigator, TraceEvent::Published, 1_200 * US + nav),
        (Stage::MotorCommand, TraceEvent::Received, 1_300 * US + nav),
        (Stage::MotorCommand, TraceEvent::Written, 1_500 * US + nav),
    ];
    for (stage, event, dt) in stamps {
        a.header.stamp(stage, event, t0 + dt);
    }
    a.v_mps = 0.25;
}

fn wait_subscribed<T: Topic>(ctx: &Context) {
    let watchdog = Instant::now();
    while topic_ports::<T>(ctx)
        .unwrap()
        .is_none_or(|(_, subs)| subs == 0)
    {
        assert!(
            watchdog.elapsed() < Duration::from_secs(30),
            "robotctl never subscribed to {}",
            T::SERVICE
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn row<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == name)
        .unwrap_or_else(|| panic!("no row {name:?} in {report:#}"))
}

/// HdrHistogram keeps 3 significant digits: within 0.1 %.
fn close(v: &Value, want_us: f64) {
    let got = v.as_f64().unwrap();
    assert!(
        (got - want_us).abs() <= want_us * 1e-3,
        "{got} us, want {want_us} us"
    );
}

#[test]
fn latency_report_and_trace_from_known_traces() {
    let ctx = testkit::fixture(&unique_namespace("latency"), None);
    let mut applied = Publisher::<AppliedCommand>::new(&ctx).unwrap();
    let mut health = Publisher::<Heartbeat>::new(&ctx).unwrap();
    let dir = std::env::temp_dir().join(format!("robotctl-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (json, trace) = (dir.join("report.json"), dir.join("trace.json"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_robotctl"))
        .args(["--namespace", ctx.namespace().as_str(), "latency"])
        .args(["--duration", "1", "--json", json.to_str().unwrap()])
        .args(["--perfetto", trace.to_str().unwrap()])
        .spawn()
        .unwrap();
    wait_subscribed::<AppliedCommand>(&ctx);
    wait_subscribed::<Heartbeat>(&ctx);

    let beat = |health: &mut Publisher<Heartbeat>, missed: u64| {
        health
            .send(|hb| {
                hb.set_process_name("navigator");
                hb.pid = 1;
                hb.state = ProcessState::Running as u8;
                hb.set_counter("missed_deadlines", missed);
            })
            .unwrap();
    };
    beat(&mut health, 7);
    let base_ns = clock::now_ns();
    for k in 0..SAMPLES {
        applied.send(|a| fill(a, base_ns, k)).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    // A deadman stop: counted, not timed.
    applied
        .send(|a| {
            fill(a, base_ns, SAMPLES);
            a.v_mps = 0.0;
            a.deadman = 1;
        })
        .unwrap();
    beat(&mut health, 9);
    assert!(child.wait().unwrap().success(), "robotctl latency failed");

    let report: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["applied"], SAMPLES + 1);
    assert_eq!(report["deadman_stops"], 1);
    let stage = |name: &str, count: u64, p50: f64, max: f64| {
        let r = row(&report, name);
        assert_eq!(r["count"], count, "{name}");
        close(&r["p50_us"], p50);
        close(&r["max_us"], max);
    };
    stage("lidar-stream acquired->published", SAMPLES, 100.0, 100.0);
    stage("lidar-stream -> scan-correction", SAMPLES, 50.0, 50.0);
    stage(
        "scan-correction received->published",
        SAMPLES,
        1_000.0,
        1_000.0,
    );
    stage("scan-correction -> navigator", SAMPLES, 50.0, 50.0);
    stage("navigator received->published", SAMPLES, 2_000.0, 3_000.0);
    stage("navigator -> motor-command", SAMPLES, 100.0, 100.0);
    stage("motor-command received->written", SAMPLES, 200.0, 200.0);
    let chain = row(
        &report,
        "chain lidar-stream acquired -> motor-command written",
    );
    assert_eq!(chain["kind"], "chain");
    assert_eq!(chain["count"], SAMPLES);
    close(&chain["p50_us"], 3_500.0);
    close(&chain["p99_us"], 4_500.0);
    close(&chain["max_us"], 4_500.0);
    // Scan intervals 100, 100, 104, 100 ms; written 1 ms later in the last cycle: 100, 100,
    // 104, 101 ms.
    let scan = &report["scan_period"];
    assert_eq!(scan["interval"]["count"], SAMPLES - 1);
    close(&scan["interval"]["max_us"], 104_000.0);
    close(&scan["jitter"]["max_us"], 4_000.0);
    close(&report["command_period"]["interval"]["max_us"], 104_000.0);
    close(&report["command_period"]["jitter"]["p90_us"], 4_000.0);
    assert_eq!(report["missed_deadlines"]["navigator"], 2);

    let trace: Value = serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
    let events = trace["traceEvents"].as_array().unwrap();
    for (name, pid) in [
        ("lidar-stream", 1),
        ("scan-correction", 2),
        ("navigator", 3),
        ("motor-command", 4),
    ] {
        let complete: Vec<&Value> = events
            .iter()
            .filter(|e| e["ph"] == "X" && e["name"] == name)
            .collect();
        assert_eq!(complete.len(), SAMPLES as usize, "{name}");
        assert!(
            complete
                .iter()
                .all(|e| e["pid"] == pid && e["dur"].is_number())
        );
        assert!(events.iter().any(|e| e["ph"] == "M"
            && e["name"] == "process_name"
            && e["pid"] == pid
            && e["args"]["name"] == name));
    }
    let flows = events.iter().filter(|e| e["ph"] == "s").count();
    assert_eq!(flows, 3 * SAMPLES as usize);
    std::fs::remove_dir_all(&dir).unwrap();
}
