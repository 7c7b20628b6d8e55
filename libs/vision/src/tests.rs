//! Tests of the stages against independent truth: segments on synthetic renders (`synth`),
//! triangulation against known 3D points, the door pattern on crafted 3D segments, and the
//! whole detector on rendered triplets. Seeds are fixed.

use crate::synth::{DoorScene, Imaging, Quad, render};
use crate::*;
use geometry::Pose2;
use geometry::camera::{Camera, Pinhole, RigConfig};
use nalgebra::{Matrix2, SVector, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn rig() -> Rig {
    RigConfig::standard().validate().unwrap()
}

fn small_camera() -> Camera {
    let k = Pinhole {
        width: 200,
        height: 160,
        fx: 400.0,
        fy: 400.0,
        cx: 99.5,
        cy: 79.5,
    };
    Camera::new(k, Vector3::zeros(), 0.0, 0.0, 0.0)
}

/// A bright quadrilateral on a darker background at 4 m; its corners in pixels.
fn quad_image(corners_px: &[[f64; 2]; 4], seed: u64) -> Vec<u8> {
    let cam = small_camera();
    let corners = corners_px
        .iter()
        .map(|c| cam.position + cam.ray(c[0], c[1]) * (4.0 / cam.ray(c[0], c[1]).x))
        .collect();
    let q = Quad {
        corners,
        albedo: 130.0,
    };
    let imaging = Imaging {
        background: 105.0,
        seed,
        ..Imaging::default()
    };
    render(&cam, &[q], &imaging)
}

/// Distance of `p` from the line of `s`, px.
fn off(s: &Segment2, p: [f64; 2]) -> f64 {
    s.signed_distance(&Vector2::new(p[0], p[1])).abs()
}

#[test]
fn segments_are_found_with_sub_pixel_lines_and_pixel_endpoints() {
    // A quadrilateral with a near-vertical, an oblique and a near-horizontal side; 25 gray
    // levels of contrast, blur 0.7 px, noise 2.
    let c = [[40.3, 30.6], [160.7, 42.2], [150.2, 130.4], [52.8, 118.9]];
    let img = quad_image(&c, 3);
    let mut det = SegmentDetector::new(200, 160, &SegmentConfig::default(), 2.0);
    let segs = det.detect(&img).to_vec();
    assert!(
        segs.len() >= 4 && segs.len() <= 6,
        "{} segments",
        segs.len()
    );
    for i in 0..4 {
        let (a, b) = (c[i], c[(i + 1) % 4]);
        let s = segs
            .iter()
            .find(|s| off(s, a) < 1.0 && off(s, b) < 1.0)
            .unwrap_or_else(|| panic!("side {i} not found"));
        // Line position: the true corners lie on the fitted line within 0.1 px.
        assert!(
            off(s, a) < 0.1 && off(s, b) < 0.1,
            "side {i}: {} {}",
            off(s, a),
            off(s, b)
        );
        // Endpoints: within 2.5 px of the corners (the corner's own blur).
        let (p, q) = (s.start(), s.end());
        let d = |x: Vector2<f64>, y: [f64; 2]| (x - Vector2::new(y[0], y[1])).norm();
        let e = d(p, a).min(d(p, b)).max(d(q, a).min(d(q, b)));
        assert!(e < 2.5, "side {i}: endpoint error {e}");
        // The brighter side is the quad's inside.
        let centre = [101.0, 80.0];
        assert!(s.signed_distance(&Vector2::new(centre[0], centre[1])) > 0.0);
    }
}

#[test]
fn line_fit_covariance_matches_the_spread() {
    // The same edge under 40 noise draws: the spread of the fitted offset at a fixed row
    // against the propagated sigma.
    let c = [
        [70.37, -20.0],
        [250.0, -20.0],
        [250.0, 200.0],
        [72.1, 200.0],
    ];
    let truth = |v: f64| 70.37 + (72.1 - 70.37) * (v + 20.0) / 220.0;
    let mut errs = Vec::new();
    let mut sigmas = Vec::new();
    let mut det = SegmentDetector::new(200, 160, &SegmentConfig::default(), 2.0);
    for seed in 0..40 {
        let img = quad_image(&c, 100 + seed);
        let s = *det
            .detect(&img)
            .iter()
            .find(|s| s.direction.y.abs() > 0.99)
            .unwrap();
        let v = 80.0;
        let t = (v - s.centre.y) / s.direction.y;
        errs.push(s.point(t).x - truth(v));
        sigmas.push(s.perpendicular_variance(t).sqrt());
    }
    let n = errs.len() as f64;
    let mean = errs.iter().sum::<f64>() / n;
    let spread = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let sigma = sigmas.iter().sum::<f64>() / n;
    assert!(mean.abs() < 0.02, "bias {mean}");
    let ratio = spread / sigma;
    assert!(
        (0.7..1.4).contains(&ratio),
        "spread {spread} vs sigma {sigma}"
    );
}

/// An exact image segment of the 3D segment `a -> b` seen by `cam`, with line variances.
fn exact_segment(cam: &Camera, a: &Vector3<f64>, b: &Vector3<f64>, var: (f64, f64)) -> Segment2 {
    let (p, q) = (cam.project(a).unwrap(), cam.project(b).unwrap());
    let d = (q - p).normalize();
    let centre = 0.5 * (p + q);
    let h = 0.5 * (q - p).norm();
    Segment2 {
        centre,
        direction: d,
        t_start: -h,
        t_end: h,
        var_offset: var.0,
        var_angle: var.1,
        contrast: 30.0,
        log10_nfa: -50.0,
    }
}

#[test]
fn triangulation_is_exact_without_noise() {
    let rig = rig();
    let cfg = MatchingConfig::default();
    for (a, b, x, y) in [
        // a jamb with the left-right pair, a lintel with left-top
        (
            Vector3::new(4.0, 0.5, 0.1),
            Vector3::new(4.0, 0.5, 1.9),
            0,
            1,
        ),
        (
            Vector3::new(5.0, -0.4, 2.0),
            Vector3::new(5.3, 0.5, 2.0),
            0,
            2,
        ),
        (
            Vector3::new(3.0, 1.0, 0.3),
            Vector3::new(6.0, -1.0, 1.4),
            1,
            2,
        ),
    ] {
        let sx = exact_segment(&rig.cameras[x], &a, &b, (0.01, 1e-6));
        let sy = exact_segment(&rig.cameras[y], &a, &b, (0.01, 1e-6));
        let s3 = triangulate_pair(&rig, &cfg, 1.5, x, &sx, y, &sy).unwrap();
        assert!((s3.start - a).norm() < 1e-9, "{} vs {a}", s3.start);
        assert!((s3.end - b).norm() < 1e-9, "{} vs {b}", s3.end);
    }
}

#[test]
fn propagated_covariance_matches_a_monte_carlo_spread() {
    // Perturb the two image lines by their stated variances; the spread of the triangulated
    // endpoints must match the propagated covariance (mean NEES of each 3D endpoint ~ 3).
    let rig = rig();
    let cfg = MatchingConfig::default();
    let (a, b) = (Vector3::new(5.0, 0.45, 0.2), Vector3::new(5.0, 0.45, 1.9));
    let var = (0.03f64.powi(2), 2e-4f64.powi(2));
    let sx = exact_segment(&rig.cameras[0], &a, &b, var);
    let sy = exact_segment(&rig.cameras[1], &a, &b, var);
    let nominal = triangulate_pair(&rig, &cfg, 1.5, 0, &sx, 1, &sy).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let mut perturb = |s: &Segment2| {
        let mut s = *s;
        let (da, db) = (
            unit.sample(&mut rng) * var.0.sqrt(),
            unit.sample(&mut rng) * var.1.sqrt(),
        );
        s.centre += s.normal() * da;
        s.direction = (s.direction + s.normal() * db).normalize();
        s
    };
    let n = 2000;
    // Only the line parameters are perturbed: compare the cross-line (x, y) block, which does
    // not depend on the along-line endpoint sigma.
    let mut nees = 0.0;
    for _ in 0..n {
        let (px, py) = (perturb(&sx), perturb(&sy));
        let s3 = triangulate_pair(&rig, &cfg, 1.5, 0, &px, 1, &py).unwrap();
        let e = Vector2::new(s3.start.x - nominal.start.x, s3.start.y - nominal.start.y);
        let c = nominal.covariance.fixed_view::<2, 2>(0, 0).into_owned();
        nees += (e.transpose() * c.try_inverse().unwrap() * e)[0];
    }
    let mean = nees / n as f64;
    assert!((1.8..2.2).contains(&mean), "mean NEES {mean} (2 dof)");
}

/// A crafted scene: 3D segments with a nominal covariance and their exact projections.
struct Crafted {
    segments: Vec<Segment3>,
    images: [Vec<Segment2>; 3],
}

fn crafted(lines: &[(Vector3<f64>, Vector3<f64>)]) -> Crafted {
    let rig = rig();
    let var = (0.05f64.powi(2), 1e-4f64.powi(2));
    let mut c = Crafted {
        segments: Vec::new(),
        images: [Vec::new(), Vec::new(), Vec::new()],
    };
    let cfg = MatchingConfig::default();
    for (a, b) in lines {
        let segs: Vec<Segment2> = rig
            .cameras
            .iter()
            .map(|cam| exact_segment(cam, a, b, var))
            .collect();
        // Triangulate with the pair most transverse to it, like the matcher.
        let vertical = (b - a).normalize().z.abs() > 0.9;
        let (x, y) = if vertical { (0, 1) } else { (0, 2) };
        let mut s3 = triangulate_pair(&rig, &cfg, 1.5, x, &segs[x], y, &segs[y]).unwrap();
        s3.start = *a;
        s3.end = *b;
        // The image segments pushed below, one per camera.
        s3.image_segments = [c.segments.len(); 3];
        c.segments.push(s3);
        for (i, s) in segs.into_iter().enumerate() {
            c.images[i].push(s);
        }
    }
    c
}

fn pattern() -> DoorPattern {
    let cfg = VisionConfig::default();
    DoorPattern::new(&rig(), &cfg.door, cfg.gates().unwrap())
}

fn find(c: &Crafted) -> PatternResult {
    pattern().find(&c.segments, [&c.images[0], &c.images[1], &c.images[2]])
}

/// The first (selected) door the pattern finds among `lines`; panics with the rejections.
fn first_door(lines: &[(Vector3<f64>, Vector3<f64>)]) -> Door {
    let r = find(&crafted(lines));
    r.doors
        .first()
        .copied()
        .unwrap_or_else(|| panic!("no door: {:?}", r.rejected))
}

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// A door at x = 5 between y = -0.45 and 0.45: jambs 0.05..1.95, lintel at 2.0.
fn door_lines() -> Vec<(Vector3<f64>, Vector3<f64>)> {
    vec![
        (v(5.0, -0.45, 0.05), v(5.0, -0.45, 1.95)),
        (v(5.0, 0.45, 0.05), v(5.0, 0.45, 1.95)),
        (v(5.0, -0.43, 2.0), v(5.0, 0.43, 2.0)),
    ]
}

#[test]
fn a_door_is_found_with_its_pose_and_p0() {
    let r = find(&crafted(&door_lines()));
    assert_eq!(r.doors.len(), 1, "{:?}", r.rejected);
    let d = r.doors[0];
    assert_eq!(d.state, DoorState::Open);
    assert!((d.pose.x - 5.0).abs() < 1e-6 && d.pose.y.abs() < 1e-6 && d.pose.theta.abs() < 1e-6);
    assert!((d.width_m - 0.9).abs() < 1e-6);
    assert!((d.lintel_height_m - 2.0).abs() < 1e-3);
    assert!(
        d.jambs[0].position.y < d.jambs[1].position.y,
        "right then left"
    );
    assert!(geometry::is_covariance(&d.covariance, 1e-9));
    // P0 is J diag(C1, C2) J^T: check x and theta against the jambs' covariances.
    let (c1, c2) = (d.jambs[0].covariance, d.jambs[1].covariance);
    assert!((d.covariance[(0, 0)] - 0.25 * (c1[(0, 0)] + c2[(0, 0)])).abs() < 1e-12);
    let th = (c1[(0, 0)] + c2[(0, 0)]) / 0.81;
    assert!((d.covariance[(2, 2)] - th).abs() < 1e-9 * th.max(1.0));
}

/// A jamb whose ends' errors are nearly common (its offset far less certain than its
/// direction), leaning 8 mm: its floor position lies between its ends. Without the tilt in the
/// model of the common position, the GLS put it 16 mm beyond the lower end (checked).
#[test]
fn a_jamb_with_nearly_common_end_errors_stays_between_its_ends() {
    let mut lines = door_lines();
    lines[0] = (v(5.0, -0.45, 0.05), v(5.008, -0.45, 1.95));
    let mut c = crafted(&lines);
    // Per horizontal axis: start variance a, end variance b, cross c > a (PSD: c^2 <= a b).
    let (a, b, cross) = (4.0e-4, 4.1e-4, 4.04e-4);
    let cov = &mut c.segments[0].covariance;
    *cov = Matrix6::identity() * 1e-6;
    for i in 0..2 {
        cov[(i, i)] = a;
        cov[(i + 3, i + 3)] = b;
        cov[(i, i + 3)] = cross;
        cov[(i + 3, i)] = cross;
    }
    let r = find(&c);
    let jamb = r
        .doors
        .first()
        .map(|d| d.jambs[0])
        .unwrap_or_else(|| panic!("no door: {:?}", r.rejected));
    let x = jamb.position.x;
    assert!(
        (4.9999..=5.0081).contains(&x),
        "jamb at x = {x}, ends at 5.000 and 5.008"
    );
}

#[test]
fn door_pose_jacobian_matches_finite_differences() {
    let jamb = |x: f64, y: f64| Jamb {
        position: Vector2::new(x, y),
        covariance: Matrix2::identity() * 1e-4,
        z_min: 0.0,
        z_max: 2.0,
        z_max_sigma_m: 0.01,
        segment: 0,
    };
    let (r, l) = (jamb(4.0, -0.3), jamb(4.3, 0.55));
    let (p, _) = door_pose(&r, &l);
    let h = 1e-6;
    let mut j = nalgebra::SMatrix::<f64, 3, 4>::zeros();
    for k in 0..4 {
        let (mut rp, mut lp, mut rm, mut lm) = (r, l, r, l);
        if k < 2 {
            rp.position[k] += h;
            rm.position[k] -= h;
        } else {
            lp.position[k - 2] += h;
            lm.position[k - 2] -= h;
        }
        let d = door_pose(&rp, &lp).0.difference(&door_pose(&rm, &lm).0) / (2.0 * h);
        j.set_column(k, &d);
    }
    let c = nalgebra::Matrix4::identity() * 1e-4;
    let (_, p0) = door_pose(&r, &l);
    assert!(((j * c * j.transpose()) - p0).amax() < 1e-9);
    // The normal points away from the robot.
    assert!(p.theta.cos() * p.x + p.theta.sin() * p.y > 0.0);
}

#[test]
fn a_bottom_segment_means_closed() {
    let mut lines = door_lines();
    lines.push((v(5.0, -0.44, 0.01), v(5.0, 0.44, 0.01)));
    let r = find(&crafted(&lines));
    assert_eq!(r.doors.len(), 1);
    assert_eq!(r.doors[0].state, DoorState::Closed);
    assert!(
        r.rejected
            .iter()
            .any(|x| x.reason.to_string().starts_with("closed: bottom segment"))
    );
}

#[test]
fn unrelated_verticals_and_a_wide_pair_are_rejected_with_reasons() {
    // Two verticals at door width without a lintel, a pair 1.6 m apart with one, and a
    // horizontal line seen through the door (farther) that must not act as a lintel.
    let lines = vec![
        (v(4.0, 1.5, 0.1), v(4.0, 1.5, 1.9)),
        (v(4.0, 2.4, 0.1), v(4.0, 2.4, 1.9)),
        (v(6.0, -2.8, 0.1), v(6.0, -2.8, 1.95)),
        (v(6.0, -1.2, 0.1), v(6.0, -1.2, 1.95)),
        (v(6.0, -2.75, 2.0), v(6.0, -1.25, 2.0)),
        (v(7.5, 1.6, 2.45), v(7.5, 2.3, 2.45)),
    ];
    let r = find(&crafted(&lines));
    assert!(r.doors.is_empty(), "{:?}", r.doors);
    let text: Vec<String> = r.rejected.iter().map(|x| x.to_string()).collect();
    assert!(text.iter().any(|t| t.contains("no lintel")), "{text:?}");
    assert!(
        text.iter()
            .any(|t| t.contains("1.60 m wide outside 0.70-1.10 m")),
        "{text:?}"
    );
}

fn render_triplet(scene: &DoorScene, seed: u64) -> Vec<Vec<u8>> {
    let rig = rig();
    let quads = scene.quads();
    (0..3)
        .map(|i| {
            let imaging = Imaging {
                seed: seed * 3 + i as u64,
                ..Imaging::default()
            };
            render(&rig.cameras[i], &quads, &imaging)
        })
        .collect()
}

fn detect(scene: &DoorScene, seed: u64) -> Detection {
    let imgs = render_triplet(scene, seed);
    let mut det = DoorDetector::new(&rig(), &VisionConfig::default()).unwrap();
    det.detect([&imgs[0], &imgs[1], &imgs[2]]).unwrap()
}

#[test]
fn the_detector_finds_a_rendered_door() {
    // 4 m ahead, 0.2 m left, turned 10 degrees: the trim face (the jambs) is 2 mm in front
    // of the wall plane.
    let truth = Pose2::new(4.0, 0.2, 10f64.to_radians());
    let scene = DoorScene::new(truth, 0.9, true);
    let d = detect(&scene, 1);
    let door = d.door.unwrap_or_else(|| panic!("{:?}", d.rejected));
    let err = door.pose.difference(&truth);
    let (s, c) = truth.theta.sin_cos();
    let depth = err.x * c + err.y * s;
    let lateral = -err.x * s + err.y * c;
    assert!(depth.abs() < 0.03 && lateral.abs() < 0.015, "{err}");
    assert!(err.z.abs() < 0.05, "{err}");
    assert!((door.width_m - 0.9).abs() < 0.03);
    assert!(geometry::is_covariance(&door.covariance, 1e-9));
}

#[test]
fn the_detector_reports_a_closed_door_and_none_open() {
    let scene = DoorScene::new(Pose2::new(3.5, -0.3, 0.0), 0.85, false);
    let d = detect(&scene, 2);
    assert!(d.door.is_none(), "{:?}", d.door);
    assert_eq!(d.doors.first().map(|d| d.state), Some(DoorState::Closed));
}

#[test]
fn wrong_image_sizes_are_errors() {
    let mut det = DoorDetector::new(&rig(), &VisionConfig::default()).unwrap();
    let img = vec![0u8; 640 * 480];
    let short = vec![0u8; 10];
    let e = det.detect([&img, &short, &img]).unwrap_err();
    assert!(e.to_string().contains("image 1"), "{e}");
    let d = det.detect([&img, &img, &img]).unwrap();
    assert!(d.door.is_none() && d.segments == [0, 0, 0]);
}

/// `cargo test -p vision --release -- --ignored --nocapture evaluation`: accuracy and NEES of
/// `P0` over 60 synthetic `DoorScene`s, printed (a quick look while working on the detector;
/// the figures in lib.rs and the notes come from `robotctl vision-eval` on the renderer).
#[test]
#[ignore]
fn evaluation() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let uni = |rng: &mut ChaCha8Rng, a: f64, b: f64| a + (b - a) * rand::Rng::random::<f64>(rng);
    let (mut found, mut total, mut nees, mut depth, mut lateral) = (0, 0, 0.0, vec![], vec![]);
    for seed in 0..60 {
        let range = uni(&mut rng, 2.5, 8.0);
        let bearing = uni(&mut rng, -0.2, 0.2);
        let theta = bearing + uni(&mut rng, -0.4, 0.4);
        let width = uni(&mut rng, 0.8, 1.0);
        let truth = Pose2::new(range * bearing.cos(), range * bearing.sin(), theta);
        let d = detect(&DoorScene::new(truth, width, true), seed);
        total += 1;
        let Some(door) = d.door else {
            println!(
                "{seed}: range {range:.1} missed: {:?}",
                d.rejected.first().map(|r| r.to_string())
            );
            continue;
        };
        found += 1;
        // The trim face is 2 mm in front of the wall plane.
        let truth_face = truth.compose(&Pose2::new(-0.002, 0.0, 0.0));
        let e = door.pose.difference(&truth_face);
        let (s, c) = truth.theta.sin_cos();
        depth.push(((e.x * c + e.y * s).abs(), range));
        lateral.push(((-e.x * s + e.y * c).abs(), range));
        let inv = door.covariance.try_inverse().unwrap();
        let n = (e.transpose() * inv * e)[0];
        nees += n;
        println!(
            "{seed}: range {range:.1} err depth {:+.3} lat {:+.3} th {:+.3}  sd {:.3} {:.3} {:.3} nees {n:.1}",
            e.x * c + e.y * s,
            -e.x * s + e.y * c,
            e.z,
            door.covariance[(0, 0)].sqrt(),
            door.covariance[(1, 1)].sqrt(),
            door.covariance[(2, 2)].sqrt()
        );
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let mut d5: Vec<f64> = depth.iter().filter(|x| x.1 <= 5.0).map(|x| x.0).collect();
    let mut l5: Vec<f64> = lateral.iter().filter(|x| x.1 <= 5.0).map(|x| x.0).collect();
    println!(
        "found {found}/{total}; within 5 m: median depth {:.3} m, lateral {:.3} m; mean NEES {:.2}",
        median(&mut d5),
        median(&mut l5),
        nees / found as f64
    );
}

/// The frame of a 1.0 m door at x = 5 (opening y = -0.5..0.5, top 2.0) with a 7 cm casing
/// (outer edges at y = -0.57, 0.57, top 2.07), as the renderer draws it: the casing's top is
/// a line across the whole casing width, the opening's top stops a casing width short of
/// each outer edge.
fn casing_head_lines() -> Vec<(Vector3<f64>, Vector3<f64>)> {
    vec![
        (v(5.0, -0.56, 2.07), v(5.0, 0.56, 2.07)),
        (v(5.0, -0.49, 2.0), v(5.0, 0.49, 2.0)),
    ]
}

#[test]
fn a_casing_pair_wider_than_the_interval_is_the_door_of_its_opening() {
    // Only the casing's outer edges are seen (1.14 m apart, above width_max_m): the two head
    // lines give the casing width, the opening is 1.0 m, the pose is the frame's centre.
    let mut lines = vec![
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 2.07)),
        (v(5.0, 0.57, 0.05), v(5.0, 0.57, 2.07)),
    ];
    lines.extend(casing_head_lines());
    let r = find(&crafted(&lines));
    assert_eq!(r.doors.len(), 1, "{:?}", r.rejected);
    let d = r.doors[0];
    assert_eq!(d.edges, DoorEdges::Casing);
    assert!((d.width_m - 1.0).abs() < 0.01, "{}", d.width_m);
    assert!((d.pose.x - 5.0).abs() < 1e-6 && d.pose.y.abs() < 1e-6);
    assert!((d.lintel_height_m - 2.07).abs() < 0.01);
}

