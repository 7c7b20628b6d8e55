//! Behaviour of the simulator through its public API: ray casting against known geometry,
//! motion-corrected scans, the base's limits, collisions, door crossing, odometry drift,
//! the vision error model and determinism.

// A test binary: its helpers fail loudly like the tests they serve.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use geometry::{Matrix3, Pose2, Vector2, wrap_angle};
use sim::{LidarConfig, ObstacleId, OdometryConfig, Sim, SimConfig, World, vision};
use std::path::Path;

/// A 4 x 3 m room with a 0.9 m door (x = 4, y 1.05-1.95) into a 2 x 3 m next room.
const ROOMS: &str = r#"
name = "two-rooms"
[robot]
start = [1.0, 1.5, 0.0]
radius = 0.3
[[wall]]
from = [0.0, 0.0]
to = [6.0, 0.0]
height = 2.5
[[wall]]
from = [4.0, 0.0]
to = [4.0, 3.0]
height = 2.5
[[wall]]
from = [6.0, 3.0]
to = [0.0, 3.0]
height = 2.5
[[wall]]
from = [0.0, 3.0]
to = [0.0, 0.0]
height = 2.5
[[wall]]
from = [6.0, 0.0]
to = [6.0, 3.0]
height = 2.5
[[door]]
jambs = [[4.0, 1.05], [4.0, 1.95]]
height = 2.0
target = true
"#;

/// Distance from `o` along `(c, s)` to the boundary of the axis-aligned rectangle it is in.
fn rect_exit(o: Vector2<f64>, c: f64, s: f64, min: Vector2<f64>, max: Vector2<f64>) -> f64 {
    let mut t = f64::INFINITY;
    if c > 1e-12 {
        t = t.min((max.x - o.x) / c);
    }
    if c < -1e-12 {
        t = t.min((min.x - o.x) / c);
    }
    if s > 1e-12 {
        t = t.min((max.y - o.y) / s);
    }
    if s < -1e-12 {
        t = t.min((min.y - o.y) / s);
    }
    t
}

/// The analytic range in `ROOMS` from a laser at `o` (inside the first room) along `angle`.
fn analytic_range(o: Vector2<f64>, angle: f64) -> f64 {
    let (s, c) = angle.sin_cos();
    let t = rect_exit(o, c, s, Vector2::new(0.0, 0.0), Vector2::new(4.0, 3.0));
    let hit = o + Vector2::new(c, s) * t;
    if (hit.x - 4.0).abs() < 1e-9 && hit.y > 1.05 && hit.y < 1.95 {
        // Through the door: the next room's boundary.
        t + rect_exit(hit, c, s, Vector2::new(4.0, 0.0), Vector2::new(6.0, 3.0))
    } else {
        t
    }
}

fn rooms(lidar_extra: &str) -> World {
    World::from_toml_str(&format!("{ROOMS}{lidar_extra}"), "rooms.toml").unwrap()
}

fn noiseless(world: &World) -> SimConfig {
    let mut cfg = SimConfig::from_world(world);
    cfg.lidar.range_sigma = 0.0;
    cfg.lidar.spurious_rate = 0.0;
    cfg.odometry = OdometryConfig::perfect();
    cfg
}

fn paper_room() -> World {
    World::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml"))
        .unwrap()
}

#[test]
fn ranges_match_the_analytic_distances() {
    let world = rooms("");
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    let ranges = sim.scan(0.0);
    assert_eq!(ranges.len(), 1081);
    let laser = Vector2::new(1.15, 1.5);
    let mut through_door = 0;
    for (i, &r) in ranges.iter().enumerate() {
        let a = cfg.lidar.beam_angle_rad(i);
        let expected = analytic_range(laser, a);
        let expected = if expected > 6.5 { 0.0 } else { expected };
        assert!((r - expected).abs() < 1e-9, "beam {i}: {r} vs {expected}");
        if expected > 4.0 {
            through_door += 1;
        }
    }
    // The door spans about 2 * atan(0.45 / 2.85) = 18 deg, 71 beams, all seeing the next room.
    assert!((65..=75).contains(&through_door), "{through_door}");
    // Beam 540 looks straight ahead through the door at the next room's far wall.
    assert!((ranges[540] - 4.85).abs() < 1e-9);
}

