//! `cargo bench -p laser`: per-scan cost of the laser pipeline on a synthetic 1081-beam scan.
//! Plain `Instant` timing of each call, many iterations, median and p99 (targets: correction +
//! sectoring + integration < 100 us; hole detection + EKF update < 50 us).
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../src/synth.rs"]
mod synth;

use geometry::Pose2;
use laser::{HoleDetector, LaserConfig, ScanCorrector, ScanGeometry, ScanIntegrator, Twist};
use relocation::{DoorMeasurement, DoorTracker, Flank, RelocationConfig};
use std::hint::black_box;
use std::time::Instant;

fn measure(name: &str, target_us: f64, iters: usize, mut f: impl FnMut()) {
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
        "| {name:<44} | {iters:>7} | {:>9.2} | {:>9.2} | {:>9.2} | {target_us:>7.0} |",
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

fn main() {
    let world = synth::room_with_door();
    let geom = ScanGeometry::default();
    let cfg = LaserConfig::default();
    let mount = cfg.mount.pose();
    let robot = Pose2::new(2.0, 1.8, 0.1);
    let laser = robot.compose(&mount);
    let ranges: Vec<f32> = (0..1081)
        .map(|i| synth::raycast(&world, &laser, geom.beam_angle(i), geom.max_range_m) as f32)
        .collect();
    let twist = Twist::new(0.25, 0.4);

    println!(
        "| stage (one 1081-beam scan)                   |   iters | median us |    p99 us |    max us | target  |"
    );
    println!(
        "|----------------------------------------------|---------|-----------|-----------|-----------|---------|"
    );

    let mut corrector = ScanCorrector::new(mount);
    measure("deskew", 100.0, 20_000, || {
        black_box(
            corrector
                .correct(0, &geom, black_box(&ranges), twist)
                .unwrap(),
        );
    });

    let mut integrator = ScanIntegrator::new(&cfg).unwrap();
    let mut k = 0u64;
    measure(
        "deskew + sectoring + 10-scan integration",
        100.0,
        20_000,
        || {
            k += 1;
            let odom = Pose2::new(0.025 * (k % 100) as f64, 0.0, 0.01 * (k % 100) as f64);
            let scan = corrector
                .correct(0, &geom, black_box(&ranges), twist)
                .unwrap();
            black_box(integrator.step(&odom, scan).unwrap());
        },
    );

    let scan = corrector
        .correct(0, &geom, &ranges, Twist::default())
        .unwrap()
        .clone();
    let door = robot.relative(&Pose2::new(6.0, 2.0, 0.0));
    let predicted = door.compose(&Pose2::new(0.1, -0.05, 0.03));
    let mut detector = HoleDetector::new(&cfg).unwrap();
    measure("hole detection", 50.0, 20_000, || {
        black_box(detector.detect(black_box(&scan.beams), &[], Some(&predicted)));
    });

    let rcfg = RelocationConfig::default();
    let p0 = geometry::Matrix3::from_diagonal(&geometry::Vector3::new(0.01, 0.01, 0.003));
    let tracker0 = DoorTracker::new(predicted, p0, &rcfg).unwrap();
    let mut measurements = Vec::with_capacity(8);
    measure(
        "hole detection + measurements + EKF update",
        50.0,
        20_000,
        || {
            let mut tracker = tracker0.clone();
            measurements.clear();
            for h in detector.detect(black_box(&scan.beams), &[], Some(&predicted)) {
                if let Ok(m) = DoorMeasurement::from_flanks(
                    Flank::new(h.start.rho_m, h.start.theta_rad),
                    Flank::new(h.end.rho_m, h.end.theta_rad),
                    &mount,
                    &rcfg.laser,
                ) {
                    measurements.push(m);
                }
            }
            black_box(tracker.update(&measurements, relocation::DoorView::Unseen));
        },
    );
}
