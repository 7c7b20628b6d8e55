//! Line segments in one gray image: LSD-style detection (gradient, pseudo-ordering, region
//! growing, rectangle, a-contrario validation) followed by a sub-pixel refit of each line from
//! intensity profiles across the edge, with the line's covariance from the pixel noise.
//!
//! Differences from LSD as published, and why:
//! - 3x3 Sobel gradient (normalised by 8) at the pixel centre instead of LSD's 2x2 mask and
//!   its 0.8 Gaussian sub-sampling: the images are already blurred (~0.7 px) and the Sobel
//!   mask has 2.3 times LSD's signal-to-noise ratio, which weak (15 gray level) door edges need.
//! - No atan2 per pixel: the angle test is a dot product of unit gradients.
//! - Refinement of low-density regions is one re-growth with half the tolerance, then LSD's
//!   region-radius reduction; LSD's rectangle improvement by NFA is left out.
//! - Before that, a region is narrowed to one edge from its gradient magnitude across it
//!   (`narrow_to_edge`): two parallel edges of one polarity a few pixels apart (a door
//!   casing's two edges far away) are split at the valley between them, and stray pixels at
//!   the flanks (a weak parallel edge beside a strong one) are dropped, when what remains is
//!   straight. LSD keeps such regions whole: too sparse for its density test, they were lost or
//!   cut into fragments, or fitted as one line between the edges.
//! - The refit's profile window ends, on either side, in the gap before a neighbouring edge's
//!   step when the gradient across the line rises again significantly there
//!   (`CrossProfile::window_sides`): the weaker of two parallel edges 3-5 px apart (a casing's outer edge
//!   beside the opening's) was fitted up to 2 px towards the stronger.
//! - The line itself is not LSD's rectangle axis but the weighted least-squares fit described
//!   at [`SegmentDetector`], which is what the 3D reconstruction's accuracy rests on.

use crate::config::SegmentConfig;
use crate::nfa;
use nalgebra::Vector2;

/// A line segment in one image, pixel coordinates (`u` right, `v` down, pixel centres at
/// integers).
///
/// The segment is oriented: the image gets brighter along [`Segment2::normal`], which is
/// `direction` turned by +90 degrees (`(-d.y, d.x)`). The same 3D edge therefore has the same
/// orientation in every camera of the rig (unless its background changes between views).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment2 {
    /// A point of the fitted line: the weighted centre of the fit's samples.
    pub centre: Vector2<f64>,
    /// Unit direction of the line.
    pub direction: Vector2<f64>,
    /// Extent along `direction` from `centre`, `t_start < t_end`, px.
    pub t_start: f64,
    pub t_end: f64,
    /// Variance of the line's perpendicular position at `centre`, px^2.
    pub var_offset: f64,
    /// Variance of the line's angle, rad^2 (uncorrelated with the offset at `centre`).
    pub var_angle: f64,
    /// Mean gray-level step across the edge.
    pub contrast: f64,
    /// `log10` of the a-contrario number of false alarms (negative: meaningful).
    pub log10_nfa: f64,
}

impl Segment2 {
    /// Unit normal, towards the bright side.
    pub fn normal(&self) -> Vector2<f64> {
        Vector2::new(-self.direction.y, self.direction.x)
    }

    /// The point at `t` along the line.
    pub fn point(&self, t: f64) -> Vector2<f64> {
        self.centre + self.direction * t
    }

    pub fn start(&self) -> Vector2<f64> {
        self.point(self.t_start)
    }

    pub fn end(&self) -> Vector2<f64> {
        self.point(self.t_end)
    }

    pub fn length(&self) -> f64 {
        self.t_end - self.t_start
    }

    /// Variance of the line's perpendicular position at `t`, px^2.
    pub fn perpendicular_variance(&self, t: f64) -> f64 {
        self.var_offset + t * t * self.var_angle
    }

    /// Signed distance of `p` from the line, positive on the bright side.
    pub fn signed_distance(&self, p: &Vector2<f64>) -> f64 {
        (p - self.centre).dot(&self.normal())
    }

    /// Position of the orthogonal projection of `p` along the line.
    pub fn along(&self, p: &Vector2<f64>) -> f64 {
        (p - self.centre).dot(&self.direction)
    }
}

const UNUSED: u8 = 0;
const USED: u8 = 1;
const NOT_DEFINED: u8 = 2;
const ORDER_BINS: usize = 1024;
/// A region is two parallel edges when the gradient magnitude across it dips below this
/// fraction of the lower of the peaks on both sides ([`SegmentDetector::narrow_to_edge`];
/// one blurred edge has a single peak) ...
const DOUBLE_EDGE_VALLEY: f64 = 0.6;
/// ... and the lower peak is at least this fraction of the higher (a weaker one is a skirt).
const DOUBLE_EDGE_MIN_PEAK: f64 = 0.2;
/// Outer bins of that profile carrying less than this fraction of its peak are stray pixels.
const STRAY_BIN: f64 = 0.1;
/// A narrowed region must be straight: the across-centroids of this many parts of its length
/// within this distance of their line, px.
const STRAIGHT_PARTS: usize = 8;
const STRAIGHT_PX: f64 = 0.3;
/// The largest profile half-window `J` (`fit_half_window_px` is validated to 4 at most).
const MAX_FIT_HALF: i64 = 5;

/// Detects [`Segment2`]s in images of one size; owns its buffers, so repeated calls do not
/// allocate once the buffers have grown.
///
/// Sub-pixel fit: the line is parametrised along the image axis closest to it (`m`: rows for
/// a steep line, columns otherwise) and each row (column) gives one sample of its position
/// `b` across. The sample is the centroid of the pixel differences of the `2J + 1` pixels
/// centred on the pixel nearest to the current line (`J = fit_half_window_px + 1`):
/// `b = b_c + sum (j + 1/2) (I[j+1] - I[j]) / (I[J] - I[-J])`. It uses exact pixel values
/// (no interpolation, hence no sub-pixel phase bias) and is linear in them up to the
/// normalisation, so its variance follows from the pixel noise `sigma` exactly to first order;
/// different rows use different pixels, so for white noise the samples are independent. A
/// weighted least-squares line through the samples (outliers beyond 4 sigma dropped, 3
/// re-centrings) gives the line and its offset and angle variances, scaled by the fit's
/// reduced chi-square when it exceeds one (texture, clutter) and by [`PROFILE_CORRELATION`].
/// Profiles of less contrast than `min_profile_contrast_sigmas` (the edge's background
/// changes) are left out. The margin of `J` pixels at both ends keeps corners out. Next to
/// another edge the window is cut short on that side, to `[-J_l, J_r]`
/// (`CrossProfile::window_sides`); the same centroid and variance hold with the window's ends
/// in place of `-J` and `J`. Where the centroid and the gradient's peak disagree (an
/// asymmetric step, `SKEW_MIN_PX`), their difference is added to the offset's variance, and
/// where they disagree differently on the line's two halves (`SKEW_HALF_MIN_ROWS`), the lean
/// that makes is added to the angle's, and half the halves' difference to the offset's.
#[derive(Debug, Clone)]
pub struct SegmentDetector {
    width: usize,
    height: usize,
    cfg: SegmentConfig,
    noise_sigma: f64,
    log10_tests: f64,
    gx: Vec<f32>,
    gy: Vec<f32>,
    mag: Vec<f32>,
    status: Vec<u8>,
    order: Vec<u32>,
    bins: Vec<u32>,
    region: Vec<u32>,
    samples: Vec<[f64; 4]>,
    /// Gradient magnitude across the current region, 1 px bins (double-edge test).
    profile: Vec<f64>,
    /// Profile half-window `J` of the current region's refit (smaller next to a parallel edge).
    fit_half: i64,
    segments: Vec<Segment2>,
}