#[test]
fn noisy_ranges_are_within_the_noise() {
    let world = rooms("[lidar]\nspurious_rate = 0.0\n");
    let cfg = SimConfig::from_world(&world);
    let mut sim = Sim::new(world, 3, &cfg).unwrap();
    let laser = Vector2::new(1.15, 1.5);
    let (mut sum2, mut n) = (0.0, 0);
    for k in 0..20 {
        for (i, &r) in sim.scan(k as f64 * 0.1).iter().enumerate() {
            let e = analytic_range(laser, cfg.lidar.beam_angle_rad(i));
            if e < 6.4 {
                assert!(r > 0.0);
                sum2 += (r - e).powi(2);
                n += 1;
            }
        }
    }
    let sigma = (sum2 / n as f64).sqrt();
    assert!((sigma - 0.025).abs() < 0.001, "range noise {sigma}");
}

#[test]
fn beyond_max_range_reads_zero() {
    let world = rooms("[lidar]\nmax_range = 2.0\n");
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    let laser = Vector2::new(1.15, 1.5);
    let ranges = sim.scan(0.0);
    let mut zeros = 0;
    for (i, &r) in ranges.iter().enumerate() {
        let e = analytic_range(laser, cfg.lidar.beam_angle_rad(i));
        if e > 2.0 {
            assert_eq!(r.to_bits(), 0.0f64.to_bits(), "beam {i}");
            zeros += 1;
        } else {
            assert!((r - e).abs() < 1e-9);
        }
    }
    assert!(zeros > 300, "{zeros}");
}

#[test]
fn through_an_open_door_into_nothing_reads_zero() {
    // Without the next room's walls, the beams through the door have no return.
    let text = ROOMS
        .replace("to = [6.0, 0.0]", "to = [4.0, 0.0]")
        .replace("from = [6.0, 3.0]", "from = [4.0, 3.0]")
        .replace(
            "from = [6.0, 0.0]\nto = [6.0, 3.0]",
            "from = [20.0, 0.0]\nto = [20.0, 3.0]",
        );
    let world = World::from_toml_str(&text, "open.toml").unwrap();
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    let ranges = sim.scan(0.0);
    assert_eq!(ranges[540].to_bits(), 0.0f64.to_bits());
    let zeros = ranges[500..580].iter().filter(|&&r| r == 0.0).count();
    assert!((65..=75).contains(&zeros), "{zeros}");
}

#[test]
fn low_obstacles_are_under_the_scan_plane() {
    let low = "[[cylinder]]\ncenter = [2.5, 1.5]\nradius = 0.2\nheight = 0.2\n";
    let tall = "[[cylinder]]\ncenter = [2.5, 1.5]\nradius = 0.2\nheight = 1.0\n";
    for (extra, expected) in [(low, 4.85), (tall, 2.5 - 0.2 - 1.15)] {
        let world = rooms(extra);
        let cfg = noiseless(&world);
        let mut sim = Sim::new(world, 1, &cfg).unwrap();
        assert!((sim.scan(0.0)[540] - expected).abs() < 1e-9);
    }
}

#[test]
fn spurious_returns_are_rare_and_short() {
    let world = rooms("[lidar]\nrange_sigma = 0.0\nspurious_rate = 0.01\n");
    let cfg = SimConfig::from_world(&world);
    let mut sim = Sim::new(world, 5, &cfg).unwrap();
    let laser = Vector2::new(1.15, 1.5);
    let mut spurious = 0;
    for k in 0..50 {
        for (i, &r) in sim.scan(k as f64 * 0.1).iter().enumerate() {
            let e = analytic_range(laser, cfg.lidar.beam_angle_rad(i));
            if (r - e).abs() > 1e-9 {
                assert!((0.02..=1.0).contains(&r));
                spurious += 1;
            }
        }
    }
    // 54050 beams at 1%: 540 +- 23.
    assert!((440..640).contains(&spurious), "{spurious}");
}

