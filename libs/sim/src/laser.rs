//! 2D laser ray casting at the scan-plane height, one beam at a time at that beam's own time.
//!
//! A scan casts its 1081 beams from origins that all lie in a small disc (the laser moves a few
//! centimetres in 0.1 s), so each scan first sorts the obstacles into angular bins around that
//! disc: bin `b` lists every primitive that some ray from the disc with a direction in `b` can
//! hit within range. A beam then tests only its bin's few primitives, with the same arithmetic
//! as a linear pass over all of them ([`Laser::cast`]), so the range is the same to the bit for
//! the same origin and direction.

use crate::config::LidarConfig;
use crate::error::WorldError;
use crate::world::Obstacles;
use geometry::{Pose2, Vector2, wrap_angle};
use rand::Rng;
use rand_distr::StandardNormal;
use std::f64::consts::TAU;

/// Angular bins of a scan's culling table (0.7 degrees each).
const BINS: usize = 512;
/// Slack added to every angular interval, radians: covers the difference between a beam's
/// nominal angle (used to pick its bin) and its direction vector (which the caster uses), a few
/// 1e-13 rad after a scan's incremental rotations, and the rounding of `atan2`/`asin`.
const ANGLE_SLACK: f64 = 1e-6;
/// Slack on distances, metres (rounding of the origins' bounding disc and of the culling tests).
const DISTANCE_SLACK: f64 = 1e-9;

#[derive(Debug, Clone, Copy)]
struct RaySegment {
    ax: f64,
    ay: f64,
    dx: f64,
    dy: f64,
}

impl RaySegment {
    /// The distance along the ray `origin + t (cx, cy)` to this segment, if it is hit with
    /// `0 < t < best`. The one formula both casters use, so their results agree to the bit.
    #[inline(always)]
    fn hit(&self, ox: f64, oy: f64, cx: f64, cy: f64, best: f64) -> Option<f64> {
        // origin + t u = a + k d: Cramer's rule with 2D cross products.
        let denom = cx * self.dy - cy * self.dx;
        if denom.abs() < 1e-12 {
            return None;
        }
        let (wx, wy) = (self.ax - ox, self.ay - oy);
        let t = (wx * self.dy - wy * self.dx) / denom;
        if t <= 0.0 || t >= best {
            return None;
        }
        let k = (wx * cy - wy * cx) / denom;
        (0.0..=1.0).contains(&k).then_some(t)
    }

