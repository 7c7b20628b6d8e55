//! The world as the renderer sees it: vertical primitives with height ranges and materials
//! (albedo, texture offsets), and the 2D ray caster that lists every primitive a column's
//! vertical plane cuts, nearest first.

use crate::config::RenderConfig;
use crate::world::{ObstacleId, World};
use geometry::Vector2;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

/// Samples of a texture table, 1 cm apart (a period of 40.96 m).
const TEX_LEN: usize = 4096;
const TEX_MASK: i64 = TEX_LEN as i64 - 1;
const TEX_PER_M: f64 = 100.0;
/// The most primitives one column ray keeps (the nearest ones).
pub(crate) const MAX_HITS: usize = 24;
/// A jamb is where a wall piece ends within this of a door's jamb point.
const JAMB_MATCH: f64 = 0.02;
/// Rays start this far in front of the optical centre (nothing is nearer in a valid world).
const T_MIN: f64 = 1e-4;

/// Smooth 1D noise tables, values in `[-1, 1]`, shared by every surface (each with its own
/// offsets, so no two surfaces look alike).
#[derive(Debug, Clone)]
pub(crate) struct Textures {
    tables: [Box<[f32; TEX_LEN]>; 4],
}

impl Textures {
    fn new(rng: &mut ChaCha8Rng) -> Textures {
        let table = |rng: &mut ChaCha8Rng| {
            let white: Vec<f32> = (0..TEX_LEN).map(|_| rng.random_range(-1.0..1.0)).collect();
            // Two octaves: ~10 cm grain over ~40 cm blotches.
            let fine = smooth(&smooth(&white, 5), 5);
            let coarse = smooth(&smooth(&white, 20), 20);
            let mixed: Vec<f32> = fine
                .iter()
                .zip(&coarse)
                .map(|(f, c)| 0.5 * f + c * 2.0)
                .collect();
            let max = mixed.iter().fold(1e-6_f32, |m, v| m.max(v.abs()));
            let mut t = Box::new([0.0_f32; TEX_LEN]);
            for (d, v) in t.iter_mut().zip(&mixed) {
                *d = v / max;
            }
            t
        };
        Textures {
            tables: [table(rng), table(rng), table(rng), table(rng)],
        }
    }

    /// Table `k` at `x` metres, linearly interpolated, periodic.
    #[inline(always)]
    pub(crate) fn at(&self, k: usize, x: f64) -> f32 {
        let t = &self.tables[k & 3];
        let p = x * TEX_PER_M;
        // floor() without the libm call (baseline x86-64 has no rounding instruction).
        let i = p as i64;
        let i = if (i as f64) > p { i - 1 } else { i };
        let f = (p - i as f64) as f32;
        let a = t[(i & TEX_MASK) as usize];
        let b = t[((i + 1) & TEX_MASK) as usize];
        a + (b - a) * f
    }
}

/// Cyclic box filter of half-width `r`.
fn smooth(v: &[f32], r: usize) -> Vec<f32> {
    let n = v.len();
    let w = (2 * r + 1) as f32;
    (0..n)
        .map(|i| (0..=2 * r).map(|k| v[(i + n + k - r) % n]).sum::<f32>() / w)
        .collect()
}

/// What a surface looks like: albedo in gray levels and where it reads the texture tables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Material {
    pub albedo: f32,
    pub offsets: [f64; 4],
}

impl Material {
    fn draw(rng: &mut ChaCha8Rng, albedo: f64) -> Material {
        let period = TEX_LEN as f64 / TEX_PER_M;
        Material {
            albedo: albedo as f32,
            offsets: [
                rng.random_range(0.0..period),
                rng.random_range(0.0..period),
                rng.random_range(0.0..period),
                rng.random_range(0.0..period),
            ],
        }
    }

    fn with_albedo(self, albedo: f64) -> Material {
        Material {
            albedo: albedo as f32,
            ..self
        }
    }
}

