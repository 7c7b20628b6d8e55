//! Renderer tests on the paper room, with fixed seeds. Geometry is checked against
//! `Camera::project` (an independent derivation: the renderer never projects points).

use super::*;
use geometry::camera::RigConfig;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use std::path::Path;

const W: usize = 640;
const H: usize = 480;

fn paper_room_text() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml");
    std::fs::read_to_string(path).unwrap()
}

fn paper_room() -> World {
    World::from_toml_str(&paper_room_text(), "paper-room.toml").unwrap()
}

fn rig() -> Rig {
    RigConfig::standard().validate().unwrap()
}

/// Renders the triplet; returns the three images.
fn render(world: &World, cfg: &RenderConfig, pose: Pose2, seed: u64) -> Vec<Vec<u8>> {
    let mut r = Renderer::new(world, &rig(), cfg).unwrap();
    let mut imgs = vec![vec![0u8; W * H]; 3];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let [a, b, c] = &mut imgs[..] else {
        unreachable!()
    };
    r.render(pose, &mut rng, [a, b, c]).unwrap();
    imgs
}

/// Facing the exit door from 4.9 m (camera to door plane).
fn facing_exit() -> Pose2 {
    Pose2::new(4.0, 2.4, 0.0)
}

/// Where a world point projects in camera `i` for the robot at `pose`.
fn project(pose: Pose2, cam: usize, p: Vector2<f64>, z: f64) -> Vector2<f64> {
    let q = pose.inverse_transform_point(p);
    rig().cameras[cam]
        .project(&Vector3::new(q.x, q.y, z))
        .unwrap()
}

/// The sub-pixel position of the intensity step nearest `guess` in `profile`: where the
/// profile crosses the mean of the plateaus `plateau` samples either side.
fn step_position(profile: &[f64], guess: f64, plateau: usize) -> (f64, f64) {
    let g = guess.round() as usize;
    let lo = profile[g - plateau];
    let hi = profile[g + plateau];
    let level = 0.5 * (lo + hi);
    for i in g - plateau..g + plateau {
        let (a, b) = (profile[i] - level, profile[i + 1] - level);
        if a == 0.0 {
            return (i as f64, hi - lo);
        }
        if a * b < 0.0 {
            return (i as f64 + a / (a - b), hi - lo);
        }
    }
    panic!(
        "no step near {guess}: {:?}",
        &profile[g - plateau..=g + plateau]
    );
}

#[test]
fn door_edges_are_where_the_camera_model_projects_them() {
    let world = paper_room();
    // Blur on (it is symmetric, so it must not move edges); no noise, fixed exposure.
    let cfg = RenderConfig {
        noise_sigma: 0.0,
        exposure_sigma: 0.0,
        camera_exposure_sigma: 0.0,
        ..RenderConfig::default()
    };
    for (pose, label) in [
        (facing_exit(), "facing the exit"),
        (Pose2::new(3.5, 1.6, 0.25), "oblique"),
        (Pose2::new(6.0, 2.3, -0.05), "close"),
    ] {
        let imgs = render(&world, &cfg, pose, 1);
        let door = world.target();
        let mut worst: f64 = 0.0;
        for (cam, img) in imgs.iter().enumerate() {
            // The jambs (vertical edges) along a row at 1.0 m.
            for jamb in door.jambs {
                let uv = project(pose, cam, jamb, 1.0);
                let row = uv.y.round() as usize;
                let profile: Vec<f64> = (0..W).map(|u| f64::from(img[row * W + u])).collect();
                let (u, contrast) = step_position(&profile, uv.x, 3);
                assert!(
                    contrast.abs() > 8.0,
                    "{label}, camera {cam}: contrast {contrast}"
                );
                worst = worst.max((u - uv.x).abs());
                assert!(
                    (u - uv.x).abs() < 0.2,
                    "{label}, camera {cam}: jamb edge at u = {u}, projected at {}",
                    uv.x
                );
            }
            // The lintel's bottom edge (horizontal) down the column through the door centre,
            // from close enough that the next room's ceiling shows below it.
            if label != "close" {
                continue;
            }
            let uv = project(pose, cam, door.pose.position(), door.height);
            let col = uv.x.round() as usize;
            let profile: Vec<f64> = (0..H).map(|v| f64::from(img[v * W + col])).collect();
            let (v, contrast) = step_position(&profile, uv.y, 3);
            assert!(
                contrast.abs() > 8.0,
                "{label}, camera {cam}: contrast {contrast}"
            );
            worst = worst.max((v - uv.y).abs());
            assert!(
                (v - uv.y).abs() < 0.2,
                "{label}, camera {cam}: lintel edge at v = {v}, projected at {}",
                uv.y
            );
        }
        eprintln!("{label}: worst edge error {worst:.3} px");
        assert!(worst < 0.2, "{label}: worst {worst}");
    }
}