    /// Distance from `(px, py)` to the segment.
    fn distance(&self, px: f64, py: f64) -> f64 {
        let (wx, wy) = (px - self.ax, py - self.ay);
        let len2 = self.dx * self.dx + self.dy * self.dy;
        let k = if len2 > 0.0 {
            ((wx * self.dx + wy * self.dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (wx - k * self.dx).hypot(wy - k * self.dy)
    }
}

#[derive(Debug, Clone, Copy)]
struct RayCircle {
    cx: f64,
    cy: f64,
    r: f64,
    r2: f64,
}

impl RayCircle {
    /// Like [`RaySegment::hit`], for the circle (only its outside: a ray from inside never hits).
    #[inline(always)]
    fn hit(&self, ox: f64, oy: f64, cx: f64, cy: f64, best: f64) -> Option<f64> {
        let (wx, wy) = (self.cx - ox, self.cy - oy);
        let tc = wx * cx + wy * cy;
        if tc <= 0.0 {
            return None;
        }
        let d2 = wx * wx + wy * wy - tc * tc;
        if d2 >= self.r2 {
            return None;
        }
        let t = tc - (self.r2 - d2).sqrt();
        (t > 0.0 && t < best).then_some(t)
    }
}

/// The robot pose at one beam's time, with the cosine and sine of its heading, as the scan
/// wants it. `theta` only picks the culling bin and may be unwrapped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RobotAt {
    pub x: f64,
    pub y: f64,
    pub c: f64,
    pub s: f64,
    pub theta: f64,
}

impl RobotAt {
    pub fn from_pose(p: Pose2) -> RobotAt {
        let (s, c) = p.theta.sin_cos();
        RobotAt {
            x: p.x,
            y: p.y,
            c,
            s,
            theta: p.theta,
        }
    }
}

/// One beam of the scan being cast: laser origin, unit direction, culling bin.
#[derive(Debug, Clone, Copy, Default)]
struct Ray {
    ox: f64,
    oy: f64,
    cx: f64,
    cy: f64,
    bin: usize,
}

/// Per-scan buffers, kept so a steady-state scan allocates nothing.
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// Robot poses at the beam times (filled by the caller of [`Laser::cast_scan`]).
    robot: Vec<RobotAt>,
    rays: Vec<Ray>,
    /// `BINS * words` bitmasks: bit `k` of bin `b` is set when primitive `k` (segments first,
    /// then circles) may be hit by a ray in that bin.
    masks: Vec<u64>,
}

/// A simulated scanning laser: the obstacles cut by its scan plane, flattened for casting, and
/// the buffers of the per-scan culling table.
#[derive(Debug, Clone)]
pub struct Laser {
    cfg: LidarConfig,
    mount: Pose2,
    /// `(cos, sin)` of the mount's heading.
    mount_rot: (f64, f64),
    beam_dt_s: f64,
    /// `(cos, sin)` of each beam angle in the laser frame.
    beam_dirs: Vec<(f64, f64)>,
    /// Each beam angle in the laser frame, radians.
    beam_angles: Vec<f64>,
    segments: Vec<RaySegment>,
    circles: Vec<RayCircle>,
    /// 64-bit words per bin of [`Scratch::masks`].
    words: usize,
    scratch: Scratch,
}

impl Laser {
    /// A laser seeing the obstacles of `obstacles` taller than `cfg.height`; `cfg` is checked
    /// like a world file's `[lidar]` table.
    pub fn new(cfg: &LidarConfig, obstacles: &Obstacles) -> Result<Laser, WorldError> {
        cfg.validate("lidar config")?;
        let h = cfg.height;
        let mount = cfg.mount_pose();
        let (ms, mc) = mount.theta.sin_cos();
        let segments: Vec<RaySegment> = obstacles
            .segments
            .iter()
            .filter(|s| s.height > h)
            .map(|s| RaySegment {
                ax: s.a.x,
                ay: s.a.y,
                dx: s.b.x - s.a.x,
                dy: s.b.y - s.a.y,
            })
            .collect();
        let circles: Vec<RayCircle> = obstacles
            .circles
            .iter()
            .filter(|c| c.height > h)
            .map(|c| RayCircle {
                cx: c.center.x,
                cy: c.center.y,
                r: c.radius,
                r2: c.radius * c.radius,
            })
            .collect();
        let words = (segments.len() + circles.len()).div_ceil(64).max(1);
        let beam_angles: Vec<f64> = (0..cfg.beams).map(|i| cfg.beam_angle_rad(i)).collect();
        Ok(Laser {
            cfg: cfg.clone(),
            mount,
            mount_rot: (mc, ms),
            beam_dt_s: cfg.beam_dt_s(),
            beam_dirs: beam_angles
                .iter()
                .map(|a| {
                    let (s, c) = a.sin_cos();
                    (c, s)
                })
                .collect(),
            beam_angles,
            segments,
            circles,
            words,
            scratch: Scratch {
                robot: Vec::with_capacity(cfg.beams),
                rays: Vec::with_capacity(cfg.beams),
                masks: vec![0; BINS * words],
            },
        })
    }

    pub fn config(&self) -> &LidarConfig {
        &self.cfg
    }

    /// The laser pose in the robot frame.
    pub fn mount(&self) -> Pose2 {
        self.mount
    }

    /// When beam `i` of a scan starting at `t0` is measured.
    pub fn beam_time(&self, t0: f64, i: usize) -> f64 {
        t0 + i as f64 * self.beam_dt_s
    }