/// Each beam is cast from the pose at its own time: a spinning robot's scan matches the
/// analytic ranges from the interpolated poses, and differs from a scan of a static robot.
#[test]
fn scans_are_cast_from_the_pose_at_each_beam_time() {
    let world = rooms("");
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    sim.set_command(0.0, 1.5);
    for _ in 0..100 {
        assert!(sim.step(0.01).collision.is_none());
    }
    let t0 = sim.now();
    for _ in 0..10 {
        sim.step(0.01);
    }
    let ranges = sim.scan(t0);
    let static_pose = sim.pose_at(t0);
    let mut moved = 0;
    for (i, &r) in ranges.iter().enumerate() {
        let t = sim.laser().beam_time(t0, i);
        let laser = sim.pose_at(t).compose(&sim.laser().mount());
        let a = laser.theta + cfg.lidar.beam_angle_rad(i);
        let e = analytic_range(laser.position(), a);
        let e = if e > 6.5 { 0.0 } else { e };
        assert!((r - e).abs() < 1e-6, "beam {i}: {r} vs {e}");
        let s = static_pose.compose(&sim.laser().mount());
        let e_static = analytic_range(s.position(), s.theta + cfg.lidar.beam_angle_rad(i));
        if (e - e_static).abs() > 0.05 {
            moved += 1;
        }
    }
    assert!(moved > 300, "{moved} beams affected by the motion");
    // The last beam is 1080/1440 * 0.1 s = 75 ms after the first: 0.1125 rad at 1.5 rad/s.
    let turned = wrap_angle(sim.pose_at(sim.laser().beam_time(t0, 1080)).theta - static_pose.theta);
    assert!((turned - 0.1125).abs() < 1e-3, "{turned}");
}

#[test]
fn wheel_speed_and_acceleration_limits() {
    let world = rooms("");
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    sim.set_command(2.0, 0.0);
    sim.step(0.5);
    let o = sim.odometry();
    assert!((o.v - 0.25).abs() < 1e-9, "0.5 m/s^2 for 0.5 s: {}", o.v);
    sim.step(2.0);
    assert!(sim.step(0.01).collision.is_none());
    let o = sim.odometry();
    assert!((o.left_wheel - 1.0).abs() < 1e-9 && (o.right_wheel - 1.0).abs() < 1e-9);
    // A turn that asks too much of one wheel keeps its curvature.
    let world = rooms("");
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    sim.set_command(1.0, 2.0);
    sim.step(3.0);
    let o = sim.odometry();
    assert!(o.left_wheel.abs().max(o.right_wheel.abs()) <= 1.0 + 1e-12);
    assert!((o.w / o.v - 2.0).abs() < 1e-9, "curvature {}", o.w / o.v);
}

#[test]
fn perfect_odometry_follows_the_truth() {
    let world = rooms("");
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    sim.set_command(0.3, 0.4);
    for _ in 0..50 {
        sim.step(0.1);
    }
    let d = sim.dead_reckoning_pose().difference(&sim.true_pose());
    assert!(d.amax() < 1e-9, "{d}");
}

