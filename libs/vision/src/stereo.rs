//! Trinocular matching and 3D segments with covariance.
//!
//! Each image segment back-projects to a plane through its camera's optical centre. For a
//! segment `a` of camera 0 the partner camera `p` is the one whose baseline is most transverse
//! to `a`'s plane (a segment parallel to a baseline is invisible to that pair's epipolar
//! geometry); the remaining camera `k` verifies.
//!
//! 1. Epipolar constraint: `b` in camera `p` is a candidate when the epipolar-plane angles of
//!    the two segments' endpoints overlap (the angle of the plane through the baseline and a
//!    ray: identical for the two cameras of a pair, so this is a cheap interval test).
//! 2. `a`'s endpoint rays cut `b`'s plane, `b`'s cut `a`'s: the common part of the two extents
//!    along the 3D line must cover `min_overlap` of the shorter, with the same orientation
//!    (the gradient's polarity), at depths within `min_depth_m..max_depth_m`.
//! 3. Verification: the 3D segment projects into camera `k`; a detected segment there must
//!    run within `verify_angle_deg` of it, overlap it, and lie within `verify_distance_px` of
//!    the predicted line at both ends of the overlap. The best-verified `(b, c)` wins.
//!    When candidates of different 3D lines pass (the third camera cannot tell them apart,
//!    e.g. a horizontal line cut by the image borders, level cameras side by side), the
//!    segment is dropped rather than guessed (only consistent rivals count, see below; the
//!    best must itself be consistent), unless cameras `p` and `k` each see the lines as
//!    separate edges: then camera 0 sees two edges along one image line (a jamb just behind
//!    a pillar's outline), and each is triangulated from its two edges in `p` and `k` alone,
//!    camera 0's edge being the other's, or a mixture of both. Otherwise every other
//!    candidate on the same 3D line whose third-camera residual is *consistent* (within the
//!    chi-square gate of the three lines' propagated uncertainty, not just
//!    `verify_distance_px`) and covers a part of `a` no better one took (abutting pieces may
//!    share their end pixels) is a piece
//!    of the same 3D segment: a low-contrast jamb edge breaks into fragments that differ from
//!    camera to camera (what is seen behind it changes), and keeping only the best fragment
//!    left 3D jambs too short to count.
//! 4. The triple is triangulated again with its most transverse pair (of all three), and the
//!    endpoints' joint 6x6 covariance is propagated from the two lines' offset and angle
//!    variances and the endpoints' along-line uncertainty (Jacobian by central differences).
//! 5. The third camera's residual from that pair's projection, beyond what the three line
//!    fits explain, is an error the fits do not know of (a fit pulled by an edge beside the
//!    jamb in one image): when significant (chi-square, 0.95), its moment estimate, per end,
//!    is added across both lines of the pair (see `excess_variance`). vision-eval over the 11
//!    worlds whose mean NEES was out of 2-4 (4909 vertical 3D segments): the depth error over
//!    its propagated sigma had an RMS of 1.1 for residuals under 0.05 px, rising to 6.8-8.2
//!    above 0.3 px; with the excess (before its significance gate), 0.8-1.1 in every band.
//! 6. Edges hidden from one camera by a nearer edge are matched in the two others when the
//!    hidden camera explains their absence (see `match_occluded`). With 3's two-edge rule,
//!    vision-eval (20 worlds x 200 views, seeds 1 and 2) detected 93.9 % and 89.9 % of
//!    pillar-hall's fully visible views instead of 89.9 % and 86.9 %, and more on three
//!    other worlds (hall-door 92.1 -> 96.6 %, near-side-door 97.5 -> 100 %, office-door
//!    97.6 -> 98.8 %). False doors only rose on hall-door, seed 1: 5 instead of 4 (2.5 %),
//!    all at its other doors. Mean NEES moved by 0.27 at most (pillar-hall 3.36 -> 3.63).

use crate::config::MatchingConfig;
use crate::segments::Segment2;
use geometry::camera::{Camera, RIG_CAMERAS, Rig};
use nalgebra::{SMatrix, SVector, Vector2, Vector3};

/// Joint covariance of a 3D segment's two endpoints `(start, end)`.
pub type Matrix6 = SMatrix<f64, 6, 6>;

/// A reconstructed 3D segment in the robot frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment3 {
    pub start: Vector3<f64>,
    pub end: Vector3<f64>,
    /// Joint covariance of `(start, end)`, m^2.
    pub covariance: Matrix6,
    /// Index of the segment in each camera's list that made it. The camera outside `pair`
    /// names the edge it verified with, or, for a segment that camera could not see apart
    /// (matching steps 3 and 6), the nearer edge it sees there instead.
    pub image_segments: [usize; RIG_CAMERAS],
    /// The two cameras that triangulated it.
    pub pair: [usize; 2],
    /// Worst distance of the verifying segment from the predicted line, px (step 3's
    /// two-camera segments: camera `k`'s residual from the prediction by cameras 0 and `p`;
    /// step 6: how far behind the nearer edge the segment projects in the camera that cannot
    /// see it, down to `-verify_distance_px` for one along it).
    pub verify_residual_px: f64,
}

impl Segment3 {
    pub fn direction(&self) -> Vector3<f64> {
        (self.end - self.start).normalize()
    }

    pub fn length(&self) -> f64 {
        (self.end - self.start).norm()
    }
}

/// What a back-projected image segment contributes.
#[derive(Debug, Clone, Copy)]
struct Plane {
    /// Unit normal of the plane through the optical centre and the segment (robot frame).
    normal: Vector3<f64>,
    /// Epipolar-plane angle interval of the endpoints, per other camera (`[lo, hi]`).
    psi: [[f64; 2]; RIG_CAMERAS],
}