    /// Distance from `origin` along the unit direction `(cx, cy)` to the nearest obstacle
    /// closer than `limit`, noise-free: a linear pass over every primitive. Scans get the same
    /// ranges through their culling table; this is the reference they are tested against.
    pub fn cast(&self, origin: Vector2<f64>, cx: f64, cy: f64, limit: f64) -> Option<f64> {
        let (ox, oy) = (origin.x, origin.y);
        let mut best = limit;
        for s in &self.segments {
            if let Some(t) = s.hit(ox, oy, cx, cy, best) {
                best = t;
            }
        }
        for c in &self.circles {
            if let Some(t) = c.hit(ox, oy, cx, cy, best) {
                best = t;
            }
        }
        (best < limit).then_some(best)
    }

    /// [`Laser::cast`] restricted to the primitives of bin `bin` of the current culling table.
    /// The candidates are tested in the same order as there, with the same arithmetic.
    #[inline]
    fn cast_binned(&self, ray: &Ray, limit: f64) -> Option<f64> {
        let (ox, oy, cx, cy) = (ray.ox, ray.oy, ray.cx, ray.cy);
        let n_seg = self.segments.len();
        let mut best = limit;
        let from = ray.bin * self.words;
        let masks = self
            .scratch
            .masks
            .get(from..from + self.words)
            .unwrap_or_default();
        for (w, &mask) in masks.iter().enumerate() {
            let mut m = mask;
            while m != 0 {
                let k = w * 64 + m.trailing_zeros() as usize;
                m &= m - 1;
                let hit = match self.segments.get(k) {
                    Some(s) => s.hit(ox, oy, cx, cy, best),
                    None => self
                        .circles
                        .get(k - n_seg)
                        .and_then(|c| c.hit(ox, oy, cx, cy, best)),
                };
                if let Some(t) = hit {
                    best = t;
                }
            }
        }
        (best < limit).then_some(best)
    }

    /// Fills the culling table for rays starting in the disc of radius `rho` around `(ox, oy)`
    /// and reaching at most `limit`.
    ///
    /// A ray from `p` in the disc hits a point `q` of a primitive in a direction within
    /// `asin(rho / |q - o|)` of the direction from the centre `o` to `q` (the triangle `o p q`'s
    /// angle at `q`, acute since `|o p| < |o q|`); the directions from `o` to a segment span
    /// the short arc between its ends, those to a circle's points lie within `asin(r / D)` of
    /// its centre's. Primitives within `rho` of `o` go into every bin, those farther than
    /// `limit + rho` into none (a hit at `t` is at least the point's distance away).
    fn build_bins(&mut self, ox: f64, oy: f64, rho: f64, limit: f64) {
        let words = self.words;
        let masks = &mut self.scratch.masks;
        masks.clear();
        masks.resize(BINS * words, 0);
        let bins_per_rad = BINS as f64 / TAU;
        let finite = ox.is_finite() && oy.is_finite() && rho.is_finite() && limit.is_finite();
        let reach = limit + rho + DISTANCE_SLACK;
        let mut mark = |k: usize, interval: Option<(f64, f64)>| {
            let (word, bit) = (k / 64, 1u64 << (k % 64));
            let (first, last) = match interval {
                Some((start, width)) if width < TAU => (
                    (start * bins_per_rad).floor() as i64,
                    ((start + width) * bins_per_rad).floor() as i64,
                ),
                _ => (0, BINS as i64 - 1),
            };
            let last = last.min(first + BINS as i64 - 1);
            for b in first..=last {
                let b = b.rem_euclid(BINS as i64) as usize;
                if let Some(m) = masks.get_mut(b * words + word) {
                    *m |= bit;
                }
            }
        };
        for (k, s) in self.segments.iter().enumerate() {
            let d = s.distance(ox, oy);
            if !finite || d <= rho + DISTANCE_SLACK {
                mark(k, None);
                continue;
            }
            if d > reach {
                continue;
            }
            let a = (s.ay - oy).atan2(s.ax - ox);
            let b = (s.ay + s.dy - oy).atan2(s.ax + s.dx - ox);
            let span = wrap_angle(b - a);
            let (start, width) = if span >= 0.0 { (a, span) } else { (b, -span) };
            let widen = (rho / d).min(1.0).asin() + ANGLE_SLACK;
            mark(k, Some((start - widen, width + 2.0 * widen)));
        }
        let n_seg = self.segments.len();
        for (k, c) in self.circles.iter().enumerate() {
            let d = (c.cx - ox).hypot(c.cy - oy);
            if !finite || d <= c.r + rho + DISTANCE_SLACK {
                mark(n_seg + k, None);
                continue;
            }
            if d - c.r > reach {
                continue;
            }
            let centre = (c.cy - oy).atan2(c.cx - ox);
            let half = (c.r / d).min(1.0).asin() + (rho / (d - c.r)).min(1.0).asin() + ANGLE_SLACK;
            mark(n_seg + k, Some((centre - half, 2.0 * half)));
        }
    }

