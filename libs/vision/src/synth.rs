//! A tiny rasterizer for the unit tests and the benchmark (compiled into both with `#[path]`):
//! planar convex polygons of constant albedo painted in list order (back to front) with
//! exact pixel-area coverage (anti-aliased edges), then a Gaussian blur and Gaussian
//! noise, quantised to 8 bits. Only as much as the tests need; `libs/sim` has the real renderer.

#![allow(dead_code)] // each includer uses a different part
use geometry::Pose2;
use geometry::camera::Camera;
use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A planar convex polygon (corners in order, robot frame) of constant gray level.
#[derive(Debug, Clone)]
pub struct Quad {
    pub corners: Vec<Vector3<f64>>,
    pub albedo: f64,
}

/// Image formation: background level, blur and noise.
#[derive(Debug, Clone, Copy)]
pub struct Imaging {
    pub background: f64,
    pub blur_sigma_px: f64,
    pub noise_sigma: f64,
    pub seed: u64,
}

impl Default for Imaging {
    fn default() -> Self {
        Imaging {
            background: 185.0,
            blur_sigma_px: 0.7,
            noise_sigma: 2.0,
            seed: 1,
        }
    }
}

/// Clips a camera-frame polygon to `z >= near` (Sutherland-Hodgman, one plane).
fn clip_near(poly: &[Vector3<f64>], near: f64) -> Vec<Vector3<f64>> {
    let mut out = Vec::with_capacity(poly.len() + 1);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (ina, inb) = (a.z >= near, b.z >= near);
        if ina {
            out.push(a);
        }
        if ina != inb {
            let t = (near - a.z) / (b.z - a.z);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// The exact area of the pixel square centred at `(x, y)` inside all `edges` (the square
/// clipped by each half-plane, then the shoelace formula).
fn pixel_coverage(edges: &[[f64; 3]], x: f64, y: f64) -> f64 {
    let mut poly = vec![
        Vector2::new(x - 0.5, y - 0.5),
        Vector2::new(x + 0.5, y - 0.5),
        Vector2::new(x + 0.5, y + 0.5),
        Vector2::new(x - 0.5, y + 0.5),
    ];
    for e in edges {
        let f = |p: &Vector2<f64>| e[0] * p.x + e[1] * p.y + e[2];
        let mut out = Vec::with_capacity(poly.len() + 1);
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let (fa, fb) = (f(&a), f(&b));
            if fa >= 0.0 {
                out.push(a);
            }
            if (fa >= 0.0) != (fb >= 0.0) {
                out.push(a + (b - a) * (fa / (fa - fb)));
            }
        }
        poly = out;
        if poly.len() < 3 {
            return 0.0;
        }
    }
    let twice: f64 = (0..poly.len())
        .map(|i| {
            let (p, r) = (poly[i], poly[(i + 1) % poly.len()]);
            p.x * r.y - r.x * p.y
        })
        .sum();
    (0.5 * twice).abs()
}

/// Paints `quads` in order into a float image seen by `cam`.
pub fn paint(cam: &Camera, quads: &[Quad], background: f64) -> Vec<f64> {
    let k = cam.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let mut img = vec![background; w * h];
    for q in quads {
        let in_cam: Vec<Vector3<f64>> = q.corners.iter().map(|p| cam.to_camera(p)).collect();
        let clipped = clip_near(&in_cam, 0.05);
        if clipped.len() < 3 {
            continue;
        }
        let pts: Vec<Vector2<f64>> = clipped
            .iter()
            .map(|p| Vector2::new(k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy))
            .collect();
        // Edge lines (a, b, c) with a x + b y + c >= 0 inside, (a, b) unit.
        let area: f64 = (0..pts.len())
            .map(|i| {
                let (p, r) = (pts[i], pts[(i + 1) % pts.len()]);
                p.x * r.y - r.x * p.y
            })
            .sum();
        let sign = if area >= 0.0 { 1.0 } else { -1.0 };
        let edges: Vec<[f64; 3]> = (0..pts.len())
            .filter_map(|i| {
                let (p, r) = (pts[i], pts[(i + 1) % pts.len()]);
                let d = r - p;
                let len = d.norm();
                (len > 1e-12).then(|| {
                    let (a, b) = (-d.y * sign / len, d.x * sign / len);
                    [a, b, -(a * p.x + b * p.y)]
                })
            })
            .collect();
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in &pts {
            x0 = x0.min(p.x);
            y0 = y0.min(p.y);
            x1 = x1.max(p.x);
            y1 = y1.max(p.y);
        }
        let xa = (x0.floor() - 1.0).max(0.0) as usize;
        let ya = (y0.floor() - 1.0).max(0.0) as usize;
        let xb = ((x1.ceil() + 1.0).max(0.0) as usize).min(w - 1);
        let yb = ((y1.ceil() + 1.0).max(0.0) as usize).min(h - 1);
        if xa > xb || ya > yb {
            continue;
        }
        for y in ya..=yb {
            for x in xa..=xb {
                let (fx, fy) = (x as f64, y as f64);
                let m = edges
                    .iter()
                    .map(|e| e[0] * fx + e[1] * fy + e[2])
                    .fold(f64::MAX, f64::min);
                let cover = if m >= 0.75 {
                    1.0
                } else if m <= -0.75 {
                    0.0
                } else {
                    pixel_coverage(&edges, fx, fy)
                };
                if cover > 0.0 {
                    let v = &mut img[y * w + x];
                    *v = cover * q.albedo + (1.0 - cover) * *v;
                }
            }
        }
    }
    img
}

/// Blur, noise and quantisation of a painted image.
pub fn expose(img: &[f64], w: usize, h: usize, imaging: &Imaging) -> Vec<u8> {
    let mut blurred = img.to_vec();
    if imaging.blur_sigma_px > 0.0 {
        let r = (3.0 * imaging.blur_sigma_px).ceil() as i64;
        let kernel: Vec<f64> = (-r..=r)
            .map(|i| (-0.5 * (i as f64 / imaging.blur_sigma_px).powi(2)).exp())
            .collect();
        let sum: f64 = kernel.iter().sum();
        let kernel: Vec<f64> = kernel.iter().map(|k| k / sum).collect();
        let mut tmp = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (i, kv) in kernel.iter().enumerate() {
                    let xx = (x as i64 + i as i64 - r).clamp(0, w as i64 - 1) as usize;
                    acc += kv * img[y * w + xx];
                }
                tmp[y * w + x] = acc;
            }
        }
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (i, kv) in kernel.iter().enumerate() {
                    let yy = (y as i64 + i as i64 - r).clamp(0, h as i64 - 1) as usize;
                    acc += kv * tmp[yy * w + x];
                }
                blurred[y * w + x] = acc;
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(imaging.seed);
    let noise = Normal::new(0.0, imaging.noise_sigma.max(1e-12)).unwrap();
    blurred
        .iter()
        .map(|&v| {
            let n = if imaging.noise_sigma > 0.0 {
                noise.sample(&mut rng)
            } else {
                0.0
            };
            (v + n).round().clamp(0.0, 255.0) as u8
        })
        .collect()
}