/// The epipolar frame of a camera pair: baseline `e`, and `u1`, `u2` spanning its normal
/// plane; the angle `atan2(r.u2, r.u1)` of a ray `r` names its epipolar plane.
#[derive(Debug, Clone, Copy)]
struct EpiFrame {
    e: Vector3<f64>,
    u1: Vector3<f64>,
    u2: Vector3<f64>,
}

impl EpiFrame {
    fn psi(&self, r: &Vector3<f64>) -> f64 {
        r.dot(&self.u2).atan2(r.dot(&self.u1))
    }
}

const ANGLE_BINS: usize = 36;

/// Candidates of one segment whose 3D lines are farther apart than this (plus the per-metre
/// part times the range) are different lines: the match is ambiguous and dropped.
const AMBIGUITY_M: f64 = 0.03;
const AMBIGUITY_PER_M: f64 = 0.01;

/// The verification residual's consistency gate (a fragment is a piece of the best's 3D
/// segment): chi-square, 1 dof, 0.99, on the three lines' perpendicular variances carried into
/// the third camera ...
const VERIFY_CHI2_1: f64 = 6.635;
/// ... plus this model part (rendering and calibration), px.
const VERIFY_MODEL_SIGMA_PX: f64 = 0.25;

/// The third camera's residual shows an error beyond the line fits (`excess_variance`) only
/// when it exceeds their propagated sigma by this chi-square (1 dof, 0.95): below it, the
/// moment estimate would add variance by chance to a third of clean segments. vision-eval,
/// 20 worlds x 100 poses (seed 1): mean NEES within 2-4 on 17 worlds, against 13 when every
/// residual above one sigma counted; detection unchanged but for one view of pillar-hall.
const EXCESS_CHI2_1: f64 = 3.841;

/// An edge hides another in a camera only if it is this much nearer to it, m.
const OCCLUSION_GAP_M: f64 = 0.3;

/// How many direction bins either side of a direction's own can hold a direction within
/// `angle_deg` of it.
fn bin_reach(angle_deg: f64) -> usize {
    (angle_deg / (360.0 / ANGLE_BINS as f64)).ceil() as usize
}

fn angle_bin(d: &Vector2<f64>) -> usize {
    let a = d.y.atan2(d.x).rem_euclid(std::f64::consts::TAU);
    ((a / std::f64::consts::TAU * ANGLE_BINS as f64) as usize).min(ANGLE_BINS - 1)
}

/// A segment's perpendicular variance at its ends, px^2 (the worst along it).
fn line_variance(s: &Segment2) -> f64 {
    s.perpendicular_variance(s.t_start.abs().max(s.t_end.abs()))
}

/// Intersection of the ray `origin + lambda * dir` with the plane through `point` with
/// `normal`; `lambda` must be positive.
pub(crate) fn ray_plane(
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    point: &Vector3<f64>,
    normal: &Vector3<f64>,
) -> Option<(Vector3<f64>, f64)> {
    let den = normal.dot(dir);
    if den.abs() < 1e-12 {
        return None;
    }
    let lambda = normal.dot(&(point - origin)) / den;
    (lambda > 0.0).then(|| (origin + dir * lambda, lambda))
}

/// A line in one image, perturbed: `centre + t d + (offset + t angle) n` for the Jacobians.
#[derive(Debug, Clone, Copy, Default)]
struct LineParams {
    offset: f64,
    angle: f64,
}

fn line_point(s: &Segment2, p: LineParams, t: f64) -> Vector2<f64> {
    s.point(t) + s.normal() * (p.offset + t * p.angle)
}

/// The back-projected plane normal of a (perturbed) segment.
fn plane_normal(cam: &Camera, s: &Segment2, p: LineParams) -> Vector3<f64> {
    let a = line_point(s, p, s.t_start);
    let b = line_point(s, p, s.t_end);
    cam.ray(a.x, a.y).cross(&cam.ray(b.x, b.y)).normalize()
}

/// Trinocular matcher for one rig; owns its buffers.
#[derive(Debug, Clone)]
pub struct TrinocularMatcher {
    cameras: [Camera; RIG_CAMERAS],
    frames: [[EpiFrame; RIG_CAMERAS]; RIG_CAMERAS],
    cfg: MatchingConfig,
    endpoint_var: f64,
    covariance_scale: f64,
    planes: [Vec<Plane>; RIG_CAMERAS],
    bins: [Vec<Vec<u32>>; RIG_CAMERAS],
    verified: Vec<(f64, usize, usize, Pairing, bool)>,
    /// Parts of the current camera-0 segment already reconstructed (its line coordinate).
    taken: Vec<(f64, f64)>,
    /// Indices into `verified` of the candidates that start a 3D line.
    heads: Vec<usize>,
    /// Per camera, whether each segment is in a 3D segment already (matching step 6).
    used: [Vec<bool>; RIG_CAMERAS],
    out: Vec<Segment3>,
}

/// A triangulated pair before its covariance.
#[derive(Debug, Clone, Copy)]
struct Pairing {
    start: Vector3<f64>,
    end: Vector3<f64>,
    /// The overlap, in the first segment's line coordinate.
    t0: f64,
    t1: f64,
}

