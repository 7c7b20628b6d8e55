//! The hole detector of DESIGN.md section 5: doors are runs of no-return beams of door width.

use crate::config::{ConfigError, HoleConfig, LaserConfig};
use crate::deskew::Beam;
use geometry::{Pose2, Vector2};

/// A valid beam next to a hole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flank {
    /// Index of the beam in the scan given to [`HoleDetector::detect`].
    pub beam: usize,
    /// Polar coordinates in the **laser** frame (what the range noise model is written in).
    pub rho_m: f64,
    pub theta_rad: f64,
    /// The point in the **robot** frame.
    pub in_robot: Vector2<f64>,
}

/// A candidate door.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hole {
    /// Door pose in the robot frame: the midpoint of the flanks, `theta` the normal of the line
    /// through them, pointing away from the robot (`x_RL (+) z_laser`).
    pub door_in_robot: Pose2,
    /// Flank to flank distance.
    pub width_m: f64,
    /// The flank before the run of no-return beams (lower beam index) and the one after it.
    pub start: Flank,
    pub end: Flank,
}

/// What a planar scan shows in a door's opening ([`HoleDetector::opening`]): the laser's
/// evidence that a door is open or closed, whether or not a hole was detected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Opening {
    /// Most beams into the middle of the opening return at or before its line (within
    /// `edge_margin_m`): a surface across it, a closed leaf (or something in the way).
    Blocked,
    /// Most of them pass it: no return, or a return beyond the line.
    Clear,
    /// Too few beams into the middle of the opening to tell (out of the field of view, seen
    /// edge-on, the laser on the line), or no clear majority.
    Unseen,
}

/// Beams needed into the middle half of an opening to tell what it shows...
const OPENING_MIN_BEAMS: usize = 5;
/// ...and the fraction of them that must agree.
const OPENING_QUORUM: f64 = 0.8;
/// Beams more oblique to the door line than this (the cosine of their angle to its normal) do
/// not count: they graze the jambs.
const OPENING_MIN_COSINE: f64 = 0.2;

/// Step-shaped detector: `HoleDetector::new(&cfg)`, then `detect` once per planar scan. Scratch
/// buffers are reused, so a steady-state call does not allocate.
#[derive(Debug, Clone)]
pub struct HoleDetector {
    cfg: HoleConfig,
    mount: Pose2,
    rho: Vec<f64>,
    filtered: Vec<f64>,
    holes: Vec<Hole>,
}

impl HoleDetector {
    pub fn new(cfg: &LaserConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(HoleDetector {
            cfg: cfg.holes,
            mount: cfg.mount.pose(),
            rho: Vec::new(),
            filtered: Vec::new(),
            holes: Vec::new(),
        })
    }

    /// Sets the laser mount `x_RL` of the next detections: a process that takes the mount from
    /// the scans it is given (door-relocation) instead of from its config.
    pub fn set_mount(&mut self, mount: Pose2) {
        self.mount = mount;
    }