#[test]
fn an_opening_wider_than_the_interval_is_not_taken_for_a_casing_pair() {
    // A 1.14 m opening with its own 7 cm casing: its opening top runs the whole width between
    // the edges, so the pair is its opening and too wide.
    let lines = vec![
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 1.98)),
        (v(5.0, 0.57, 0.05), v(5.0, 0.57, 1.98)),
        (v(5.0, -0.56, 2.0), v(5.0, 0.56, 2.0)),
        (v(5.0, -0.63, 2.07), v(5.0, 0.63, 2.07)),
    ];
    let r = find(&crafted(&lines));
    assert!(r.doors.is_empty(), "{:?}", r.doors);
    assert!(
        r.rejected
            .iter()
            .any(|x| matches!(x.reason, Rejection::Width { .. })),
        "{:?}",
        r.rejected
    );
}

#[test]
fn a_lone_casing_edge_is_paired_with_the_other_sides_casing_edge() {
    // Right side: opening edge (top 2.0) and casing edge 7 cm outside (top 2.07); left side:
    // only the casing edge (its opening edge lost against the background). The narrowest
    // pair (0.5 + 0.57) would put the centre 3.5 cm off; the lone edge's top says casing.
    let mut lines = vec![
        (v(5.0, -0.5, 0.05), v(5.0, -0.5, 2.0)),
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 2.07)),
        (v(5.0, 0.57, 0.05), v(5.0, 0.57, 2.07)),
    ];
    lines.extend(casing_head_lines());
    let d = first_door(&lines);
    assert_eq!(d.edges, DoorEdges::Casing);
    assert!(d.pose.y.abs() < 1e-3, "centre {}", d.pose.y);
    assert!((d.width_m - 1.0).abs() < 0.01, "{}", d.width_m);
}

