//! 2D laser ray casting at the scan-plane height, one beam at a time at that beam's own time.

use crate::config::LidarConfig;
use crate::error::WorldError;
use crate::world::Obstacles;
use geometry::{Pose2, Vector2};
use rand::Rng;
use rand_distr::StandardNormal;

#[derive(Debug, Clone, Copy)]
struct RaySegment {
    ax: f64,
    ay: f64,
    dx: f64,
    dy: f64,
}

#[derive(Debug, Clone, Copy)]
struct RayCircle {
    cx: f64,
    cy: f64,
    r2: f64,
}

/// A simulated scanning laser: the obstacles cut by its scan plane, flattened for casting (a few
/// dozen segments and circles in a room; a linear pass over them per ray is faster than any tree
/// at that size, and allocates nothing).
#[derive(Debug, Clone)]
pub struct Laser {
    cfg: LidarConfig,
    mount: Pose2,
    beam_dt_s: f64,
    /// `(cos, sin)` of each beam angle in the laser frame.
    beam_dirs: Vec<(f64, f64)>,
    segments: Vec<RaySegment>,
    circles: Vec<RayCircle>,
}

impl Laser {
    /// A laser seeing the obstacles of `obstacles` taller than `cfg.height`; `cfg` is checked
    /// like a world file's `[lidar]` table.
    pub fn new(cfg: &LidarConfig, obstacles: &Obstacles) -> Result<Laser, WorldError> {
        cfg.validate("lidar config")?;
        let h = cfg.height;
        Ok(Laser {
            cfg: cfg.clone(),
            mount: cfg.mount_pose(),
            beam_dt_s: cfg.beam_dt_s(),
            beam_dirs: (0..cfg.beams)
                .map(|i| {
                    let (s, c) = cfg.beam_angle_rad(i).sin_cos();
                    (c, s)
                })
                .collect(),
            segments: obstacles
                .segments
                .iter()
                .filter(|s| s.height > h)
                .map(|s| RaySegment {
                    ax: s.a.x,
                    ay: s.a.y,
                    dx: s.b.x - s.a.x,
                    dy: s.b.y - s.a.y,
                })
                .collect(),
            circles: obstacles
                .circles
                .iter()
                .filter(|c| c.height > h)
                .map(|c| RayCircle {
                    cx: c.center.x,
                    cy: c.center.y,
                    r2: c.radius * c.radius,
                })
                .collect(),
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
    /// closer than `limit`, noise-free.
    pub fn cast(&self, origin: Vector2<f64>, cx: f64, cy: f64, limit: f64) -> Option<f64> {
        let (ox, oy) = (origin.x, origin.y);
        let mut best = limit;
        for s in &self.segments {
            // origin + t u = a + k d: Cramer's rule with 2D cross products.
            let denom = cx * s.dy - cy * s.dx;
            if denom.abs() < 1e-12 {
                continue;
            }
            let (wx, wy) = (s.ax - ox, s.ay - oy);
            let t = (wx * s.dy - wy * s.dx) / denom;
            if t <= 0.0 || t >= best {
                continue;
            }
            let k = (wx * cy - wy * cx) / denom;
            if (0.0..=1.0).contains(&k) {
                best = t;
            }
        }
        for c in &self.circles {
            let (wx, wy) = (c.cx - ox, c.cy - oy);
            let tc = wx * cx + wy * cy;
            if tc <= 0.0 {
                continue;
            }
            let d2 = wx * wx + wy * wy - tc * tc;
            if d2 >= c.r2 {
                continue;
            }
            let t = tc - (c.r2 - d2).sqrt();
            if t > 0.0 && t < best {
                best = t;
            }
        }
        (best < limit).then_some(best)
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
        &self,
        t0: f64,
        mut robot_pose_at: impl FnMut(f64) -> Pose2,
        rng: &mut R,
        out: &mut Vec<f64>,
    ) {
        let cfg = &self.cfg;
        let limit = cfg.max_range + 5.0 * cfg.range_sigma;
        out.clear();
        for (i, &(bc, bs)) in self.beam_dirs.iter().enumerate() {
            let laser = robot_pose_at(self.beam_time(t0, i)).compose(&self.mount);
            let (s, c) = laser.theta.sin_cos();
            let (cx, cy) = (c * bc - s * bs, s * bc + c * bs);
            let spurious = rng.random::<f64>() < cfg.spurious_rate;
            let noise: f64 = rng.sample(StandardNormal);
            let range = if spurious {
                rng.random_range(cfg.min_range..=cfg.spurious_max_range.max(cfg.min_range))
            } else {
                match self.cast(laser.position(), cx, cy, limit) {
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
}