    /// Finds every hole of door width in `beams`.
    ///
    /// `beams` is one planar scan in the **laser** frame, in beam order (angle increasing), as
    /// [`crate::ScanCorrector`] produces it; `rho_m == 0` (or non-finite) is no return. The
    /// holes come out in the **robot** frame, where the door EKF lives.
    ///
    /// `lost[i]` marks beam `i` as unknown (its data was damaged on the line; empty: none
    /// is). An unknown beam is not an opening: a run of no-return beams with an unknown beam in
    /// it, or within half a median window of its ends (where the flank is searched), is no
    /// hole, since the unknown beam may be the wall that closes it or the jamb that bounds it.
    ///
    /// `predicted_door_in_robot` is the EKF's prediction; with it, step 1 (distance filter)
    /// drops returns more than `edge_margin_m` beyond the predicted door line, i.e. what is
    /// seen through the door. The rule is per beam against the line through the predicted
    /// edges rather than one radius ("farther than the farther edge"): seen obliquely, the wall
    /// past the far jamb is farther than that jamb but on the door line, and a radius would cut
    /// it away and merge it into the hole. `None` skips the filter.
    pub fn detect(
        &mut self,
        beams: &[Beam],
        lost: &[bool],
        predicted_door_in_robot: Option<&Pose2>,
    ) -> &[Hole] {
        self.holes.clear();
        let n = beams.len();
        self.rho.clear();
        self.rho.extend(beams.iter().map(|b| {
            if b.rho_m.is_finite() && b.rho_m > 0.0 && b.theta_rad.is_finite() {
                b.rho_m
            } else {
                0.0
            }
        }));

        // 1. distance filter
        if let Some(door) = predicted_door_in_robot.filter(|d| d.is_finite()) {
            let door_l = self.mount.relative(door);
            let c = door_l.position();
            let mut normal = Vector2::new(door_l.theta.cos(), door_l.theta.sin());
            let mut offset = normal.dot(&c);
            if offset < 0.0 {
                normal = -normal;
                offset = -offset;
            }
            // A laser (nearly) on the door line has no "beyond"; skip the filter then.
            if offset > 1e-3 {
                let limit = offset + self.cfg.edge_margin_m;
                for (r, b) in self.rho.iter_mut().zip(beams) {
                    // n . p <= rho: nearer returns cannot be beyond, skip their trigonometry
                    if *r > limit {
                        let (s, c) = b.theta_rad.sin_cos();
                        if *r * (normal.x * c + normal.y * s) > limit {
                            *r = 0.0;
                        }
                    }
                }
            }
        }

        // 2. median filter (the ends keep their value)
        let w = self.cfg.median_window;
        let h = w / 2;
        self.filtered.clear();
        self.filtered.extend_from_slice(&self.rho);
        if h > 0 && n >= w {
            let mut win = [0.0f64; 7];
            for i in h..n - h {
                let src = &self.rho[i - h..=i + h];
                let win = &mut win[..w];
                win.copy_from_slice(src);
                win.sort_unstable_by(f64::total_cmp);
                self.filtered[i] = win[h];
            }
        }

        // 3. maximal runs of rho = 0 with a valid beam on both sides
        let mut i = 0;
        while i < n {
            if self.filtered[i] > 0.0 {
                i += 1;
                continue;
            }
            let first = i;
            while i < n && self.filtered[i] <= 0.0 {
                i += 1;
            }
            // run is first..i; flanks first-1 and i
            if first == 0 || i >= n {
                continue;
            }
            let searched = first.saturating_sub(1 + h)..(i + 1 + h).min(n);
            if lost.get(searched).is_some_and(|l| l.contains(&true)) {
                continue;
            }
            let start = self.flank(beams, first - 1, -1);
            let end = self.flank(beams, i, 1);
            let width = (end.in_robot - start.in_robot).norm();
            if !(self.cfg.min_width_m..=self.cfg.max_width_m).contains(&width) {
                continue;
            }
            // 4. midpoint and normal away from the robot
            let mid = (start.in_robot + end.in_robot) * 0.5;
            let d = end.in_robot - start.in_robot;
            let mut normal = Vector2::new(-d.y, d.x);
            if normal.dot(&mid) < 0.0 {
                normal = -normal;
            }
            self.holes.push(Hole {
                door_in_robot: Pose2::new(mid.x, mid.y, normal.y.atan2(normal.x)),
                width_m: width,
                start,
                end,
            });
        }
        &self.holes
    }

    /// The flank next to a hole, searched from beam `k` outwards (`step` = -1 before the hole,
    /// +1 after it): the first beam with a real return (one that survived the distance filter).
    /// A beam that only the median made valid is skipped: with window 5 a spurious return two
    /// beams inside the hole becomes the median of the edge beam, and would be taken for the
    /// jamb. Falls back to the median's value at `k` if no real return is within half a window.
    fn flank(&self, beams: &[Beam], k: usize, step: isize) -> Flank {
        let h = self.cfg.median_window / 2;
        let mut found = None;
        for j in 0..=h {
            let Some(idx) = k.checked_add_signed(step * j as isize) else {
                break;
            };
            match self.rho.get(idx) {
                Some(&r) if r > 0.0 => {
                    found = Some((idx, r));
                    break;
                }
                Some(_) => {}
                None => break,
            }
        }
        let (idx, rho) = found.unwrap_or_else(|| (k, self.filtered.get(k).copied().unwrap_or(0.0)));
        let theta = beams.get(idx).map_or(0.0, |b| b.theta_rad);
        let p = Vector2::new(rho * theta.cos(), rho * theta.sin());
        Flank {
            beam: idx,
            rho_m: rho,
            theta_rad: theta,
            in_robot: self.mount.transform_point(p),
        }
    }

    /// The holes of the last call.
    pub fn last(&self) -> &[Hole] {
        &self.holes
    }