/// A door frame's trim at one end of a wall piece: the strip of `trim_width` along the wall,
/// from the floor to `top` (the door height plus the trim width), per wall side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Trim {
    pub top: f64,
    pub mat: [Material; 2],
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Shape {
    /// `a + k d`, `k` in `[0, 1]`, `len = |d|`; `nl` = n.l of the normal on each side.
    Segment {
        ax: f64,
        ay: f64,
        dx: f64,
        dy: f64,
        len: f64,
        nl: [f32; 2],
    },
    Circle {
        cx: f64,
        cy: f64,
        r: f64,
    },
    /// Axis-aligned; faces 0..4 = -x, +x, -y, +y with `nl` each.
    Aabb {
        min: Vector2<f64>,
        max: Vector2<f64>,
        nl: [f32; 4],
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Kind {
    /// A wall piece, with the door trims at its start (`k = 0`) and end (`k = 1`).
    Wall { trims: [Option<Trim>; 2] },
    /// The wall above a door opening, with the door's trim along its bottom.
    Lintel { trim: [Material; 2] },
    /// A closed door's leaf.
    Leaf,
    /// A box or a cylinder: a front face and a top.
    Solid,
}

/// One vertical primitive: its footprint, height range and materials. For walls, lintels and
/// leaves `mat` is per side (0: left of `a -> b`); for solids `[sides, top]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Prim {
    pub shape: Shape,
    pub kind: Kind,
    pub z0: f64,
    pub z1: f64,
    pub mat: [Material; 2],
    /// Texture coordinate of `a` (so the pieces of one wall share one texture).
    pub along0: f64,
    /// Covers the whole column from the floor to the ceiling: nothing behind it is seen.
    pub terminal: bool,
}

/// One primitive cut by a column's ray `o + s h` (`s` is the depth along the optical axis).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Hit {
    pub s: f64,
    pub prim: u32,
    /// The far side of a solid, standing for its top face; `s_near` is where the ray enters.
    pub top: bool,
    pub s_near: f64,
    /// Wall side (0, 1) or solid face; part of the signature.
    pub face: u8,
    /// 0: plain; 1 or 2: inside the trim at a piece's start or end.
    pub zone: u8,
    /// Texture coordinate along the surface, metres.
    pub along: f64,
    /// Cosine between the surface normal and the light's horizontal direction.
    pub nl: f32,
}

/// The hits of one ray, nearest first, cut after the first terminal one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hits {
    pub n: usize,
    pub h: [Hit; MAX_HITS],
}

impl Default for Hits {
    fn default() -> Self {
        Hits {
            n: 0,
            h: [Hit::default(); MAX_HITS],
        }
    }
}

impl Hits {
    fn push(&mut self, hit: Hit) {
        // Insertion keeps the list sorted; beyond MAX_HITS the farthest is dropped.
        let mut i = self.n.min(MAX_HITS - 1);
        if self.n == MAX_HITS && hit.s >= self.h[MAX_HITS - 1].s {
            return;
        }
        while i > 0 && self.h[i - 1].s > hit.s {
            self.h[i] = self.h[i - 1];
            i -= 1;
        }
        self.h[i] = hit;
        self.n = (self.n + 1).min(MAX_HITS);
    }

    pub fn as_slice(&self) -> &[Hit] {
        &self.h[..self.n]
    }

    /// What the column looks like, horizontally: which surfaces, faces and trim zones, in
    /// order. Columns with equal signatures differ only continuously.
    pub fn signature(&self) -> u64 {
        let mut sig: u64 = 0xcbf2_9ce4_8422_2325;
        for h in self.as_slice() {
            let word = (u64::from(h.prim) << 16)
                | (u64::from(h.top) << 12)
                | (u64::from(h.face) << 4)
                | u64::from(h.zone);
            sig = (sig ^ word).wrapping_mul(0x0000_0100_0000_01b3);
        }
        sig ^ self.n as u64
    }
}

/// The renderer's scene: primitives, floor and ceiling materials, textures and light.
#[derive(Debug, Clone)]
pub(crate) struct Scene {
    pub prims: Vec<Prim>,
    pub floor: Material,
    pub ceiling: Material,
    pub baseboard: Material,
    pub ceiling_height: f64,
    pub textures: Textures,
    /// Fixed per-camera gain mismatch.
    pub gains: [f32; 3],
    pub trim_width: f64,
    /// Horizontal direction the light comes from (shading of vertical surfaces).
    pub light: Vector2<f64>,
}