#[test]
fn a_lone_opening_edge_is_paired_with_the_other_sides_opening_edge() {
    // Right side: opening and casing edges; left side: only the opening edge (top 2.0).
    let mut lines = vec![
        (v(5.0, -0.5, 0.05), v(5.0, -0.5, 2.0)),
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 2.07)),
        (v(5.0, 0.5, 0.05), v(5.0, 0.5, 2.0)),
    ];
    lines.extend(casing_head_lines());
    let d = first_door(&lines);
    // The tops (2.0 and 2.07, 2 cm sigma at 5 m) leave the other pairing about 1 %: the
    // mixture's centre is within a millimetre.
    assert_eq!(d.edges, DoorEdges::Opening);
    assert!(d.pose.y.abs() < 1e-3 && (d.width_m - 1.0).abs() < 2e-3);
}

#[test]
fn a_lone_edge_is_classified_against_the_lintel_not_a_cut_opening_edge() {
    // Right side: opening edge cut at 1.6 m (what is seen behind it changes) and the casing
    // edge 7 cm outside (top 2.07); left side: only the opening edge, up to the opening's top
    // at 2.0. Against the right opening edge's cut top, the lone edge's top looked like the
    // casing's (the centre then 3.5 cm off under a millimetre P0); the lintel's lines put the
    // opening's top at 2.0 and the casing's at 2.07: it is the opening's.
    let mut lines = vec![
        (v(5.0, -0.5, 0.05), v(5.0, -0.5, 1.6)),
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 2.07)),
        (v(5.0, 0.5, 0.05), v(5.0, 0.5, 2.0)),
    ];
    lines.extend(casing_head_lines());
    let d = first_door(&lines);
    assert_eq!(d.edges, DoorEdges::Opening);
    assert!(d.pose.y.abs() < 1e-3, "centre {}", d.pose.y);
    assert!((d.width_m - 1.0).abs() < 2e-3, "{}", d.width_m);
}