impl Pairing {
    /// Whether the middle of this pairing lies on `line`'s 3D line, within the ambiguity
    /// distance (`AMBIGUITY_M` plus `AMBIGUITY_PER_M` per metre of range).
    fn on_line_of(&self, line: &Pairing) -> bool {
        let dir = (line.end - line.start).normalize();
        let mid = 0.5 * (self.start + self.end);
        (mid - line.start).cross(&dir).norm() <= AMBIGUITY_M + AMBIGUITY_PER_M * mid.norm()
    }
}

/// Whether two segments' epipolar-plane angle intervals (of one camera pair) overlap.
fn epipolar_overlap(a: [f64; 2], b: [f64; 2]) -> bool {
    const MARGIN_RAD: f64 = 1e-3;
    b[0] <= a[1] + MARGIN_RAD && b[1] >= a[0] - MARGIN_RAD
}

/// The third camera's view of a pair, at the pair's two ends: the signed distance of its
/// segment from the pair's projection, px, and how much that projection moves when the pair's
/// first (`cx`) or second (`cy`) line moves by a pixel across itself. Where the third camera
/// sits with respect to the pair sets these (half of each for a camera midway, twice for one
/// beyond); they are measured by moving each line, not derived.
#[derive(Debug, Clone, Copy)]
struct ThirdView {
    residual: [f64; 2],
    cx: [f64; 2],
    cy: [f64; 2],
}

impl TrinocularMatcher {
    /// `endpoint_sigma_px`: along-line endpoint uncertainty; `covariance_scale` multiplies
    /// every propagated covariance.
    pub fn new(
        rig: &Rig,
        cfg: &MatchingConfig,
        endpoint_sigma_px: f64,
        covariance_scale: f64,
    ) -> Self {
        let cams = rig.cameras;
        let forward = cams
            .iter()
            .map(|c| c.rotation * Vector3::z())
            .sum::<Vector3<f64>>()
            .normalize();
        let frame = |i: usize, j: usize| {
            let (a, b) = (i.min(j), i.max(j));
            let e = (cams[b].position - cams[a].position).normalize();
            let mut u1 = forward - e * forward.dot(&e);
            if u1.norm() < 1e-6 {
                // Baseline along the optical axes: any normal direction names the planes.
                u1 = e.cross(&Vector3::z());
                if u1.norm() < 1e-6 {
                    u1 = e.cross(&Vector3::x());
                }
            }
            let u1 = u1.normalize();
            EpiFrame {
                e,
                u1,
                u2: e.cross(&u1),
            }
        };
        let frames = std::array::from_fn(|i| std::array::from_fn(|j| frame(i, j)));
        TrinocularMatcher {
            cameras: cams,
            frames,
            cfg: *cfg,
            endpoint_var: endpoint_sigma_px * endpoint_sigma_px,
            covariance_scale,
            planes: std::array::from_fn(|_| Vec::with_capacity(512)),
            bins: std::array::from_fn(|_| vec![Vec::new(); ANGLE_BINS]),
            verified: Vec::with_capacity(16),
            taken: Vec::with_capacity(8),
            heads: Vec::with_capacity(4),
            used: std::array::from_fn(|_| Vec::with_capacity(512)),
            out: Vec::with_capacity(256),
        }
    }

    /// The 3D segments of the last [`Self::match_segments`].
    pub fn segments(&self) -> &[Segment3] {
        &self.out
    }