    /// The bin of the direction at `angle` radians (any real angle).
    fn bin_of(angle: f64) -> usize {
        let b = (angle * (BINS as f64 / TAU)).floor() as i64;
        b.rem_euclid(BINS as i64) as usize
    }

    /// One scan starting at `t0`: beam `i` is cast from the laser pose at
    /// `t0 + i * scan_period_s / steps_per_rev`, the robot pose at a time coming from
    /// `robot_pose_at`. Ranges in metres; 0 means no return (nothing within `max_range`, or
    /// nearer than `min_range`). `out` is cleared and refilled (no allocation once it has grown).
    ///
    /// Noise: Gaussian `range_sigma`; with probability `spurious_rate` a beam returns a uniform
    /// range in `[min_range, spurious_max_range]` instead. The number of random draws per beam is
    /// fixed, so the noise sequence does not depend on the geometry.
    pub fn scan_into<R: Rng + ?Sized>(
        &mut self,
        t0: f64,
        mut robot_pose_at: impl FnMut(f64) -> Pose2,
        rng: &mut R,
        out: &mut Vec<f64>,
    ) {
        let mut robot = std::mem::take(&mut self.scratch.robot);
        robot.clear();
        robot.extend(
            (0..self.cfg.beams).map(|i| RobotAt::from_pose(robot_pose_at(self.beam_time(t0, i)))),
        );
        self.scratch.robot = robot;
        self.cast_scan(rng, out);
    }

    /// The buffer [`Laser::cast_scan`] reads the robot poses from, one per beam.
    pub(crate) fn robot_poses_mut(&mut self) -> &mut Vec<RobotAt> {
        &mut self.scratch.robot
    }