#[test]
fn a_jamb_leaning_past_max_tilt_has_its_lean_in_its_position() {
    // A jamb 6 m ahead reconstructed with its top 20 cm farther than its foot (7.1 degrees),
    // within its ends' depth sigmas: 5 cm common to both, 7 cm each alone.
    let mut c = crafted(&[(v(6.0, 0.45, 0.1), v(6.0, 0.45, 1.7))]);
    let s = &mut c.segments[0];
    s.end.x += 0.2;
    s.covariance = stereo::Matrix6::identity() * 1e-4;
    for (i, j) in [(0, 0), (3, 3), (0, 3), (3, 0)] {
        s.covariance[(i, j)] = 0.05f64.powi(2);
    }
    for i in [0, 3] {
        s.covariance[(i, i)] += 0.07f64.powi(2);
    }
    let jambs = |max_tilt_deg: f64, max_jamb_tilt_deg: f64| {
        let mut cfg = VisionConfig::default();
        cfg.door.max_tilt_deg = max_tilt_deg;
        cfg.door.max_jamb_tilt_deg = Some(max_jamb_tilt_deg);
        let mut p = DoorPattern::new(&rig(), &cfg.door, cfg.gates().unwrap());
        p.find(&c.segments, [&c.images[0], &c.images[1], &c.images[2]]);
        p.jambs().to_vec()
    };
    let leaning = jambs(6.0, 9.0);
    let upright = jambs(8.0, 9.0);
    assert_eq!((leaning.len(), upright.len()), (1, 1));
    // Its lean, 0.2 m along x, is half that one sigma more.
    let extra = leaning[0].covariance - upright[0].covariance;
    assert!((extra[(0, 0)] - 0.01).abs() < 1e-9, "{extra}");
    assert!(
        extra[(0, 1)].abs() < 1e-9 && extra[(1, 1)].abs() < 1e-9,
        "{extra}"
    );
    assert_eq!(leaning[0].position, upright[0].position);
    assert!(jambs(6.0, 7.0).is_empty());
}