    /// Matches the three cameras' segments and reconstructs the 3D segments.
    pub fn match_segments(&mut self, segs: [&[Segment2]; RIG_CAMERAS]) -> &[Segment3] {
        self.out.clear();
        for (cam, s) in segs.iter().enumerate() {
            self.prepare(cam, s);
        }
        let cos_verify = self.cfg.verify_angle_deg.to_radians().cos();
        for ia in 0..segs[0].len() {
            let a = &segs[0][ia];
            let na = self.planes[0][ia].normal;
            let tr = |j: usize| na.dot(&self.frames[0][j].e).abs();
            let (p, k) = if tr(1) >= tr(2) { (1, 2) } else { (2, 1) };
            if tr(p) < self.cfg.min_transversality {
                continue;
            }
            let psi_a = self.planes[0][ia].psi[p];
            self.verified.clear();
            for (ib, b) in segs[p].iter().enumerate() {
                if !epipolar_overlap(psi_a, self.planes[p][ib].psi[0]) {
                    continue;
                }
                let Some(pair) = self.pair(0, a, &self.planes[0][ia], p, b, &self.planes[p][ib])
                else {
                    continue;
                };
                if let Some((score, ic)) = self.verify(&pair, k, segs[k], cos_verify) {
                    let c = &segs[k][ic];
                    let consistent = self.consistent(&pair, (a, p, b), (k, c));
                    self.verified.push((score, ib, ic, pair, consistent));
                }
            }
            self.verified.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
            // The best must itself be consistent with the three lines' uncertainty:
            // `verify_distance_px` alone let through an occluder's edge 1.3 px from a jamb's in
            // one camera, a 3 cm error under a millimetre covariance (vision-eval: mean NEES
            // 3.1 instead of 42 on paper-room, 3.9 instead of 63 on u-trap-offset; one
            // side-wall-door view lost).
            if !self.verified.first().is_some_and(|v| v.4) {
                continue;
            }
            // The 3D lines the consistent candidates lie on, best first. Only consistent
            // candidates count: `verify_distance_px` alone lets through a pairing with the
            // neighbouring parallel edge (a door casing's outer edge 5-7 cm away, 3-5 px at
            // 4-6 m) that the camera midway between the pair puts only half that distance off,
            // and dropping the jamb's true match for it lost whole jambs.
            self.heads.clear();
            for (i, v) in self.verified.iter().enumerate() {
                if v.4
                    && self
                        .heads
                        .iter()
                        .all(|&h| !v.3.on_line_of(&self.verified[h].3))
                {
                    self.heads.push(i);
                }
            }
            // Two 3D lines pass. When the two other cameras each see them as separate edges,
            // they are two edges that camera 0 sees along one line: a jamb right behind a
            // pillar's outline, both taking `a`; each is kept. Otherwise the third camera could
            // not tell (a segment nearly parallel to its baseline with the pair's), and
            // neither is trusted.
            let apart = |s: &[Segment2], i: usize, j: usize| {
                i != j && s[i].signed_distance(&s[j].centre).abs() > self.cfg.verify_distance_px
            };
            let separate = self.heads.iter().enumerate().all(|(n, &h)| {
                self.heads[n + 1..].iter().all(|&g| {
                    let (vh, vg) = (&self.verified[h], &self.verified[g]);
                    apart(segs[p], vh.1, vg.1) && apart(segs[k], vh.2, vg.2)
                })
            });
            if !separate {
                continue;
            }
            // The partner camera may see the edge in fragments (its contrast changes with
            // what is behind it): every confirmed fragment on a head's 3D line, over a part
            // of `a` no better one took, is a piece of the 3D segment (the door pattern merges
            // collinear pieces). Abutting fragments share their end pixels: an overlap within
            // the two ends' along-line uncertainty is no overlap (vision-eval: requiring none
            // lost a jamb's upper half whose fragment overlapped the lower one by a pixel,
            // and with it the door, in one view of pillar-hall and one of side-wall-door).
            // Camera 0's edge then belongs to one of them at most, or is a mixture (a pillar's
            // outline and a jamb a pixel apart make one image edge): each is triangulated from
            // its own two edges.
            let shared = self.heads.len() > 1;
            let pk = [p.min(k), p.max(k)];
            let abut = (2.0 * self.endpoint_var).sqrt();
            for n in 0..self.heads.len() {
                let (score, ib, ic, best, _) = self.verified[self.heads[n]];
                self.taken.clear();
                for &(s, jb, jc, other, consistent) in &self.verified {
                    let first = jb == ib && jc == ic;
                    let piece = first || (consistent && other.on_line_of(&best));
                    if !piece {
                        continue;
                    }
                    let free = self
                        .taken
                        .iter()
                        .all(|&(t0, t1)| other.t1 <= t0 + abut || other.t0 >= t1 - abut);
                    if !free {
                        continue;
                    }
                    let mut idx = [0usize; RIG_CAMERAS];
                    idx[0] = ia;
                    idx[p] = jb;
                    idx[k] = jc;
                    // Another segment of camera 0 may have found the same two edges.
                    let known = shared
                        && self.out.iter().any(|o| {
                            o.pair == pk && pk.iter().all(|&c| o.image_segments[c] == idx[c])
                        });
                    if known {
                        continue;
                    }
                    self.taken.push((other.t0, other.t1));
                    let s3 = if shared {
                        self.two_view(segs, idx, pk, s.max(score))
                    } else {
                        self.reconstruct(segs, idx, s.max(score))
                    };
                    if let Some(s3) = s3 {
                        self.out.push(s3);
                    }
                }
            }
        }
        self.match_occluded(segs, cos_verify);
        &self.out
    }

    /// Step 6: edges that one camera sees only where a nearer edge hides them. A jamb just
    /// behind a pillar's outline in one camera leaves that camera a single image edge, which
    /// the pillar's triple takes; the jamb's own edges in the two other cameras then have no
    /// third view to verify them. A pair of unused segments of those two cameras is accepted
    /// when the hidden camera shows why it cannot see it: a trinocular 3D segment nearer to
    /// that camera by `OCCLUSION_GAP_M`, whose image edge there spans `min_overlap` of the
    /// pair's projection, lies beside the pair's edge on the same side in both seeing cameras
    /// (clear of it by `verify_distance_px`) and, in the hidden one, on the other side or
    /// along it. The near edge shifts more between cameras than the far one (parallax), so
    /// the far edge slides behind it; an edge in front of the occluder's outline, or on the
    /// same side in all three cameras, is not explained. The edges must run the same way in
    /// the image (`verify_angle_deg`, which includes the gradient's polarity, as every match
    /// does). Among the pairings of the first segment that are so explained, all must lie on
    /// one 3D line (pairings without an explanation do not count); segments are taken in
    /// order, the first to be explained keeps its partner. The 3D segment is triangulated
    /// from the pair alone, with the pair's covariance, and names the occluder's edge in the
    /// hidden camera.
    fn match_occluded(&mut self, segs: [&[Segment2]; RIG_CAMERAS], cos_verify: f64) {
        let trinocular = self.out.len();
        for (u, s) in self.used.iter_mut().zip(segs) {
            u.clear();
            u.resize(s.len(), false);
        }
        for s in &self.out {
            for (c, u) in self.used.iter_mut().enumerate() {
                if let Some(u) = u.get_mut(s.image_segments[c]) {
                    *u = true;
                }
            }
        }
        for hidden in 0..RIG_CAMERAS {
            let [x, y] = match hidden {
                0 => [1, 2],
                1 => [0, 2],
                _ => [0, 1],
            };
            let e = self.frames[x][y].e;
            for (ix, sx) in segs[x].iter().enumerate() {
                let px = &self.planes[x][ix];
                if self.used[x][ix] || px.normal.dot(&e).abs() < self.cfg.min_transversality {
                    continue;
                }
                self.verified.clear();
                for (iy, sy) in segs[y].iter().enumerate() {
                    let py = &self.planes[y][iy];
                    if self.used[y][iy] || !epipolar_overlap(px.psi[y], py.psi[x]) {
                        continue;
                    }
                    let Some(pair) = self.pair(x, sx, px, y, sy, py) else {
                        continue;
                    };
                    let hider = (0..trinocular).find_map(|o| {
                        self.hidden_behind(&pair, hidden, (x, sx), (y, sy), o, segs, cos_verify)
                    });
                    if let Some((offset, ic)) = hider {
                        self.verified.push((offset, iy, ic, pair, true));
                    }
                }
                let Some(&(offset, iy, ic, best, _)) =
                    self.verified.iter().min_by(|a, b| a.0.total_cmp(&b.0))
                else {
                    continue;
                };
                if !self.verified.iter().all(|v| v.3.on_line_of(&best)) {
                    continue;
                }
                let mut idx = [0; RIG_CAMERAS];
                idx[x] = ix;
                idx[y] = iy;
                idx[hidden] = ic;
                if let Some(s3) = self.two_view(segs, idx, [x, y], offset) {
                    self.used[x][ix] = true;
                    self.used[y][iy] = true;
                    self.out.push(s3);
                }
            }
        }
    }

