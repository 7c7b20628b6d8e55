//! Cost of one trinocular frame (three 640x480 gray images, the shipped rig) in the paper room,
//! from several poses: the start, mid-room facing the exit, near the exit, facing the decoy
//! doorway, and turned towards the back wall. Prints median, p99 and max per triplet, of the
//! wall-clock time and of the time the thread was on a CPU (`/proc/thread-self/schedstat`, so
//! a busy shared machine does not inflate it); the budget is 30 ms on one core.
//!
//! `cargo bench -p sim --bench render`
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use geometry::Pose2;
use geometry::camera::RigConfig;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use sim::{Renderer, World};
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

/// Nanoseconds this thread has run on a CPU, if the kernel says (Linux schedstat).
fn on_cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml");
    let world = World::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let rig = RigConfig::standard().validate().unwrap();
    let built = Instant::now();
    let mut renderer = Renderer::new(&world, &rig, world.render_config()).unwrap();
    let build_time = built.elapsed();
    let deg = f64::to_radians;
    let poses = [
        ("start", world.robot().start),
        ("mid-room, facing the exit", Pose2::new(4.5, 2.0, deg(5.0))),
        ("1.5 m from the exit", Pose2::new(7.5, 2.5, 0.0)),
        ("facing the decoy doorway", Pose2::new(6.5, 2.0, deg(60.0))),
        ("facing the back wall", Pose2::new(5.0, 1.8, deg(170.0))),
    ];
    let (w, h) = renderer.image_size(0).unwrap();
    let mut frames = vec![0u8; 3 * w * h];
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let iterations = 60;
    let mut all = (Vec::new(), Vec::new());
    let mut rows = Vec::new();
    for (name, pose) in poses {
        let mut wall = Vec::with_capacity(iterations);
        let mut cpu = Vec::with_capacity(iterations);
        for _ in 0..iterations {
            let (a, rest) = frames.split_at_mut(w * h);
            let (b, c) = rest.split_at_mut(w * h);
            let c0 = on_cpu_ns();
            let t = Instant::now();
            renderer.render(pose, &mut rng, [a, b, c]).unwrap();
            wall.push(t.elapsed());
            if let (Some(c0), Some(c1)) = (c0, on_cpu_ns()) {
                cpu.push(Duration::from_nanos(c1.saturating_sub(c0)));
            }
            black_box(&frames);
        }
        all.0.extend_from_slice(&wall);
        all.1.extend_from_slice(&cpu);
        rows.push((name.to_string(), wall, cpu));
    }
    rows.push(("all poses".to_string(), all.0, all.1));
    println!(
        "render: paper-room, 3 x {w}x{h} 8-bit, {iterations} triplets per pose (Renderer::new: {build_time:.2?})"
    );
    println!();
    println!("| pose | wall median | wall p99 | wall max | on-CPU median | on-CPU p99 |");
    println!("|------|------------:|---------:|---------:|--------------:|-----------:|");
    let q = |samples: &[Duration], f: f64| {
        samples
            .get(((samples.len().max(1) - 1) as f64 * f).round() as usize)
            .map_or("n/a".to_string(), |d| format!("{d:.2?}"))
    };
    for (name, mut wall, mut cpu) in rows {
        wall.sort();
        cpu.sort();
        println!(
            "| {name} | {} | {} | {} | {} | {} |",
            q(&wall, 0.5),
            q(&wall, 0.99),
            q(&wall, 1.0),
            q(&cpu, 0.5),
            q(&cpu, 0.99)
        );
    }
    println!();
    println!("budget: 30 ms per triplet on one core");
}