#[test]
fn a_lintel_of_one_line_leaves_a_lone_edge_reaching_it_ambiguous() {
    // Right side: the opening edge cut at 1.9 m and the casing edge 7 cm outside cut at
    // 1.88; left side: only the opening edge, up to the opening's top at 2.0; the lintel
    // shows only that top (the casing's, at 2.07, not seen). The line may be either top: the
    // lone edge is the opening's or the casing's. Taking the line for the casing's made it
    // the casing's, certain: the centre 3.5 cm off under a millimetre P0.
    let lines = vec![
        (v(5.0, -0.5, 0.05), v(5.0, -0.5, 1.9)),
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 1.88)),
        (v(5.0, 0.5, 0.05), v(5.0, 0.5, 2.0)),
        (v(5.0, -0.49, 2.0), v(5.0, 0.49, 2.0)),
    ];
    let d = first_door(&lines);
    assert_eq!(d.edges, DoorEdges::Ambiguous);
    let sigma = d.covariance[(1, 1)].sqrt();
    assert!(
        d.pose.y.abs() < 0.02 && d.pose.y.abs() < 2.0 * sigma,
        "centre {} (sigma {sigma})",
        d.pose.y
    );
}

#[test]
fn a_lintel_of_one_line_is_read_by_the_lone_edges_top() {
    // As above, but the line is the casing's top (2.0 m, the opening's top at 1.93) and the
    // lone left edge reaches 1.93: only "the line is the casing's top" explains that top, and
    // then the edge is the opening's. Averaging the two readings' answers, even odds, gave it
    // a quarter's weight as a casing edge, the centre 9 mm off.
    let lines = vec![
        (v(5.0, -0.5, 0.05), v(5.0, -0.5, 1.85)),
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 1.84)),
        (v(5.0, 0.5, 0.05), v(5.0, 0.5, 1.93)),
        (v(5.0, -0.56, 2.0), v(5.0, 0.56, 2.0)),
    ];
    let d = first_door(&lines);
    assert_eq!(d.edges, DoorEdges::Opening);
    assert!(d.pose.y.abs() < 1e-3, "centre {}", d.pose.y);
}