    /// Whether the trinocular 3D segment `self.out[o]` hides `pair` (from `sx` of camera `x`
    /// and `sy` of `y`) from camera `hidden`, as [`Self::match_occluded`] explains:
    /// `(how far behind the occluder's edge the pair projects, px; that edge's index)`.
    #[allow(clippy::too_many_arguments)]
    fn hidden_behind(
        &self,
        pair: &Pairing,
        hidden: usize,
        (x, sx): (usize, &Segment2),
        (y, sy): (usize, &Segment2),
        o: usize,
        segs: [&[Segment2]; RIG_CAMERAS],
        cos_verify: f64,
    ) -> Option<(f64, usize)> {
        let occluder = &self.out[o];
        let cam = &self.cameras[hidden];
        let depth = |s: &Vector3<f64>, e: &Vector3<f64>| (0.5 * (s + e) - cam.position).norm();
        if depth(&occluder.start, &occluder.end) + OCCLUSION_GAP_M > depth(&pair.start, &pair.end) {
            return None;
        }
        let edge = |c: usize| segs[c].get(occluder.image_segments[c]);
        let (ex, ey, eh) = (edge(x)?, edge(y)?, edge(hidden)?);
        // The side of the occluder's edge the pair's edge is seen on, in both seeing cameras.
        let clear = self.cfg.verify_distance_px;
        let side = |e: &Segment2, s: &Segment2| {
            let d = e.signed_distance(&s.centre);
            (d.abs() > clear && e.direction.dot(&s.direction) >= cos_verify).then(|| d.signum())
        };
        let seen = side(ex, sx)?;
        if side(ey, sy)? != seen {
            return None;
        }
        let q0 = cam.project(&pair.start)?;
        let q1 = cam.project(&pair.end)?;
        let len = (q1 - q0).norm();
        if len < 3.0 || eh.direction.dot(&((q1 - q0) / len)) < cos_verify {
            return None;
        }
        let u = (q1 - q0) / len;
        let (s0, s1) = ((eh.start() - q0).dot(&u), (eh.end() - q0).dot(&u));
        let (o0, o1) = (s0.min(s1).max(0.0), s0.max(s1).min(len));
        if o1 - o0 < self.cfg.min_overlap * len {
            return None;
        }
        let behind = [o0, o1].map(|t| -seen * eh.signed_distance(&(q0 + u * t)));
        behind
            .iter()
            .all(|&b| b >= -clear)
            .then(|| (behind[0].min(behind[1]), occluder.image_segments[hidden]))
    }

    fn prepare(&mut self, cam: usize, segs: &[Segment2]) {
        let c = &self.cameras[cam];
        self.planes[cam].clear();
        for b in self.bins[cam].iter_mut() {
            b.clear();
        }
        for (i, s) in segs.iter().enumerate() {
            let (p, q) = (s.start(), s.end());
            let (rs, re) = (c.ray(p.x, p.y), c.ray(q.x, q.y));
            let normal = rs.cross(&re).normalize();
            let mut psi = [[0.0; 2]; RIG_CAMERAS];
            for (j, iv) in psi.iter_mut().enumerate() {
                if j != cam {
                    let f = &self.frames[cam][j];
                    let (x, y) = (f.psi(&rs), f.psi(&re));
                    *iv = [x.min(y), x.max(y)];
                }
            }
            self.planes[cam].push(Plane { normal, psi });
            self.bins[cam][angle_bin(&s.direction)].push(i as u32);
        }
    }