/// The wall above a door opening, from `a` to `b` along the wall's direction, between heights
/// `z0` (the door's) and `z1` (the wall's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Lintel {
    pub a: Vector2<f64>,
    pub b: Vector2<f64>,
    pub z0: f64,
    pub z1: f64,
    pub wall: usize,
    pub door: usize,
}

/// The lintels of every door lower than its wall. Used by the renderer and the visibility test.
pub(crate) fn lintels(world: &World) -> Vec<Lintel> {
    let mut out = Vec::new();
    for (i, d) in world.doors.iter().enumerate() {
        let Some(w) = world.walls.get(d.wall) else {
            continue;
        };
        if d.height >= w.height {
            continue;
        }
        let u = (w.to - w.from).normalize();
        let s = |p: Vector2<f64>| (p - w.from).dot(&u);
        let (s0, s1) = (
            s(d.jambs[0]).min(s(d.jambs[1])),
            s(d.jambs[0]).max(s(d.jambs[1])),
        );
        out.push(Lintel {
            a: w.from + u * s0,
            b: w.from + u * s1,
            z0: d.height,
            z1: w.height,
            wall: d.wall,
            door: i,
        });
    }
    out
}

fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl Scene {
    pub fn new(world: &World, cfg: &RenderConfig, ceiling_height: f64) -> Scene {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.scene_seed ^ name_hash(&world.name));
        let azimuth: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let light = Vector2::new(azimuth.cos(), azimuth.sin());
        let textures = Textures::new(&mut rng);
        let floor_albedo = rng.random_range(90.0..120.0);
        let floor = Material::draw(&mut rng, floor_albedo);
        let ceiling_albedo = rng.random_range(200.0..225.0);
        let ceiling = Material::draw(&mut rng, ceiling_albedo);
        let baseboard_albedo = rng.random_range(60.0..95.0);
        let baseboard = Material::draw(&mut rng, baseboard_albedo);
        let gains = [0; 3].map(|_: i32| {
            let g = if cfg.gain_spread > 0.0 {
                rng.random_range(-cfg.gain_spread..=cfg.gain_spread)
            } else {
                0.0
            };
            (1.0 + g) as f32
        });
        // Per wall and side.
        let wall_mats: Vec<[Material; 2]> = world
            .walls
            .iter()
            .map(|_| {
                [0, 1].map(|_| {
                    let albedo = rng.random_range(120.0..200.0);
                    Material::draw(&mut rng, albedo)
                })
            })
            .collect();
        let contrast = |rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]| {
            let c = if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            };
            if rng.random_bool(0.5) { c } else { -c }
        };
        // Per door: trim per side of its wall, and the leaf.
        let mut trims: Vec<[Material; 2]> = Vec::with_capacity(world.doors.len());
        let mut leaves: Vec<Material> = Vec::with_capacity(world.doors.len());
        for d in &world.doors {
            let wall = wall_mats.get(d.wall).copied().unwrap_or([floor, floor]);
            let c = contrast(&mut rng, cfg.trim_contrast);
            trims.push([0, 1].map(|side| {
                let base = f64::from(wall[side].albedo);
                let mut t = base + c;
                if !(25.0..=235.0).contains(&t) {
                    t = base - c;
                }
                let m = Material::draw(&mut rng, 0.0);
                m.with_albedo(t.clamp(10.0, 245.0))
            }));
            let c = contrast(&mut rng, cfg.leaf_contrast);
            let base = f64::from(floor.albedo);
            let mut a = base + c;
            if !(25.0..=235.0).contains(&a) {
                a = base - c;
            }
            leaves.push(Material::draw(&mut rng, a.clamp(10.0, 245.0)));
        }

        let nl_of = |dx: f64, dy: f64| {
            // Left normal of the direction, and its opposite.
            let len = dx.hypot(dy);
            let n = Vector2::new(-dy / len, dx / len);
            let c = n.dot(&light) as f32;
            [c, -c]
        };
        let segment = |a: Vector2<f64>, b: Vector2<f64>| {
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            Shape::Segment {
                ax: a.x,
                ay: a.y,
                dx,
                dy,
                len: dx.hypot(dy),
                nl: nl_of(dx, dy),
            }
        };
        let h = ceiling_height;
        let mut prims = Vec::new();
        for seg in &world.obstacles().segments {
            match seg.source {
                ObstacleId::Wall(k) => {
                    let Some(w) = world.walls.get(k) else {
                        continue;
                    };
                    let u = (w.to - w.from).normalize();
                    let trim_at = |p: Vector2<f64>| {
                        world.doors.iter().enumerate().find_map(|(i, d)| {
                            (d.wall == k && d.jambs.iter().any(|j| (j - p).norm() < JAMB_MATCH))
                                .then(|| Trim {
                                    top: d.height + cfg.trim_width,
                                    mat: trims[i],
                                })
                        })
                    };
                    prims.push(Prim {
                        shape: segment(seg.a, seg.b),
                        kind: Kind::Wall {
                            trims: [trim_at(seg.a), trim_at(seg.b)],
                        },
                        z0: 0.0,
                        z1: seg.height,
                        mat: wall_mats[k],
                        along0: (seg.a - w.from).dot(&u),
                        terminal: seg.height >= h,
                    });
                }
                ObstacleId::DoorLeaf(i) => {
                    let m = leaves[i];
                    prims.push(Prim {
                        shape: segment(seg.a, seg.b),
                        kind: Kind::Leaf,
                        z0: 0.0,
                        z1: seg.height,
                        mat: [m, m],
                        along0: 0.0,
                        terminal: seg.height >= h,
                    });
                }
                // Boxes are drawn as solids below; cylinders are circles.
                ObstacleId::Box(_) | ObstacleId::Cylinder(_) => {}
            }
        }
        for Lintel {
            a,
            b,
            z0,
            z1,
            wall: k,
            door: i,
        } in lintels(world)
        {
            let w = &world.walls[k];
            prims.push(Prim {
                shape: segment(a, b),
                kind: Kind::Lintel { trim: trims[i] },
                z0,
                z1,
                mat: wall_mats[k],
                along0: (a - w.from).norm(),
                terminal: false,
            });
        }
        for b in &world.boxes {
            let albedo = rng.random_range(60.0..170.0);
            let side = Material::draw(&mut rng, albedo);
            let top_albedo = albedo * rng.random_range(0.85..1.15);
            let top = Material::draw(&mut rng, top_albedo);
            let nl = [
                (-light.x) as f32,
                light.x as f32,
                (-light.y) as f32,
                light.y as f32,
            ];
            prims.push(Prim {
                shape: Shape::Aabb {
                    min: b.min,
                    max: b.max,
                    nl,
                },
                kind: Kind::Solid,
                z0: 0.0,
                z1: b.height,
                mat: [side, top],
                along0: 0.0,
                terminal: b.height >= h,
            });
        }
        for c in &world.cylinders {
            let albedo = rng.random_range(90.0..190.0);
            let side = Material::draw(&mut rng, albedo);
            let top_albedo = albedo * rng.random_range(0.85..1.15);
            let top = Material::draw(&mut rng, top_albedo);
            prims.push(Prim {
                shape: Shape::Circle {
                    cx: c.center.x,
                    cy: c.center.y,
                    r: c.radius,
                },
                kind: Kind::Solid,
                z0: 0.0,
                z1: c.height,
                mat: [side, top],
                along0: 0.0,
                terminal: c.height >= h,
            });
        }
        Scene {
            prims,
            floor,
            ceiling,
            baseboard,
            ceiling_height,
            textures,
            gains,
            trim_width: cfg.trim_width,
            light,
        }
    }

    /// Every primitive the ray `o + s h` cuts at `s > 0`, nearest first, cut after the first
    /// terminal one.
    pub fn cast(&self, ox: f64, oy: f64, hx: f64, hy: f64, out: &mut Hits) {
        out.n = 0;
        for (idx, p) in self.prims.iter().enumerate() {
            let prim = idx as u32;
            match p.shape {
                Shape::Segment {
                    ax,
                    ay,
                    dx,
                    dy,
                    len,
                    nl,
                } => {
                    let denom = hx * dy - hy * dx;
                    if denom.abs() < 1e-12 {
                        continue;
                    }
                    let (wx, wy) = (ax - ox, ay - oy);
                    let t = (wx * dy - wy * dx) / denom;
                    if t <= T_MIN {
                        continue;
                    }
                    let k = (wx * hy - wy * hx) / denom;
                    if !(0.0..=1.0).contains(&k) {
                        continue;
                    }
                    // Side 0 when the origin is on the left of a -> b.
                    let side = usize::from(dx * (oy - ay) - dy * (ox - ax) < 0.0);
                    let along_k = k * len;
                    let zone = match p.kind {
                        Kind::Wall { trims } => {
                            let tw = self.trim_width;
                            if trims[0].is_some() && along_k < tw {
                                1
                            } else if trims[1].is_some() && len - along_k < tw {
                                2
                            } else {
                                0
                            }
                        }
                        _ => 0,
                    };
                    out.push(Hit {
                        s: t,
                        prim,
                        top: false,
                        s_near: t,
                        face: side as u8,
                        zone,
                        along: p.along0 + along_k,
                        nl: nl[side],
                    });
                }
                Shape::Circle { cx, cy, r } => {
                    // |o + t h - c|^2 = r^2
                    let (wx, wy) = (ox - cx, oy - cy);
                    let a = hx * hx + hy * hy;
                    let b = wx * hx + wy * hy;
                    let c = wx * wx + wy * wy - r * r;
                    let disc = b * b - a * c;
                    if disc <= 0.0 {
                        continue;
                    }
                    let sq = disc.sqrt();
                    let (t1, t2) = ((-b - sq) / a, (-b + sq) / a);
                    if t1 <= T_MIN {
                        continue;
                    }
                    let (px, py) = (ox + t1 * hx - cx, oy + t1 * hy - cy);
                    let nl = ((px * self.light.x + py * self.light.y) / r) as f32;
                    out.push(Hit {
                        s: t1,
                        prim,
                        top: false,
                        s_near: t1,
                        face: 0,
                        zone: 0,
                        // World-fixed and continuous around the circumference.
                        along: px + 1.7 * py,
                        nl,
                    });
                    out.push(Hit {
                        s: t2,
                        prim,
                        top: true,
                        s_near: t1,
                        face: 1,
                        zone: 0,
                        along: 0.0,
                        nl: 0.0,
                    });
                }
                Shape::Aabb { min, max, nl } => {
                    let slab = |o: f64, h: f64, lo: f64, hi: f64| {
                        if h.abs() < 1e-12 {
                            if o > lo && o < hi {
                                Some((f64::NEG_INFINITY, f64::INFINITY, false))
                            } else {
                                None
                            }
                        } else {
                            let (a, b) = ((lo - o) / h, (hi - o) / h);
                            // Entering through the low face when moving up the axis.
                            Some(if a < b { (a, b, false) } else { (b, a, true) })
                        }
                    };
                    let (Some((x0, x1, xflip)), Some((y0, y1, yflip))) =
                        (slab(ox, hx, min.x, max.x), slab(oy, hy, min.y, max.y))
                    else {
                        continue;
                    };
                    let (t_in, in_face) = if x0 > y0 {
                        (x0, usize::from(xflip))
                    } else {
                        (y0, 2 + usize::from(yflip))
                    };
                    let (t_out, out_face) = if x1 < y1 {
                        (x1, 1 - usize::from(xflip))
                    } else {
                        (y1, 3 - usize::from(yflip))
                    };
                    if t_in <= T_MIN || t_out <= t_in {
                        continue;
                    }
                    let (px, py) = (ox + t_in * hx, oy + t_in * hy);
                    out.push(Hit {
                        s: t_in,
                        prim,
                        top: false,
                        s_near: t_in,
                        face: in_face as u8,
                        zone: 0,
                        along: if in_face < 2 { py } else { px },
                        nl: nl[in_face],
                    });
                    out.push(Hit {
                        s: t_out,
                        prim,
                        top: true,
                        s_near: t_in,
                        face: 4 + out_face as u8,
                        zone: 0,
                        along: 0.0,
                        nl: 0.0,
                    });
                }
            }
        }
        if let Some(i) = out
            .as_slice()
            .iter()
            .position(|h| !h.top && self.prims[h.prim as usize].terminal)
        {
            out.n = i + 1;
        }
    }
}