#[test]
fn driving_into_a_wall_collides() {
    // Facing the bottom wall, 1.5 m away.
    let text = ROOMS.replace("start = [1.0, 1.5, 0.0]", "start = [1.0, 1.5, -90.0]");
    let world = World::from_toml_str(&text, "rooms.toml").unwrap();
    let cfg = SimConfig::from_world(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    sim.set_command(0.5, 0.0);
    let mut hit = None;
    for _ in 0..100 {
        if let Some(c) = sim.step(0.1).collision {
            hit = Some(c);
            break;
        }
    }
    let hit = hit.expect("no collision");
    assert_eq!(hit.obstacle, ObstacleId::Wall(0));
    // The robot stopped within a substep of touching: centre about one radius from the wall.
    assert!(hit.pose.y > 0.3 && hit.pose.y < 0.32, "{:?}", hit.pose);
    assert_eq!(sim.first_collision(), Some(hit));
    assert_eq!(sim.odometry().v.to_bits(), 0.0f64.to_bits());
}

#[test]
fn driving_through_the_door_centre_does_not_collide() {
    let world = rooms("");
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    sim.set_command(0.5, 0.0);
    let mut crossed_at = None;
    for _ in 0..80 {
        let out = sim.step(0.1);
        assert!(out.collision.is_none(), "{:?}", out.collision);
        if out.crossed_door {
            crossed_at = Some(sim.true_pose().x);
        }
    }
    let x = crossed_at.expect("never crossed");
    assert!((4.0..4.06).contains(&x), "{x}");
    assert!(sim.has_crossed_door());
    assert!(sim.true_pose().x > 4.5);
}

#[test]
fn driving_into_a_jamb_collides() {
    // 0.3 m off the door centre: the disc reaches past the jamb at y = 1.95.
    let text = ROOMS.replace("start = [1.0, 1.5, 0.0]", "start = [1.0, 1.8, 0.0]");
    let world = World::from_toml_str(&text, "rooms.toml").unwrap();
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    sim.set_command(0.5, 0.0);
    let mut hit = None;
    for _ in 0..100 {
        if let Some(c) = sim.step(0.1).collision {
            hit = Some(c);
            break;
        }
    }
    let hit = hit.expect("no collision with the jamb");
    assert_eq!(hit.obstacle, ObstacleId::Wall(1));
    // The disc touches the wall end at (4, 1.95): centre about 0.3 m from it.
    let d = (hit.pose.position() - Vector2::new(4.0, 1.95)).norm();
    assert!((0.3..0.31).contains(&d), "{d}");
    assert!(!sim.has_crossed_door());
}

/// A 10 Hz waypoint follower on the true pose (an ideal navigator), from the start past the
/// cylinders to the exit of the paper room. Returns the dead-reckoning position error when the
/// robot crosses the door, and the distance driven.
fn drive_paper_room(seed: u64) -> (f64, f64) {
    let world = paper_room();
    let cfg = SimConfig::from_world(&world);
    let mut sim = Sim::new(world, seed, &cfg).unwrap();
    let waypoints = [
        (2.0, 0.6),
        (3.6, 0.6),
        (5.4, 1.2),
        (7.0, 1.6),
        (8.0, 2.5),
        (9.6, 2.5),
    ];
    let mut k = 0;
    let mut driven = 0.0;
    for _ in 0..2000 {
        let p = sim.true_pose();
        let (gx, gy) = waypoints[k];
        let (dx, dy) = (gx - p.x, gy - p.y);
        if dx.hypot(dy) < 0.2 && k + 1 < waypoints.len() {
            k += 1;
            continue;
        }
        let e = wrap_angle(dy.atan2(dx) - p.theta);
        sim.set_command(0.3 * e.cos().max(0.0), (2.0 * e).clamp(-1.0, 1.0));
        let out = sim.step(0.1);
        assert!(out.collision.is_none(), "seed {seed}: {:?}", out.collision);
        driven += (sim.true_pose().position() - p.position()).norm();
        if out.crossed_door {
            let err = (sim.dead_reckoning_pose().position() - sim.true_pose().position()).norm();
            return (err, driven);
        }
    }
    panic!("seed {seed}: never reached the door");
}

/// The default odometry errors make dead reckoning miss the door by a few tens of centimetres
/// after the ~9 m drive (what relocation has to correct).
#[test]
fn odometry_drift_at_the_door() {
    let runs: Vec<(f64, f64)> = (0..50).map(drive_paper_room).collect();
    let mean = runs.iter().map(|r| r.0).sum::<f64>() / runs.len() as f64;
    let max = runs.iter().map(|r| r.0).fold(0.0, f64::max);
    let driven = runs.iter().map(|r| r.1).sum::<f64>() / runs.len() as f64;
    let beyond = runs.iter().filter(|r| r.0 > 0.15).count();
    println!(
        "dead-reckoning error at the door over 50 seeds: mean {mean:.3} m, max {max:.3} m, \
         {beyond}/50 above 0.15 m, path {driven:.2} m"
    );
    assert!((0.15..0.6).contains(&mean), "mean {mean}");
}

/// In the paper room, near the exit: the beams through the exit see the next room's far wall,
/// those through the side doorway the closet's wall.
#[test]
fn the_paper_room_is_seen_through_both_openings() {
    let world = paper_room().with_start(Pose2::new(7.0, 2.5, 0.0)).unwrap();
    let cfg = noiseless(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    let ranges = sim.scan(0.0);
    let laser = Vector2::new(7.15, 2.5);
    // Straight ahead through the exit: x = 12.
    assert!(
        (ranges[540] - (12.0 - 7.15)).abs() < 1e-9,
        "{}",
        ranges[540]
    );
    // Towards the middle of the side doorway (7.6, 3.5): the closet wall at y = 5.
    let a = (3.5f64 - 2.5).atan2(7.6 - 7.15);
    let i = ((a.to_degrees() + 135.0) / 0.25).round() as usize;
    let expected = (5.0 - 2.5) / cfg.lidar.beam_angle_rad(i).sin();
    assert!(
        (ranges[i] - expected).abs() < 1e-9,
        "{} vs {expected}",
        ranges[i]
    );
    // A beam at the exit's jamb side hits the far wall right next to the opening.
    let a = (1.9f64 - 2.5).atan2(9.0 - laser.x);
    let i = ((a.to_degrees() + 135.0) / 0.25).round() as usize;
    assert!((ranges[i] - (9.0 - laser.x) / cfg.lidar.beam_angle_rad(i).cos()).abs() < 1e-9);
    // A start on a cylinder is refused.
    let err = paper_room()
        .with_start(Pose2::new(3.0, 1.3, 0.0))
        .unwrap_err();
    assert_eq!(err.entry, "robot");
}

/// True when a 5 cm grid search finds a way for the robot disc (plus 5 cm margin) from the
/// start to 0.6 m beyond the target door.
fn passable(world: &World) -> bool {
    let obstacles = world.obstacles();
    let (mut lo, mut hi) = (Vector2::repeat(f64::MAX), Vector2::repeat(f64::MIN));
    for s in &obstacles.segments {
        lo = lo.inf(&s.a.inf(&s.b));
        hi = hi.sup(&s.a.sup(&s.b));
    }
    let cell = 0.05;
    let (nx, ny) = (
        ((hi.x - lo.x) / cell) as usize + 1,
        ((hi.y - lo.y) / cell) as usize + 1,
    );
    let centre = |i: usize, j: usize| lo + Vector2::new(i as f64, j as f64) * cell;
    let index = |p: Vector2<f64>| {
        (
            ((p.x - lo.x) / cell).round() as usize,
            ((p.y - lo.y) / cell).round() as usize,
        )
    };
    let clearance = world.robot().radius + 0.05;
    let goal = world.target().pose.compose(&Pose2::new(0.6, 0.0, 0.0));
    let goal = index(goal.position());
    let start = index(world.robot().start.position());
    let mut seen = vec![false; nx * ny];
    let mut queue = std::collections::VecDeque::from([start]);
    seen[start.0 * ny + start.1] = true;
    while let Some((i, j)) = queue.pop_front() {
        if (i, j) == goal {
            return true;
        }
        for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let (a, b) = (i as i64 + di, j as i64 + dj);
            if a < 0 || b < 0 || a >= nx as i64 || b >= ny as i64 {
                continue;
            }
            let (a, b) = (a as usize, b as usize);
            if !seen[a * ny + b] && obstacles.disc_hit(centre(a, b), clearance).is_none() {
                seen[a * ny + b] = true;
                queue.push_back((a, b));
            }
        }
    }
    false
}

/// Every deployed world whose target door is open can be passed (from the start through the
/// door), and none whose target is closed. (Whether the door is in view from the start is the
/// harness's business: the robot searches for it.)
#[test]
fn deployed_worlds_are_passable() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let world = World::load(&path).unwrap();
        let name = path.display();
        assert_eq!(
            passable(&world),
            world.target().open,
            "{name}: a way from the start through the door exists if and only if it is open"
        );
        n += 1;
    }
    assert!(n >= 4, "{n} worlds");
    // The search does find closed rooms closed.
    let path = dir.join("paper-room.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let closed = text.replacen(
        "open = true\ntarget = true",
        "open = false\ntarget = true",
        1,
    );
    assert_ne!(closed, text);
    let world = World::from_toml_str(&closed, "closed.toml").unwrap();
    assert!(!passable(&world));
}