    /// Triangulates segment `sx` of camera `x` with `sy` of camera `y`: the common extent, in
    /// `sx`'s line coordinate, and its endpoints on `sy`'s plane.
    fn pair(
        &self,
        x: usize,
        sx: &Segment2,
        px: &Plane,
        y: usize,
        sy: &Segment2,
        py: &Plane,
    ) -> Option<Pairing> {
        let (cx, cy) = (&self.cameras[x], &self.cameras[y]);
        let (dmin, dmax) = (self.cfg.min_depth_m, self.cfg.max_depth_m);
        // sy's endpoints transferred onto sx's line.
        let along_x = |uv: Vector2<f64>| -> Option<f64> {
            let (p, l) = ray_plane(&cy.position, &cy.ray(uv.x, uv.y), &cx.position, &px.normal)?;
            if !(dmin..=dmax).contains(&l) {
                return None;
            }
            Some(sx.along(&cx.project(&p)?))
        };
        let (ts, te) = (along_x(sy.start())?, along_x(sy.end())?);
        if te <= ts {
            return None;
        }
        let (t0, t1) = (sx.t_start.max(ts), sx.t_end.min(te));
        let shorter = sx.length().min(te - ts);
        if t1 - t0 < self.cfg.min_overlap * shorter {
            return None;
        }
        let on_y = |t: f64| -> Option<Vector3<f64>> {
            let uv = sx.point(t);
            let (p, l) = ray_plane(&cx.position, &cx.ray(uv.x, uv.y), &cy.position, &py.normal)?;
            (dmin..=dmax).contains(&l).then_some(p)
        };
        Some(Pairing {
            start: on_y(t0)?,
            end: on_y(t1)?,
            t0,
            t1,
        })
    }

    /// Whether segment `c` of camera `k` lies on the projection of `pair` (from segment `a` of
    /// camera 0 and `b` of camera `p`) within the chi-square gate of the three lines'
    /// perpendicular uncertainty, at both ends of the projection (see [`ThirdView`] for how
    /// `a`'s and `b`'s uncertainty moves the projected line).
    fn consistent(
        &self,
        pair: &Pairing,
        (a, p, b): (&Segment2, usize, &Segment2),
        (k, c): (usize, &Segment2),
    ) -> bool {
        let Some(view) = self.third_view(pair, (0, a), (p, b), (k, c)) else {
            return false;
        };
        let (va, vb, vc) = (line_variance(a), line_variance(b), line_variance(c));
        (0..2).all(|i| {
            let (r, cx, cy) = (view.residual[i], view.cx[i], view.cy[i]);
            let var = cx * cx * va + cy * cy * vb + vc + VERIFY_MODEL_SIGMA_PX.powi(2);
            r * r <= VERIFY_CHI2_1 * var
        })
    }

    /// How the third camera `z` (segment `sz`) sees `pair`, triangulated from `sx` of camera
    /// `x` and `sy` of `y`: see [`ThirdView`].
    fn third_view(
        &self,
        pair: &Pairing,
        (x, sx): (usize, &Segment2),
        (y, sy): (usize, &Segment2),
        (z, sz): (usize, &Segment2),
    ) -> Option<ThirdView> {
        let cam = &self.cameras[z];
        let distances = |q: &Pairing| -> Option<[f64; 2]> {
            let d = |p: &Vector3<f64>| cam.project(p).map(|uv| sz.signed_distance(&uv));
            Some([d(&q.start)?, d(&q.end)?])
        };
        let plane = |c: usize, s: &Segment2| Plane {
            normal: plane_normal(&self.cameras[c], s, LineParams::default()),
            psi: [[0.0; 2]; RIG_CAMERAS],
        };
        let moved = |s: &Segment2| Segment2 {
            centre: s.centre + s.normal(),
            ..*s
        };
        let (x1, y1) = (moved(sx), moved(sy));
        let r = distances(pair)?;
        let rx = distances(&self.pair(x, &x1, &plane(x, &x1), y, sy, &plane(y, sy))?)?;
        let ry = distances(&self.pair(x, sx, &plane(x, sx), y, &y1, &plane(y, &y1))?)?;
        Some(ThirdView {
            residual: r,
            cx: std::array::from_fn(|i| rx[i] - r[i]),
            cy: std::array::from_fn(|i| ry[i] - r[i]),
        })
    }

    /// The best segment of camera `k` along the projection of `pair`: `(residual px, index)`.
    fn verify(
        &self,
        pair: &Pairing,
        k: usize,
        segs: &[Segment2],
        cos_verify: f64,
    ) -> Option<(f64, usize)> {
        let cam = &self.cameras[k];
        let q0 = cam.project(&pair.start)?;
        let q1 = cam.project(&pair.end)?;
        let len = (q1 - q0).norm();
        if len < 3.0 {
            return None;
        }
        let u = (q1 - q0) / len;
        let bin = angle_bin(&u);
        let reach = bin_reach(self.cfg.verify_angle_deg);
        let mut best: Option<(f64, usize)> = None;
        for db in 0..=2 * reach {
            for &ic in &self.bins[k][(bin + ANGLE_BINS - reach + db) % ANGLE_BINS] {
                let c = &segs[ic as usize];
                if c.direction.dot(&u) < cos_verify {
                    continue;
                }
                let s0 = (c.start() - q0).dot(&u);
                let s1 = (c.end() - q0).dot(&u);
                let (o0, o1) = (s0.max(0.0), s1.min(len));
                if o1 - o0 < self.cfg.min_overlap * c.length().min(len) {
                    continue;
                }
                let d0 = c.signed_distance(&(q0 + u * o0)).abs();
                let d1 = c.signed_distance(&(q0 + u * o1)).abs();
                let score = d0.max(d1);
                if score <= self.cfg.verify_distance_px && best.is_none_or(|(s, _)| score < s) {
                    best = Some((score, ic as usize));
                }
            }
        }
        best
    }