#[test]
fn a_lone_casing_edge_cut_at_the_openings_top_is_told_by_the_lintels_ends() {
    // As `a_lone_casing_edge_is_paired_with_the_other_sides_casing_edge`, but the lone left
    // casing edge is seen only up to 2.01 m, as an opening edge would be: by its top alone it
    // was taken for the opening's (P(casing) 0.01), the centre 3.5 cm off under a millimetre
    // P0. The lintel's casing top runs out to it and its opening top stops 8 cm short.
    let mut lines = vec![
        (v(5.0, -0.5, 0.05), v(5.0, -0.5, 2.0)),
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 2.07)),
        (v(5.0, 0.57, 0.05), v(5.0, 0.57, 2.01)),
    ];
    lines.extend(casing_head_lines());
    let d = first_door(&lines);
    assert_ne!(d.edges, DoorEdges::Opening);
    let sigma = d.covariance[(1, 1)].sqrt();
    assert!(
        d.pose.y.abs() < 0.005 && d.pose.y.abs() < 3.0 * sigma,
        "centre {} (sigma {sigma})",
        d.pose.y
    );
}

#[test]
fn a_vertical_close_beside_another_in_the_images_gets_the_fits_bias() {
    // Two verticals 3 cm apart at 5 m, 2.7 px in the images: each line's sub-pixel fit takes
    // in the other's step. The jamb's sigma across the line of sight grows to about
    // 5 m * close_edge_sigma_px / f, from well under a millimetre alone.
    let lone = vec![(v(5.0, 0.45, 0.05), v(5.0, 0.45, 1.95))];
    let mut pair = lone.clone();
    pair.push((v(5.0, 0.48, 0.05), v(5.0, 0.48, 1.95)));
    let lateral = |lines: &[(Vector3<f64>, Vector3<f64>)]| {
        let c = crafted(lines);
        let mut p = pattern();
        p.find(&c.segments, [&c.images[0], &c.images[1], &c.images[2]]);
        let j = p
            .jambs()
            .iter()
            .find(|j| (j.position.y - 0.45).abs() < 1e-3)
            .copied()
            .unwrap();
        let across = Vector2::new(-0.45, 5.0).normalize();
        (across.transpose() * j.covariance * across)[0].sqrt()
    };
    let (alone, beside) = (lateral(&lone), lateral(&pair));
    let expected = 5.0 * VisionConfig::default().door.close_edge_sigma_px / 450.0;
    assert!(alone < 0.2 * expected, "{alone}");
    assert!(
        (beside / expected - 1.0).abs() < 0.25,
        "{beside} vs {expected}"
    );
}

#[test]
fn a_lone_edge_of_unknown_kind_widens_p0_by_the_two_pairings() {
    // Left side: one edge ending well below both tops (cut), and the lintel's two lines both
    // cut 17 cm short of it: opening or casing cannot be told; the pose is the mixture, P0
    // covers both centres.
    let lines = vec![
        (v(5.0, -0.5, 0.05), v(5.0, -0.5, 2.0)),
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 2.07)),
        (v(5.0, 0.57, 0.05), v(5.0, 0.57, 1.6)),
        (v(5.0, -0.56, 2.07), v(5.0, 0.4, 2.07)),
        (v(5.0, -0.49, 2.0), v(5.0, 0.4, 2.0)),
    ];
    let d = first_door(&lines);
    assert_eq!(d.edges, DoorEdges::Ambiguous);
    // Centres: 0.035 (opening right, casing left) and 0 (both casings): halfway, and the
    // lateral sigma at least half their distance.
    assert!((d.pose.y - 0.0175).abs() < 1e-3, "{}", d.pose.y);
    assert!(d.covariance[(1, 1)].sqrt() >= 0.0175 * 0.99);
}

#[test]
fn the_door_ahead_is_selected_over_a_nearer_side_doorway() {
    // The exit 6 m ahead, slightly left; a side doorway at 3.4 m in a wall parallel to the
    // robot's course (seen 63 degrees off its normal), nearer and just as open.
    let lines = vec![
        (v(6.0, -0.15, 0.05), v(6.0, -0.15, 1.95)),
        (v(6.0, 0.75, 0.05), v(6.0, 0.75, 1.95)),
        (v(6.0, -0.13, 2.0), v(6.0, 0.73, 2.0)),
        (v(2.55, -1.5, 0.05), v(2.55, -1.5, 1.95)),
        (v(3.45, -1.5, 0.05), v(3.45, -1.5, 1.95)),
        (v(2.57, -1.5, 2.0), v(3.43, -1.5, 2.0)),
    ];
    let r = find(&crafted(&lines));
    assert_eq!(r.doors.len(), 2, "{:?}", r.rejected);
    let (ahead, side) = (r.doors[0], r.doors[1]);
    assert!((ahead.pose.x - 6.0).abs() < 1e-6, "{:?}", ahead.pose);
    assert!((side.pose.y + 1.5).abs() < 1e-6, "{:?}", side.pose);
    // |bearing| + |view| / 2: 0.05 + 0.025 ahead, 0.46 + 0.55 for the side doorway.
    let bearing = 0.3f64.atan2(6.0);
    assert!((ahead.selection_cost_rad() - 1.5 * bearing).abs() < 1e-6);
    let b_side = (1.5f64).atan2(3.0);
    let view = std::f64::consts::FRAC_PI_2 - b_side;
    assert!((side.selection_cost_rad() - (b_side + 0.5 * view)).abs() < 1e-6);
}

#[test]
fn a_doorway_seen_edge_on_is_rejected_as_oblique() {
    // A doorway in a wall along the course (y = -1.5), its normal 61.8 and 67.9 degrees off
    // the line of sight: the first is a door, the second is beyond `max_view_angle_deg` (65).
    let doorway = |x: f64| {
        vec![
            (v(x - 0.45, -1.5, 0.05), v(x - 0.45, -1.5, 1.95)),
            (v(x + 0.45, -1.5, 0.05), v(x + 0.45, -1.5, 1.95)),
            (v(x - 0.43, -1.5, 2.0), v(x + 0.43, -1.5, 2.0)),
        ]
    };
    let view_deg = |x: f64| (1.5 / x.hypot(1.5)).acos().to_degrees();
    assert!((view_deg(2.8) - 61.8).abs() < 0.05 && (view_deg(3.7) - 67.9).abs() < 0.05);
    let near = first_door(&doorway(2.8));
    assert!(
        (near.pose.x - 2.8).abs() < 1e-6 && (near.pose.y + 1.5).abs() < 1e-6,
        "{:?}",
        near.pose
    );
    let far = find(&crafted(&doorway(3.7)));
    assert!(far.doors.is_empty(), "{:?}", far.doors);
    assert!(
        far.rejected.iter().any(|r| matches!(
            r.reason,
            Rejection::Oblique { angle_deg, max_deg } if (angle_deg - 67.9).abs() < 0.05 && max_deg == 65.0
        )),
        "{:?}",
        far.rejected
    );
}

