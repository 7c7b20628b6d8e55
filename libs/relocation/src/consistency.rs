//! Monte-Carlo consistency of the door EKF on its own models: a robot drives towards a door with
//! odometry drawn from the alpha model used for `Q` and holes whose flanks are drawn with the
//! noise used for `R`; the time-averaged NEES must lie in the chi-square bounds.

use crate::{
    DoorEkf, DoorMeasurement, Flank, LaserNoise, OdometryNoise, RelocationConfig, RotTransRot,
};
use geometry::chi2::{Confidence, nees_bounds};
use geometry::{Matrix3, Pose2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, Uniform};

const RUNS: usize = 200;
const STEPS: usize = 150; // 15 s at 10 Hz
const DT: f64 = 0.1;
const SCAN_EVERY: usize = 10; // planar scan at 1 Hz

struct Run {
    nees: Vec<f64>,
    final_err: Vector3<f64>,
    matches: usize,
    scans: usize,
}

fn unicycle(v: f64, w: f64, dt: f64) -> Pose2 {
    let a = w * dt;
    if a.abs() < 1e-9 {
        Pose2::new(v * dt, 0.0, a)
    } else {
        Pose2::new(v / w * a.sin(), v / w * (1.0 - a.cos()), a)
    }
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// One run: the world draws odometry errors from `truth_noise`, the filter runs with `cfg`.
fn run(seed: u64, truth_noise: &OdometryNoise, cfg: &RelocationConfig) -> Run {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mount = Pose2::new(0.15, 0.0, 0.0);
    let laser = LaserNoise::default();
    let half_step = laser.angle_step_rad / 2.0;
    let bearing = Uniform::new(-half_step, half_step).unwrap();
    let door_world = Pose2::new(6.0, 0.8, 0.1);
    let mut robot = Pose2::new(0.0, 0.0, 0.0);

    // vision fix: truth + N(0, P0)
    let p0 = Matrix3::from_diagonal(&Vector3::new(
        0.25f64.powi(2),
        0.25f64.powi(2),
        0.08f64.powi(2),
    ));
    let l0 = p0.cholesky().unwrap().l();
    let truth0 = robot.relative(&door_world);
    let e0 = l0 * Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
    let x0 = Pose2::new(truth0.x + e0.x, truth0.y + e0.y, truth0.theta + e0.z);
    let mut ekf = DoorEkf::new(x0, p0, cfg).unwrap();

    let mut nees = Vec::with_capacity(STEPS);
    let (mut matches, mut scans) = (0, 0);
    for k in 1..=STEPS {
        // true motion: steer at the door, 0.25 m/s, with a weave
        let d = robot.relative(&door_world);
        let w = (1.2 * d.y.atan2(d.x) + 0.3 * (k as f64 * 0.2).sin()).clamp(-1.0, 1.0);
        let u_true = unicycle(0.25, w, DT);
        robot = robot.compose(&u_true);
        // odometry: the alpha model's errors on (rot1, trans, rot2)
        let m = RotTransRot::from_increment(&u_true);
        let sd = truth_noise.variances(&m).map(f64::sqrt);
        let u_odo = RotTransRot {
            rot1: m.rot1 + sd[0] * gaussian(&mut rng),
            trans: m.trans + sd[1] * gaussian(&mut rng),
            rot2: m.rot2 + sd[2] * gaussian(&mut rng),
        }
        .to_increment();
        ekf.predict(&u_odo, &cfg.odometry.covariance(&u_odo))
            .unwrap();

        let truth = robot.relative(&door_world);
        if k % SCAN_EVERY == 0 {
            // the jambs seen from the laser, range noise Gaussian, bearing quantised
            let flank = |side: f64, rng: &mut ChaCha8Rng| {
                let p = mount
                    .relative(&truth.compose(&Pose2::new(0.0, side * 0.45, 0.0)))
                    .position();
                Flank::new(
                    p.norm() + laser.range_sigma_m * gaussian(rng),
                    p.y.atan2(p.x) + bearing.sample(rng),
                )
            };
            let a = flank(1.0, &mut rng);
            let b = flank(-1.0, &mut rng);
            let z = DoorMeasurement::from_flanks(a, b, &mount, &laser).unwrap();
            scans += 1;
            if ekf.update(&[z]).matched.is_some() {
                matches += 1;
            }
        }
        let e = truth.difference(&ekf.door());
        let p_inv = ekf.covariance().try_inverse().unwrap();
        nees.push(e.dot(&(p_inv * e)));
    }
    Run {
        nees,
        final_err: robot.relative(&door_world).difference(&ekf.door()),
        matches,
        scans,
    }
}

fn per_step_nees(runs: &[Run]) -> Vec<f64> {
    (0..STEPS)
        .map(|k| runs.iter().map(|r| r.nees[k]).sum::<f64>() / runs.len() as f64)
        .collect()
}

/// The figure asked for: the NEES averaged over 200 runs at every step, then over the 150
/// steps, lies inside the 95 % bounds for 200 runs of a 3-dof estimate; and the per-step run
/// average is inside them at most steps.
#[test]
fn door_ekf_is_consistent_monte_carlo() {
    let cfg = RelocationConfig::default();
    let runs: Vec<Run> = (0..RUNS as u64)
        .map(|s| run(1000 + s, &cfg.odometry, &cfg))
        .collect();
    let (lo, hi) = nees_bounds(3, RUNS, Confidence::P95);
    let per_step = per_step_nees(&runs);
    let avg = per_step.iter().sum::<f64>() / STEPS as f64;
    let inside = per_step.iter().filter(|&&n| (lo..=hi).contains(&n)).count();
    let matches: usize = runs.iter().map(|r| r.matches).sum();
    let scans: usize = runs.iter().map(|r| r.scans).sum();
    let rms =
        |i: usize| (runs.iter().map(|r| r.final_err[i].powi(2)).sum::<f64>() / RUNS as f64).sqrt();
    println!(
        "door EKF Monte-Carlo: {RUNS} runs x {STEPS} steps: time-averaged NEES {avg:.3} \
         (95% bounds [{lo:.3}, {hi:.3}]), per-step mean inside bounds at {inside}/{STEPS} steps, \
         holes accepted {matches}/{scans}, final RMS error x {:.3} m y {:.3} m phi {:.4} rad",
        rms(0),
        rms(1),
        rms(2)
    );
    assert!(
        (lo..=hi).contains(&avg),
        "time-averaged NEES {avg} outside [{lo}, {hi}]"
    );
    assert!(
        inside * 100 >= STEPS * 85,
        "only {inside}/{STEPS} steps inside the bounds"
    );
    // the 0.99 gate should reject about 1 % of true holes
    assert!(
        matches * 100 >= scans * 97,
        "{matches}/{scans} true holes accepted"
    );
    // and the filter is useful: far better than the vision fix at the end
    assert!(rms(0) < 0.08 && rms(1) < 0.08 && rms(2) < 0.05);
}

/// The test has teeth: a filter that believes the odometry is twice as good as it is (variances
/// / 4) is caught by the same bound.
#[test]
fn overconfident_odometry_model_fails_the_nees_test() {
    let truth = RelocationConfig::default();
    let mut filter = truth;
    let o = &mut filter.odometry;
    o.rot_per_rot /= 4.0;
    o.rot_per_trans /= 4.0;
    o.trans_per_trans /= 4.0;
    o.trans_per_rot /= 4.0;
    o.rot_walk_per_rad /= 4.0;
    o.rot_walk_per_m /= 4.0;
    o.trans_walk_per_m /= 4.0;
    let runs: Vec<Run> = (0..RUNS as u64)
        .map(|s| run(1000 + s, &truth.odometry, &filter))
        .collect();
    let avg = per_step_nees(&runs).iter().sum::<f64>() / STEPS as f64;
    let (_, hi) = nees_bounds(3, RUNS, Confidence::P95);
    println!("overconfident filter: time-averaged NEES {avg:.3} (upper bound {hi:.3})");
    assert!(avg > hi, "NEES {avg} should exceed {hi}");
}

/// One run against a base with the simulator's systematic errors (UMBmark `Eb`, `Ed` drawn
/// per run, slip as the white model): turning in place for `turn_s` seconds (the door out of
/// sight, no update), returning the time-averaged NEES of that prediction-only stretch.
fn turning_run(seed: u64, cfg: &RelocationConfig, turn_s: f64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let bias = OdometryBiasDraw {
        rot: 0.02 * gaussian(&mut rng),
        per_m: 0.00606 * gaussian(&mut rng),
    };
    let slip = RelocationConfig::default().odometry;
    let door_world = Pose2::new(6.0, 0.8, 0.1);
    let mut robot = Pose2::IDENTITY;
    let p0 = Matrix3::from_diagonal(&Vector3::new(
        0.1f64.powi(2),
        0.1f64.powi(2),
        0.05f64.powi(2),
    ));
    let l0 = p0.cholesky().unwrap().l();
    let truth0 = robot.relative(&door_world);
    let e0 = l0 * Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
    let x0 = Pose2::new(truth0.x + e0.x, truth0.y + e0.y, truth0.theta + e0.z);
    let mut ekf = DoorEkf::new(x0, p0, cfg).unwrap();
    let steps = (turn_s / DT) as usize;
    let mut sum = 0.0;
    for k in 0..steps {
        // a turn in place that mostly goes one way (a search, a wall-follow around a corner)
        let w = 0.8 * (0.3 + (k as f64 * 0.05).sin());
        let u_odo = unicycle(0.02, w, DT);
        let m = RotTransRot::from_increment(&u_odo);
        let sd = slip.variances(&m).map(f64::sqrt);
        let mut u_true = RotTransRot {
            rot1: m.rot1 + sd[0] * gaussian(&mut rng),
            trans: m.trans + sd[1] * gaussian(&mut rng),
            rot2: m.rot2 + sd[2] * gaussian(&mut rng),
        }
        .to_increment();
        u_true.theta += u_odo.theta * bias.rot + m.trans * bias.per_m;
        robot = robot.compose(&u_true);
        ekf.predict(&u_odo, &cfg.odometry.covariance(&u_odo))
            .unwrap();
        let e = robot.relative(&door_world).difference(&ekf.door());
        sum += e.dot(&(ekf.covariance().try_inverse().unwrap() * e));
    }
    sum / steps as f64
}

struct OdometryBiasDraw {
    rot: f64,
    per_m: f64,
}

/// The failure of seeds 132 and 181 of paper-room, in isolation: 30 s of turning (about 7 rad
/// net) without a door sighting, on a base with a systematic wheelbase error. The heading
/// error is then `Eb`'s share of the net rotation; a white model matched to one relocation
/// interval (the former defaults) is overconfident (5.3 for 200 runs), the filter with the
/// bias states nearly consistent (3.6: what is left is the first-order linearisation of a
/// ~8 degree heading error carrying a door 6 m away along an arc).
#[test]
fn long_turn_without_sighting_is_consistent_with_bias_states() {
    let runs = 200;
    let (lo, hi) = nees_bounds(3, runs, Confidence::P95);
    let avg = |cfg: &RelocationConfig| {
        (0..runs as u64)
            .map(|s| turning_run(5000 + s, cfg, 30.0))
            .sum::<f64>()
            / runs as f64
    };
    let with_bias = avg(&RelocationConfig::default());
    let mut white = RelocationConfig {
        odometry_bias: crate::OdometryBias::NONE,
        ..RelocationConfig::default()
    };
    white.odometry.rot_walk_per_rad = 4.6e-4;
    white.odometry.rot_walk_per_m = 3.76e-4;
    let white_only = avg(&white);
    println!(
        "30 s turning, no sighting: NEES {with_bias:.3} with bias states, {white_only:.3} \
         white model matched to 1 rad (95% bounds [{lo:.3}, {hi:.3}])"
    );
    assert!(
        with_bias < 4.0,
        "bias-state filter overconfident: {with_bias}"
    );
    assert!(
        white_only > hi && white_only > 1.3 * with_bias,
        "white model {white_only} should be clearly overconfident (bound {hi})"
    );
}