    /// Triangulates segments `idx` of the two cameras `[x, y]` alone, with the pair's
    /// covariance (the third camera's segment is named, not used); none when either plane is
    /// within `min_transversality` of the pair's baseline.
    fn two_view(
        &self,
        segs: [&[Segment2]; RIG_CAMERAS],
        idx: [usize; RIG_CAMERAS],
        [x, y]: [usize; 2],
        residual: f64,
    ) -> Option<Segment3> {
        let e = self.frames[x][y].e;
        let transverse = [x, y]
            .iter()
            .all(|&c| self.planes[c][idx[c]].normal.dot(&e).abs() >= self.cfg.min_transversality);
        if !transverse {
            return None;
        }
        let (sx, sy) = (&segs[x][idx[x]], &segs[y][idx[y]]);
        let pair = self.pair(
            x,
            sx,
            &self.planes[x][idx[x]],
            y,
            sy,
            &self.planes[y][idx[y]],
        )?;
        Some(Segment3 {
            start: pair.start,
            end: pair.end,
            covariance: self.covariance(x, sx, y, sy, pair.t0, pair.t1)?,
            image_segments: idx,
            pair: [x, y],
            verify_residual_px: residual,
        })
    }

    /// Triangulates a verified triple with its most transverse pair, with covariance.
    fn reconstruct(
        &self,
        segs: [&[Segment2]; RIG_CAMERAS],
        idx: [usize; RIG_CAMERAS],
        residual: f64,
    ) -> Option<Segment3> {
        let plane = |c: usize| &self.planes[c][idx[c]];
        let transversality = |x: usize, y: usize| {
            let e = self.frames[x][y].e;
            plane(x)
                .normal
                .dot(&e)
                .abs()
                .min(plane(y).normal.dot(&e).abs())
        };
        let [x, y] = [[0, 1], [0, 2], [1, 2]]
            .into_iter()
            .max_by(|a, b| transversality(a[0], a[1]).total_cmp(&transversality(b[0], b[1])))?;
        let (sx, sy) = (&segs[x][idx[x]], &segs[y][idx[y]]);
        let pair = self.pair(x, sx, plane(x), y, sy, plane(y))?;
        let z = RIG_CAMERAS - x - y;
        let excess = self.excess_variance(&pair, (x, sx), (y, sy), (z, &segs[z][idx[z]]));
        let mut covariance = self.covariance(x, sx, y, sy, pair.t0, pair.t1)?;
        if let Some(extra) = excess.and_then(|e| self.excess_covariance(x, sx, y, sy, &pair, e)) {
            covariance += extra;
        }
        Some(Segment3 {
            start: pair.start,
            end: pair.end,
            covariance,
            image_segments: idx,
            pair: [x, y],
            verify_residual_px: residual,
        })
    }

    /// The per-camera line error the third camera `z` shows beyond the line fits, px^2, at
    /// the two ends of `pair` (triangulated from `sx` of camera `x` and `sy` of `y`).
    ///
    /// The line fits' variances describe pixel noise only; a fit pulled by what lies beside
    /// the edge (a background edge seen next to a jamb through the door, different in each
    /// camera by parallax; part of a neighbouring edge's step) is off by more, and the pair
    /// alone cannot see it. The third camera can: its residual `r` from the pair's projection
    /// has, with an independent extra error of variance `s^2` in each camera, the variance
    /// `V0 + (1 + cx^2 + cy^2) s^2`, where `V0` is the line fits' part and `cx`, `cy` how much a
    /// pixel across line `x` (`y`) moves the projection ([`ThirdView`]). The
    /// moment estimate `s^2 = (r^2 - V0) / (1 + cx^2 + cy^2)` is taken when `r` is
    /// significantly beyond the fits (`r^2 > EXCESS_CHI2_1 V0`; zero otherwise, when the three
    /// lines agree within their noise), and when one camera is off by `b` it gives the pair's
    /// lines an error that covers it (the midway camera sees `b / 2`: `s^2 = b^2 / 6`, so
    /// the pair's disparity variance `2 s^2` holds `b^2` at 1.7 sigma). Which camera is off
    /// cannot be told from one residual, so both lines of the pair get it.
    fn excess_variance(
        &self,
        pair: &Pairing,
        (x, sx): (usize, &Segment2),
        (y, sy): (usize, &Segment2),
        (z, sz): (usize, &Segment2),
    ) -> Option<[f64; 2]> {
        let view = self.third_view(pair, (x, sx), (y, sy), (z, sz))?;
        let scale = self.covariance_scale;
        let (vx, vy, vz) = (line_variance(sx), line_variance(sy), line_variance(sz));
        Some(std::array::from_fn(|i| {
            let (r, cx, cy) = (view.residual[i], view.cx[i], view.cy[i]);
            let v0 = scale * (cx * cx * vx + cy * cy * vy + vz);
            if r * r <= EXCESS_CHI2_1 * v0 {
                return 0.0;
            }
            (r * r - v0) / (1.0 + cx * cx + cy * cy)
        }))
    }