    /// [`Laser::scan_into`] with the robot poses already in [`Laser::robot_poses_mut`] (beams
    /// past its end are not cast).
    pub(crate) fn cast_scan<R: Rng + ?Sized>(&mut self, rng: &mut R, out: &mut Vec<f64>) {
        let limit = self.cfg.max_range + 5.0 * self.cfg.range_sigma;
        let (mx, my) = (self.mount.x, self.mount.y);
        let (mc, ms) = self.mount_rot;
        let mount_turns = self.mount.theta != 0.0;
        let mut rays = std::mem::take(&mut self.scratch.rays);
        rays.clear();
        let (mut lo_x, mut lo_y) = (f64::INFINITY, f64::INFINITY);
        let (mut hi_x, mut hi_y) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let beams = self.beam_dirs.iter().zip(&self.beam_angles);
        for (r, (&(bc, bs), &angle)) in self.scratch.robot.iter().zip(beams) {
            // The laser pose x_WR (+) x_RL; its heading is the robot's when the mount is straight.
            let ox = r.x + r.c * mx - r.s * my;
            let oy = r.y + r.s * mx + r.c * my;
            let (c, s) = if mount_turns {
                (r.c * mc - r.s * ms, r.s * mc + r.c * ms)
            } else {
                (r.c, r.s)
            };
            lo_x = lo_x.min(ox);
            lo_y = lo_y.min(oy);
            hi_x = hi_x.max(ox);
            hi_y = hi_y.max(oy);
            rays.push(Ray {
                ox,
                oy,
                cx: c * bc - s * bs,
                cy: s * bc + c * bs,
                bin: Self::bin_of(r.theta + self.mount.theta + angle),
            });
        }
        let (cx, cy) = ((lo_x + hi_x) / 2.0, (lo_y + hi_y) / 2.0);
        let rho = (hi_x - lo_x).hypot(hi_y - lo_y) / 2.0 * (1.0 + 1e-12) + DISTANCE_SLACK;
        self.build_bins(cx, cy, rho, limit);

        let cfg = &self.cfg;
        out.clear();
        for ray in &rays {
            let spurious = rng.random::<f64>() < cfg.spurious_rate;
            let noise: f64 = rng.sample(StandardNormal);
            let range = if spurious {
                rng.random_range(cfg.min_range..=cfg.spurious_max_range.max(cfg.min_range))
            } else {
                match self.cast_binned(ray, limit) {
                    Some(t) => {
                        let r = t + cfg.range_sigma * noise;
                        if r < cfg.min_range || r > cfg.max_range {
                            0.0
                        } else {
                            r
                        }
                    }
                    None => 0.0,
                }
            };
            out.push(range);
        }
        self.scratch.rays = rays;
    }
}

/// The straightforward scan the culled one replaced, kept as the test oracle: each beam from
/// `robot_pose_at(t).compose(mount)`, its direction from that pose's heading, a linear cast.
#[cfg(test)]
pub(crate) fn reference_scan<R: Rng + ?Sized>(
    laser: &Laser,
    t0: f64,
    mut robot_pose_at: impl FnMut(f64) -> Pose2,
    rng: &mut R,
    out: &mut Vec<f64>,
) {
    let cfg = &laser.cfg;
    let limit = cfg.max_range + 5.0 * cfg.range_sigma;
    out.clear();
    for (i, &(bc, bs)) in laser.beam_dirs.iter().enumerate() {
        let pose = robot_pose_at(laser.beam_time(t0, i)).compose(&laser.mount);
        let (s, c) = pose.theta.sin_cos();
        let (cx, cy) = (c * bc - s * bs, s * bc + c * bs);
        let spurious = rng.random::<f64>() < cfg.spurious_rate;
        let noise: f64 = rng.sample(StandardNormal);
        let range = if spurious {
            rng.random_range(cfg.min_range..=cfg.spurious_max_range.max(cfg.min_range))
        } else {
            match laser.cast(pose.position(), cx, cy, limit) {
                Some(t) => {
                    let r = t + cfg.range_sigma * noise;
                    if r < cfg.min_range || r > cfg.max_range {
                        0.0
                    } else {
                        r
                    }
                }
                None => 0.0,
            }
        };
        out.push(range);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::World;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;
    use std::path::Path;

    fn deployed_worlds() -> Vec<World> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds");
        let mut paths: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        paths.sort();
        let worlds: Vec<World> = paths
            .iter()
            .map(|p| World::load(p).unwrap_or_else(|e| panic!("{e}")))
            .collect();
        assert!(worlds.iter().any(|w| w.name() == "paper-room"));
        worlds
    }

    /// The corners, ends and circle tangents of a world's primitives: the rays most likely to
    /// slip between a culling interval's edge and a bin boundary.
    fn interesting_points(laser: &Laser) -> Vec<(f64, f64)> {
        let mut pts = Vec::new();
        for s in &laser.segments {
            pts.push((s.ax, s.ay));
            pts.push((s.ax + s.dx, s.ay + s.dy));
            pts.push((s.ax + 0.5 * s.dx, s.ay + 0.5 * s.dy));
        }
        for c in &laser.circles {
            for k in 0..8 {
                let a = f64::from(k) * PI / 4.0;
                pts.push((c.cx + c.r * a.cos(), c.cy + c.r * a.sin()));
            }
        }
        pts
    }

    /// The culled caster against the linear one on random rays from random discs in every
    /// deployed world: same hit (or none) to the bit. A third of the rays aim at a primitive's
    /// end, middle or circle rim, where culling mistakes would show.
    #[test]
    fn binned_cast_matches_the_linear_cast_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut rays = 0usize;
        let mut hits = 0usize;
        for world in deployed_worlds() {
            let mut laser = Laser::new(world.lidar(), world.obstacles()).unwrap();
            let limit = laser.cfg.max_range + 5.0 * laser.cfg.range_sigma;
            let targets = interesting_points(&laser);
            let (mut lo, mut hi) = (
                (f64::INFINITY, f64::INFINITY),
                (f64::NEG_INFINITY, f64::NEG_INFINITY),
            );
            for &(x, y) in &targets {
                lo = (lo.0.min(x), lo.1.min(y));
                hi = (hi.0.max(x), hi.1.max(y));
            }
            for disc in 0..400 {
                let cx = rng.random_range(lo.0 - 1.0..hi.0 + 1.0);
                let cy = rng.random_range(lo.1 - 1.0..hi.1 + 1.0);
                // Mostly scan-sized discs, some points, some far larger than any scan.
                let rho = match disc % 4 {
                    0 => 0.0,
                    1 => rng.random_range(0.0..0.05),
                    2 => rng.random_range(0.0..0.3),
                    _ => rng.random_range(0.0..3.0),
                };
                laser.build_bins(cx, cy, rho, limit);
                for k in 0..200 {
                    let r = rho * rng.random::<f64>().sqrt();
                    let a = rng.random_range(-PI..PI);
                    let (ox, oy) = (cx + r * a.cos(), cy + r * a.sin());
                    let angle = if k % 3 == 0 {
                        let (tx, ty) = targets[rng.random_range(0..targets.len())];
                        (ty - oy).atan2(tx - ox)
                    } else {
                        rng.random_range(-3.0 * PI..3.0 * PI)
                    };
                    let (dy, dx) = angle.sin_cos();
                    let ray = Ray {
                        ox,
                        oy,
                        cx: dx,
                        cy: dy,
                        bin: Laser::bin_of(angle),
                    };
                    let fast = laser.cast_binned(&ray, limit);
                    let slow = laser.cast(Vector2::new(ox, oy), dx, dy, limit);
                    assert_eq!(
                        fast.map(f64::to_bits),
                        slow.map(f64::to_bits),
                        "{}: ray from ({ox}, {oy}) at {angle} rad, disc ({cx}, {cy}) r {rho}: {fast:?} vs {slow:?}",
                        world.name()
                    );
                    rays += 1;
                    hits += usize::from(slow.is_some());
                }
            }
        }
        assert!(hits > rays / 2, "{hits} hits of {rays} rays");
    }