    /// What `beams` (one planar scan, laser frame, as for [`Self::detect`]) show in the opening
    /// of the door `door_in_robot`, `width_m` wide: the beams that cross its line within the
    /// middle half of the opening (a lateral error of the prediction up to a quarter of the
    /// width keeps them in it) either return at or before the line, within `edge_margin_m`
    /// ([`Opening::Blocked`]), or pass it ([`Opening::Clear`]), by a quorum of 80 %. Beams
    /// in `lost` (as for [`Self::detect`]) show nothing.
    pub fn opening(
        &self,
        beams: &[Beam],
        lost: &[bool],
        door_in_robot: &Pose2,
        width_m: f64,
    ) -> Opening {
        let door_l = self.mount.relative(door_in_robot);
        let c = door_l.position();
        let mut normal = Vector2::new(door_l.theta.cos(), door_l.theta.sin());
        let mut offset = normal.dot(&c);
        if !(offset.is_finite() && width_m.is_finite()) || offset.abs() < 1e-3 {
            return Opening::Unseen;
        }
        if offset < 0.0 {
            normal = -normal;
            offset = -offset;
        }
        let tangent = Vector2::new(-normal.y, normal.x);
        let (mut blocked, mut clear) = (0usize, 0usize);
        let known = beams
            .iter()
            .enumerate()
            .filter(|(i, _)| !lost.get(*i).copied().unwrap_or(false))
            .map(|(_, b)| b);
        for b in known.filter(|b| b.theta_rad.is_finite()) {
            let d = Vector2::new(b.theta_rad.cos(), b.theta_rad.sin());
            let cosine = d.dot(&normal);
            if cosine < OPENING_MIN_COSINE {
                continue;
            }
            let to_line = offset / cosine;
            if (d * to_line - c).dot(&tangent).abs() > width_m / 4.0 {
                continue;
            }
            let returned = b.rho_m.is_finite() && b.rho_m > 0.0;
            if returned && b.rho_m <= to_line + self.cfg.edge_margin_m {
                blocked += 1;
            } else {
                clear += 1;
            }
        }
        let seen = blocked + clear;
        let quorum = (OPENING_QUORUM * seen as f64).ceil() as usize;
        if seen < OPENING_MIN_BEAMS {
            Opening::Unseen
        } else if blocked >= quorum {
            Opening::Blocked
        } else if clear >= quorum {
            Opening::Clear
        } else {
            Opening::Unseen
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ScanGeometry;
    use crate::deskew::{ScanCorrector, Twist};
    use crate::synth::{Segment, raycast, room_with_door, room_without_door, seg};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const MOUNT: Pose2 = Pose2 {
        x: 0.15,
        y: 0.0,
        theta: 0.0,
    };

    /// The door of `room_with_door` in the world, normal pointing out of the room.
    fn door_world() -> Pose2 {
        Pose2::new(6.0, 2.0, 0.0)
    }

    fn scan(world: &[Segment], robot: &Pose2, seed: u64) -> Vec<Beam> {
        let geom = ScanGeometry::default();
        let laser = robot.compose(&MOUNT);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 0.01).unwrap();
        let ranges: Vec<f32> = (0..1081)
            .map(|i| {
                let r = raycast(world, &laser, geom.beam_angle(i), geom.max_range_m);
                if r > 0.0 {
                    (r + noise.sample(&mut rng)) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let mut c = ScanCorrector::new(MOUNT);
        c.correct(0, &geom, &ranges, Twist::default())
            .unwrap()
            .beams
            .clone()
    }

    fn detector(median_window: usize) -> HoleDetector {
        let mut cfg = LaserConfig::default();
        cfg.mount.x_m = MOUNT.x;
        cfg.holes.median_window = median_window;
        HoleDetector::new(&cfg).unwrap()
    }

    /// A slightly wrong prediction, as the EKF would give.
    fn predicted(robot: &Pose2) -> Pose2 {
        robot
            .relative(&door_world())
            .compose(&Pose2::new(0.15, -0.1, 0.05))
    }

    fn near_door(h: &Hole, robot: &Pose2) -> bool {
        let truth = robot.relative(&door_world());
        (h.door_in_robot.position() - truth.position()).norm() < 0.3
    }

    #[test]
    fn finds_the_door_with_the_next_room_visible() {
        for (k, robot) in [
            Pose2::new(2.0, 1.8, 0.1),
            Pose2::new(4.5, 0.8, 0.6),
            Pose2::new(1.0, 3.0, -0.5),
        ]
        .iter()
        .enumerate()
        {
            let beams = scan(&room_with_door(), robot, k as u64);
            let mut det = detector(3);
            let holes = det.detect(&beams, &[], Some(&predicted(robot)));
            let truth = robot.relative(&door_world());
            let at_door: Vec<_> = holes.iter().filter(|h| near_door(h, robot)).collect();
            assert_eq!(at_door.len(), 1, "robot {robot:?}: {holes:?}");
            let h = at_door[0];
            let e = h.door_in_robot.difference(&truth);
            assert!(e.x.abs() < 0.04 && e.y.abs() < 0.04, "{e:?}");
            assert!(e.z.abs() < 0.06, "phi error {}", e.z);
            assert!((0.86..=0.95).contains(&h.width_m), "width {}", h.width_m);
            // normal points away from the robot
            let n = Vector2::new(h.door_in_robot.theta.cos(), h.door_in_robot.theta.sin());
            assert!(n.dot(&h.door_in_robot.position()) > 0.0);
            assert!(h.start.beam < h.end.beam);

            // Without the distance filter the far wall seen through the door fills the hole.
            let mut det = detector(3);
            let holes = det.detect(&beams, &[], None);
            assert!(!holes.iter().any(|h| near_door(h, robot)), "{holes:?}");
        }
    }

    /// Beams lost on the line are unknown, not openings: a lost block inside the door or at its
    /// flank hides the hole, one elsewhere changes nothing, and a lost block of wall is no hole.
    #[test]
    fn lost_beams_are_never_an_opening() {
        let robot = Pose2::new(2.0, 1.8, 0.1);
        let beams = scan(&room_with_door(), &robot, 0);
        let mut det = detector(3);
        let pred = predicted(&robot);
        let door = *det
            .detect(&beams, &[], Some(&pred))
            .iter()
            .find(|h| near_door(h, &robot))
            .unwrap();
        let (a, b) = (door.start.beam, door.end.beam);
        let lose = |range: std::ops::Range<usize>| {
            let mut lost = vec![false; beams.len()];
            lost[range].fill(true);
            lost
        };
        let at_door = |det: &mut HoleDetector, lost: &[bool]| {
            det.detect(&beams, lost, Some(&pred))
                .iter()
                .filter(|h| near_door(h, &robot))
                .count()
        };
        for lost in [
            lose(a + 5..a + 8),
            lose(a..a + 1),
            lose(b - 2..b - 1),
            lose(b + 1..b + 3),
        ] {
            assert_eq!(at_door(&mut det, &lost), 0);
        }
        // Far from the door: the same hole.
        let far = if a > 300 {
            lose(10..40)
        } else {
            lose(beams.len() - 40..beams.len() - 10)
        };
        let found = det.detect(&beams, &far, Some(&pred)).to_vec();
        assert!(found.contains(&door), "{found:?}");
        // A stretch of wall read as no return would be a hole of door width; lost, it is none.
        let mut walled = beams.clone();
        let mid = if a > 300 { 200 } else { 900 };
        // Beams that span 0.9 m of wall at its range.
        let half = (0.45 / (beams[mid].rho_m * 0.25f64.to_radians())) as usize;
        let gap = mid - half..mid + half;
        let holes_at_mid = |det: &mut HoleDetector, beams: &[Beam], lost: &[bool]| {
            det.detect(beams, lost, None)
                .iter()
                .filter(|h| (h.start.beam..=h.end.beam).contains(&mid))
                .count()
        };
        for b in &mut walled[gap.clone()] {
            b.rho_m = 0.0;
        }
        assert_eq!(
            holes_at_mid(&mut det, &walled, &[]),
            1,
            "the wall gap is a hole"
        );
        assert_eq!(holes_at_mid(&mut det, &walled, &lose(gap)), 0);
        // The opening evidence counts only known beams: all of them lost, nothing is seen.
        assert_eq!(det.opening(&beams, &[], &pred, 0.9), Opening::Clear);
        assert_eq!(
            det.opening(&beams, &vec![true; beams.len()], &pred, 0.9),
            Opening::Unseen
        );
    }

    #[test]
    fn isolated_spurious_returns_are_removed_by_the_median() {
        let robot = Pose2::new(2.0, 1.8, 0.1);
        let mut beams = scan(&room_with_door(), &robot, 3);
        // after the distance filter the hole would be clean; put returns (dust, a reflection)
        // in front of the door line, every 6th beam inside the hole
        let pred = predicted(&robot);
        let mut det = detector(1);
        let clean = *det
            .detect(&beams, &[], Some(&pred))
            .iter()
            .find(|h| near_door(h, &robot))
            .unwrap();
        let mut k = clean.start.beam + 3;
        while k < clean.end.beam - 1 {
            beams[k].rho_m = 2.5;
            k += 6;
        }
        let mut no_median = detector(1);
        assert!(
            !no_median
                .detect(&beams, &[], Some(&pred))
                .iter()
                .any(|h| near_door(h, &robot))
        );
        for w in [3, 5] {
            let mut det = detector(w);
            let holes: Vec<_> = det
                .detect(&beams, &[], Some(&pred))
                .iter()
                .copied()
                .filter(|h| near_door(h, &robot))
                .collect();
            assert_eq!(
                holes.len(),
                1,
                "window {w}: {:?} clean {clean:?}",
                det.last()
            );
            assert!((holes[0].width_m - clean.width_m).abs() < 0.03);
        }
    }

    #[test]
    fn partly_occluded_door_gives_no_door_sized_hole() {
        let robot = Pose2::new(2.0, 2.0, 0.0);
        let mut world = room_with_door();
        // a cabinet side 0.3 m in front of the door hides its upper half: what is left of the
        // hole runs from the lower jamb to the cabinet's edge, 0.54 m, too narrow for a door
        world.push(seg([5.7, 2.0], [5.7, 2.8]));
        let beams = scan(&world, &robot, 4);
        let mut det = detector(3);
        let holes = det.detect(&beams, &[], Some(&predicted(&robot)));
        assert!(holes.is_empty(), "{holes:?}");
    }

    #[test]
    fn no_door_no_hole() {
        for robot in [Pose2::new(2.0, 1.8, 0.1), Pose2::new(4.0, 2.5, -0.3)] {
            let beams = scan(&room_without_door(), &robot, 5);
            let mut det = detector(3);
            assert!(det.detect(&beams, &[], Some(&predicted(&robot))).is_empty());
            assert!(det.detect(&beams, &[], None).is_empty());
        }
    }

    /// The opening of a door predicted 15 cm off (as the EKF would) shows the next room when the
    /// door is open and a surface on its line when it is closed, from the front and obliquely;
    /// with a partly hidden door (no door-sized hole) it is still seen clear; seen edge-on from
    /// along the door line, or behind the laser, it is unseen.
    #[test]
    fn the_opening_shows_open_or_closed() {
        let det = detector(3);
        for robot in [Pose2::new(2.0, 2.0, 0.0), Pose2::new(3.5, 0.8, 0.4)] {
            let p = predicted(&robot);
            let open = scan(&room_with_door(), &robot, 6);
            assert_eq!(
                det.opening(&open, &[], &p, 0.9),
                Opening::Clear,
                "{robot:?}"
            );
            let closed = scan(&room_without_door(), &robot, 7);
            assert_eq!(
                det.opening(&closed, &[], &p, 0.9),
                Opening::Blocked,
                "{robot:?}"
            );
        }
        let robot = Pose2::new(2.0, 2.0, 0.0);
        let mut hidden = room_with_door();
        hidden.push(seg([5.7, 2.25], [5.7, 2.8]));
        let beams = scan(&hidden, &robot, 8);
        assert_eq!(
            det.opening(&beams, &[], &predicted(&robot), 0.9),
            Opening::Clear
        );
        let beside = Pose2::new(5.9, 3.6, -std::f64::consts::FRAC_PI_2);
        let beams = scan(&room_with_door(), &beside, 9);
        assert_eq!(
            det.opening(&beams, &[], &beside.relative(&door_world()), 0.9),
            Opening::Unseen
        );
        let behind = Pose2::new(2.0, 2.0, std::f64::consts::PI);
        let beams = scan(&room_without_door(), &behind, 10);
        assert_eq!(
            det.opening(&beams, &[], &behind.relative(&door_world()), 0.9),
            Opening::Unseen
        );
    }

    #[test]
    fn degenerate_input_is_harmless() {
        let mut det = detector(5);
        assert!(det.detect(&[], &[], None).is_empty());
        let beams = [Beam {
            rho_m: f64::NAN,
            theta_rad: 0.0,
        }; 3];
        assert!(
            det.detect(&beams, &[], Some(&Pose2::new(f64::NAN, 0.0, 0.0)))
                .is_empty()
        );
    }

    /// The relocation crate rebuilds the door pose from the flanks' polar coordinates to
    /// propagate their noise; both must agree with what the detector reports.
    #[test]
    fn flank_model_agrees_with_relocation() {
        let robot = Pose2::new(4.5, 0.8, 0.6);
        let beams = scan(&room_with_door(), &robot, 6);
        let mut det = detector(3);
        let h = det
            .detect(&beams, &[], Some(&predicted(&robot)))
            .iter()
            .copied()
            .find(|h| near_door(h, &robot))
            .unwrap();
        let noise = relocation::LaserNoise::default();
        let m = relocation::DoorMeasurement::from_flanks(
            relocation::Flank::new(h.start.rho_m, h.start.theta_rad),
            relocation::Flank::new(h.end.rho_m, h.end.theta_rad),
            &MOUNT,
            &noise,
        )
        .unwrap();
        assert!(m.z.difference(&h.door_in_robot).amax() < 1e-12);
    }
}