    /// The endpoints' covariance from an extra error of variance `excess[i]` across both
    /// lines at the ends `pair.t0`, `pair.t1` (independent ends, independent lines).
    fn excess_covariance(
        &self,
        x: usize,
        sx: &Segment2,
        y: usize,
        sy: &Segment2,
        pair: &Pairing,
        excess: [f64; 2],
    ) -> Option<Matrix6> {
        if excess.iter().all(|&v| v <= 0.0) {
            return None;
        }
        let (t0, t1) = (pair.t0, pair.t1);
        // The pair's ends in each line's own coordinate.
        let on = |c: usize, s: &Segment2| -> Option<[f64; 2]> {
            let cam = &self.cameras[c];
            Some([
                s.along(&cam.project(&pair.start)?),
                s.along(&cam.project(&pair.end)?),
            ])
        };
        let mut c = Matrix6::zeros();
        for (ends, (i_off, i_ang)) in [(on(x, sx)?, (0, 1)), (on(y, sy)?, (4, 5))] {
            let [a, b] = ends;
            let span = b - a;
            if span.abs() < 1.0 {
                return None;
            }
            // Shifts `d0` at `a` and `d1` at `b` across the line are the perturbation
            // `offset + t angle` of the line through both shifted ends.
            let per_end = [(b / span, -1.0 / span), (-a / span, 1.0 / span)];
            for (e, &(off, ang)) in per_end.iter().enumerate() {
                if excess[e] <= 0.0 {
                    continue;
                }
                let h = 1e-3;
                let mut qp = SVector::<f64, 6>::zeros();
                qp[i_off] = off * h;
                qp[i_ang] = ang * h;
                let plus = self.endpoints(x, sx, y, sy, t0, t1, &qp)?;
                let minus = self.endpoints(x, sx, y, sy, t0, t1, &(-qp))?;
                let j = (plus - minus) / (2.0 * h);
                c += j * j.transpose() * excess[e];
            }
        }
        c.iter().all(|v| v.is_finite()).then_some(c)
    }

    /// The endpoints as a function of the six uncertain parameters
    /// `(offset_x, angle_x, dt0, dt1, offset_y, angle_y)`.
    #[allow(clippy::too_many_arguments)]
    fn endpoints(
        &self,
        x: usize,
        sx: &Segment2,
        y: usize,
        sy: &Segment2,
        t0: f64,
        t1: f64,
        q: &SVector<f64, 6>,
    ) -> Option<SVector<f64, 6>> {
        let (cx, cy) = (&self.cameras[x], &self.cameras[y]);
        let lx = LineParams {
            offset: q[0],
            angle: q[1],
        };
        let ly = LineParams {
            offset: q[4],
            angle: q[5],
        };
        let ny = plane_normal(cy, sy, ly);
        let at = |t: f64| -> Option<Vector3<f64>> {
            let uv = line_point(sx, lx, t);
            Some(ray_plane(&cx.position, &cx.ray(uv.x, uv.y), &cy.position, &ny)?.0)
        };
        let (a, b) = (at(t0 + q[2])?, at(t1 + q[3])?);
        Some(SVector::<f64, 6>::new(a.x, a.y, a.z, b.x, b.y, b.z))
    }

    fn covariance(
        &self,
        x: usize,
        sx: &Segment2,
        y: usize,
        sy: &Segment2,
        t0: f64,
        t1: f64,
    ) -> Option<Matrix6> {
        let steps = [1e-3, 1e-5, 1e-3, 1e-3, 1e-3, 1e-5];
        let var = [
            sx.var_offset,
            sx.var_angle,
            self.endpoint_var,
            self.endpoint_var,
            sy.var_offset,
            sy.var_angle,
        ];
        let mut jac = Matrix6::zeros();
        for (i, h) in steps.iter().enumerate() {
            let mut qp = SVector::<f64, 6>::zeros();
            qp[i] = *h;
            let plus = self.endpoints(x, sx, y, sy, t0, t1, &qp)?;
            let minus = self.endpoints(x, sx, y, sy, t0, t1, &(-qp))?;
            jac.set_column(i, &((plus - minus) / (2.0 * h)));
        }
        let q = Matrix6::from_diagonal(&SVector::<f64, 6>::from(var)) * self.covariance_scale;
        let c = jac * q * jac.transpose();
        c.iter().all(|v| v.is_finite()).then_some(c)
    }
}

/// Triangulates one image segment in each of two cameras with covariance, as the matcher does
/// for a verified triple (for tests and tools that already know the correspondence).
pub fn triangulate_pair(
    rig: &Rig,
    cfg: &MatchingConfig,
    endpoint_sigma_px: f64,
    x: usize,
    sx: &Segment2,
    y: usize,
    sy: &Segment2,
) -> Option<Segment3> {
    let m = TrinocularMatcher::new(rig, cfg, endpoint_sigma_px, 1.0);
    let plane = |c: usize, s: &Segment2| Plane {
        normal: plane_normal(&rig.cameras[c], s, LineParams::default()),
        psi: [[0.0; 2]; RIG_CAMERAS],
    };
    let pair = m.pair(x, sx, &plane(x, sx), y, sy, &plane(y, sy))?;
    let covariance = m.covariance(x, sx, y, sy, pair.t0, pair.t1)?;
    Some(Segment3 {
        start: pair.start,
        end: pair.end,
        covariance,
        image_segments: [usize::MAX; RIG_CAMERAS],
        pair: [x, y],
        verify_residual_px: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every direction within `verify_angle_deg` of another lies in the bins `verify` searches
    /// (up to the 45 degrees the config allows, not only the 10 of the neighbouring bins).
    #[test]
    fn the_searched_bins_hold_every_direction_within_the_verify_angle() {
        let dir = |deg: f64| Vector2::new(deg.to_radians().cos(), deg.to_radians().sin());
        for angle in [1.0, 3.0, 9.9, 10.0, 12.0, 25.0, 44.9] {
            let reach = bin_reach(angle) as i64;
            for step in 0..3600 {
                let theta = step as f64 * 0.1 + 0.05;
                let own = angle_bin(&dir(theta)) as i64;
                for off in [-angle, -0.5 * angle, 0.5 * angle, angle] {
                    let other = angle_bin(&dir(theta + off)) as i64;
                    let d = (other - own).rem_euclid(ANGLE_BINS as i64);
                    let d = d.min(ANGLE_BINS as i64 - d);
                    assert!(d <= reach, "{angle} deg at {theta}: bin {other} vs {own}");
                }
            }
        }
    }
}