    /// Whole scans through the public closure API against the reference scan, from poses along
    /// a random trajectory: the noise draws line up and every range agrees (to rounding: with a
    /// turned mount the laser heading is rotated rather than recomputed).
    #[test]
    fn scans_match_the_reference_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for world in deployed_worlds() {
            for mount_deg in [0.0, 7.5] {
                let mut cfg = world.lidar().clone();
                cfg.mount[2] = mount_deg;
                let mut laser = Laser::new(&cfg, world.obstacles()).unwrap();
                let start = world.robot().start;
                for scan in 0..20 {
                    let (v, w) = (rng.random_range(-1.0..1.0), rng.random_range(-3.0..3.0));
                    let p0 = Pose2::new(
                        start.x + rng.random_range(-0.3..0.3),
                        start.y + rng.random_range(-0.3..0.3),
                        rng.random_range(-PI..PI),
                    );
                    let pose_at = |t: f64| {
                        p0.compose(&Pose2::new(
                            v * t * (w * t).cos(),
                            v * t * (w * t).sin(),
                            w * t,
                        ))
                    };
                    let seed = rng.random::<u64>();
                    let (mut fast, mut slow) = (Vec::new(), Vec::new());
                    laser.scan_into(
                        0.0,
                        pose_at,
                        &mut ChaCha8Rng::seed_from_u64(seed),
                        &mut fast,
                    );
                    reference_scan(
                        &laser,
                        0.0,
                        pose_at,
                        &mut ChaCha8Rng::seed_from_u64(seed),
                        &mut slow,
                    );
                    assert_eq!(fast.len(), slow.len());
                    for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
                        if mount_deg == 0.0 {
                            assert_eq!(
                                a.to_bits(),
                                b.to_bits(),
                                "{} scan {scan} beam {i}",
                                world.name()
                            );
                        } else {
                            assert!(
                                (a - b).abs() < 1e-9,
                                "{} scan {scan} beam {i}: {a} vs {b}",
                                world.name()
                            );
                        }
                    }
                }
            }
        }
    }
}