/// Renders `quads` as `cam` sees them.
pub fn render(cam: &Camera, quads: &[Quad], imaging: &Imaging) -> Vec<u8> {
    let k = cam.intrinsics;
    let img = paint(cam, quads, imaging.background);
    expose(&img, k.width as usize, k.height as usize, imaging)
}

/// A door scene, like the worlds' doors: a 2.5 m wall with a gap `width` wide and 2.0 m high,
/// a trim strip on the wall face around the gap, the next room's floor and far wall seen
/// through it, or a leaf when closed. `door` is the gap's centre on the floor with its normal
/// (pointing away from the robot), robot frame.
#[derive(Debug, Clone, Copy)]
pub struct DoorScene {
    pub door: Pose2,
    pub width_m: f64,
    pub height_m: f64,
    pub open: bool,
    pub trim_m: f64,
    pub wall_half_length_m: f64,
}

impl DoorScene {
    pub fn new(door: Pose2, width_m: f64, open: bool) -> Self {
        DoorScene {
            door,
            width_m,
            height_m: 2.0,
            open,
            trim_m: 0.05,
            wall_half_length_m: 5.0,
        }
    }

    /// A point `s` along the wall (to the left seen from the robot), `depth` beyond it and at
    /// height `z`.
    pub fn at(&self, s: f64, depth: f64, z: f64) -> Vector3<f64> {
        let (sn, cs) = self.door.theta.sin_cos();
        Vector3::new(
            self.door.x - sn * s + cs * depth,
            self.door.y + cs * s + sn * depth,
            z,
        )
    }

    /// A rectangle in the plane `depth`, from `s0` to `s1` along the wall and `z0` to `z1`.
    fn rect(&self, s0: f64, s1: f64, z0: f64, z1: f64, depth: f64, albedo: f64) -> Quad {
        Quad {
            corners: vec![
                self.at(s0, depth, z0),
                self.at(s1, depth, z0),
                self.at(s1, depth, z1),
                self.at(s0, depth, z1),
            ],
            albedo,
        }
    }

    fn floor(&self, s0: f64, s1: f64, d0: f64, d1: f64, albedo: f64) -> Quad {
        Quad {
            corners: vec![
                self.at(s0, d0, 0.0),
                self.at(s1, d0, 0.0),
                self.at(s1, d1, 0.0),
                self.at(s0, d1, 0.0),
            ],
            albedo,
        }
    }

    /// The polygons, back to front.
    pub fn quads(&self) -> Vec<Quad> {
        let (hw, h, t, big) = (
            0.5 * self.width_m,
            self.height_m,
            self.trim_m,
            self.wall_half_length_m,
        );
        let near = -(self.door.position().norm() - 0.3);
        vec![
            // the next room: far wall 3.7 m behind, its floor
            self.rect(-big, big, 0.0, 2.5, 3.7, 100.0),
            self.floor(-big, big, 0.0, 3.7, 92.0),
            // this room's floor, up to near the robot
            self.floor(-big, big, near, 0.0, 92.0),
            // the wall with the gap (pieces overlap where they have the same albedo)
            self.rect(-big, -hw, 0.0, 2.5, 0.0, 112.0),
            self.rect(hw, big, 0.0, 2.5, 0.0, 112.0),
            self.rect(-big, big, h, 2.5, 0.0, 112.0),
            // trim on the wall face
            self.rect(-hw - t, -hw, 0.0, h + t, -0.002, 140.0),
            self.rect(hw, hw + t, 0.0, h + t, -0.002, 140.0),
            self.rect(-hw - t, hw + t, h, h + t, -0.002, 140.0),
        ]
        .into_iter()
        .chain((!self.open).then(|| self.rect(-hw, hw, 0.01, h, 0.0, 122.0)))
        .collect()
    }
}