#[test]
fn of_two_doors_at_the_same_bearing_the_one_seen_more_squarely_wins() {
    // Mirror images about the course: same |bearing|; the right one faces the robot, the
    // left one is turned 30 degrees away.
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let (lx, ly) = (5.0, 1.0);
    let jl = [
        (lx - 0.45 * s, ly + 0.45 * c),
        (lx + 0.45 * s, ly - 0.45 * c),
    ];
    let jl_top = [
        (lx - 0.43 * s, ly + 0.43 * c),
        (lx + 0.43 * s, ly - 0.43 * c),
    ];
    let lines = vec![
        (v(5.0, -1.45, 0.05), v(5.0, -1.45, 1.95)),
        (v(5.0, -0.55, 0.05), v(5.0, -0.55, 1.95)),
        (v(5.0, -1.43, 2.0), v(5.0, -0.57, 2.0)),
        (v(jl[0].0, jl[0].1, 0.05), v(jl[0].0, jl[0].1, 1.95)),
        (v(jl[1].0, jl[1].1, 0.05), v(jl[1].0, jl[1].1, 1.95)),
        (
            v(jl_top[0].0, jl_top[0].1, 2.0),
            v(jl_top[1].0, jl_top[1].1, 2.0),
        ),
    ];
    let r = find(&crafted(&lines));
    assert_eq!(r.doors.len(), 2, "{:?}", r.rejected);
    assert!(r.doors[0].pose.y < 0.0, "{:?}", r.doors[0].pose);
    assert!(r.doors[0].selection_cost_rad() < r.doors[1].selection_cost_rad());
}

/// A vertical at 5 m seen exactly by the left and top cameras and with its line fit pulled
/// 0.6 px across in the right camera (something beside the edge in that image only): the
/// pair's depth is off by 10 cm, the top camera's residual (0.3 px) passes verification, and
/// the covariance must cover the error through the excess it shows. With no bias, or one
/// the third camera cannot tell from the fits' noise, the covariance is the line fits' alone.
#[test]
fn a_third_camera_residual_beyond_the_fits_widens_the_3d_covariance() {
    let rig = rig();
    let cfg = MatchingConfig::default();
    let (a, b) = (Vector3::new(5.0, 0.3, 0.2), Vector3::new(5.0, 0.3, 1.9));
    let var = (0.1f64.powi(2), 1e-4f64.powi(2));
    let exact: Vec<Segment2> = rig
        .cameras
        .iter()
        .map(|cam| exact_segment(cam, &a, &b, var))
        .collect();
    // Camera 1's line moved `bias_px` across itself.
    let biased = |bias_px: f64| -> Vec<Segment2> {
        let mut segs = exact.clone();
        let n = segs[1].normal();
        segs[1].centre += n * bias_px;
        segs
    };
    let floor_nees = |bias_px: f64| -> (f64, Matrix2<f64>) {
        let segs = biased(bias_px);
        let mut m = TrinocularMatcher::new(&rig, &cfg, 1.5, 1.0);
        let out = m.match_segments([&segs[0..1], &segs[1..2], &segs[2..3]]);
        assert_eq!(out.len(), 1, "bias {bias_px}: {out:?}");
        let s = out[0];
        let e = Vector2::new(s.start.x - a.x, s.start.y - a.y);
        let c = s.covariance.fixed_view::<2, 2>(0, 0).into_owned();
        ((e.transpose() * c.try_inverse().unwrap() * e)[0], c)
    };
    let (nees, _) = floor_nees(0.6);
    assert!(nees < 9.21, "NEES {nees} (2 dof, 0.99 gate 9.21)");
    // A residual within the fits' noise is no evidence of an extra error: the covariance
    // stays the pair's, as with none. A bias of 0.4 px on camera 1 leaves a residual of
    // 0.2 px in camera 2 (midway, it sees half) against the fits' sigma of 0.12 px: above
    // one sigma, under the gate's 1.96.
    for bias_px in [0.0, 0.4] {
        let (_, c) = floor_nees(bias_px);
        let segs = biased(bias_px);
        let pair = triangulate_pair(&rig, &cfg, 1.5, 0, &segs[0], 1, &segs[1]).unwrap();
        let c_pair = pair.covariance.fixed_view::<2, 2>(0, 0).into_owned();
        assert!(
            (c - c_pair).norm() < 1e-9 * c_pair.norm(),
            "bias {bias_px}: {c} vs {c_pair}"
        );
    }
}

#[test]
fn an_edge_placed_on_the_door_line_only_loosely_is_no_casing_edge() {
    // As `a_lone_casing_edge_is_paired_with_the_other_sides_casing_edge`, plus a vertical
    // 15 cm behind the left casing edge and 3 cm outside it whose depth sigma is 6 cm (a
    // line fit pulled in one camera): the plane gate cannot reject it, but it is no evidence
    // of a casing edge beside the left one; taken for one, the narrowest pair (right
    // opening, left casing) would stand as both openings, the centre 3.5 cm off.
    let mut lines = vec![
        (v(5.0, -0.5, 0.05), v(5.0, -0.5, 2.0)),
        (v(5.0, -0.57, 0.05), v(5.0, -0.57, 2.07)),
        (v(5.0, 0.57, 0.05), v(5.0, 0.57, 2.07)),
        (v(5.15, 0.60, 0.05), v(5.15, 0.60, 2.0)),
    ];
    lines.extend(casing_head_lines());
    let mut c = crafted(&lines);
    let loose = SVector::<f64, 6>::from([0.06f64, 0.002, 0.01, 0.06, 0.002, 0.01]);
    c.segments[3].covariance = Matrix6::from_diagonal(&loose.component_mul(&loose));
    let r = find(&c);
    let d = r
        .doors
        .first()
        .copied()
        .unwrap_or_else(|| panic!("no door: {:?}", r.rejected));
    assert_eq!(d.edges, DoorEdges::Casing);
    assert!(d.pose.y.abs() < 1e-3, "centre {}", d.pose.y);
}

