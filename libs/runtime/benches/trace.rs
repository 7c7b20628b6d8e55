//! `cargo bench -p runtime --bench trace`: what the trace stamps cost the control loop (issue
//! #9, "tracing overhead under 1 % of the chain's latency").
//!
//! A stage's tracing work is: copy the trigger's trace into its output (`continue_trace`), and
//! append its `received` and `published` stamps, each a `CLOCK_MONOTONIC` read. The control
//! chain (lidar-stream -> scan-correction -> navigator -> motor-command) does that four times and
//! carries 8 stamps. This bench times exactly that work (one chain's worth per iteration) and
//! prints it against the chain latency given on the command line (`-- CHAIN_P50_US`, default
//! the p50 measured by `robotctl latency` on the simulated pipeline).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::{Header, Stage, TraceEvent};
use std::hint::black_box;
use std::time::Instant;

const STAGES: [Stage; 4] = [
    Stage::LidarStream,
    Stage::ScanCorrection,
    Stage::Navigator,
    Stage::MotorCommand,
];

/// One chain's tracing: every stage continues the previous header and stamps twice.
fn chain(headers: &mut [Header; 4]) {
    for i in 0..STAGES.len() {
        if i > 0 {
            let (before, after) = headers.split_at_mut(i);
            after[0].continue_trace(&before[i - 1]);
        } else {
            headers[0] = Header::default();
        }
        let h = &mut headers[i];
        h.stamp(STAGES[i], TraceEvent::Received, runtime::clock::now_ns());
        h.stamp(STAGES[i], TraceEvent::Published, runtime::clock::now_ns());
    }
}

fn main() {
    let chain_p50_us: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(300.0);
    let mut headers = [Header::default(); 4];
    let iters = 200_000;
    for _ in 0..iters / 10 {
        chain(black_box(&mut headers));
    }
    let mut ns: Vec<u64> = Vec::with_capacity(iters);
    for _ in 0..iters {
        let t = Instant::now();
        chain(black_box(&mut headers));
        ns.push(t.elapsed().as_nanos() as u64);
    }
    assert_eq!(headers[3].stamps().len(), 8);
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p) as usize] as f64;
    println!(
        "| tracing work of one control chain (4 stages, 8 stamps) | median ns | p99 ns | share of a {chain_p50_us:.0} us chain |"
    );
    println!("|---|---|---|---|");
    println!(
        "| continue_trace + 2 stamps per stage | {:.0} | {:.0} | {:.3} % |",
        q(0.5),
        q(0.99),
        100.0 * q(0.5) / (chain_p50_us * 1000.0)
    );
}
