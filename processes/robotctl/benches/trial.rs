//! What the Monte-Carlo harness costs, with vision in the loop (rendered frames through the
//! detector, the shipped configs of deploy/config):
//! - CPU of one paper-room trial (about 45 s of robot time), 40 seeds on one thread, and the
//!   frames each rendered and detected;
//! - wall time of paper-room's 200 seeds on every core, as `robotctl experiment --seeds 200`
//!   runs them (the target: under 5 minutes on a 2-core machine).
//!
//! `cargo bench -p robotctl --bench trial` (`-- --quick`: 10 and 20 seeds)

use nix::sys::resource::{UsageWho, getrusage};
use robotctl::experiment::{Robot, TrialConfig, run_trial, run_trials};
use std::path::Path;
use std::time::{Duration, Instant};

fn cpu() -> Duration {
    getrusage(UsageWho::RUSAGE_SELF).map_or(Duration::ZERO, |u| {
        let t = |tv: nix::sys::time::TimeVal| {
            Duration::new(tv.tv_sec() as u64, tv.tv_usec() as u32 * 1000)
        };
        t(u.user_time()) + t(u.system_time())
    })
}

fn fail(e: impl std::fmt::Display) -> ! {
    eprintln!("{e}");
    std::process::exit(1);
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let (single, parallel) = if quick { (10, 20) } else { (40, 200) };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world =
        sim::World::load(root.join("deploy/worlds/paper-room.toml")).unwrap_or_else(|e| fail(e));
    let cfg = TrialConfig::new(
        Robot::load(&root.join("deploy/config"), None).unwrap_or_else(|e| fail(format!("{e:#}"))),
    );
    let mut cpu_ms = Vec::new();
    let mut ratio = Vec::new();
    let mut frames = Vec::new();
    for seed in 1..=single {
        let (c0, w0) = (cpu(), Instant::now());
        let record = run_trial(&world, seed, &cfg).unwrap_or_else(|e| fail(e));
        let (c, w) = (cpu() - c0, w0.elapsed());
        cpu_ms.push(c.as_secs_f64() * 1e3);
        ratio.push(record.time_s / w.as_secs_f64());
        frames.push(f64::from(record.vision_frames));
    }
    let worlds = [world];
    let jobs: Vec<(usize, u64)> = (1..=parallel).map(|seed| (0, seed)).collect();
    let w0 = Instant::now();
    let records = run_trials(&worlds, &jobs, &cfg, None, || {}).unwrap_or_else(|e| fail(e));
    let wall = w0.elapsed();
    let successes = records
        .iter()
        .filter(|r| r.as_ref().is_ok_and(|r| r.success))
        .count();
    for v in [&mut cpu_ms, &mut ratio, &mut frames] {
        v.sort_by(f64::total_cmp);
    }
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f) as usize];
    println!("robotctl experiment: paper-room, vision in the loop");
    println!("{:<40} {:>10} {:>10} {:>10}", "", "median", "p90", "max");
    println!(
        "{:<40} {:>10.1} {:>10.1} {:>10.1}",
        format!("CPU per trial (ms, {single} seeds, 1 thread)"),
        q(&cpu_ms, 0.5),
        q(&cpu_ms, 0.9),
        q(&cpu_ms, 1.0)
    );
    println!(
        "{:<40} {:>10.0} {:>10.0} {:>10.0}",
        "frames rendered and detected per trial",
        q(&frames, 0.5),
        q(&frames, 0.9),
        q(&frames, 1.0)
    );
    println!(
        "{:<40} {:>10.0} {:>10.0} {:>10.0}",
        "times real time (robot s / wall s)",
        q(&ratio, 0.5),
        q(&ratio, 0.1),
        q(&ratio, 0.0)
    );
    let threads = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    println!(
        "{parallel} seeds on {threads} threads: {:.1} s wall (target 300 s), {successes} successes",
        wall.as_secs_f64()
    );
}
