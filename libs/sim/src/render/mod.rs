//! Images of the world from the trinocular rig (issue #7): three calibrated pinhole cameras
//! ([`geometry::camera::Rig`], `deploy/config/cameras.toml`) see the world from the robot's true
//! pose as 8-bit gray images.
//!
//! # The scene
//! - Walls are zero-thickness vertical segments from the floor to their height; each side of a
//!   wall has its own albedo (two rooms share a wall), with a low-amplitude procedural texture
//!   and a darker baseboard along the floor.
//! - A door opening shows what is behind it (an open door) or a leaf filling it (`open = false`)
//!   with an albedo 30-60 levels off the floor's, so its bottom edge shows. Around the opening,
//!   on both faces of the wall, a trim strip `trim_width` wide runs up both jambs and along the
//!   lintel (the wall above the door, up to the wall's height), 15-50 levels off the wall's
//!   albedo, drawn per door.
//! - Floor, and a ceiling at the tallest wall's height (or `ceiling_height`); boxes (sides and
//!   top) and cylinders (side and top).
//! - Lighting: a per-scene light direction shades vertical surfaces by orientation, brightness
//!   falls slowly with distance, walls are a little brighter near the ceiling; every frame draws
//!   an exposure shared by the cameras plus a small per-camera jitter, on top of a fixed
//!   per-camera gain mismatch. Then a Gaussian blur, sensor noise, rounding and clamping.
//!
//! Albedos, textures and the light direction are drawn from `scene_seed` and the world's name:
//! a world always looks the same. A frame depends only on the pose and the `rng` passed in.
//!
//! # How
//! The cameras must be level (no pitch, no roll; [`Renderer::new`] rejects others): then every
//! image column is one vertical plane through the optical centre, and the scene is a set of
//! vertical prisms, so a column is rendered from one 2D ray. The ray lists every primitive it
//! cuts, nearest first, up to the first one that spans floor to ceiling; the column is painted
//! far to near, each surface covering the rows between the projections of its top and bottom,
//! with exact fractional coverage of the boundary rows. Across columns, a column whose two
//! boundary rays and centre ray see the same surfaces (same primitives, faces and trim zones)
//! is uniform; otherwise the vertical edges inside it are located by bisection to 1/4096 px and
//! the column is the coverage-weighted mix of its parts. Edges are thus anti-aliased with their
//! exact area coverage, so a symmetric blur keeps them where `Camera::project` puts them.
//! About 12 ms of CPU per triplet on one core (`cargo bench -p sim --bench render`).

mod raster;
mod scene;

use crate::config::RenderConfig;
use crate::error::WorldError;
use crate::world::World;
use geometry::camera::{Camera, RIG_CAMERAS, Rig};
use geometry::{Pose2, Vector2, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use raster::Column;
use scene::{Hits, Lintel, Scene, lintels};

/// Largest image side accepted.
pub const MAX_IMAGE_SIDE: u32 = 4096;
/// Bisection steps locating a vertical edge inside a pixel column (1/4096 px).
const EDGE_BISECTIONS: usize = 12;
/// Tolerance on the camera's image-down axis being the robot's -z.
const LEVEL_TOLERANCE: f64 = 1e-6;

/// Why a renderer could not be built, or a frame not written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Config(#[from] WorldError),
    #[error(
        "camera[{camera}] is not level (pitch and roll must be 0): the renderer draws each image column as one vertical plane"
    )]
    NotLevel { camera: usize },
    #[error(
        "camera[{camera}] is at height {height} m, not between the floor and the ceiling ({ceiling} m)"
    )]
    CameraHeight {
        camera: usize,
        height: f64,
        ceiling: f64,
    },
    #[error("camera[{camera}]: a {width}x{height} image is empty or larger than {MAX_IMAGE_SIDE}")]
    ImageSize {
        camera: usize,
        width: u32,
        height: u32,
    },
    #[error("image buffer {camera} holds {got} bytes, {expected} needed")]
    BufferSize {
        camera: usize,
        expected: usize,
        got: usize,
    },
}

/// A level camera as the column caster wants it, in the robot frame.
#[derive(Debug, Clone, Copy)]
struct LevelCamera {
    /// Optical centre (x, y) and height.
    position: Vector2<f64>,
    height: f64,
    /// Horizontal optical axis and image-right direction (unit vectors).
    forward: Vector2<f64>,
    right: Vector2<f64>,
    cols: usize,
    rows: usize,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
}