#[test]
fn vision_errors_have_the_stated_covariance() {
    let cfg = sim::CameraConfig::default();
    let door = Pose2::new(4.0, 2.0, 0.3);
    let mut rng = Sim::auxiliary_rng(9, 0);
    let n = 20000;
    let mut cov = Matrix3::zeros();
    let (mut along2, mut across2) = (0.0, 0.0);
    let cam = cfg.mount_pose().position();
    let ray = (door.position() - cam).normalize();
    for _ in 0..n {
        let o = vision::observe_door(&door, &cfg, &mut rng);
        let d = o.door_in_robot.difference(&door);
        cov += d * d.transpose();
        let e = Vector2::new(d[0], d[1]);
        along2 += e.dot(&ray).powi(2);
        across2 += (e.x * ray.y - e.y * ray.x).powi(2);
        assert!(geometry::is_covariance(&o.covariance, 1e-9));
    }
    cov /= n as f64;
    let p0 = vision::vision_covariance(&door, &cfg);
    assert!((cov - p0).amax() < 0.05 * p0.amax(), "{cov} vs {p0}");
    let (along, across) = ((along2 / n as f64).sqrt(), (across2 / n as f64).sqrt());
    assert!((along - 0.10).abs() < 0.003, "depth sigma {along}");
    assert!((across - 0.04).abs() < 0.0015, "lateral sigma {across}");
    assert!((p0[(2, 2)].sqrt().to_degrees() - 3.0).abs() < 1e-9);
    assert!(vision::door_visible(&door, &cfg));
    assert!(!vision::door_visible(&Pose2::new(-3.0, 0.0, 0.0), &cfg));
}

