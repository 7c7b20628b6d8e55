//! The door pattern of DESIGN.md section 5 on the 3D segments, every test a Mahalanobis gate
//! (the reconstruction covariance plus a small model tolerance), and the door pose with `P0`.
//!
//! 1. Jambs: vertical 3D segments, at least `min_jamb_length_m` long; the horizontal part of
//!    `end - start` must be zero (chi-square, 2 dof, tilt tolerance `tilt_sigma_deg` added) and
//!    the tilt below `max_jamb_tilt_deg` (past `max_tilt_deg`, the lean is added to the
//!    position's covariance). The floor position of a jamb is the generalised
//!    least-squares common `(x, y)` of its two endpoints, with its 2x2 covariance, plus
//!    `jamb_model_sigma_m`. Collinear fragments (same position within the gate) are merged
//!    first (by information when they come from different image segments; sharing one, the
//!    more precise is kept), the heights united; a line with another edge close beside it
//!    in an image gets the sub-pixel fit's bias (`close_edge_sigma_px`); then the length
//!    test.
//! 2. Pairs of jambs: the width must be compatible with `width_min_m..width_max_m` (1 dof gate
//!    on the width's sigma), the door's normal within `max_view_angle_deg` of the line of sight.
//!    The interval is the opening's. A pair up to two `casing_max_m` wider may be the casing's
//!    outer edges (the opening's edges lost against what is seen through the door, common
//!    far away): it is a door only if the lintel shows the frame's head as seen between the
//!    casing edges, the casing's top across the whole width and the opening's top lower by
//!    the casing width and stopping that far short of each edge; the opening, the pair's
//!    width less two casing widths, must then be in the interval ([`DoorEdges::Casing`]).
//! 3. Lintel: the image segments of each camera are back-projected onto the jambs' vertical
//!    plane; those horizontal there, between the jambs and at `height_min_m..height_max_m`
//!    support a lintel when two cameras whose baseline separates heights (the top camera with
//!    either other, in the shipped rig) agree on the height (1 dof gate). This monocular
//!    back-projection onto the known plane is why a lintel parallel to the left-right baseline
//!    cannot be confused with a line seen through the door (which lands at different heights
//!    from the two cameras). The pairs' common intervals must cover `lintel_min_coverage` of
//!    the width, and both jambs' tops must end near its height (`jamb_top_below_m` below, a
//!    background that changes behind the jamb breaks it, to `jamb_top_above_m` above).
//!    Without one: not a door.
//! 4. Bottom: the same support below `bottom_max_height_m`, covering `bottom_min_coverage`:
//!    the door is closed.
//! 5. Pose: centre between the jambs on the floor, `theta` the normal of the jamb line pointing
//!    away from the robot; `P0 = J diag(C1, C2) J^T` with `J` the Jacobian of the pose with
//!    respect to the two jamb positions. Candidates closer than `same_door_m` are one door
//!    (inner and outer trim edges): the narrowest pair stands. A side whose edge's kind
//!    (opening or casing) is not known is classified by its top against the lintel's lines
//!    and by where those lines end beside it (the casing's top runs out to the casing's
//!    outer edge, the opening's stops a casing width short); the pose and `P0` are the
//!    moment-matched mixture of the pairings by their probability.

use crate::config::{DoorConfig, Gates};
use crate::segments::Segment2;
use crate::stereo::Segment3;
use geometry::Pose2;
use geometry::camera::{Camera, RIG_CAMERAS, Rig};
use nalgebra::{Matrix2, Matrix3, Matrix4, SMatrix, Vector2, Vector3, Vector4};
use std::fmt;

/// A door jamb: a vertical 3D segment's floor position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jamb {
    /// Position on the floor plane, robot frame, m.
    pub position: Vector2<f64>,
    /// Its covariance, m^2 (model tolerance included).
    pub covariance: Matrix2<f64>,
    /// Heights of the segment's ends, m.
    pub z_min: f64,
    pub z_max: f64,
    /// Standard deviation of `z_max` from the reconstruction, m.
    pub z_max_sigma_m: f64,
    /// Index of the (longest) 3D segment that made it.
    pub segment: usize,
}

/// Whether a door is open.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DoorState {
    Open,
    /// A bottom edge between the jambs: the leaf is there.
    Closed,
}

/// A door pattern found in one triplet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Door {
    /// Centre between the jambs on the floor, robot frame; `theta` is the normal of the jamb
    /// line pointing away from the robot.
    pub pose: Pose2,
    /// `P0`: covariance of `(x, y, theta)`.
    pub covariance: Matrix3<f64>,
    pub width_m: f64,
    pub width_sigma_m: f64,
    /// Mean height of the lintel segments, m.
    pub lintel_height_m: f64,
    /// Height of the lintel's highest line (the casing's top, when the lintel shows it), m.
    pub head_top_m: f64,
    /// The casing's width over the opening (the lintel's highest line less its lowest), when
    /// the lintel shows both lines, m.
    pub head_casing_m: Option<f64>,
    /// Where those two lines end beside each jamb (right, left): the casing top's end and the
    /// opening top's, outward from the jamb (positive beyond it), m; when the lintel shows both.
    pub head_ends_m: Option<[[f64; 2]; 2]>,
    /// Fraction of the width covered by the lintel segments.
    pub lintel_coverage: f64,
    /// Fraction of the width covered by bottom segments (closed when large).
    pub bottom_coverage: f64,
    pub state: DoorState,
    /// Which edges of the frame the pose comes from.
    pub edges: DoorEdges,
    /// The edges the pose was computed from, right then left as the robot sees them (the
    /// casing's outer edges when `edges` is [`DoorEdges::Casing`]).
    pub jambs: [Jamb; 2],
}

/// Which vertical edges of a door frame give the door's pose.
///
/// A frame has two edges per side: the opening's (the jamb proper, against what is seen through
/// the door) and the casing's outer edge (against the wall). The opening's edge can vanish when
/// the background happens to match the casing; the casing's rarely does. Pairing an opening edge
/// with the other side's casing edge would shift the centre by half the casing width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DoorEdges {
    /// Both opening edges (or one edge per side, of indistinguishable kinds).
    Opening,
    /// One opening edge was not seen: both casing edges, symmetric about the same centre.
    Casing,
    /// One side shows a single edge that cannot be told opening or casing: the pose is the
    /// moment-matched mixture of the two pairings, `P0` includes their spread.
    Ambiguous,
}

impl Door {
    /// How far the door is from the course of a robot pointed at its exit, rad: the bearing
    /// of its centre plus half the angle between the line of sight and its normal,
    /// `|bearing| + |view| / 2`. The detector reports the open door with the least (see
    /// [`crate::Detection::door`]). The bearing says how directly the robot is pointed at the
    /// door; the view angle how squarely it faces it. The view counts half: the navigator
    /// turns onto the normal progressively on its way to the approach point, while a side
    /// opening seen edge-on (a doorway in a side wall) is not the exit the robot is pointed at.
    pub fn selection_cost_rad(&self) -> f64 {
        let bearing = self.pose.y.atan2(self.pose.x);
        bearing.abs() + 0.5 * geometry::wrap_angle(self.pose.theta - bearing).abs()
    }
}