/// A jamb edge seen in two fragments by one camera, split where its background changes: LSD's
/// two segments share the pixel row where they meet, so in camera 0's line they overlap by
/// about a pixel. Both are pieces of the 3D segment, which must cover the whole edge.
#[test]
fn abutting_fragments_in_one_camera_make_the_whole_3d_segment() {
    let rig = rig();
    let cfg = MatchingConfig::default();
    let (a, m, b) = (v(5.0, 0.3, 0.2), v(5.0, 0.3, 1.1), v(5.0, 0.3, 1.9));
    let var = (0.02f64.powi(2), 1e-5f64.powi(2));
    let whole = |c: usize| exact_segment(&rig.cameras[c], &a, &b, var);
    let (mut lower, mut upper) = (
        exact_segment(&rig.cameras[1], &a, &m, var),
        exact_segment(&rig.cameras[1], &m, &b, var),
    );
    // Each fragment runs half a pixel past the meeting point: one pixel of overlap.
    lower.t_end += 0.5;
    upper.t_start -= 0.5;
    let mut matcher = TrinocularMatcher::new(&rig, &cfg, 1.5, 1.0);
    let out = matcher.match_segments([&[whole(0)], &[lower, upper], &[whole(2)]]);
    let (lo, hi) = out
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
            (
                lo.min(s.start.z.min(s.end.z)),
                hi.max(s.start.z.max(s.end.z)),
            )
        });
    assert_eq!(out.len(), 2, "{out:?}");
    assert!(
        lo < 0.25 && hi > 1.85,
        "the pieces cover z {lo:.2}-{hi:.2} of 0.2-1.9"
    );
}

/// A pillar's outline 3 m ahead of the robot and a jamb 6 m ahead, the jamb `lag_px` to the
/// pillar's side of its outline in camera 0 (the left camera; negative: behind the pillar),
/// where camera 0 shows the pillar's edge only. Cameras 1 and 2 see both edges apart (the near
/// one shifts more between cameras): in camera 1 about 23 px more to the jamb's side than in
/// camera 0, in camera 2 half that. The matcher's 3D segments.
fn pillar_and_jamb(lag_px: f64) -> Vec<Segment3> {
    let rig = rig();
    let cfg = MatchingConfig::default();
    let var = (0.02f64.powi(2), 1e-5f64.powi(2));
    let (pillar, jamb) = (PILLAR, jamb_beside(lag_px));
    let seg = |c: usize, l: &(Vector3<f64>, Vector3<f64>)| {
        exact_segment(&rig.cameras[c], &l.0, &l.1, var)
    };
    let left = [seg(0, &pillar)];
    let right = [seg(1, &pillar), seg(1, &jamb)];
    let top = [seg(2, &pillar), seg(2, &jamb)];
    let mut matcher = TrinocularMatcher::new(&rig, &cfg, 1.5, 1.0);
    matcher.match_segments([&left, &right, &top]).to_vec()
}

const PILLAR: (Vector3<f64>, Vector3<f64>) =
    (Vector3::new(3.0, 0.0, 0.0), Vector3::new(3.0, 0.0, 2.5));

/// The jamb of [`pillar_and_jamb`]: at x = 6 m, z 0.1-2.0 m, projecting `lag_px` from the
/// pillar's outline in camera 0 (a level camera looking along x).
fn jamb_beside(lag_px: f64) -> (Vector3<f64>, Vector3<f64>) {
    let cam = &rig().cameras[0];
    let fx = cam.intrinsics.fx;
    let outline = cam.project(&PILLAR.0).unwrap().x;
    // Image x grows to the right, robot y to the left: u = cx - fx (y - y_cam) / (x - x_cam).
    let pillar_u = outline - cam.intrinsics.cx;
    let y = cam.position.y - (pillar_u + lag_px) * (6.0 - cam.position.x) / fx;
    let jamb = (v(6.0, y, 0.1), v(6.0, y, 2.0));
    let u = cam.project(&jamb.0).unwrap().x;
    assert!(
        (u - outline - lag_px).abs() < 1e-9,
        "{u} vs {outline} + {lag_px}"
    );
    jamb
}

#[test]
fn an_edge_behind_a_nearer_outline_in_one_camera_is_matched_in_the_two_others() {
    let near = |s: &Segment3, p: &Vector3<f64>| {
        let mid = 0.5 * (s.start + s.end);
        (mid.x - p.x).hypot(mid.y - p.y) < 0.01
    };
    let find = |out: &[Segment3], p: &Vector3<f64>, what: &str| -> Segment3 {
        *out.iter()
            .find(|s| near(s, p))
            .unwrap_or_else(|| panic!("no {what} in {out:?}"))
    };
    // Exactly on the outline in camera 0 (one image edge, two 3D edges: step 3) and hidden
    // 4.5 px behind it (step 6): the jamb comes from cameras 1 and 2 alone, over its whole
    // height, and the pillar is kept too.
    for lag in [0.0, -4.5] {
        let out = pillar_and_jamb(lag);
        let jamb = find(&out, &jamb_beside(lag).0, "jamb");
        assert_eq!(jamb.pair, [1, 2], "lag {lag}");
        let (lo, hi) = (jamb.start.z.min(jamb.end.z), jamb.start.z.max(jamb.end.z));
        assert!(lo < 0.15 && hi > 1.95, "lag {lag}: z {lo:.2}-{hi:.2}");
        let pillar = find(&out, &PILLAR.0, "pillar");
        // On the outline, camera 0's edge is the pillar's and the jamb's at once: step 3
        // triangulates both from cameras 1 and 2. Behind it, the pillar's triple stands.
        let expected = if lag == 0.0 { [1, 2] } else { [0, 1] };
        assert_eq!(pillar.pair, expected, "lag {lag}");
    }
    // 4.5 px in front of the outline camera 0 would see the jamb apart: its absence there is
    // not explained, and the pair of cameras 1 and 2 alone is no evidence.
    let out = pillar_and_jamb(4.5);
    assert!(!out.iter().any(|s| near(s, &jamb_beside(4.5).0)), "{out:?}");
}
