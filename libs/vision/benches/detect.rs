//! `cargo bench -p vision`: full door detection (three 640x480 images to the door) on a
//! rendered triplet of the shipped rig, per stage. Plain `Instant` timing of each call, median,
//! p99 and max (target: the whole detection under 100 ms on one core).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../src/synth.rs"]
mod synth;

use geometry::Pose2;
use geometry::camera::RigConfig;
use std::hint::black_box;
use std::time::Instant;
use synth::{DoorScene, Imaging, render};
use vision::{DoorDetector, VisionConfig};

fn measure(name: &str, target_ms: f64, iters: usize, mut f: impl FnMut()) {
    for _ in 0..iters / 10 + 1 {
        f();
    }
    let mut ns: Vec<u64> = Vec::with_capacity(iters);
    for _ in 0..iters {
        let t = Instant::now();
        f();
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
    let scene = DoorScene::new(Pose2::new(4.5, 0.3, 0.15), 0.9, true);
    let quads = scene.quads();
    let images: Vec<Vec<u8>> = (0..3)
        .map(|i| {
            let imaging = Imaging {
                seed: i as u64,
                ..Imaging::default()
            };
            render(&rig.cameras[i], &quads, &imaging)
        })
        .collect();
    let images = [&images[0][..], &images[1][..], &images[2][..]];
    let mut det = DoorDetector::new(&rig, &VisionConfig::default()).unwrap();
    let d = det.detect(images).unwrap();
    assert!(d.door.is_some(), "the bench scene must hold a door");
    println!(
        "segments per image {:?}, 3D segments {}, jambs {}",
        d.segments, d.segments_3d, d.pattern.verticals
    );

    println!(
        "| stage (one 640x480 triplet)          | iters | median ms |    p99 ms |    max ms | target |"
    );
    println!(
        "|--------------------------------------|-------|-----------|-----------|-----------|--------|"
    );
    measure("segments, 3 images", 100.0, 200, || {
        det.detect_segments(black_box(images)).unwrap();
    });
    measure("trinocular matching + 3D", 100.0, 200, || {
        black_box(det.reconstruct());
    });
    measure("door pattern", 100.0, 200, || {
        black_box(det.find_doors());
    });
    measure("full detection (three images to door)", 100.0, 200, || {
        black_box(det.detect(black_box(images)).unwrap());
    });
}