/// Why a pair of jambs is not a door.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// The width is outside the door interval.
    Width {
        width_m: f64,
        min_m: f64,
        max_m: f64,
    },
    /// The door would be seen too obliquely.
    Oblique { angle_deg: f64, max_deg: f64 },
    /// No horizontal segment over the jambs in their plane at lintel height; `coverage` is
    /// the best fraction of the span found.
    NoLintel { coverage: f64 },
    /// A lintel, but the jambs do not reach up to it.
    JambTops { lintel_height_m: f64 },
    /// A bottom segment between the jambs: the door is closed (listed among the doors too).
    Closed { coverage: f64 },
    /// The same door as a narrower pair (the trim's other edge).
    Duplicate,
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Rejection::Width {
                width_m,
                min_m,
                max_m,
            } => write!(
                f,
                "pair {width_m:.2} m wide outside {min_m:.2}-{max_m:.2} m"
            ),
            Rejection::Oblique { angle_deg, max_deg } => write!(
                f,
                "seen {angle_deg:.0} deg off its normal (max {max_deg:.0})"
            ),
            Rejection::NoLintel { coverage } => write!(
                f,
                "no lintel (best covers {:.0}% of the width)",
                coverage * 100.0
            ),
            Rejection::JambTops { lintel_height_m } => {
                write!(f, "jambs do not reach the lintel at {lintel_height_m:.2} m")
            }
            Rejection::Closed { coverage } => write!(
                f,
                "closed: bottom segment covers {:.0}% of the width",
                coverage * 100.0
            ),
            Rejection::Duplicate => write!(f, "same door as a narrower pair"),
        }
    }
}

/// A rejected pair of jambs and the reason.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rejected {
    pub jambs: [Vector2<f64>; 2],
    pub width_m: f64,
    pub reason: Rejection,
}

impl fmt::Display for Rejected {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [a, b] = self.jambs;
        write!(
            f,
            "jambs ({:.2}, {:.2}) ({:.2}, {:.2}): {}",
            a.x, a.y, b.x, b.y, self.reason
        )
    }
}

/// Counts of one run of the pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PatternStats {
    pub verticals: usize,
    pub pairs: usize,
    /// Rejected pairs, including those beyond the listed ones.
    pub rejected: usize,
}

/// The doors and rejections of one run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PatternResult {
    /// Open doors first, then closed doors, each by [`Door::selection_cost_rad`].
    pub doors: Vec<Door>,
    pub rejected: Vec<Rejected>,
    pub stats: PatternStats,
}

/// An image segment back-projected onto a candidate door's plane.
#[derive(Debug, Clone, Copy)]
struct PlaneLine {
    camera: usize,
    /// Interval along the door line from the first jamb, m.
    s0: f64,
    s1: f64,
    /// Height on the plane, m, and its variance from the image line alone.
    z: f64,
    z_var: f64,
    /// Height change per metre of plane displacement along its normal.
    slope: f64,
}

/// A camera pair tells heights on a plane apart only if its baseline has a component across
/// the door's horizontal direction at least this large (sine of the angle).
const HEIGHT_PAIR_MIN_SINE: f64 = 0.5;

/// Two parallel edges closer than this along the door line are one edge, not a casing's two.
const CASING_MIN_M: f64 = 0.02;

/// A jamb's visible top, when not cut, ends at the frame's edge within its reconstruction
/// sigma plus this (vision-eval, 20 worlds: uncut tops end 0.4-1 cm short, spread 0.4-0.8 cm,
/// from the fit's margin at the ends).
const TOP_MODEL_SIGMA_M: f64 = 0.01;

/// Probability that a jamb's visible top is cut below the frame's edge (vision-eval, 20
/// worlds, 2-6 m: 7 % of the casing edges and 28 % of the opening edges end more than 2 cm
/// short; under 2 m, where the image's top cuts them, 70 % and 50 %).
const TOP_CUT_PROBABILITY: f64 = 0.3;

/// The close-edge bias model (see [`DoorConfig::close_edge_sigma_px`]): the sigma is
/// `close_edge_sigma_px` at this separation or less ...
const CLOSE_EDGE_REF_PX: f64 = 3.0;
/// ... and falls by a factor e every this much more ...
const CLOSE_EDGE_DECAY_PX: f64 = 0.67;
/// ... to nothing from this separation on (vision-eval, 20 worlds: lines 5 px or more from
/// their neighbour are as accurate as their propagated sigma).
const CLOSE_EDGE_REACH_PX: f64 = 5.0;
/// Image segments within this angle of a vertical's line, overlapping it along by this much,
/// are edges beside it.
const CLOSE_EDGE_MAX_ANGLE_DEG: f64 = 10.0;
const CLOSE_EDGE_MIN_OVERLAP_PX: f64 = 5.0;
/// The bias is nearly the same in the two cameras of a pair (they see the edges at nearly the
/// same separation): the disparity error is about 0.4 times the lateral one, a correlation of
/// about 0.92.
const CLOSE_EDGE_CORRELATION: f64 = 0.9;

/// A lintel line's end, where not cut, lies within this of the frame's edge, px, plus
/// [`TOP_MODEL_SIGMA_M`] (the segments' fits stop short of a corner, and a line's end in the
/// lintel support is the nearer of two cameras')...
const LINE_END_SIGMA_PX: f64 = 2.0;
/// ... or, with this probability, is cut anywhere over the door's width short of it; and
/// with this one it is anywhere (another line at the same height running on).
const LINE_CUT_PROBABILITY: f64 = 0.3;
const LINE_STRAY_PROBABILITY: f64 = 0.05;

/// Vertical segments seen up to the image's top end about this far below it (the fit's margin).
const IMAGE_TOP_MARGIN_PX: f64 = 4.0;

/// A mixture component lighter than this is dropped (the other pairing is certain) ...
const MIXTURE_MIN_WEIGHT: f64 = 0.001;
/// ... and one lighter than this does not make the edges [`DoorEdges::Ambiguous`] (the pose
/// and `P0` are still the mixture's).
const LABEL_MIN_WEIGHT: f64 = 0.05;

/// Vertical 3D segments shorter than this are not even jamb fragments.
const MIN_FRAGMENT_M: f64 = 0.15;

/// The door pattern; owns its buffers.
#[derive(Debug, Clone)]
pub struct DoorPattern {
    cfg: DoorConfig,
    gates: Gates,
    cameras: [Camera; RIG_CAMERAS],
    verticals: Vec<Jamb>,
    /// The 3D segments merged into each vertical: `(vertical, segment)`.
    members: Vec<(usize, usize)>,
    lines: Vec<PlaneLine>,
    intervals: Vec<(f64, f64)>,
    /// The supporting pairs of the last [`Self::support`]: `(height, from, to)`.
    heights: Vec<(f64, f64, f64)>,
    candidates: Vec<Door>,
}