#[test]
fn the_sim_observes_the_target_door() {
    let world = paper_room();
    let cfg = SimConfig::from_world(&world);
    let mut sim = Sim::new(world, 2, &cfg).unwrap();
    let truth = sim.door_truth().pose;
    assert!((truth.x - 9.0).abs() < 1e-12 && (truth.y - 2.5).abs() < 1e-12);
    let obs = sim.observe_door().expect("door in view from the start");
    let d = obs.door_in_robot.difference(&sim.door_in_robot());
    assert!(
        d[0].abs() < 0.5 && d[1].abs() < 0.2 && d[2].abs() < 0.2,
        "{d}"
    );
}

fn scripted_run(seed: u64) -> (Vec<u64>, Vec<u64>) {
    let world = paper_room();
    let cfg = SimConfig::from_world(&world);
    let mut sim = Sim::new(world, seed, &cfg).unwrap();
    let (mut scans, mut poses) = (Vec::new(), Vec::new());
    let mut buf = Vec::new();
    for k in 0..30 {
        sim.set_command(0.3, if k < 15 { 0.2 } else { -0.2 });
        let t0 = sim.now();
        sim.step(0.1);
        sim.scan_into(t0, &mut buf);
        scans.extend(buf.iter().map(|r| r.to_bits()));
        let p = sim.true_pose();
        let o = sim.odometry().pose;
        poses.extend([p.x, p.y, p.theta, o.x, o.y, o.theta].map(f64::to_bits));
    }
    (scans, poses)
}

#[test]
fn the_same_seed_gives_bit_identical_runs() {
    let a = scripted_run(42);
    let b = scripted_run(42);
    assert!(a == b, "same seed, different run");
    let c = scripted_run(43);
    assert!(a.0 != c.0 && a.1 != c.1, "another seed should differ");
}

#[test]
fn bad_inputs_do_not_break_the_sim() {
    let world = rooms("");
    let cfg = SimConfig::from_world(&world);
    let mut sim = Sim::new(world, 1, &cfg).unwrap();
    sim.set_command(f64::NAN, 0.0);
    sim.step(f64::NAN);
    sim.step(-1.0);
    sim.step(0.5);
    assert!(sim.true_pose().is_finite());
    assert_eq!(sim.odometry().v.to_bits(), 0.0f64.to_bits());
    let mut bad = cfg.clone();
    bad.lidar = LidarConfig {
        beams: 0,
        ..LidarConfig::default()
    };
    assert!(Sim::new(rooms(""), 1, &bad).is_err());
}