#[test]
fn an_open_door_shows_the_next_room_a_closed_one_its_leaf() {
    let open = paper_room();
    let closed_text = paper_room_text().replacen(
        "open = true\ntarget = true",
        "open = false\ntarget = true",
        1,
    );
    let closed = World::from_toml_str(&closed_text, "closed.toml").unwrap();
    assert!(!closed.target().open);
    let cfg = RenderConfig::noise_free();
    let pose = facing_exit();
    let (a, b) = (
        &render(&open, &cfg, pose, 1)[0],
        &render(&closed, &cfg, pose, 1)[0],
    );
    let door = open.target();
    let u0 = project(pose, 0, door.jambs[0], 1.0).x; // the right jamb in the image
    let u1 = project(pose, 0, door.jambs[1], 1.0).x;
    let (ul, ur) = (u1.min(u0) + 3.0, u1.max(u0) - 3.0);
    let vt = project(pose, 0, door.pose.position(), door.height).y + 3.0;
    let vb = project(pose, 0, door.pose.position(), 0.0).y - 3.0;
    let inside = |img: &[u8]| -> Vec<f64> {
        let mut v = Vec::new();
        for row in vt.ceil() as usize..vb.floor() as usize {
            for u in ul.ceil() as usize..ur.floor() as usize {
                v.push(f64::from(img[row * W + u]));
            }
        }
        v
    };
    let (pa, pb) = (inside(a), inside(b));
    let mean_diff = pa.iter().zip(&pb).map(|(x, y)| (x - y).abs()).sum::<f64>() / pa.len() as f64;
    assert!(
        mean_diff > 10.0,
        "the gap looks the same open and closed ({mean_diff})"
    );
    // The leaf is one surface: nearly uniform (texture and shading only).
    let mean = pb.iter().sum::<f64>() / pb.len() as f64;
    let sd = (pb.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / pb.len() as f64).sqrt();
    assert!(sd < 6.0, "leaf sd {sd}");
    // The open door shows the next room: its far wall, and its floor (not the leaf) low down.
    let sd_open = {
        let m = pa.iter().sum::<f64>() / pa.len() as f64;
        (pa.iter().map(|x| (x - m).powi(2)).sum::<f64>() / pa.len() as f64).sqrt()
    };
    assert!(sd_open > sd, "open {sd_open} vs leaf {sd}");
    // The leaf's bottom edge against the floor.
    let col = (0.5 * (u0 + u1)).round() as usize;
    let v_floor = project(pose, 0, door.pose.position(), 0.0).y;
    let above = f64::from(b[(v_floor - 3.0).round() as usize * W + col]);
    let below = f64::from(b[(v_floor + 3.0).round() as usize * W + col]);
    assert!(
        (above - below).abs() >= 20.0,
        "leaf {above} vs floor {below}"
    );
    // Away from the door, nothing changed.
    for row in (0..H).step_by(7) {
        for u in (0..(ul as usize).saturating_sub(20)).step_by(5) {
            assert_eq!(a[row * W + u], b[row * W + u], "pixel ({u}, {row})");
        }
    }
}