fn block3(c: &SMatrix<f64, 6, 6>, i: usize, j: usize) -> Matrix3<f64> {
    c.fixed_view::<3, 3>(3 * i, 3 * j).into_owned()
}

fn xy_block(c: &Matrix3<f64>) -> Matrix2<f64> {
    c.fixed_view::<2, 2>(0, 0).into_owned()
}

/// Length of the union of intervals clipped to `[0, len]`.
fn union_coverage(intervals: &mut [(f64, f64)], len: f64) -> f64 {
    intervals.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let (mut total, mut end) = (0.0, 0.0f64);
    for &(a, b) in intervals.iter() {
        let (a, b) = (a.clamp(0.0, len), b.clamp(0.0, len));
        let a = a.max(end);
        if b > a {
            total += b - a;
            end = b;
        }
    }
    total
}

impl DoorPattern {
    pub fn new(rig: &Rig, cfg: &DoorConfig, gates: Gates) -> Self {
        DoorPattern {
            cfg: *cfg,
            gates,
            cameras: rig.cameras,
            verticals: Vec::with_capacity(64),
            members: Vec::with_capacity(128),
            lines: Vec::with_capacity(64),
            intervals: Vec::with_capacity(64),
            heights: Vec::with_capacity(64),
            candidates: Vec::with_capacity(16),
        }
    }

    /// The jambs (merged verticals) of the last [`Self::find`].
    pub fn jambs(&self) -> &[Jamb] {
        &self.verticals
    }

