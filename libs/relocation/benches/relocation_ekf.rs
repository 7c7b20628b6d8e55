//! `cargo bench -p relocation`: cost of the door EKF steps. Plain `Instant` timing of each call,
//! many iterations, median and p99.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use geometry::{Matrix3, Pose2, Vector3};
use relocation::{DoorMeasurement, DoorTracker, Flank, RelocationConfig};
use std::hint::black_box;
use std::time::Instant;

fn measure(name: &str, iters: usize, mut f: impl FnMut()) {
    for _ in 0..iters / 10 {
        f();
    }
    let mut ns: Vec<u64> = Vec::with_capacity(iters);
    for _ in 0..iters {
        let t = Instant::now();
        f();
        ns.push(t.elapsed().as_nanos() as u64);
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p) as usize] as f64 / 1000.0;
    println!(
        "| {name:<40} | {iters:>7} | {:>9.3} | {:>9.3} | {:>9.3} |",
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

fn hole(z: Pose2, cfg: &RelocationConfig) -> DoorMeasurement {
    let half = Pose2::new(0.0, 0.45, 0.0);
    let a = z.compose(&half).position();
    let b = z.compose(&half.inverse()).position();
    DoorMeasurement::from_flanks(
        Flank::new(a.norm(), a.y.atan2(a.x)),
        Flank::new(b.norm(), b.y.atan2(b.x)),
        &Pose2::IDENTITY,
        &cfg.laser,
    )
    .unwrap()
}

fn main() {
    let cfg = RelocationConfig::default();
    let door = Pose2::new(3.0, 0.2, 0.05);
    let p0 = Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.003));
    let tracker0 = DoorTracker::new(door, p0, &cfg).unwrap();
    let holes = [
        hole(Pose2::new(3.02, 0.18, 0.07), &cfg),
        hole(Pose2::new(3.0, 1.4, 0.1), &cfg),
        hole(Pose2::new(1.0, -2.0, -1.2), &cfg),
        hole(Pose2::new(5.0, 0.0, 0.6), &cfg),
    ];
    println!(
        "| step                                     |   iters | median us |    p99 us |    max us |"
    );
    println!(
        "|------------------------------------------|---------|-----------|-----------|-----------|"
    );
    let mut t = tracker0.clone();
    let mut k = 0u32;
    measure("predict_odometry (Q from alpha model)", 100_000, || {
        k += 1;
        let prev = Pose2::new(0.0, 0.0, 0.001 * f64::from(k % 100));
        let new = prev.compose(&Pose2::new(0.025, 0.001, 0.01));
        black_box(t.predict_odometry(&prev, &new)).unwrap();
        if k.is_multiple_of(1000) {
            t = tracker0.clone();
        }
    });
    measure("measurement from flanks (z, R)", 100_000, || {
        black_box(hole(black_box(door), &cfg));
    });
    measure("update: gate 4 holes + Joseph update", 100_000, || {
        let mut t = tracker0.clone();
        black_box(t.update(black_box(&holes), relocation::DoorView::Unseen));
    });
}