#[test]
fn frames_are_deterministic_per_seed() {
    let world = paper_room();
    let cfg = RenderConfig::default();
    let pose = world.robot().start;
    let first = render(&world, &cfg, pose, 42);
    assert_eq!(first, render(&world, &cfg, pose, 42));
    let other = render(&world, &cfg, pose, 43);
    let changed = first[0]
        .iter()
        .zip(&other[0])
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > W * H / 2, "{changed} pixels differ");
    // A renderer reused gives what a fresh one gives.
    let mut r = Renderer::new(&world, &rig(), &cfg).unwrap();
    let mut imgs = vec![vec![0u8; W * H]; 3];
    for seed in [7, 42] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let [a, b, c] = &mut imgs[..] else {
            unreachable!()
        };
        r.render(pose, &mut rng, [a, b, c]).unwrap();
    }
    assert_eq!(imgs, first);
}

#[test]
fn images_have_a_reasonable_histogram() {
    let world = paper_room();
    let cfg = RenderConfig::default();
    for pose in [world.robot().start, Pose2::new(5.0, 1.8, 3.0)] {
        for img in render(&world, &cfg, pose, 3) {
            let n = img.len() as f64;
            let mean = img.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
            let sd = (img
                .iter()
                .map(|&v| (f64::from(v) - mean).powi(2))
                .sum::<f64>()
                / n)
                .sqrt();
            let clipped = img.iter().filter(|&&v| v == 0 || v == 255).count() as f64 / n;
            let mut levels = [false; 256];
            for &v in &img {
                levels[v as usize] = true;
            }
            let distinct = levels.iter().filter(|&&l| l).count();
            assert!((60.0..200.0).contains(&mean), "mean {mean}");
            assert!(sd > 15.0, "sd {sd}");
            assert!(clipped < 0.001, "clipped {clipped}");
            assert!(distinct > 60, "{distinct} levels");
        }
    }
}

#[test]
fn noise_has_the_configured_sigma() {
    let world = paper_room();
    let pose = facing_exit();
    let clean = render(&world, &RenderConfig::noise_free(), pose, 5);
    let cfg = RenderConfig {
        blur_sigma_px: 0.0,
        exposure_sigma: 0.0,
        camera_exposure_sigma: 0.0,
        ..RenderConfig::default()
    };
    let noisy = render(&world, &cfg, pose, 5);
    let diffs: Vec<f64> = clean[1]
        .iter()
        .zip(&noisy[1])
        .map(|(a, b)| f64::from(*b) - f64::from(*a))
        .collect();
    let n = diffs.len() as f64;
    let mean = diffs.iter().sum::<f64>() / n;
    let sd = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n).sqrt();
    // Rounding adds 1/12 to the variance.
    let expected = (cfg.noise_sigma.powi(2) + 1.0 / 12.0).sqrt();
    assert!(mean.abs() < 0.1, "{mean}");
    assert!((sd - expected).abs() < 0.15, "{sd} vs {expected}");
}