/// Variance factor for correlated noise between neighbouring profiles (1 for white pixel
/// noise, which the renderer adds after the blur). The Monte-Carlo test
/// `line_fit_covariance_matches_the_spread` checks the fitted lines' spread against the
/// propagated standard deviation.
pub const PROFILE_CORRELATION: f64 = 1.0;

impl SegmentDetector {
    /// A detector for `width x height` images with noise `noise_sigma` gray levels. The
    /// configuration is expected to be validated ([`crate::VisionConfig::validate`]).
    pub fn new(width: usize, height: usize, cfg: &SegmentConfig, noise_sigma: f64) -> Self {
        let n = width * height;
        SegmentDetector {
            width,
            height,
            cfg: *cfg,
            noise_sigma,
            log10_tests: nfa::log10_tests(width, height),
            gx: vec![0.0; n],
            gy: vec![0.0; n],
            mag: vec![0.0; n],
            status: vec![NOT_DEFINED; n],
            order: Vec::with_capacity(n / 4),
            bins: vec![0; ORDER_BINS + 1],
            region: Vec::with_capacity(4096),
            samples: Vec::with_capacity(1024),
            profile: Vec::with_capacity(64),
            fit_half: i64::from(cfg.fit_half_window_px) + 1,
            segments: Vec::with_capacity(512),
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The segments of the last [`Self::detect`].
    pub fn segments(&self) -> &[Segment2] {
        &self.segments
    }

    /// Detects the segments of `image` (row-major, `width * height` bytes; a shorter image
    /// gives no segments). The longest `max_segments` are kept, longest first.
    pub fn detect(&mut self, image: &[u8]) -> &[Segment2] {
        self.segments.clear();
        if image.len() < self.width * self.height || self.width < 8 || self.height < 8 {
            return &self.segments;
        }
        let max_mag = self.gradient(image);
        self.pseudo_order(max_mag);
        let cos_tol = self.cfg.angle_tolerance_deg.to_radians().cos();
        for oi in 0..self.order.len() {
            let seed = self.order[oi] as usize;
            if self.status[seed] != UNUSED {
                continue;
            }
            if let Some(seg) = self.segment_from_seed(image, seed, cos_tol) {
                self.segments.push(seg);
            }
        }
        self.segments
            .sort_unstable_by(|a, b| b.length().total_cmp(&a.length()));
        self.segments.truncate(self.cfg.max_segments);
        &self.segments
    }

    /// Sobel gradient, the status map (border and weak pixels not defined); returns the largest
    /// magnitude.
    fn gradient(&mut self, image: &[u8]) -> f32 {
        let (w, h) = (self.width, self.height);
        let thr = self.cfg.gradient_threshold as f32;
        let mut max_mag = 0.0f32;
        self.status.fill(NOT_DEFINED);
        for y in 1..h - 1 {
            let rows = (&image[(y - 1) * w..y * w], &image[y * w..(y + 1) * w]);
            let below = &image[(y + 1) * w..(y + 2) * w];
            let (above, row) = rows;
            for x in 1..w - 1 {
                let p = |r: &[u8], i: usize| i32::from(r[i]);
                let gx = (p(above, x + 1) + 2 * p(row, x + 1) + p(below, x + 1))
                    - (p(above, x - 1) + 2 * p(row, x - 1) + p(below, x - 1));
                let gy = (p(below, x - 1) + 2 * p(below, x) + p(below, x + 1))
                    - (p(above, x - 1) + 2 * p(above, x) + p(above, x + 1));
                let (gx, gy) = (gx as f32 * 0.125, gy as f32 * 0.125);
                let m = (gx * gx + gy * gy).sqrt();
                let i = y * w + x;
                self.gx[i] = gx;
                self.gy[i] = gy;
                self.mag[i] = m;
                if m >= thr {
                    self.status[i] = UNUSED;
                    max_mag = max_mag.max(m);
                }
            }
        }
        max_mag
    }

    /// Seeds by decreasing gradient magnitude, bucket-sorted (LSD's pseudo-ordering).
    fn pseudo_order(&mut self, max_mag: f32) {
        self.bins.fill(0);
        self.order.clear();
        if max_mag <= 0.0 {
            return;
        }
        let scale = (ORDER_BINS as f32 - 1.0) / max_mag;
        let bin = |m: f32| ORDER_BINS - 1 - ((m * scale) as usize).min(ORDER_BINS - 1);
        for (i, &s) in self.status.iter().enumerate() {
            if s == UNUSED {
                self.bins[bin(self.mag[i]) + 1] += 1;
            }
        }
        for b in 1..=ORDER_BINS {
            self.bins[b] += self.bins[b - 1];
        }
        let total = self.bins[ORDER_BINS] as usize;
        self.order.resize(total, 0);
        for (i, &s) in self.status.iter().enumerate() {
            if s == UNUSED {
                let b = bin(self.mag[i]);
                self.order[self.bins[b] as usize] = i as u32;
                self.bins[b] += 1;
            }
        }
    }

    /// Unit gradient at pixel `i`.
    #[inline]
    fn unit(&self, i: usize) -> (f64, f64) {
        let m = f64::from(self.mag[i]);
        (f64::from(self.gx[i]) / m, f64::from(self.gy[i]) / m)
    }

    /// Region growing from `seed`: 8-connected pixels whose gradient is within the tolerance
    /// of the region's mean direction, which is updated as pixels join. Returns that direction.
    fn grow(&mut self, seed: usize, cos_tol: f64) -> (f64, f64) {
        let w = self.width;
        self.region.clear();
        self.region.push(seed as u32);
        self.status[seed] = USED;
        let (mut sx, mut sy) = self.unit(seed);
        let (mut dx, mut dy) = (sx, sy);
        let mut next = 0;
        while next < self.region.len() {
            let p = self.region[next] as usize;
            next += 1;
            for q in [
                p - w - 1,
                p - w,
                p - w + 1,
                p - 1,
                p + 1,
                p + w - 1,
                p + w,
                p + w + 1,
            ] {
                if self.status[q] != UNUSED {
                    continue;
                }
                let (ux, uy) = self.unit(q);
                if ux * dx + uy * dy >= cos_tol {
                    self.status[q] = USED;
                    self.region.push(q as u32);
                    sx += ux;
                    sy += uy;
                    let n = (sx * sx + sy * sy).sqrt();
                    (dx, dy) = (sx / n, sy / n);
                }
            }
        }
        (dx, dy)
    }

    /// The rectangle of the region: weighted centroid, principal axis (oriented so the
    /// gradient points to its left-hand normal), extents along and across it.
    fn rectangle(&self, grad: (f64, f64)) -> Rect {
        let w = self.width;
        let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for &p in &self.region {
            let p = p as usize;
            let m = f64::from(self.mag[p]);
            sw += m;
            sx += m * (p % w) as f64;
            sy += m * (p / w) as f64;
        }
        let (cx, cy) = (sx / sw, sy / sw);
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        for &p in &self.region {
            let p = p as usize;
            let m = f64::from(self.mag[p]);
            let (x, y) = ((p % w) as f64 - cx, (p / w) as f64 - cy);
            a += m * x * x;
            b += m * x * y;
            c += m * y * y;
        }
        let theta = 0.5 * (2.0 * b).atan2(a - c);
        let (mut ux, mut uy) = (theta.cos(), theta.sin());
        // direction = gradient turned by -90 degrees: (g.y, -g.x)
        if ux * grad.1 - uy * grad.0 < 0.0 {
            ux = -ux;
            uy = -uy;
        }
        let (nx, ny) = (-uy, ux);
        let (mut l0, mut l1, mut w0, mut w1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &p in &self.region {
            let p = p as usize;
            let (x, y) = ((p % w) as f64 - cx, (p / w) as f64 - cy);
            let l = x * ux + y * uy;
            let q = x * nx + y * ny;
            l0 = l0.min(l);
            l1 = l1.max(l);
            w0 = w0.min(q);
            w1 = w1.max(q);
        }
        Rect {
            centre: Vector2::new(cx, cy),
            direction: Vector2::new(ux, uy),
            l0,
            l1,
            w0,
            w1,
        }
    }

    /// `log10 NFA` of a rectangle: pixels sampled on its unit grid, aligned when defined and
    /// within the tolerance of its normal.
    fn log10_nfa(&self, r: &Rect, cos_tol: f64) -> f64 {
        let n_rect = Vector2::new(-r.direction.y, r.direction.x);
        let (mut n, mut k) = (0u32, 0u32);
        let steps_l = (r.l1 - r.l0).round() as i32;
        let steps_w = (r.w1 - r.w0).round() as i32;
        for i in 0..=steps_l {
            for j in 0..=steps_w {
                let p =
                    r.centre + r.direction * (r.l0 + f64::from(i)) + n_rect * (r.w0 + f64::from(j));
                let (x, y) = (p.x.round(), p.y.round());
                if x < 0.0 || y < 0.0 || x >= self.width as f64 || y >= self.height as f64 {
                    continue;
                }
                n += 1;
                let q = y as usize * self.width + x as usize;
                if self.status[q] != NOT_DEFINED {
                    let (ux, uy) = self.unit(q);
                    if ux * n_rect.x + uy * n_rect.y >= cos_tol {
                        k += 1;
                    }
                }
            }
        }
        let p = self.cfg.angle_tolerance_deg / 180.0;
        self.log10_tests + nfa::log10_binomial_tail(n, k, p)
    }

    /// Narrows a region to one edge, from the gradient magnitude summed across it (1 px bins
    /// along the rectangle's normal). Returns `None` when the region is kept as it is, else
    /// `Some(valley)`: the pixels given up are released (they can seed other segments) and
    /// `valley` is the distance from the kept edge's peak to the valley that split it off a
    /// parallel edge, px (`None` when only stray pixels were dropped).
    ///
    /// - Two parallel edges of the same polarity a few pixels apart (a door casing's outer edge
    ///   beside the opening's, 3-5 px apart at 5-7 m) grow into one region: their gradient
    ///   directions agree, so neither the tolerance nor the radius refinement separates them;
    ///   the region is too sparse for the density test (lost, or kept in fragments) or, dense
    ///   enough, fitted between the two edges. Across the region the magnitude then has two
    ///   peaks: when the valley between them is below `DOUBLE_EDGE_VALLEY` of the lower peak,
    ///   the seed's side is kept.
    /// - A weak parallel edge or texture beside a strong edge adds a few stray pixels just above
    ///   the gradient threshold: they widen the rectangle enough to fail the density test, and
    ///   the radius refinement then cuts the strong edge into fragments (a 1.5 m jamb edge into
    ///   20-80 px pieces, which the cameras break at different places). Outer bins below
    ///   `STRAY_BIN` of the peak are dropped.
    fn narrow_to_edge(&mut self, seed: usize, rect: &Rect) -> Option<Option<f64>> {
        let w = self.width;
        let n = Vector2::new(-rect.direction.y, rect.direction.x);
        let across = |p: usize| {
            let (x, y) = (
                (p % w) as f64 - rect.centre.x,
                (p / w) as f64 - rect.centre.y,
            );
            x * n.x + y * n.y
        };
        let bins = ((rect.w1 - rect.w0).round() as usize) + 1;
        if bins < 3 {
            return None;
        }
        let bin = |q: f64| ((q - rect.w0).round().max(0.0) as usize).min(bins - 1);
        self.profile.clear();
        self.profile.resize(bins, 0.0);
        for &p in &self.region {
            let p = p as usize;
            self.profile[bin(across(p))] += f64::from(self.mag[p]);
        }
        let prof = &self.profile;
        let seed_bin = bin(across(seed));
        let (mut lo, mut hi) = (0, bins - 1);
        // The deepest valley relative to the lower of the peaks on its two sides.
        let mut valley: Option<(f64, usize)> = None;
        for v in 1..bins - 1 {
            let left = prof[..v].iter().copied().fold(0.0, f64::max);
            let right = prof[v + 1..].iter().copied().fold(0.0, f64::max);
            let lower = left.min(right);
            if lower <= 0.0 || lower < DOUBLE_EDGE_MIN_PEAK * left.max(right) {
                continue;
            }
            let ratio = prof[v] / lower;
            if ratio < DOUBLE_EDGE_VALLEY && valley.is_none_or(|(r, _)| ratio < r) {
                valley = Some((ratio, v));
            }
        }
        let mut valley_px = None;
        if let Some((_, v)) = valley
            && seed_bin != v
        {
            (lo, hi) = if seed_bin < v {
                (0, v - 1)
            } else {
                (v + 1, bins - 1)
            };
            let peak = (lo..=hi)
                .max_by(|&a, &b| prof[a].total_cmp(&prof[b]))
                .unwrap_or(seed_bin);
            valley_px = Some((peak as f64 - v as f64).abs());
        }
        let peak = prof[lo..=hi].iter().copied().fold(0.0, f64::max);
        while lo < hi && prof[lo] < STRAY_BIN * peak {
            lo += 1;
        }
        while hi > lo && prof[hi] < STRAY_BIN * peak {
            hi -= 1;
        }
        if (lo == 0 && hi == bins - 1) || !(lo..=hi).contains(&seed_bin) {
            return None;
        }
        // What remains must be one straight edge: collinear pieces a pixel or two apart (an
        // edge that steps where its background changes) are left to the density refinement,
        // which cuts them apart, instead of being fitted as one line between them.
        if !self.straight(rect, |q| (lo..=hi).contains(&bin(q))) {
            return None;
        }
        let status = &mut self.status;
        self.region.retain(|&p| {
            let keep = (lo..=hi).contains(&bin(across(p as usize)));
            if !keep {
                status[p as usize] = UNUSED;
            }
            keep
        });
        Some(valley_px)
    }

    /// Whether the region's pixels passing `keep` (by their coordinate across `rect`) form a
    /// straight band: the magnitude-weighted across-centroids of `STRAIGHT_PARTS` equal parts of
    /// its length lie within `STRAIGHT_PX` of their least-squares line.
    fn straight(&self, rect: &Rect, keep: impl Fn(f64) -> bool) -> bool {
        let w = self.width;
        let n = Vector2::new(-rect.direction.y, rect.direction.x);
        let len = (rect.l1 - rect.l0).max(1.0);
        let mut parts = [[0.0f64; 3]; STRAIGHT_PARTS];
        for &p in &self.region {
            let p = p as usize;
            let (x, y) = (
                (p % w) as f64 - rect.centre.x,
                (p / w) as f64 - rect.centre.y,
            );
            let (l, q) = (
                x * rect.direction.x + y * rect.direction.y,
                x * n.x + y * n.y,
            );
            if !keep(q) {
                continue;
            }
            let k =
                (((l - rect.l0) / len * STRAIGHT_PARTS as f64) as usize).min(STRAIGHT_PARTS - 1);
            let m = f64::from(self.mag[p]);
            parts[k][0] += m;
            parts[k][1] += m * l;
            parts[k][2] += m * q;
        }
        let pts: Vec<(f64, f64)> = parts
            .iter()
            .filter(|c| c[0] > 0.0)
            .map(|c| (c[1] / c[0], c[2] / c[0]))
            .collect();
        if pts.len() < 3 {
            return true;
        }
        let k = pts.len() as f64;
        let (ml, mq) = (
            pts.iter().map(|p| p.0).sum::<f64>() / k,
            pts.iter().map(|p| p.1).sum::<f64>() / k,
        );
        let sll: f64 = pts.iter().map(|p| (p.0 - ml).powi(2)).sum();
        let slq: f64 = pts.iter().map(|p| (p.0 - ml) * (p.1 - mq)).sum();
        let b = if sll > 0.0 { slq / sll } else { 0.0 };
        pts.iter()
            .all(|p| (p.1 - mq - b * (p.0 - ml)).abs() <= STRAIGHT_PX)
    }

    fn segment_from_seed(&mut self, image: &[u8], seed: usize, cos_tol: f64) -> Option<Segment2> {
        let min_len = self.cfg.min_length_px;
        let mut grad = self.grow(seed, cos_tol);
        if (self.region.len() as f64) < min_len {
            return None;
        }
        let mut rect = self.rectangle(grad);
        self.fit_half = i64::from(self.cfg.fit_half_window_px) + 1;
        if let Some(valley_px) = self.narrow_to_edge(seed, &rect) {
            if (self.region.len() as f64) < min_len {
                return None;
            }
            rect = self.rectangle(grad);
            // The profiles must not reach the other edge (its step would pull the centroid).
            if let Some(v) = valley_px {
                self.fit_half = self.fit_half.min((v.floor() as i64).max(1));
            }
        }
        let mut tol = cos_tol;
        if rect.density(self.region.len()) < self.cfg.min_density {
            for &p in &self.region {
                self.status[p as usize] = UNUSED;
            }
            tol = (self.cfg.angle_tolerance_deg * 0.5).to_radians().cos();
            grad = self.grow(seed, tol);
            if (self.region.len() as f64) < min_len {
                return None;
            }
            rect = self.rectangle(grad);
            // Then shrink the region around the seed until it is dense enough (LSD's
            // radius reduction); the pixels given up can seed other segments.
            let (sx, sy) = ((seed % self.width) as f64, (seed / self.width) as f64);
            let mut radius = 0.5 * rect.length();
            while rect.density(self.region.len()) < self.cfg.min_density {
                radius *= 0.75;
                let (w, r2) = (self.width, radius * radius);
                let status = &mut self.status;
                self.region.retain(|&p| {
                    let (x, y) = ((p as usize % w) as f64 - sx, (p as usize / w) as f64 - sy);
                    let keep = x * x + y * y <= r2;
                    if !keep {
                        status[p as usize] = UNUSED;
                    }
                    keep
                });
                if (self.region.len() as f64) < min_len || radius < min_len {
                    return None;
                }
                rect = self.rectangle(grad);
            }
        }
        if rect.length() < min_len {
            return None;
        }
        let log10_nfa = self.log10_nfa(&rect, tol.min(cos_tol));
        if log10_nfa > self.cfg.max_log10_nfa {
            return None;
        }
        let mut seg = self.refit(image, &rect)?;
        seg.log10_nfa = log10_nfa;
        (seg.length() >= min_len).then_some(seg)
    }

    /// The sub-pixel line of a rectangle (see the type's documentation).
    fn refit(&mut self, image: &[u8], rect: &Rect) -> Option<Segment2> {
        let (w, h) = (self.width as i64, self.height as i64);
        let half = self.fit_half;
        let var_i = self.noise_sigma * self.noise_sigma;
        let min_c = self.cfg.min_profile_contrast_sigmas * self.noise_sigma;
        // Major axis m: the image axis closest to the line; the profiles run along b.
        let vertical = rect.direction.y.abs() >= rect.direction.x.abs();
        let to_mb = |p: Vector2<f64>| if vertical { (p.y, p.x) } else { (p.x, p.y) };
        let from_mb = |m: f64, b: f64| {
            if vertical {
                Vector2::new(b, m)
            } else {
                Vector2::new(m, b)
            }
        };
        let (m_size, b_size) = if vertical { (h, w) } else { (w, h) };
        let n = Vector2::new(-rect.direction.y, rect.direction.x);
        let sign = if (if vertical { n.x } else { n.y }) >= 0.0 {
            1.0
        } else {
            -1.0
        };
        let (dm, db) = to_mb(rect.direction);
        let (mut m_ref, mut b0) = to_mb(rect.centre);
        let mut slope = db / dm;
        let end_a = rect.centre + rect.direction * (rect.l0 - 0.5);
        let end_b = rect.centre + rect.direction * (rect.l1 + 0.5);
        let (ma, mb) = (to_mb(end_a).0, to_mb(end_b).0);
        // Keep the profiles clear of the ends, where other edges meet this one.
        let margin = half as f64;
        let m_first = ((ma.min(mb) + margin).ceil() as i64).max(0);
        let m_last = ((ma.max(mb) - margin).floor() as i64).min(m_size - 1);
        if m_last - m_first < 5 {
            return None;
        }
        let px = |m: i64, b: i64| -> f64 {
            let (x, y) = if vertical { (b, m) } else { (m, b) };
            image
                .get((y * w + x) as usize)
                .map_or(0.0, |&v| f64::from(v))
        };
        let profile = |rows, line| CrossProfile::new(&px, rows, line, half, b_size, sign);
        let mut fit = None;
        for iter in 0..4 {
            self.samples.clear();
            // How far the profiles may reach on each side of the line before another edge's
            // step (see `CrossProfile::window_sides`), px from the line.
            let (reach_l, reach_r) = profile((m_first, m_last), (b0, slope, m_ref))
                .map_or((half as f64, half as f64), |c| {
                    c.window_sides(self.noise_sigma)
                });
            for m in m_first..=m_last {
                let b_line = b0 + slope * (m as f64 - m_ref);
                let bc = b_line.round() as i64;
                if bc - half < 0 || bc + half >= b_size {
                    continue;
                }
                // The window's end pixels on the near side of a neighbouring edge's step.
                let jl = (bc - (b_line - reach_l).round() as i64).clamp(1, half);
                let jr = ((b_line + reach_r).round() as i64 - bc).clamp(1, half);
                // Centroid of the differences: sum (j + 1/2) (I[j+1] - I[j]), j = -Jl..Jr-1.
                let lo = px(m, bc - jl);
                let mut prev = lo;
                let mut num = 0.0;
                for j in -jl..jr {
                    let next = px(m, bc + j + 1);
                    num += (j as f64 + 0.5) * (next - prev);
                    prev = next;
                }
                let step = prev - lo;
                if sign * step < min_c {
                    continue;
                }
                let delta = num / step;
                // Linearised variance: the coefficient of each pixel in d(delta) (-1 / step for
                // the inner pixels, (Jr - 1/2 - delta) / step and (Jl - 1/2 + delta) / step for
                // the ends).
                let inner = (jl + jr - 1) as f64;
                let s2 =
                    inner + (jr as f64 - 0.5 - delta).powi(2) + (jl as f64 - 0.5 + delta).powi(2);
                let var = var_i * s2 / (step * step);
                let x = bc as f64 + delta;
                let limit = if iter == 0 {
                    1.5
                } else {
                    (4.0 * var.sqrt()).clamp(0.5, 1.5)
                };
                if (x - b_line).abs() > limit {
                    continue;
                }
                self.samples.push([m as f64, x, 1.0 / var, sign * step]);
            }
            if self.samples.len() < 6 {
                return None;
            }
            let sw: f64 = self.samples.iter().map(|s| s[2]).sum();
            let mm = self.samples.iter().map(|s| s[2] * s[0]).sum::<f64>() / sw;
            let bm = self.samples.iter().map(|s| s[2] * s[1]).sum::<f64>() / sw;
            let (mut smm, mut smb) = (0.0, 0.0);
            for s in &self.samples {
                let dm = s[0] - mm;
                smm += s[2] * dm * dm;
                smb += s[2] * dm * (s[1] - bm);
            }
            if smm <= 0.0 {
                return None;
            }
            let new_slope = smb / smm;
            let chi2: f64 = self
                .samples
                .iter()
                .map(|s| s[2] * (s[1] - bm - new_slope * (s[0] - mm)).powi(2))
                .sum();
            let chi2_red = chi2 / (self.samples.len() - 2).max(1) as f64;
            let moved = (bm - (b0 + slope * (mm - m_ref))).abs();
            let turned = (new_slope - slope).abs();
            (m_ref, b0, slope) = (mm, bm, new_slope);
            fit = Some((sw, smm, chi2_red));
            if iter > 0 && moved < 0.002 && turned < 1e-5 {
                break;
            }
        }
        let (sw, smm, chi2_red) = fit?;
        let scale = chi2_red.max(1.0) * PROFILE_CORRELATION;
        // The centroid's bias from an asymmetric step profile (`SKEW_MIN_PX`): across the line
        // from the whole line's gradient peak; where the two halves' peaks differ
        // (`SKEW_HALF_MIN_ROWS`), in its slope from their difference, and across it from half
        // that difference.
        let peak = |rows| profile(rows, (b0, slope, m_ref)).and_then(|c| c.peak_offset());
        let mid = (m_first + m_last) / 2;
        let lean = if mid - m_first + 1 < SKEW_HALF_MIN_ROWS {
            None
        } else {
            match (peak((m_first, mid)), peak((mid + 1, m_last))) {
                (Some(a), Some(b)) if (b - a).abs() > SKEW_MIN_PX => Some(b - a),
                _ => None,
            }
        };
        // The halves' centres are half the fitted rows apart.
        let skew_slope_var =
            lean.map_or(0.0, |d| (d / (0.5 * (m_last - m_first + 1) as f64)).powi(2));
        let skew_var = peak((m_first, m_last))
            .map_or(0.0, |p| if p.abs() > SKEW_MIN_PX { p * p } else { 0.0 })
            + lean.map_or(0.0, |d| (0.5 * d).powi(2));
        let cos2 = 1.0 / (1.0 + slope * slope);
        let centre = from_mb(m_ref, b0);
        let mut direction = from_mb(1.0, slope).normalize();
        if direction.dot(&rect.direction) < 0.0 {
            direction = -direction;
        }
        let (ta, tb) = (
            (end_a - centre).dot(&direction),
            (end_b - centre).dot(&direction),
        );
        let contrast = self.samples.iter().map(|s| s[3]).sum::<f64>() / self.samples.len() as f64;
        Some(Segment2 {
            centre,
            direction,
            t_start: ta.min(tb),
            t_end: ta.max(tb),
            var_offset: (scale / sw + skew_var) * cos2,
            var_angle: (scale / smm + skew_slope_var) * cos2 * cos2,
            contrast,
            log10_nfa: 0.0,
        })
    }
}

/// A neighbouring edge's step is significant when the mean gradient across the line rises by
/// this many standard deviations (of the difference of two bins' means) past its least
/// magnitude beside the edge.
const NEIGHBOUR_RISE_SIGMAS: f64 = 3.0;
/// ... and the least magnitude is below this fraction of the lower of the two peaks. Sampled
/// in 1 px bins, two steps blurred by 0.76 px (the optics' 0.7 px and the pixel's width) 2 px
/// apart leave a valley above 0.8 of the lower peak (one edge to the fit), 3.5 px apart 0.45
/// (equal steps) to 0.65 (12 and 20 gray levels).
const WINDOW_VALLEY: f64 = 0.75;

/// The centroid of the differences is the edge's position only when the profile of its step is
/// symmetric. A weak second step just beside it that leaves no gap deep enough to cut the
/// window at (a door casing's trim shading into the opening 3 px away, at 6 m) draws the
/// centroid towards itself while the gradient still peaks at the edge: across one casing edge,
/// all three cameras' lines 0.2-0.6 px off in the same direction, which no third-camera check
/// can see (vision-eval, pillar-hall view 33: NEES 279). Where the fitted line and the
/// averaged gradient's peak ([`CrossProfile::peak_offset`]) differ by more than this, their
/// difference squared is added to the line's offset variance. Below it, the peak's own
/// interpolation error (0.05-0.1 px, from the bins' phase) would add variance to clean edges.
/// vision-eval, 20 worlds x 100 poses (seed 1): pillar-hall's mean NEES 8.3 -> 2.5, every world
/// within 1.9-3.5, detection unchanged but for one view of u-trap-offset; at 0.1 px, 4 worlds'
/// mean NEES fell below 2 (cylinder-field to 1.8).
const SKEW_MIN_PX: f64 = 0.2;

/// The bias changes along a line where the step's asymmetry does (what is seen beside the
/// edge changes along it): the fit then leans, and its angle is as
/// wrong as the two halves' peak offsets differ over half its length. Where they differ by
/// more than [`SKEW_MIN_PX`], that slope squared is added to the angle's variance, for halves
/// of at least this many rows. pillar-hall view 56: one camera's casing edge leaned 0.4 px
/// over 152 (halves 0.27 px apart), its 3D jamb 3 degrees, outside the verticality gate.
/// vision-eval, 20 worlds x 100 poses (seed 1): detection pillar-hall 88.7 -> 90.6 %,
/// u-trap-offset 91.4 -> 96.6 %, side-wall-door 98.1 -> 100 %, no view lost, false doors
/// unchanged, mean NEES 1.91-3.61 (pillar-hall 2.52 -> 3.61). Without a minimum, office-door
/// lost a view: 35-50 px fragments took the term from their halves' noise and became
/// consistent rivals of a jamb's match; 20, 40 and 70 rows gave the same table.
///
/// Which half is right is not known, so the line's centre may be off by half the difference:
/// its square is added to the offset's variance too. corner-door view 74 (seed 4): one
/// camera's jamb edge was right at its lower end and 0.19 px off at its centre, 17 sigma of
/// the offset's variance without this term; the door's NEES was 143. vision-eval, 20 worlds x
/// 200 poses, seeds 1-4: pooled mean NEES 2.90 / 2.91 / 2.86 / 3.00 -> 2.87 / 2.86 / 2.87 /
/// 2.91, detection and false doors unchanged, worlds with mean NEES in 2-4 20 / 20 / 19 / 18
/// -> 20 / 20 / 19 / 20 (corner-door seed 4 4.41 -> 3.59, pillar-hall 4.08 -> 2.93).
const SKEW_HALF_MIN_ROWS: i64 = 40;

/// The gradient across a line, averaged over its profiles: central differences
/// `(I[x+1] - I[x-1]) / 2` in the edge's polarity, in 1 px bins by the pixel's distance from
/// the line (`-half..=half`), with the bins' mean distance.
struct CrossProfile {
    half: i64,
    sum: [f64; CROSS_BINS],
    at: [f64; CROSS_BINS],
    count: [u32; CROSS_BINS],
}

const CROSS_BINS: usize = 2 * (MAX_FIT_HALF as usize) + 1;

impl CrossProfile {
    /// `None` for a window of +-1 px (one already narrowed to a valley: no room for a gap and
    /// another step beside the line's own).
    fn new(
        px: &impl Fn(i64, i64) -> f64,
        (m_first, m_last): (i64, i64),
        (b0, slope, m_ref): (f64, f64, f64),
        half: i64,
        b_size: i64,
        sign: f64,
    ) -> Option<CrossProfile> {
        if half < 2 || (2 * half + 1) as usize > CROSS_BINS {
            return None;
        }
        let mut c = CrossProfile {
            half,
            sum: [0.0; CROSS_BINS],
            at: [0.0; CROSS_BINS],
            count: [0; CROSS_BINS],
        };
        for m in m_first..=m_last {
            let b_line = b0 + slope * (m as f64 - m_ref);
            let bc = b_line.round() as i64;
            if bc - half - 1 < 0 || bc + half + 1 >= b_size {
                continue;
            }
            for i in -half..=half {
                let x = bc + i;
                let d = x as f64 - b_line;
                let k = d.round() as i64;
                if k.abs() > half {
                    continue;
                }
                let idx = (k + half) as usize;
                c.sum[idx] += sign * 0.5 * (px(m, x + 1) - px(m, x - 1));
                c.at[idx] += d;
                c.count[idx] += 1;
            }
        }
        Some(c)
    }

    /// Bin `k`'s mean gradient and the variance of that mean for pixel noise `noise_sigma`
    /// (`(0, inf)` for an empty bin).
    fn bin(&self, k: i64, noise_sigma: f64) -> (f64, f64) {
        let i = (k + self.half) as usize;
        if self.count[i] == 0 {
            (0.0, f64::INFINITY)
        } else {
            let n = f64::from(self.count[i]);
            (self.sum[i] / n, 0.5 * noise_sigma * noise_sigma / n)
        }
    }

    /// The line's own peak bin: the fit may start a pixel off it (the rectangle's axis).
    fn peak_bin(&self) -> i64 {
        (-1..=1)
            .max_by(|&a, &b| self.bin(a, 1.0).0.total_cmp(&self.bin(b, 1.0).0))
            .unwrap_or(0)
    }

    /// The reach of the refit's profiles on each side of the line, px from it (`half` at
    /// most): the distance of the flattest point between the line's own step and the next step
    /// beside it, of either polarity, within `half`.
    ///
    /// The centroid of the differences is the edge's position only when the window holds its
    /// step alone: another edge 3-5 px away (a door casing's two edges at 5-7 m, an occluder's
    /// outline beside a jamb) adds part of its step and pulls the fitted line towards it, up to
    /// half the separation for a weaker edge beside a stronger one. The gradient across the
    /// line, averaged over all its profiles (`n` rows: noise `sigma / sqrt(2 n)`), falls from
    /// the line's peak to the gap between the steps and rises again towards the other: the
    /// window ends at that minimum when the rise is significant ([`NEIGHBOUR_RISE_SIGMAS`])
    /// and the gap deep ([`WINDOW_VALLEY`]). A lone edge's gradient only falls, so its window
    /// stays symmetric.
    fn window_sides(&self, noise_sigma: f64) -> (f64, f64) {
        let half = self.half;
        let g = |k: i64| self.bin(k, noise_sigma);
        let peak = self.peak_bin();
        let top = g(peak).0;
        let side = |dir: i64| -> f64 {
            let (mut least, mut at) = (g(peak + dir).0.abs(), peak + dir);
            let mut k = peak + 2 * dir;
            while k.abs() <= half {
                let (v, var) = g(k);
                if v.abs() < least {
                    (least, at) = (v.abs(), k);
                } else if v.abs() - least > NEIGHBOUR_RISE_SIGMAS * (var + g(at).1).sqrt() {
                    // A gap between two steps ([`WINDOW_VALLEY`]): shallower, the steps are one
                    // blurred edge to the fit (a leaf's bottom 1 cm above the floor line, 1.3 px
                    // at 3.5 m), and cutting it would leave part of the line's own step out.
                    let (mut other, mut j) = (0.0f64, k);
                    while j.abs() <= half {
                        other = other.max(g(j).0.abs());
                        j += dir;
                    }
                    return if least < WINDOW_VALLEY * top.min(other) {
                        (at * dir) as f64
                    } else {
                        half as f64
                    };
                }
                k += dir;
            }
            half as f64
        };
        (side(-1), side(1))
    }

    /// Where the averaged gradient peaks, px from the line: the vertex of the parabola through
    /// the logarithms of the three bins around the largest, at their mean distances (exact for
    /// a Gaussian peak). `None` when a bin is empty or not positive there.
    fn peak_offset(&self) -> Option<f64> {
        let peak = self.peak_bin();
        let point = |k: i64| -> Option<(f64, f64)> {
            let (v, _) = self.bin(k, 1.0);
            let i = (k + self.half) as usize;
            (self.count[i] > 0 && v > 0.0).then(|| (self.at[i] / f64::from(self.count[i]), v.ln()))
        };
        let ((x0, l0), (x1, l1), (x2, l2)) = (point(peak - 1)?, point(peak)?, point(peak + 1)?);
        let (d01, d12) = ((l1 - l0) / (x1 - x0), (l2 - l1) / (x2 - x1));
        let a = (d12 - d01) / (x2 - x0);
        if a.is_nan() || a >= 0.0 {
            return None;
        }
        let b = d01 - a * (x0 + x1);
        Some(-b / (2.0 * a))
    }
}

/// An LSD rectangle: centre, unit axis, extents along (`l0..l1`) and across (`w0..w1`).
#[derive(Debug, Clone, Copy)]
struct Rect {
    centre: Vector2<f64>,
    direction: Vector2<f64>,
    l0: f64,
    l1: f64,
    w0: f64,
    w1: f64,
}

impl Rect {
    fn length(&self) -> f64 {
        self.l1 - self.l0 + 1.0
    }

    /// LSD's density: region pixels per unit area of the rectangle between the extreme pixel
    /// centres.
    fn density(&self, pixels: usize) -> f64 {
        pixels as f64 / ((self.l1 - self.l0).max(1.0) * (self.w1 - self.w0).max(1.0))
    }
}

#[cfg(test)]
mod double_edge_tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::synth::{Imaging, expose};

    /// A door casing seen from 5-7 m, `(width, height, casing edge, opening edge)`: three
    /// vertical bands (wall, a 3.5 px trim, what is seen through the door) ...
    const CASING: (usize, usize, f64, f64) = (120, 200, 50.3, 53.8);

    /// ... with two steps of the same polarity (12 and 20 gray levels), each pixel's value
    /// from its exact area coverage by each band: its segments, exposed with noise `seed`.
    fn casing_segments(seed: u64) -> Vec<Segment2> {
        let (w, h, casing, opening) = CASING;
        let cover = |x: usize, edge: f64| (x as f64 + 0.5 - edge).clamp(0.0, 1.0);
        let scene: Vec<f64> = (0..w * h)
            .map(|i| 130.0 - 12.0 * cover(i % w, casing) - 20.0 * cover(i % w, opening))
            .collect();
        let image = expose(
            &scene,
            w,
            h,
            &Imaging {
                seed,
                ..Imaging::default()
            },
        );
        SegmentDetector::new(w, h, &SegmentConfig::default(), 2.0)
            .detect(&image)
            .to_vec()
    }

    /// A window already narrowed to +-1 px (`narrow_to_edge`) is left as it is, wherever the
    /// line's peak falls in it (door-vision crashed on an index out of bounds when the peak was
    /// a pixel off the line, in the end-to-end pipeline).
    #[test]
    fn a_one_pixel_window_is_kept_whole() {
        // A step between columns 3 and 4: the gradient peaks a pixel left of the line at 5.
        let px = |_m: i64, x: i64| if x >= 4 { 100.0 } else { 0.0 };
        for line in [4.6, 5.0, 5.4] {
            assert!(CrossProfile::new(&px, (0, 10), (line, 0.0, 0.0), 1, 20, 1.0).is_none());
        }
    }

    /// A vertical edge at x = 50.3 px (wall 128, trim 103) whose trim shades into the opening
    /// (10 gray levels lower) over the 2.5 px beside it, in the rows where `shaded(y)`: the
    /// scene of the two tests below, one detected line per seed.
    fn shaded_edge(shaded: impl Fn(usize) -> bool) -> impl Iterator<Item = (u64, Segment2)> {
        let (w, h, edge) = (120, 200, SHADED_EDGE_X);
        let cover = |x: usize| (x as f64 + 0.5 - edge).clamp(0.0, 1.0);
        let shade = |x: usize, y: usize| {
            if shaded(y) {
                ((x as f64 - (edge + 1.5)) / 2.5).clamp(0.0, 1.0)
            } else {
                0.0
            }
        };
        let scene: Vec<f64> = (0..w * h)
            .map(|i| 128.0 - 25.0 * cover(i % w) - 10.0 * shade(i % w, i / w))
            .collect();
        (0..5).map(move |seed| {
            let image = expose(
                &scene,
                w,
                h,
                &Imaging {
                    seed,
                    ..Imaging::default()
                },
            );
            let segs = SegmentDetector::new(w, h, &SegmentConfig::default(), 2.0)
                .detect(&image)
                .to_vec();
            let s = segs
                .iter()
                .filter(|s| s.direction.y.abs() > 0.99 && s.length() > 150.0)
                .min_by(|a, b| {
                    (a.centre.x - edge)
                        .abs()
                        .total_cmp(&(b.centre.x - edge).abs())
                })
                .copied()
                .unwrap_or_else(|| panic!("seed {seed}: no edge in {segs:?}"));
            (seed, s)
        })
    }

    const SHADED_EDGE_X: f64 = 50.3;

    /// `shaded_edge` shaded in every row, a casing edge as seen from 6 m, with no gap beside it
    /// to cut the window at: the centroid is drawn about 0.6 px into the shading while the gradient peaks near the
    /// edge (as in pillar-hall view 33, `SKEW_MIN_PX`). The line's sigma (0.45-0.5 px) covers
    /// its error within 3 sigma on every seed; the fit's own (0.02 px) put it 30 sigma off
    /// (checked).
    #[test]
    fn a_step_shading_off_on_one_side_has_its_bias_in_the_offset_variance() {
        for (seed, s) in shaded_edge(|_| true) {
            let (err, sd) = (s.centre.x - SHADED_EDGE_X, s.var_offset.sqrt());
            eprintln!("seed {seed}: error {err:+.3} px, sigma {sd:.3} px");
            assert!(
                err.abs() > 0.15,
                "seed {seed}: the scene no longer biases the centroid: {err}"
            );
            assert!(
                err.abs() <= 3.0 * sd,
                "seed {seed}: error {err:+.3} px, sigma {sd:.3} px"
            );
        }
    }

    /// The same shading beside only the lower half of the edge (`SKEW_HALF_MIN_ROWS`): the
    /// fit leans towards it there, and its centre is off by about half the lower half's bias.
    /// The line's angle sigma covers its angle error within 3 sigma on every seed (1.0-1.2
    /// sigma; the fit's own put it 12 sigma off), and its offset sigma the centre's error
    /// (1.2-1.6 sigma; without the halves' term in the offset variance, 16 sigma on seed 0).
    #[test]
    fn shading_beside_half_an_edge_has_its_lean_in_the_line_variances() {
        for (seed, s) in shaded_edge(|y| y >= 100) {
            let (err, sd) = ((s.direction.x / s.direction.y).atan(), s.var_angle.sqrt());
            let (off, off_sd) = (s.centre.x - SHADED_EDGE_X, s.var_offset.sqrt());
            eprintln!(
                "seed {seed}: angle error {err:+.5} rad, sigma {sd:.5} rad; centre {off:+.3} px, sigma {off_sd:.3} px"
            );
            assert!(
                err.abs() > 0.002,
                "seed {seed}: the scene no longer leans the fit: {err}"
            );
            assert!(
                err.abs() <= 3.0 * sd,
                "seed {seed}: angle error {err:+.5} rad, sigma {sd:.5} rad"
            );
            assert!(
                off.abs() > 0.15,
                "seed {seed}: the scene no longer biases the centre: {off}"
            );
            assert!(
                off.abs() <= 3.0 * off_sd,
                "seed {seed}: centre {off:+.3} px, sigma {off_sd:.3} px"
            );
        }
    }

    /// The weaker of two parallel edges 3.5 px apart (a casing's outer edge, 12 gray levels,
    /// beside the opening's, 20): its refit window used to reach the stronger step, which
    /// pulled its line about 2 px towards it (and made a rival 3D line that cost the jamb its
    /// match). The window now ends in the gap between the steps (`CrossProfile::window_sides`): every piece
    /// of the weaker edge is fitted to it, not between the two.
    #[test]
    fn a_weak_edge_beside_a_stronger_one_is_fitted_to_itself() {
        let (_, _, casing, opening) = CASING;
        let mut found = 0;
        for seed in 0..5 {
            let segs = casing_segments(seed);
            // Segments of the weaker edge: vertical, nearer it than the stronger one.
            let weak: Vec<f64> = segs
                .iter()
                .filter(|s| {
                    s.direction.y.abs() > 0.99
                        && s.length() >= 30.0
                        && (s.centre.x - casing).abs() < (s.centre.x - opening).abs()
                        && (s.centre.x - casing).abs() < 2.5
                })
                .map(|s| s.centre.x - casing)
                .collect();
            assert!(
                weak.iter().all(|d| d.abs() < 0.3),
                "seed {seed}: weak-edge lines {weak:?} px off"
            );
            found += weak.len();
        }
        assert!(found >= 5, "{found} weak-edge segments in 5 images");
    }

    /// The casing scene ([`CASING`]), blurred and noisy like the renderer's images. Without the
    /// double-edge split the two edges grew into one sparse region: no segment, fragments, or
    /// one line fitted between the edges. Now the stronger edge is one segment over the whole
    /// length, fitted to a fraction of a pixel. (The weaker one is found apart from it, in
    /// pieces: see `a_weak_edge_beside_a_stronger_one_is_fitted_to_itself` for its fit.)
    #[test]
    fn parallel_edges_of_one_polarity_are_not_fitted_as_one() {
        let (_, _, _, opening) = CASING;
        for seed in 0..5 {
            let segs = casing_segments(seed);
            let at = |u: f64, tol: f64| {
                segs.iter().find(|s| {
                    s.direction.y.abs() > 0.99 && (s.centre.x - u).abs() < tol && s.length() > 150.0
                })
            };
            assert!(
                at(opening, 0.35).is_some(),
                "seed {seed}: {:?}",
                segs.iter()
                    .map(|s| (s.centre.x, s.length()))
                    .collect::<Vec<_>>()
            );
        }
    }
}

#[cfg(test)]
mod robustness_tests {
    use super::*;
    use crate::synth::{Imaging, expose};
    use proptest::prelude::*;

    /// Random scenes of the kind that exercise the edge-splitting and window logic: vertical
    /// bands 1-8 px wide at random levels (trim, casings, neighbouring edges of either
    /// polarity), slanted by up to a pixel per 10 rows, with random blur and noise, at every
    /// allowed fit window. The detector must return, whatever it finds (it once read outside
    /// a narrowed window and panicked).
    fn scene() -> impl Strategy<Value = (Vec<(f64, f64)>, f64, f64, f64, u32, u64)> {
        (
            prop::collection::vec((1.0f64..8.0, 0.0f64..255.0), 1..12),
            -0.1f64..0.1,
            0.0f64..1.5,
            0.0f64..6.0,
            1u32..=4,
            any::<u64>(),
        )
    }

    proptest! {
        // A fixed seed: the same scenes every run. With this seed the test panics without the
        // one-pixel-window guard of `CrossProfile::new`.
        #![proptest_config(ProptestConfig {
            cases: 2000,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5E6_2026),
            rng_algorithm: proptest::test_runner::RngAlgorithm::XorShift,
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        #[test]
        fn random_banded_scenes_never_panic(
            (bands, slant, blur, noise, half, seed) in scene()
        ) {
            let (w, h) = (64usize, 48usize);
            // Each pixel takes the level of the last band that starts left of it.
            let img: Vec<f64> = (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f64, (i / w) as f64);
                    let mut start = 20.0 + slant * y;
                    let mut value = 128.0;
                    for &(width, level) in &bands {
                        if x >= start {
                            value = level;
                        }
                        start += width;
                    }
                    value
                })
                .collect();
            let image = expose(
                &img,
                w,
                h,
                &Imaging {
                    blur_sigma_px: blur,
                    noise_sigma: noise,
                    seed,
                    ..Imaging::default()
                },
            );
            let cfg = SegmentConfig {
                fit_half_window_px: half,
                ..SegmentConfig::default()
            };
            let mut det = SegmentDetector::new(w, h, &cfg, noise.max(0.5));
            for s in det.detect(&image) {
                prop_assert!(s.centre.x.is_finite() && s.centre.y.is_finite());
            }
        }
    }
}
