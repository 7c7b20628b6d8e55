//! CPU cost of one closed-loop paper-room trial (about 45 s of robot time): the budget is 50 ms
//! (1000 times real time), so 200 Monte-Carlo trials take seconds.
//!
//! `cargo bench -p robotctl --bench trial`

use nix::sys::resource::{UsageWho, getrusage};
use robotctl::experiment::{Robot, TrialConfig, run_trial};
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

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml");
    let world = match sim::World::load(&path) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config");
    let cfg = match Robot::load(&config, None) {
        Ok(robot) => TrialConfig::new(robot),
        Err(e) => {
            eprintln!("{e:#}");
            std::process::exit(1);
        }
    };
    let mut cpu_ms = Vec::new();
    let mut ratio = Vec::new();
    for seed in 1..=40 {
        let (c0, w0) = (cpu(), Instant::now());
        let record = match run_trial(&world, seed, &cfg) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("seed {seed}: {e}");
                std::process::exit(1);
            }
        };
        let (c, w) = (cpu() - c0, w0.elapsed());
        cpu_ms.push(c.as_secs_f64() * 1e3);
        ratio.push(record.time_s / w.as_secs_f64());
    }
    cpu_ms.sort_by(f64::total_cmp);
    ratio.sort_by(f64::total_cmp);
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f) as usize];
    println!("robotctl experiment: one paper-room trial, 40 seeds");
    println!("{:<34} {:>10} {:>10} {:>10}", "", "median", "p90", "max");
    println!(
        "{:<34} {:>10.1} {:>10.1} {:>10.1}",
        "CPU per trial (ms, budget 50)",
        q(&cpu_ms, 0.5),
        q(&cpu_ms, 0.9),
        q(&cpu_ms, 1.0)
    );
    println!(
        "{:<34} {:>10.0} {:>10.0} {:>10.0}",
        "times real time (robot s / wall s)",
        q(&ratio, 0.5),
        q(&ratio, 0.1),
        q(&ratio, 0.0)
    );
}