/// Renders the three images of a rig in a world. Built once per world and rig (the scene's
/// geometry, materials and textures are precomputed); [`Renderer::render`] then allocates
/// nothing.
#[derive(Debug, Clone)]
pub struct Renderer {
    scene: Scene,
    cameras: [LevelCamera; RIG_CAMERAS],
    cfg: RenderConfig,
    kernel: Vec<f32>,
    /// Column-major radiance of the camera being rendered, and blur scratch.
    img: Vec<f32>,
    tmp: Vec<f32>,
    col: Vec<f32>,
    part: Vec<f32>,
    /// Signatures of the rays through the column boundaries.
    sigs: Vec<u64>,
    /// Per row of the camera being rendered: floor or ceiling depth.
    plane_depth: Vec<f64>,
}

impl Renderer {
    /// Checks `cfg` (like a world's `[render]` table) and the rig (level cameras between floor
    /// and ceiling, sane image sizes), and precomputes the scene.
    pub fn new(world: &World, rig: &Rig, cfg: &RenderConfig) -> Result<Renderer, RenderError> {
        cfg.validate("render config")?;
        let ceiling = cfg.ceiling_height.unwrap_or_else(|| {
            let tallest = world.walls.iter().map(|w| w.height).fold(0.0, f64::max);
            if tallest > 0.0 { tallest } else { 2.5 }
        });
        let mut cameras = Vec::with_capacity(RIG_CAMERAS);
        for (i, cam) in rig.cameras.iter().enumerate() {
            cameras.push(level_camera(i, cam, ceiling)?);
        }
        let [a, b, c] = [cameras[0], cameras[1], cameras[2]];
        let pixels = [a, b, c].iter().map(|k| k.cols * k.rows).max().unwrap_or(0);
        let rows = [a, b, c].iter().map(|k| k.rows).max().unwrap_or(0);
        let cols = [a, b, c].iter().map(|k| k.cols).max().unwrap_or(0);
        Ok(Renderer {
            scene: Scene::new(world, cfg, ceiling),
            cameras: [a, b, c],
            cfg: cfg.clone(),
            kernel: raster::gaussian_kernel(cfg.blur_sigma_px),
            img: vec![0.0; pixels],
            tmp: vec![0.0; pixels],
            col: vec![0.0; rows],
            part: vec![0.0; rows],
            sigs: vec![0; cols + 1],
            plane_depth: vec![0.0; rows],
        })
    }

    /// `(width, height)` of camera `i`'s images.
    pub fn image_size(&self, camera: usize) -> Option<(usize, usize)> {
        self.cameras.get(camera).map(|c| (c.cols, c.rows))
    }

    /// The ceiling's height, metres.
    pub fn ceiling_height(&self) -> f64 {
        self.scene.ceiling_height
    }

    /// Renders the three images seen from the robot at `robot_in_world` into `out` (row-major,
    /// `width * height` bytes each, camera `i` into `out[i]`). Draws the frame's exposure and
    /// the sensor noise from `rng`: the same pose and `rng` state give the same bytes.
    pub fn render<R: Rng + ?Sized>(
        &mut self,
        robot_in_world: Pose2,
        rng: &mut R,
        out: [&mut [u8]; RIG_CAMERAS],
    ) -> Result<(), RenderError> {
        for (i, (buf, cam)) in out.iter().zip(&self.cameras).enumerate() {
            let expected = cam.cols * cam.rows;
            if buf.len() != expected {
                return Err(RenderError::BufferSize {
                    camera: i,
                    expected,
                    got: buf.len(),
                });
            }
        }
        let exposure = (self.cfg.exposure_sigma * rng.sample::<f64, _>(StandardNormal))
            .exp()
            .clamp(0.6, 1.6);
        let jitter: [f64; RIG_CAMERAS] = [0; RIG_CAMERAS].map(|_: i32| {
            (self.cfg.camera_exposure_sigma * rng.sample::<f64, _>(StandardNormal)).exp()
        });
        for (i, buf) in out.into_iter().enumerate() {
            let cam = self.cameras[i];
            self.render_radiance(&cam, robot_in_world);
            let n = cam.cols * cam.rows;
            raster::blur(
                &mut self.img[..n],
                &mut self.tmp[..n],
                cam.cols,
                cam.rows,
                &self.kernel,
            );
            let gain = (exposure * jitter[i]) as f32 * self.scene.gains[i];
            raster::expose(
                &self.img[..n],
                cam.cols,
                cam.rows,
                gain,
                self.cfg.noise_sigma as f32,
                rng,
                buf,
            );
        }
        Ok(())
    }

