//! Cost of one simulated second in the paper room, as robot-sim spends it: 10 robot steps of
//! 0.1 s (10 ms substeps), 10 scans of 1081 beams (each beam cast from its own pose) encoded as
//! SCIP 2.0 `MD` frames, and 10 P2OS SIPs. Prints median and p99 over many simulated seconds;
//! the budget is 50 ms (5% of a core at real time).
//!
//! `cargo bench -p sim`

use sim::{BaseDevice, LaserDevice, Sim, SimConfig, World};
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml");
    let world = match World::load(&path) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let cfg = SimConfig::from_world(&world);
    let mut prepared = match Sim::new(world, 1, &cfg) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    // Let the robot reach cruising speed in free space first.
    prepared.set_command(0.3, 0.1);
    prepared.step(1.0);

    // The devices in their streaming state: MD running, the P2OS server open.
    let mut laser = LaserDevice::new(&cfg.lidar, 0);
    laser.receive(b"MD0000108000000\n", 0.0);
    let mut base = BaseDevice::new(&cfg.base);
    for packet in [
        [0xFA, 0xFB, 3, 0, 0, 0],
        [0xFA, 0xFB, 3, 1, 0, 1],
        [0xFA, 0xFB, 3, 2, 0, 2],
        [0xFA, 0xFB, 3, 1, 0, 1],
    ] {
        base.receive(&packet, 0.0);
    }
    black_box(laser.take_output());
    black_box(base.take_output());
    assert!(
        laser.wants_scan() && base.is_open(),
        "devices not streaming"
    );

    let iterations = 300;
    let mut encodes = Vec::with_capacity(iterations * 10);
    let mut whole = Vec::with_capacity(iterations);
    let mut scans = Vec::with_capacity(iterations * 10);
    let mut steps = Vec::with_capacity(iterations * 10);
    let mut buf = Vec::with_capacity(1081);
    for _ in 0..iterations {
        let mut sim = prepared.clone();
        let start = Instant::now();
        for _ in 0..10 {
            let t0 = sim.now();
            let s = Instant::now();
            black_box(sim.step(0.1));
            let m = Instant::now();
            sim.scan_into(t0, &mut buf);
            black_box(&buf);
            let e = Instant::now();
            laser.on_scan(t0, &buf);
            base.sip(&sim.odometry(), false, 12.8);
            black_box(laser.take_output());
            black_box(base.take_output());
            encodes.push(e.elapsed());
            scans.push(e - m);
            steps.push(m - s);
        }
        whole.push(start.elapsed());
    }
    println!(
        "sim: paper-room, 1081 beams/scan, 10 ms substeps, MD + SIP encoding, {iterations} simulated seconds"
    );
    println!("{:<32} {:>12} {:>12} {:>12}", "", "median", "p99", "max");
    for (name, samples) in [
        ("one simulated second", &mut whole),
        ("one scan (1081 beams)", &mut scans),
        ("one step(0.1) (10 substeps)", &mut steps),
        ("one MD frame + one SIP encoded", &mut encodes),
    ] {
        samples.sort();
        let q = |f: f64| samples[((samples.len() - 1) as f64 * f) as usize];
        println!(
            "{name:<32} {:>12.3?} {:>12.3?} {:>12.3?}",
            q(0.5),
            q(0.99),
            q(1.0)
        );
    }
    let median = whole[whole.len() / 2];
    println!(
        "share of one core at real time (median): {:.3}%  (budget 5%)",
        median.as_secs_f64() / Duration::from_secs(1).as_secs_f64() * 100.0
    );
}
