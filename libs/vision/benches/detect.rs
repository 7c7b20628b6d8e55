//! `cargo bench -p vision`: full door detection (three 640x480 images to the door) on triplets
//! rendered by `libs/sim` in paper-room (the world of `robotctl vision-eval`), per stage. Plain
//! `Instant` timing of each call over a set of views from 2 to 7 m, median, p99 and max
//! (target: the whole detection under 100 ms on one core).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use geometry::Pose2;
use geometry::camera::RigConfig;
use std::hint::black_box;
use std::time::Instant;
use vision::{DoorDetector, VisionConfig};

/// Robot poses in paper-room (exit door centre (9, 2.5), normal +x) facing the exit from 2 to
/// 7 m, some oblique, some with the decoy side doorway in view.
const POSES: [(f64, f64, f64); 8] = [
    (7.0, 2.3, 0.05),
    (6.0, 1.6, 0.30),
    (5.2, 2.9, -0.12),
    (4.5, 0.9, 0.35),
    (3.8, 2.0, 0.10),
    (3.0, 1.2, 0.20),
    (2.5, 2.6, 0.00),
    (6.5, 0.9, 0.60),
];

fn measure(name: &str, target_ms: f64, iters: usize, mut f: impl FnMut(usize)) {
    for i in 0..iters / 10 + 1 {
        f(i);
    }
    let mut ns: Vec<u64> = Vec::with_capacity(iters);
    for i in 0..iters {
        let t = Instant::now();
        f(i);
        ns.push(t.elapsed().as_nanos() as u64);
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p) as usize] as f64 / 1e6;
    println!(
        "| {name:<36} | {iters:>5} | {:>9.2} | {:>9.2} | {:>9.2} | {target_ms:>6.0} |",
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

fn main() {
    let rig = RigConfig::standard().validate().unwrap();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/worlds/paper-room.toml"
    );
    let world = sim::World::load(path).unwrap();
    let mut renderer = sim::Renderer::new(&world, &rig, world.render_config()).unwrap();
    let k = rig.cameras[0].intrinsics;
    let n = (k.width * k.height) as usize;
    let mut rng = sim::Sim::auxiliary_rng(1, 0);
    let triplets: Vec<[Vec<u8>; 3]> = POSES
        .iter()
        .map(|&(x, y, th)| {
            let mut t = [vec![0; n], vec![0; n], vec![0; n]];
            let [a, b, c] = &mut t;
            renderer
                .render(Pose2::new(x, y, th), &mut rng, [a, b, c])
                .unwrap();
            t
        })
        .collect();
    let images = |i: usize| {
        let t = &triplets[i % triplets.len()];
        [&t[0][..], &t[1][..], &t[2][..]]
    };
    let mut det = DoorDetector::new(&rig, &VisionConfig::default()).unwrap();
    let mut found = 0;
    for i in 0..triplets.len() {
        let d = det.detect(images(i)).unwrap();
        found += usize::from(d.door.is_some());
        println!(
            "view {i}: segments per image {:?}, 3D segments {}, jambs {}, door {}",
            d.segments,
            d.segments_3d,
            d.pattern.verticals,
            d.door.map_or("none".into(), |d| format!(
                "({:.2}, {:.2})",
                d.pose.x, d.pose.y
            ))
        );
    }
    assert!(found > 0, "the bench views must hold a door");

    println!(
        "| stage (one 640x480 triplet)          | iters | median ms |    p99 ms |    max ms | target |"
    );
    println!(
        "|--------------------------------------|-------|-----------|-----------|-----------|--------|"
    );
    let iters = 25 * triplets.len();
    measure("segments, 3 images", 100.0, iters, |i| {
        det.detect_segments(black_box(images(i))).unwrap();
    });
    measure("trinocular matching + 3D", 100.0, iters, |_| {
        black_box(det.reconstruct());
    });
    measure("door pattern", 100.0, iters, |_| {
        black_box(det.find_doors());
    });
    measure("full detection (three images to door)", 100.0, iters, |i| {
        black_box(det.detect(black_box(images(i))).unwrap());
    });
}