#[test]
fn bad_rigs_configs_and_buffers_are_rejected() {
    let world = paper_room();
    let cfg = RenderConfig::default();
    let mut tilted = RigConfig::standard();
    tilted.camera[2].pitch_deg = 5.0;
    let err = Renderer::new(&world, &tilted.validate().unwrap(), &cfg).unwrap_err();
    assert_eq!(err, RenderError::NotLevel { camera: 2 });
    assert!(err.to_string().contains("not level"), "{err}");
    let mut rolled = RigConfig::standard();
    rolled.camera[0].roll_deg = 1.0;
    assert_eq!(
        Renderer::new(&world, &rolled.validate().unwrap(), &cfg).unwrap_err(),
        RenderError::NotLevel { camera: 0 }
    );
    // Yaw is fine.
    let mut turned = RigConfig::standard();
    turned.camera[1].yaw_deg = -10.0;
    assert!(Renderer::new(&world, &turned.validate().unwrap(), &cfg).is_ok());
    let mut high = RigConfig::standard();
    high.camera[2].position_m[2] = 3.0;
    assert!(matches!(
        Renderer::new(&world, &high.validate().unwrap(), &cfg),
        Err(RenderError::CameraHeight { camera: 2, .. })
    ));
    let bad = RenderConfig {
        blur_sigma_px: 5.0,
        ..RenderConfig::default()
    };
    match Renderer::new(&world, &rig(), &bad) {
        Err(RenderError::Config(e)) => assert_eq!(e.entry, "render"),
        other => panic!("{other:?}"),
    }
    let mut r = Renderer::new(&world, &rig(), &cfg).unwrap();
    let (mut a, mut b, mut c) = (vec![0; W * H], vec![0; W * H], vec![0; W * H - 1]);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    assert_eq!(
        r.render(Pose2::IDENTITY, &mut rng, [&mut a, &mut b, &mut c]),
        Err(RenderError::BufferSize {
            camera: 2,
            expected: W * H,
            got: W * H - 1
        })
    );
}

#[test]
fn the_render_table_of_a_world_file() {
    let text = paper_room_text();
    let w = World::from_toml_str(
        &format!("{text}\n[render]\nnoise_sigma = 3.0\nceiling_height = 2.8\n"),
        "w.toml",
    )
    .unwrap();
    assert!((w.render_config().noise_sigma - 3.0).abs() < 1e-12);
    assert_eq!(w.render_config().ceiling_height, Some(2.8));
    let r = Renderer::new(&w, &rig(), w.render_config()).unwrap();
    assert!((r.ceiling_height() - 2.8).abs() < 1e-12);
    assert!(
        (Renderer::new(&paper_room(), &rig(), &RenderConfig::default())
            .unwrap()
            .ceiling_height()
            - 2.5)
            .abs()
            < 1e-12
    );
    for bad in [
        "[render]\nblur_sigma_px = -1.0\n",
        "[render]\ntrim_contrast = [50.0, 15.0]\n",
        "[render]\nceiling_height = 0.0\n",
        "[render]\nnoise = 2.0\n",
    ] {
        let e = World::from_toml_str(&format!("{text}\n{bad}"), "w.toml").unwrap_err();
        assert!(
            e.entry == "render" || e.entry.starts_with("line"),
            "{bad}: {e}"
        );
    }
}

#[test]
fn door_visibility_ground_truth() {
    let world = paper_room();
    let rig = rig();
    let exit = world.target_door_index();
    assert!(door_fully_visible(&world, facing_exit(), &rig, exit));
    // Turned away, or too close for the top corners to fit in the images.
    assert!(!door_fully_visible(
        &world,
        Pose2::new(4.0, 2.4, 3.0),
        &rig,
        exit
    ));
    assert!(!door_fully_visible(
        &world,
        Pose2::new(8.3, 2.5, 0.0),
        &rig,
        exit
    ));
    // cylinder[0] at (3.0, 1.2) on the left camera's line of sight to the bottom of jamb 0:
    // from (9, 2.05) through (3, 1.2) to x = 1.1 gives y = 0.9308.
    let hidden = Pose2::new(1.0, 0.9308 - 0.15, 0.0);
    assert!(!door_fully_visible(&world, hidden, &rig, exit));
    // The paper room puts its cylinders on the way to the exit: from x = 1.5 only a band of
    // starts around y = 2.15 sees all four corners from all three cameras.
    let clear = Pose2::new(1.5, 2.15, 0.0);
    assert!(door_fully_visible(&world, clear, &rig, exit));
    // No such door.
    assert!(!door_fully_visible(&world, facing_exit(), &rig, 99));
    let d = door_in_robot(&world, facing_exit(), exit).unwrap();
    assert!((d.x - 5.0).abs() < 1e-12 && (d.y - 0.1).abs() < 1e-12 && d.theta.abs() < 1e-12);
}