    /// A vertical segment's jamb, if it passes the verticality gate.
    fn jamb(&self, s: &Segment3, index: usize) -> Option<Jamb> {
        let c = &s.covariance;
        let (lo, hi, clo, chi) = if s.start.z <= s.end.z {
            (s.start, s.end, block3(c, 0, 0), block3(c, 1, 1))
        } else {
            (s.end, s.start, block3(c, 1, 1), block3(c, 0, 0))
        };
        let d = hi - lo;
        let len = d.norm();
        // Fragments count: the length test applies to the merged jamb.
        if len < MIN_FRAGMENT_M {
            return None;
        }
        let g = Vector2::new(d.x, d.y);
        let lean = g.norm().atan2(d.z);
        if lean > self.cfg.jamb_tilt_limit_deg().to_radians() {
            return None;
        }
        let cross = xy_block(&block3(c, 0, 1));
        let tilt = (self.cfg.tilt_sigma_deg.to_radians() * len).powi(2);
        let cg = xy_block(&clo) + xy_block(&chi) - cross - cross.transpose()
            + Matrix2::identity() * tilt;
        let d2 = cg.try_inverse().map(|i| (g.transpose() * i * g)[0])?;
        if d2 > self.gates.chi2_2 {
            return None;
        }
        // GLS common position of the two ends: z = H p + (-t/2, t/2) + e, H = [I; I], with
        // the tilt `t` of the gate above. Without `t`, the ends of a segment whose offset is
        // far less certain than its direction (errors nearly common to both ends) differ by
        // almost nothing in the model, and their few millimetres apart made the estimate run
        // 15-30 cm beyond them (vision-eval, pillar-hall view 12, once the fits' skew was in
        // the offsets' variance).
        let mut c4 = Matrix4::zeros();
        for (a, ia) in [0usize, 1, 3, 4].iter().enumerate() {
            for (b, ib) in [0usize, 1, 3, 4].iter().enumerate() {
                c4[(a, b)] = c[(*ia, *ib)];
            }
        }
        for i in 0..2 {
            c4[(i, i)] += 0.25 * tilt;
            c4[(i + 2, i + 2)] += 0.25 * tilt;
            c4[(i, i + 2)] -= 0.25 * tilt;
            c4[(i + 2, i)] -= 0.25 * tilt;
        }
        let jitter = 1e-12 + 1e-9 * c4.diagonal().max();
        let zvec = Vector4::new(s.start.x, s.start.y, s.end.x, s.end.y);
        let (position, cov) = match (c4 + Matrix4::identity() * jitter).try_inverse() {
            Some(w) => {
                let h = SMatrix::<f64, 4, 2>::new(1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0);
                let info = h.transpose() * w * h;
                let cov = info.try_inverse()?;
                (cov * h.transpose() * w * zvec, cov)
            }
            None => (
                Vector2::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y)),
                (xy_block(&clo) + xy_block(&chi)) * 0.25,
            ),
        };
        // A lean past what lintels may show is a biased reconstruction: one sigma of half the
        // ends' horizontal distance, along it (why and what was measured: the doc of
        // `max_jamb_tilt_deg`).
        let cov = if lean > self.cfg.max_tilt_deg.to_radians() {
            cov + g * g.transpose() * 0.25
        } else {
            cov
        };
        // The model tolerance is added once the fragments are fused (it is common to them).
        Some(Jamb {
            position,
            covariance: cov,
            z_min: lo.z,
            z_max: hi.z,
            z_max_sigma_m: chi[(2, 2)].max(0.0).sqrt(),
            segment: index,
        })
    }

    /// Finds the doors among the 3D `segments` (robot frame); `images` are the image
    /// segments of each camera, for the lintel and bottom tests.
    pub fn find(
        &mut self,
        segments: &[Segment3],
        images: [&[Segment2]; RIG_CAMERAS],
    ) -> PatternResult {
        let mut out = PatternResult::default();
        self.verticals.clear();
        self.members.clear();
        self.candidates.clear();
        let mut order: Vec<usize> = (0..segments.len()).collect();
        order.sort_unstable_by(|&a, &b| segments[b].length().total_cmp(&segments[a].length()));
        for &i in &order {
            let s = &segments[i];
            if let Some(j) = self.jamb(s, i) {
                self.add_vertical(j, segments);
            }
        }
        self.close_edges(segments, images);
        let min_len = self.cfg.min_jamb_length_m;
        self.verticals.retain(|j| j.z_max - j.z_min >= min_len);
        let model = Matrix2::identity() * self.cfg.jamb_model_sigma_m.powi(2);
        for j in self.verticals.iter_mut() {
            j.covariance += model;
        }
        out.stats.verticals = self.verticals.len();

        for i in 0..self.verticals.len() {
            for j in i + 1..self.verticals.len() {
                let (a, b) = (self.verticals[i], self.verticals[j]);
                out.stats.pairs += 1;
                match self.door(&a, &b, images) {
                    Ok(door) => self.candidates.push(door),
                    Err(reason) => self.reject(&mut out, &a, &b, reason),
                }
            }
        }

        // One door per place: the narrowest pair (the inner trim edges).
        let span = |d: &Door| (d.jambs[0].position - d.jambs[1].position).norm();
        self.candidates
            .sort_unstable_by(|a, b| span(a).total_cmp(&span(b)));
        for k in 0..self.candidates.len() {
            let d = self.candidates[k];
            let dup = out.doors.iter().any(|o: &Door| {
                (o.pose.position() - d.pose.position()).norm() < self.cfg.same_door_m
            });
            if dup {
                let reason = Rejection::Duplicate;
                self.reject(&mut out, &d.jambs[0], &d.jambs[1], reason);
            } else {
                if d.state == DoorState::Closed {
                    let coverage = d.bottom_coverage;
                    let reason = Rejection::Closed { coverage };
                    self.reject(&mut out, &d.jambs[0], &d.jambs[1], reason);
                }
                out.doors.push(d);
            }
        }
        for k in 0..out.doors.len() {
            out.doors[k] = self.resolve_edges(out.doors[k]);
        }
        out.doors.sort_by(|a, b| {
            let open = |d: &Door| u8::from(d.state != DoorState::Open);
            open(a)
                .cmp(&open(b))
                .then(a.selection_cost_rad().total_cmp(&b.selection_cost_rad()))
        });
        out
    }

    /// Adds to each vertical the bias of its image lines from a parallel edge close beside it
    /// (see [`DoorConfig::close_edge_sigma_px`]): in each camera of the pair that triangulated
    /// it, the nearest other image segment running beside its line (within
    /// [`CLOSE_EDGE_MAX_ANGLE_DEG`], overlapping it along) gives the separation, hence the
    /// line's bias sigma; the two cameras' biases are correlated by
    /// [`CLOSE_EDGE_CORRELATION`]; propagated to the floor position through the Jacobian of
    /// the two image columns.
    fn close_edges(&mut self, segments: &[Segment3], images: [&[Segment2]; RIG_CAMERAS]) {
        let sigma0 = self.cfg.close_edge_sigma_px;
        if sigma0 <= 0.0 {
            return;
        }
        let bias = |sep: f64| {
            if sep < CLOSE_EDGE_REACH_PX {
                sigma0 * (-(sep - CLOSE_EDGE_REF_PX).max(0.0) / CLOSE_EDGE_DECAY_PX).exp()
            } else {
                0.0
            }
        };
        let cos_max = CLOSE_EDGE_MAX_ANGLE_DEG.to_radians().cos();
        for j in self.verticals.iter_mut() {
            let Some(s) = segments.get(j.segment) else {
                continue;
            };
            let mut rows = [Vector2::zeros(); 2];
            let mut sigmas = [0.0; 2];
            let mut ok = true;
            for (c, &cam_index) in s.pair.iter().enumerate() {
                let cam = &self.cameras[cam_index];
                let segs = images[cam_index];
                let at = Vector3::new(j.position.x, j.position.y, cam.position.z);
                let (Some((_, d)), Some(line)) = (
                    cam.project_with_jacobian(&at),
                    segs.get(s.image_segments[cam_index]),
                ) else {
                    ok = false;
                    break;
                };
                rows[c] = Vector2::new(d[(0, 0)], d[(0, 1)]);
                let sep = segs
                    .iter()
                    .enumerate()
                    .filter(|&(k, o)| {
                        k != s.image_segments[cam_index]
                            && o.direction.dot(&line.direction).abs() >= cos_max
                    })
                    .filter_map(|(_, o)| {
                        let (t0, t1) = (line.along(&o.start()), line.along(&o.end()));
                        let lo = t0.min(t1).max(line.t_start);
                        let hi = t0.max(t1).min(line.t_end);
                        (hi - lo >= CLOSE_EDGE_MIN_OVERLAP_PX).then(|| {
                            line.signed_distance(&o.point(o.along(&line.point(0.5 * (lo + hi)))))
                                .abs()
                        })
                    })
                    .fold(f64::INFINITY, f64::min);
                sigmas[c] = bias(sep);
            }
            if !ok || sigmas == [0.0, 0.0] {
                continue;
            }
            let a = Matrix2::new(rows[0].x, rows[0].y, rows[1].x, rows[1].y);
            let Some(ai) = a.try_inverse() else {
                continue;
            };
            let r = CLOSE_EDGE_CORRELATION * sigmas[0] * sigmas[1];
            let su = Matrix2::new(sigmas[0].powi(2), r, r, sigmas[1].powi(2));
            let cov = ai * su * ai.transpose();
            j.covariance += (cov + cov.transpose()) * 0.5;
        }
    }

    fn reject(&self, out: &mut PatternResult, a: &Jamb, b: &Jamb, reason: Rejection) {
        out.stats.rejected += 1;
        if out.rejected.len() < self.cfg.max_rejections {
            out.rejected.push(Rejected {
                jambs: [a.position, b.position],
                width_m: (a.position - b.position).norm(),
                reason,
            });
        }
    }

    /// Merges a vertical into a kept one at the same place (fragments of one edge), or keeps
    /// it. Fragments triangulated from different image segments have independent noises: the
    /// merged position is their information-weighted mean (the gate allows the model
    /// tolerance on top). Fragments that share an image segment of their pairs (the matcher
    /// pairs one long line of a camera with several pieces in another) share that line's
    /// error, mostly the larger part: fusing them as independent made the jambs' NEES about
    /// twice their fragments'. The more precise one (smaller determinant) is kept instead.
    fn add_vertical(&mut self, j: Jamb, segments: &[Segment3]) {
        let model = Matrix2::identity() * (2.0 * self.cfg.jamb_model_sigma_m.powi(2));
        // `usize::MAX`: no image segment known (a 3D segment made elsewhere).
        let lines = |s: &Segment3| s.pair.map(|c| (c, s.image_segments[c]));
        let known = |l: &(usize, usize)| l.1 != usize::MAX;
        let new_lines = segments.get(j.segment).map(lines);
        for (index, k) in self.verticals.iter_mut().enumerate() {
            let d = j.position - k.position;
            let s = j.covariance + k.covariance + model;
            let same = s
                .try_inverse()
                .is_some_and(|i| (d.transpose() * i * d)[0] <= self.gates.chi2_2);
            if same {
                let shared = new_lines.is_some_and(|new| {
                    self.members.iter().any(|&(m, seg)| {
                        m == index
                            && segments.get(seg).is_some_and(|s| {
                                lines(s).iter().any(|l| known(l) && new.contains(l))
                            })
                    })
                });
                if shared {
                    if j.covariance.determinant() < k.covariance.determinant() {
                        k.position = j.position;
                        k.covariance = j.covariance;
                    }
                } else if let (Some(ik), Some(ij)) =
                    (k.covariance.try_inverse(), j.covariance.try_inverse())
                    && let Some(cov) = (ik + ij).try_inverse()
                {
                    k.position = cov * (ik * k.position + ij * j.position);
                    k.covariance = (cov + cov.transpose()) * 0.5;
                }
                self.members.push((index, j.segment));
                k.z_min = k.z_min.min(j.z_min);
                if j.z_max > k.z_max {
                    k.z_max = j.z_max;
                    k.z_max_sigma_m = j.z_max_sigma_m;
                }
                return;
            }
        }
        self.members.push((self.verticals.len(), j.segment));
        self.verticals.push(j);
    }

    /// The casing's outer edge of jamb `j`: another vertical on the door line (within the
    /// plane gate), `casing_min_m..casing_max_m` beyond `j` in direction `outward`.
    fn casing_edge(&self, j: &Jamb, outward: Vector2<f64>, normal: Vector2<f64>) -> Option<Jamb> {
        let (lo, hi) = (CASING_MIN_M, self.cfg.casing_max_m);
        self.verticals
            .iter()
            .filter_map(|v| {
                let r = v.position - j.position;
                let s = r.dot(&outward);
                let across = (normal.transpose() * (v.covariance + j.covariance) * normal)[0];
                let var = across + self.cfg.plane_sigma_m.powi(2);
                let on_line = r.dot(&normal).powi(2) <= self.gates.chi2_1 * var;
                // The gate only fails to reject: edges placed across the line less precisely
                // than the plane's own tolerance cannot tell the line from a vertical 10-20 cm
                // before or behind it (a line fit pulled in one camera, which the matcher's
                // third-camera excess makes that uncertain), and taking one for the casing
                // edge decided the pairing on no evidence (vision-eval, pillar-ahead-0.85,
                // view 37: an opening edge 24 cm off, sigma 10 cm, was taken for the outer
                // edge beside the left casing edge, so that casing edge and the right
                // opening edge stood as the two openings, the centre 3 cm off under a
                // millimetre `P0`: the world's mean NEES 626 instead of 2.5).
                let placed = across <= self.cfg.plane_sigma_m.powi(2);
                ((lo..=hi).contains(&s) && on_line && placed).then_some((s, *v))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, v)| v)
    }

    /// Probability that `j` is a casing's outer edge rather than an opening's edge, from its
    /// visible top ([`Self::edge_log_likelihoods`]), clamped to 0 or 1 within
    /// [`MIXTURE_MIN_WEIGHT`].
    fn casing_probability(
        &self,
        j: &Jamb,
        opening_top: f64,
        casing_m: f64,
        ends: Option<([f64; 2], f64)>,
    ) -> f64 {
        let (opening, casing) = self.edge_log_likelihoods(j, opening_top, casing_m, ends);
        casing_weight(opening, casing)
    }

    /// Log-likelihoods of `j`'s visible top if `j` is an opening's edge and if it is a
    /// casing's outer edge, `(ln L_opening, ln L_casing)`: the opening's edge runs up to the
    /// opening's top `opening_top`, the casing's to `casing_m` higher. Either top is seen where
    /// it is (within the reconstruction's sigma and [`TOP_MODEL_SIGMA_M`]) or, with probability
    /// [`TOP_CUT_PROBABILITY`], cut anywhere below it (what is seen behind the edge changes,
    /// the image ends). A top below both says almost nothing (about even). Where the lintel's
    /// lines end beside the edge, `ends`, is further evidence
    /// ([`Self::ends_likelihood_ratio`]).
    fn edge_log_likelihoods(
        &self,
        j: &Jamb,
        opening_top: f64,
        casing_m: f64,
        ends: Option<([f64; 2], f64)>,
    ) -> (f64, f64) {
        let ln_lr = ends.map_or(0.0, |(e, width)| {
            self.ends_likelihood_ratio(j, e, casing_m, width).ln()
        });
        let sigma = j.z_max_sigma_m.hypot(TOP_MODEL_SIGMA_M);
        // Above the image's top an edge is cut whatever its kind: a top seen there is this
        // limit's (both kinds alike when both tops lie above it).
        let limit = self.image_top(j.position);
        let q = TOP_CUT_PROBABILITY;
        let ln_norm = ((1.0 - q) / (sigma * (2.0 * std::f64::consts::PI).sqrt())).ln();
        let ln_likelihood = |top: f64| {
            let seen = ln_norm - 0.5 * ((j.z_max - top) / sigma).powi(2);
            let cut = if j.z_max <= top && top > 0.0 {
                (q / top).ln()
            } else {
                f64::NEG_INFINITY
            };
            ln_add(seen, cut)
        };
        (
            ln_likelihood(opening_top.min(limit)),
            ln_lr + ln_likelihood((opening_top + casing_m).min(limit)),
        )
    }

    /// How much likelier the lintel lines' ends beside `j` (`ends`: the casing top's and the
    /// opening top's, outward from `j`, m) are if `j` is a casing's outer edge than if it is
    /// the opening's edge. The casing's top runs out to the casing's outer edge, the opening's
    /// top stops a casing width short of it: a casing edge has them end at 0 and `-casing_m`,
    /// an opening edge at `+casing_m` and 0. Each end is seen there (within
    /// [`LINE_END_SIGMA_PX`] at `j`'s range, and [`TOP_MODEL_SIGMA_M`]), cut anywhere short of
    /// it over the door's `width` ([`LINE_CUT_PROBABILITY`]), or stray
    /// ([`LINE_STRAY_PROBABILITY`]).
    fn ends_likelihood_ratio(&self, j: &Jamb, ends: [f64; 2], casing_m: f64, width: f64) -> f64 {
        let f = self.cameras[0].intrinsics.fx;
        let sigma = (LINE_END_SIGMA_PX * j.position.norm() / f).hypot(TOP_MODEL_SIGMA_M);
        let (q, stray) = (LINE_CUT_PROBABILITY, LINE_STRAY_PROBABILITY);
        let width = width.max(casing_m);
        let p = |e: f64, t: f64| {
            let seen = (-0.5 * ((e - t) / sigma).powi(2)).exp()
                / (sigma * (2.0 * std::f64::consts::PI).sqrt());
            let cut = if (t - width..=t).contains(&e) {
                q / width
            } else {
                0.0
            };
            (1.0 - q - stray) * seen + cut + stray / (2.0 * width)
        };
        // The stray part keeps both likelihoods positive.
        let [top, opening] = ends;
        p(top, 0.0) * p(opening, -casing_m) / (p(top, casing_m) * p(opening, 0.0))
    }

    /// The highest point of the vertical line at floor position `p` that every camera sees,
    /// less [`IMAGE_TOP_MARGIN_PX`] (the segments' fits stop short of the image's border), m.
    fn image_top(&self, p: Vector2<f64>) -> f64 {
        self.cameras
            .iter()
            .filter_map(|cam| {
                // Level cameras (the rig's): the row is linear in the height.
                let row = |z: f64| cam.project(&Vector3::new(p.x, p.y, z)).map(|uv| uv.y);
                let (v0, v1) = (row(0.0)?, row(1.0)?);
                let dv = v1 - v0;
                (dv < -1e-9).then(|| (IMAGE_TOP_MARGIN_PX - 0.5 - v0) / dv)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// One edge per side, neither with a casing edge beside it: each may be the opening's or
    /// the casing's (classified by its top against the lintel's two lines, see
    /// [`Self::casing_probability`]). Two edges of the same kind give the same centre; an
    /// opening edge with a casing edge shifts it by half the casing width along the door line.
    /// The pose is the moment-matched mixture of the four pairings. Without the lintel's
    /// casing line the casing width is unknown: when the tops differ by `casing_top_min_m` or
    /// more, the centre is taken uncertain along the door line by half their difference.
    fn single_edges(&self, d: Door, along: Vector2<f64>) -> Door {
        let [right, left] = d.jambs;
        let Some(casing_m) = d.head_casing_m else {
            let dz = (right.z_max - left.z_max).abs();
            if dz < self.cfg.casing_top_min_m {
                return d;
            }
            let half = 0.5 * dz.min(self.cfg.casing_max_m);
            let mut covariance = d.covariance;
            let extra = along * along.transpose() * half.powi(2);
            let mut top = covariance.fixed_view_mut::<2, 2>(0, 0);
            top += extra;
            return Door {
                covariance,
                edges: DoorEdges::Ambiguous,
                ..d
            };
        };
        let opening_top = d.head_top_m - casing_m;
        let ends = |side: usize| d.head_ends_m.map(|e| (e[side], d.width_m));
        let pr = self.casing_probability(&right, opening_top, casing_m, ends(0));
        let pl = self.casing_probability(&left, opening_top, casing_m, ends(1));
        // A casing edge on the right lies `casing_m` right of (-along) the opening's: the
        // pair's centre is off by -casing_m / 2 along, the correction is +casing_m / 2.
        let half = 0.5 * casing_m;
        let mean = half * (pr - pl);
        let var = half * half * (pr * (1.0 - pr) + pl * (1.0 - pl));
        let certain = 1.0 - LABEL_MIN_WEIGHT;
        let edges = if (1.0 - pr) * (1.0 - pl) >= certain {
            DoorEdges::Opening
        } else if pr * pl >= certain {
            DoorEdges::Casing
        } else {
            DoorEdges::Ambiguous
        };
        let mut covariance = d.covariance;
        let extra = along * along.transpose() * var;
        let mut top = covariance.fixed_view_mut::<2, 2>(0, 0);
        top += extra;
        Door {
            pose: Pose2::new(
                d.pose.x + mean * along.x,
                d.pose.y + mean * along.y,
                d.pose.theta,
            ),
            covariance,
            width_m: d.width_m - casing_m * (pr + pl),
            edges,
            ..d
        }
    }

    /// Makes sure both sides of `d` use the same kind of frame edge (see [`DoorEdges`]).
    ///
    /// `d` is the narrowest pair at its place. If one side shows a casing edge outside its
    /// jamb and the other side a single edge, that edge is either the opening's (its casing
    /// edge unseen) or the casing's (its opening edge unseen). The casing's outer edge runs up
    /// to the casing's top, the casing width above the opening's top; the lone edge's top
    /// gives the likelihood of each ([`Self::edge_log_likelihoods`]; the other side's tops
    /// are no reference: an opening edge's top is often cut; a lintel of one line may be
    /// either top). The pose is the moment-matched mixture of the two pairings (one of them
    /// alone when the other's weight is negligible).
    fn resolve_edges(&self, d: Door) -> Door {
        if d.edges == DoorEdges::Casing {
            return d;
        }
        let [right, left] = d.jambs;
        let along = (left.position - right.position).normalize();
        let normal = Vector2::new(d.pose.theta.cos(), d.pose.theta.sin());
        let casing = (
            self.casing_edge(&right, -along, normal),
            self.casing_edge(&left, along, normal),
        );
        let (inner, outer, lone, right_has) = match casing {
            (Some(o), None) => (right, o, left, true),
            (None, Some(o)) => (left, o, right, false),
            (None, None) => return self.single_edges(d, along),
            (Some(_), Some(_)) => return d,
        };
        let pair = |side: Jamb| {
            if right_has {
                (side, lone)
            } else {
                (lone, side)
            }
        };
        let casing_m = (outer.position - inner.position).norm();
        let c = {
            let (r, l) = pair(outer);
            let (pose, covariance) = door_pose(&r, &l);
            Door {
                pose,
                covariance,
                width_m: (l.position - r.position).norm() - 2.0 * casing_m,
                edges: DoorEdges::Casing,
                jambs: [r, l],
                ..d
            }
        };
        // The casing's top: tops are only ever cut short, so at least the outer edge's top
        // and the inner edge's top plus the casing width. The lintel's highest line is the
        // casing's top when the lintel shows both lines. When it shows one, that line is the
        // casing's top or the opening's, even odds: taking it for the casing's made a lone
        // opening edge that reached the opening's top a casing edge, certain (vision-eval,
        // u-trap-offset-1.0 seed 4, view 68: the centre 3 cm off under a sub-millimetre
        // `P0`, NEES 3e5).
        let bound = outer.z_max.max(inner.z_max + casing_m);
        let lone_side = usize::from(right_has);
        let ends = d.head_ends_m.map(|e| (e[lone_side], d.width_m));
        let likelihoods = |casing_top: f64| {
            self.edge_log_likelihoods(&lone, casing_top.max(bound) - casing_m, casing_m, ends)
        };
        let (opening, casing) = match d.head_casing_m {
            Some(_) => likelihoods(d.head_top_m),
            None => {
                // Even odds on the line, each reading weighed by the lone edge's top.
                let (o1, c1) = likelihoods(d.head_top_m);
                let (o2, c2) = likelihoods(d.head_top_m + casing_m);
                (ln_add(o1, o2), ln_add(c1, c2))
            }
        };
        let w = casing_weight(opening, casing);
        if w == 0.0 {
            return d;
        }
        if w == 1.0 {
            return c;
        }
        let delta = Vector3::new(
            c.pose.x - d.pose.x,
            c.pose.y - d.pose.y,
            geometry::wrap_angle(c.pose.theta - d.pose.theta),
        );
        let covariance = d.covariance * (1.0 - w)
            + c.covariance * w
            + delta * delta.transpose() * (w * (1.0 - w));
        let edges = if w <= LABEL_MIN_WEIGHT {
            d.edges
        } else if w >= 1.0 - LABEL_MIN_WEIGHT {
            DoorEdges::Casing
        } else {
            DoorEdges::Ambiguous
        };
        Door {
            pose: Pose2::new(
                d.pose.x + w * delta.x,
                d.pose.y + w * delta.y,
                geometry::wrap_angle(d.pose.theta + w * delta.z),
            ),
            covariance,
            width_m: (1.0 - w) * d.width_m + w * c.width_m,
            edges,
            jambs: if w >= 0.5 { c.jambs } else { d.jambs },
            ..d
        }
    }

    /// The door frame of a pair: `(centre, along, normal, width)` with `along` from `a` to
    /// `b` and `normal` pointing away from the robot.
    fn frame(a: &Jamb, b: &Jamb) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>, f64) {
        let d = b.position - a.position;
        let w = d.norm();
        let along = d / w;
        let centre = 0.5 * (a.position + b.position);
        let mut normal = Vector2::new(-along.y, along.x);
        if normal.dot(&centre) < 0.0 {
            normal = -normal;
        }
        (centre, along, normal, w)
    }

    /// The image segments of every camera that lie, back-projected onto the plane of the
    /// jambs `a`, `b`, horizontal and between the jambs.
    fn plane_lines(&mut self, a: &Jamb, b: &Jamb, images: [&[Segment2]; RIG_CAMERAS]) {
        self.lines.clear();
        let (_, along, normal, w) = Self::frame(a, b);
        let origin = Vector3::new(a.position.x, a.position.y, 0.0);
        let n3 = Vector3::new(normal.x, normal.y, 0.0);
        let max_slope = self.cfg.max_tilt_deg.to_radians().sin();
        for (camera, (cam, segs)) in self.cameras.iter().zip(images).enumerate() {
            let f = cam.intrinsics.fx.max(cam.intrinsics.fy);
            for s in segs {
                let hit = |uv: Vector2<f64>| {
                    crate::stereo::ray_plane(&cam.position, &cam.ray(uv.x, uv.y), &origin, &n3)
                };
                let (Some((p, lp)), Some((q, lq))) = (hit(s.start()), hit(s.end())) else {
                    continue;
                };
                let len = (q - p).norm();
                if len < self.cfg.min_horizontal_length_m || (q.z - p.z).abs() > len * max_slope {
                    continue;
                }
                let s0 = along.dot(&(Vector2::new(p.x, p.y) - a.position));
                let s1 = along.dot(&(Vector2::new(q.x, q.y) - a.position));
                let (s0, s1) = (s0.min(s1), s0.max(s1));
                if s1 <= 0.0 || s0 >= w {
                    continue;
                }
                let range = 0.5 * (lp + lq);
                let z = 0.5 * (p.z + q.z);
                let across = n3.dot(&(0.5 * (p + q) - cam.position)).max(1e-3);
                self.lines.push(PlaneLine {
                    camera,
                    s0,
                    s1,
                    z,
                    z_var: (range / f).powi(2) * s.var_offset,
                    slope: (z - cam.position.z) / across,
                });
            }
        }
    }

    /// Support for a horizontal edge of the door plane at a height passing `height_ok`: pairs
    /// of back-projected lines from two cameras whose baseline separates heights, agreeing on
    /// the height (1 dof gate: image noise, and the plane's own uncertainty, which moves the two
    /// cameras' heights differently). Returns the covered fraction of the width (union of the
    /// pairs' common intervals) and the mean height.
    fn support(&mut self, a: &Jamb, b: &Jamb, height_ok: impl Fn(f64) -> bool) -> (f64, f64) {
        let (_, along, normal, w) = Self::frame(a, b);
        let t3 = Vector3::new(along.x, along.y, 0.0);
        let plane_var = (normal.transpose() * (a.covariance + b.covariance) * normal)[0] * 0.25
            + self.cfg.plane_sigma_m.powi(2);
        self.intervals.clear();
        self.heights.clear();
        let (mut zs, mut n) = (0.0, 0.0);
        for (i, li) in self.lines.iter().enumerate() {
            if !height_ok(li.z) {
                continue;
            }
            for lj in &self.lines[i + 1..] {
                if lj.camera == li.camera || !height_ok(lj.z) {
                    continue;
                }
                let e = (self.cameras[lj.camera].position - self.cameras[li.camera].position)
                    .normalize();
                if (1.0 - e.dot(&t3).powi(2)).max(0.0).sqrt() < HEIGHT_PAIR_MIN_SINE {
                    continue;
                }
                let var = li.z_var + lj.z_var + (li.slope - lj.slope).powi(2) * plane_var;
                if (li.z - lj.z).powi(2) > self.gates.chi2_1 * var {
                    continue;
                }
                let (lo, hi) = (li.s0.max(lj.s0), li.s1.min(lj.s1));
                if hi > lo {
                    self.intervals.push((lo, hi));
                    self.heights.push((0.5 * (li.z + lj.z), lo, hi));
                    zs += 0.5 * (li.z + lj.z);
                    n += 1.0;
                }
            }
        }
        let coverage = union_coverage(&mut self.intervals, w) / w;
        (coverage, if n > 0.0 { zs / n } else { f64::NAN })
    }

    /// The head of a door frame seen between its casing's outer edges, from the lintel
    /// support of the pair (`w` apart): the casing's top, a line across the whole width, and
    /// the opening's top below it by the casing width (a casing is as wide over the opening as
    /// beside it), a line that stops a casing width short of each edge. Returns the casing's
    /// top height and the casing width; `None` when the support does not show that head (a
    /// pair of the opening's edges shows its lower line across the whole width, a wall's
    /// plain edges no second line).
    fn casing_head(&self, w: f64) -> Option<(f64, f64)> {
        let top = self.heights.iter().map(|h| h.0).fold(f64::MIN, f64::max);
        let opening = self
            .heights
            .iter()
            .filter(|h| top - h.0 >= CASING_MIN_M)
            .map(|h| h.0)
            .fold(f64::MAX, f64::min);
        let casing_m = top - opening;
        if !(CASING_MIN_M..=self.cfg.casing_max_m).contains(&casing_m) {
            return None;
        }
        let (top_lo, top_hi) = self.line_extent(top, casing_m);
        let (open_lo, open_hi) = self.line_extent(opening, casing_m);
        let margin = 0.5 * casing_m;
        let full = top_hi - top_lo >= self.cfg.lintel_min_coverage * w;
        let inside = open_lo >= margin && open_hi <= w - margin;
        (full && inside).then_some((top, casing_m))
    }

    /// The extent, along the pair of the last [`Self::support`] (from its first jamb), of the
    /// lintel line at height `line`: the support within half the casing width of it, a
    /// centimetre or two. Empty (`lo > hi`) when there is none.
    fn line_extent(&self, line: f64, casing_m: f64) -> (f64, f64) {
        self.heights
            .iter()
            .filter(|h| (h.0 - line).abs() < 0.5 * casing_m)
            .fold((f64::MAX, f64::MIN), |(lo, hi), h| {
                (lo.min(h.1), hi.max(h.2))
            })
    }

    /// Where the casing top at `top` and the opening top `casing_m` below it end beside the
    /// jambs `a` (at 0) and `b` (at `w`) of the last [`Self::support`], outward from each:
    /// `[[a's top, a's opening], [b's top, b's opening]]`; `None` if a line has no support.
    fn line_ends(&self, top: f64, casing_m: f64, w: f64) -> Option<[[f64; 2]; 2]> {
        let (top_lo, top_hi) = self.line_extent(top, casing_m);
        let (open_lo, open_hi) = self.line_extent(top - casing_m, casing_m);
        (top_lo <= top_hi && open_lo <= open_hi)
            .then_some([[-top_lo, -open_lo], [top_hi - w, open_hi - w]])
    }

    /// The lintel lines of the last [`Self::support`] between a pair of opening edges: the
    /// highest line's height and, when the lowest runs `CASING_MIN_M..casing_max_m` below it
    /// (the casing's top and the opening's), their difference, the casing width.
    fn head_lines(&self) -> (f64, Option<f64>) {
        let low = self.heights.iter().map(|h| h.0).fold(f64::MAX, f64::min);
        let top = self.heights.iter().map(|h| h.0).fold(f64::MIN, f64::max);
        let casing_m = top - low;
        let casing = (CASING_MIN_M..=self.cfg.casing_max_m)
            .contains(&casing_m)
            .then_some(casing_m);
        (top, casing)
    }

    fn door(
        &mut self,
        a: &Jamb,
        b: &Jamb,
        images: [&[Segment2]; RIG_CAMERAS],
    ) -> Result<Door, Rejection> {
        let cfg = self.cfg;
        let (centre, along, normal, w) = Self::frame(a, b);
        let cov_sum = a.covariance + b.covariance;
        let sw = (along.transpose() * cov_sum * along)[0].max(0.0).sqrt();
        let g1 = self.gates.chi2_1.sqrt();
        let in_interval = |w: f64| w - g1 * sw <= cfg.width_max_m && w + g1 * sw >= cfg.width_min_m;
        let width_error = Rejection::Width {
            width_m: w,
            min_m: cfg.width_min_m,
            max_m: cfg.width_max_m,
        };
        // The width interval is the opening's. A pair wider than it may be the casing's two
        // outer edges (the opening's edges unseen), up to two casing widths wider: that
        // hypothesis is tested on the lintel below.
        let casing_pair = !in_interval(w);
        if casing_pair && !in_interval(w - 2.0 * cfg.casing_max_m.min(0.5 * w)) {
            return Err(width_error);
        }
        if casing_pair && w < cfg.width_min_m {
            return Err(width_error);
        }
        let view = normal.dot(&centre.normalize()).clamp(-1.0, 1.0).acos();
        if view > cfg.max_view_angle_deg.to_radians() {
            return Err(Rejection::Oblique {
                angle_deg: view.to_degrees(),
                max_deg: cfg.max_view_angle_deg,
            });
        }
        let (hmin, hmax) = (cfg.height_min_m, cfg.height_max_m);
        self.plane_lines(a, b, images);
        let (coverage, lintel_z) = self.support(a, b, |z| (hmin..=hmax).contains(&z));
        if coverage < cfg.lintel_min_coverage {
            return Err(Rejection::NoLintel { coverage });
        }
        let (lintel_z, edges, opening_w, head_top, head_casing) = if casing_pair {
            let Some((top, casing_m)) = self.casing_head(w) else {
                return Err(width_error);
            };
            if !in_interval(w - 2.0 * casing_m) {
                return Err(width_error);
            }
            let opening_w = w - 2.0 * casing_m;
            (top, DoorEdges::Casing, opening_w, top, Some(casing_m))
        } else {
            let (head_top, head_casing) = self.head_lines();
            (lintel_z, DoorEdges::Opening, w, head_top, head_casing)
        };
        let ends_ab = head_casing.and_then(|c| self.line_ends(head_top, c, w));
        let top_ok = |j: &Jamb| {
            j.z_max >= lintel_z - cfg.jamb_top_below_m && j.z_max <= lintel_z + cfg.jamb_top_above_m
        };
        if !top_ok(a) || !top_ok(b) {
            return Err(Rejection::JambTops {
                lintel_height_m: lintel_z,
            });
        }
        let bmax = cfg.bottom_max_height_m;
        let (bottom, _) = self.support(a, b, |z| z <= bmax);
        let state = if bottom >= cfg.bottom_min_coverage {
            DoorState::Closed
        } else {
            DoorState::Open
        };
        // Right then left as seen from the robot: `left - right` turned by -90 degrees is the
        // normal pointing away.
        let a_right = Vector2::new(along.y, -along.x).dot(&normal) > 0.0;
        let (right, left) = if a_right { (*a, *b) } else { (*b, *a) };
        let head_ends = ends_ab.map(|[ea, eb]| if a_right { [ea, eb] } else { [eb, ea] });
        let (pose, covariance) = door_pose(&right, &left);
        Ok(Door {
            pose,
            covariance,
            width_m: opening_w,
            width_sigma_m: sw,
            lintel_height_m: lintel_z,
            head_top_m: head_top,
            head_casing_m: head_casing,
            head_ends_m: head_ends,
            lintel_coverage: coverage,
            bottom_coverage: bottom,
            state,
            edges,
            jambs: [right, left],
        })
    }
}

/// `ln(e^a + e^b)`, exact when either is `-inf`.
fn ln_add(a: f64, b: f64) -> f64 {
    let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
    if lo == f64::NEG_INFINITY {
        hi
    } else {
        hi + (lo - hi).exp().ln_1p()
    }
}

/// The weight of the casing reading from the two log-likelihoods, 0 or 1 within
/// [`MIXTURE_MIN_WEIGHT`]; even when neither explains anything.
fn casing_weight(ln_opening: f64, ln_casing: f64) -> f64 {
    let p = 1.0 / (1.0 + (ln_opening - ln_casing).exp());
    if !p.is_finite() {
        0.5
    } else if p < MIXTURE_MIN_WEIGHT {
        0.0
    } else if p > 1.0 - MIXTURE_MIN_WEIGHT {
        1.0
    } else {
        p
    }
}

/// The door pose from its right and left jambs (as the robot sees them) and its covariance
/// `J diag(C_right, C_left) J^T`.
pub fn door_pose(right: &Jamb, left: &Jamb) -> (Pose2, Matrix3<f64>) {
    let d = left.position - right.position;
    let centre = 0.5 * (right.position + left.position);
    // Normal = d turned by -90 degrees: away from the robot when `left` is on the left.
    let theta = (-d.x).atan2(d.y);
    let w2 = d.norm_squared().max(1e-12);
    let dth = Vector2::new(-d.y, d.x) / w2; // d theta / d d
    let mut j = SMatrix::<f64, 3, 4>::zeros();
    j[(0, 0)] = 0.5;
    j[(1, 1)] = 0.5;
    j[(0, 2)] = 0.5;
    j[(1, 3)] = 0.5;
    j[(2, 0)] = -dth.x;
    j[(2, 1)] = -dth.y;
    j[(2, 2)] = dth.x;
    j[(2, 3)] = dth.y;
    let mut c = Matrix4::zeros();
    c.fixed_view_mut::<2, 2>(0, 0).copy_from(&right.covariance);
    c.fixed_view_mut::<2, 2>(2, 2).copy_from(&left.covariance);
    let p = j * c * j.transpose();
    (
        Pose2::new(centre.x, centre.y, theta),
        (p + p.transpose()) * 0.5,
    )
}
