//! `robotctl hz` and `robotctl bw` on samples this test publishes: every sample is counted,
//! and the figures are those of the arrivals (the arithmetic is unit-tested in `rate.rs`; here
//! only what cannot depend on the machine's timing is asserted).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::{Odometry, Topic};
use runtime::{Publisher, topic_ports};
use std::process::{Command, Stdio};
use std::time::Duration;
use testkit::unique_namespace;

const SAMPLES: u64 = 12;

/// Runs `robotctl VERB odometry --count SAMPLES` while publishing `SAMPLES` odometry samples
/// 20 ms apart; its last output line.
fn last_line(verb: &str) -> String {
    let ctx = testkit::fixture(&unique_namespace("robotctl", verb), None);
    let mut publisher = Publisher::<Odometry>::new(&ctx).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_robotctl"))
        .args([
            "--namespace",
            ctx.namespace().as_str(),
            verb,
            Odometry::SERVICE,
        ])
        .args(["--count", &SAMPLES.to_string(), "--duration", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    testkit::wait_for("robotctl subscribing", Duration::from_secs(30), || {
        topic_ports::<Odometry>(&ctx)
            .unwrap()
            .is_some_and(|(_, subs)| subs > 0)
    });
    for k in 0..SAMPLES {
        publisher
            .send(|o| {
                o.header.stamp_ns = 1_000_000 * (k + 1);
                o.battery_v = 12.0;
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "robotctl {verb} failed");
    let text = String::from_utf8(out.stdout).unwrap();
    text.lines().last().unwrap_or_default().to_owned()
}

#[test]
fn hz_counts_every_sample() {
    let line = last_line("hz");
    assert!(line.contains(Odometry::SERVICE), "{line}");
    assert!(
        line.contains("average rate") && line.ends_with(&format!("window {SAMPLES}")),
        "{line}"
    );
}

#[test]
fn bw_is_the_rate_times_the_sample_size() {
    let line = last_line("bw");
    let size = std::mem::size_of::<Odometry>();
    assert!(
        line.contains(&format!("Hz x {size} B), over {SAMPLES} samples")),
        "{line}"
    );
}