    /// The noise-free, unblurred image of one camera into `self.img` (column-major).
    fn render_radiance(&mut self, cam: &LevelCamera, robot: Pose2) {
        let o = robot.transform_point(cam.position);
        let rot = |v: Vector2<f64>| {
            let (s, c) = robot.theta.sin_cos();
            Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
        };
        let (fwd, right) = (rot(cam.forward), rot(cam.right));
        let ceiling = self.scene.ceiling_height;
        for (r, s) in self.plane_depth.iter_mut().enumerate().take(cam.rows) {
            let dv = r as f64 - cam.cy;
            *s = if dv > 1e-3 {
                cam.fy * cam.height / dv
            } else if dv < -1e-3 {
                cam.fy * (ceiling - cam.height) / -dv
            } else {
                1e6
            };
        }
        let column = Column {
            scene: &self.scene,
            ox: o.x,
            oy: o.y,
            zc: cam.height,
            fy: cam.fy,
            cy: cam.cy,
            plane_depth: &self.plane_depth[..cam.rows],
            amp: self.cfg.texture_amplitude as f32,
            shading: self.cfg.shading as f32,
            falloff: self.cfg.falloff_per_m as f32,
            baseboard: self.cfg.baseboard_height,
        };
        let scene = &self.scene;
        // The column direction at image abscissa u (depth along the optical axis = 1).
        let dir = |u: f64| {
            let a = (u - cam.cx) / cam.fx;
            (fwd.x + a * right.x, fwd.y + a * right.y)
        };
        let mut hits = Hits::default();
        let sig_at = |u: f64, hits: &mut Hits| {
            let (hx, hy) = dir(u);
            scene.cast(o.x, o.y, hx, hy, hits);
            hits.signature()
        };
        for (b, sig) in self.sigs.iter_mut().enumerate().take(cam.cols + 1) {
            *sig = sig_at(b as f64 - 0.5, &mut hits);
        }
        let rows = cam.rows;
        let col = &mut self.col[..rows];
        let part = &mut self.part[..rows];
        for c in 0..cam.cols {
            let uc = c as f64;
            let sig_c = sig_at(uc, &mut hits);
            let (sl, sr) = (self.sigs[c], self.sigs[c + 1]);
            let dst = &mut self.img[c * rows..(c + 1) * rows];
            if sl == sig_c && sig_c == sr {
                let (hx, hy) = dir(uc);
                column.render(hx, hy, &hits, dst);
                continue;
            }
            // Edges inside this column: find them, render each part at its middle.
            let bisect = |mut lo: f64, mut hi: f64, sig_lo: u64, hits: &mut Hits| {
                for _ in 0..EDGE_BISECTIONS {
                    let mid = 0.5 * (lo + hi);
                    if sig_at(mid, hits) == sig_lo {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                0.5 * (lo + hi)
            };
            let (ul, ur) = (uc - 0.5, uc + 0.5);
            let t1 = if sl != sig_c {
                bisect(ul, uc, sl, &mut hits)
            } else {
                ul
            };
            let t2 = if sig_c != sr {
                bisect(uc, ur, sig_c, &mut hits)
            } else {
                ur
            };
            col.fill(0.0);
            for (a, b) in [(ul, t1), (t1, t2), (t2, ur)] {
                let w = (b - a) as f32;
                if w <= 0.0 {
                    continue;
                }
                let (hx, hy) = dir(0.5 * (a + b));
                scene.cast(o.x, o.y, hx, hy, &mut hits);
                column.render(hx, hy, &hits, part);
                for (d, p) in col.iter_mut().zip(part.iter()) {
                    *d += w * p;
                }
            }
            dst.copy_from_slice(col);
        }
    }
}

fn level_camera(i: usize, cam: &Camera, ceiling: f64) -> Result<LevelCamera, RenderError> {
    let k = &cam.intrinsics;
    if k.width == 0 || k.height == 0 || k.width > MAX_IMAGE_SIDE || k.height > MAX_IMAGE_SIDE {
        return Err(RenderError::ImageSize {
            camera: i,
            width: k.width,
            height: k.height,
        });
    }
    let m = cam.rotation.matrix();
    let down = m.column(1);
    if (down - Vector3::new(0.0, 0.0, -1.0)).norm() > LEVEL_TOLERANCE {
        return Err(RenderError::NotLevel { camera: i });
    }
    let height = cam.position.z;
    if !(height > 0.0 && height < ceiling) {
        return Err(RenderError::CameraHeight {
            camera: i,
            height,
            ceiling,
        });
    }
    let (fwd, right) = (m.column(2), m.column(0));
    Ok(LevelCamera {
        position: Vector2::new(cam.position.x, cam.position.y),
        height,
        forward: Vector2::new(fwd.x, fwd.y).normalize(),
        right: Vector2::new(right.x, right.y).normalize(),
        cols: k.width as usize,
        rows: k.height as usize,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
    })
}

/// The true pose of door `door` in the robot frame (centre of the opening, normal pointing out
/// of the room), for the evaluation harness.
pub fn door_in_robot(world: &World, robot_in_world: Pose2, door: usize) -> Option<Pose2> {
    world
        .doors
        .get(door)
        .map(|d| robot_in_world.relative(&d.pose))
}

/// Ground truth for the vision evaluation: true when the four corners of door `door` (both
/// jambs at the floor and at the door's height) project inside all three images and each
/// camera's line of sight to each corner is clear. The occlusion test is exact for the world's
/// primitives (wall pieces, leaves, lintels, boxes, cylinders) but ignores the last 2 cm before
/// the corner, so the wall ending at the jamb and the door's own leaf and lintel never hide it;
/// a corner grazed by another object within those 2 cm counts as visible.
pub fn door_fully_visible(world: &World, robot_in_world: Pose2, rig: &Rig, door: usize) -> bool {
    let Some(d) = world.doors.get(door) else {
        return false;
    };
    let lintels = lintels(world);
    let corners = [
        (d.jambs[0], 0.0),
        (d.jambs[0], d.height),
        (d.jambs[1], 0.0),
        (d.jambs[1], d.height),
    ];
    rig.cameras.iter().all(|cam| {
        let c2 = robot_in_world.transform_point(Vector2::new(cam.position.x, cam.position.y));
        let c3 = Vector3::new(c2.x, c2.y, cam.position.z);
        corners.iter().all(|&(p, z)| {
            let in_robot = robot_in_world.inverse_transform_point(p);
            let visible = cam
                .project(&Vector3::new(in_robot.x, in_robot.y, z))
                .is_some_and(|uv| cam.in_image(&uv));
            visible && line_of_sight(world, &lintels, c3, Vector3::new(p.x, p.y, z))
        })
    })
}

/// True when nothing solid lies on the segment from `from` to within 2 cm of `to` (world frame).
fn line_of_sight(world: &World, lintels: &[Lintel], from: Vector3<f64>, to: Vector3<f64>) -> bool {
    let d = to - from;
    let len2d = d.x.hypot(d.y);
    if len2d < 0.03 {
        return true;
    }
    let t_max = 1.0 - 0.02 / len2d;
    let z_at = |t: f64| from.z + t * d.z;
    let blocks_segment = |a: Vector2<f64>, b: Vector2<f64>, z0: f64, z1: f64| {
        let e = b - a;
        let denom = d.x * e.y - d.y * e.x;
        if denom.abs() < 1e-12 {
            return false;
        }
        let (wx, wy) = (a.x - from.x, a.y - from.y);
        let t = (wx * e.y - wy * e.x) / denom;
        let k = (wx * d.y - wy * d.x) / denom;
        t > 0.0 && t < t_max && (0.0..=1.0).contains(&k) && (z0..=z1).contains(&z_at(t))
    };
    let obstacles = world.obstacles();
    if obstacles
        .segments
        .iter()
        .any(|s| blocks_segment(s.a, s.b, 0.0, s.height))
    {
        return false;
    }
    if lintels.iter().any(|l| blocks_segment(l.a, l.b, l.z0, l.z1)) {
        return false;
    }
    !obstacles.circles.iter().any(|c| {
        let (wx, wy) = (from.x - c.center.x, from.y - c.center.y);
        let a = d.x * d.x + d.y * d.y;
        let b = wx * d.x + wy * d.y;
        let cc = wx * wx + wy * wy - c.radius * c.radius;
        let disc = b * b - a * cc;
        if disc <= 0.0 {
            return false;
        }
        let sq = disc.sqrt();
        [(-b - sq) / a, (-b + sq) / a]
            .iter()
            .any(|&t| t > 0.0 && t < t_max && (0.0..=c.height).contains(&z_at(t)))
    })
}

#[cfg(test)]
mod tests;
