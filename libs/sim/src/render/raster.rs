//! Filling one image column from the hits of its ray, with exact vertical coverage at every
//! horizontal edge; then the optics and the sensor: blur, exposure, noise, quantisation.

use super::scene::{Hit, Hits, Kind, Material, Scene};
use rand::Rng;

/// Walls are a little brighter near the ceiling lights: `1 + VGRAD * (z / H - 0.5)`.
const VGRAD: f32 = 0.08;
/// Texture contrast fades with distance (what a real camera's pixel footprint averages out):
/// amplitude / (1 + d / TEXTURE_FADE_M).
const TEXTURE_FADE_M: f32 = 6.0;
/// Brightness of horizontal surfaces relative to their albedo.
const FLOOR_SHADE: f32 = 1.0;
const CEILING_SHADE: f32 = 0.9;
const TOP_SHADE: f32 = 1.05;
/// Standard deviation of the sum of four uniform bytes.
const SUM4_SIGMA: f32 = 147.80;

/// One camera's geometry for the current frame, and the renderer's lighting constants.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Column<'a> {
    pub scene: &'a Scene,
    /// Optical centre, world frame.
    pub ox: f64,
    pub oy: f64,
    pub zc: f64,
    pub fy: f64,
    pub cy: f64,
    /// Per image row: depth of the floor (below the horizon) or the ceiling (above) seen there.
    pub plane_depth: &'a [f64],
    pub amp: f32,
    pub shading: f32,
    pub falloff: f32,
    pub baseboard: f64,
}

/// A boundary row partly covered by the hit being painted: the sum of `coverage * value` of its
/// bands and their total coverage, composited over what lies behind once the hit is done.
#[derive(Debug, Clone, Copy)]
struct Pending {
    row: usize,
    value: f32,
    coverage: f32,
    active: bool,
}

impl Pending {
    const NONE: Pending = Pending {
        row: 0,
        value: 0.0,
        coverage: 0.0,
        active: false,
    };

    fn flush(&mut self, buf: &mut [f32]) {
        if self.active {
            if let Some(px) = buf.get_mut(self.row) {
                *px = self.value + (1.0 - self.coverage.min(1.0)) * *px;
            }
            self.active = false;
        }
    }

    fn add(&mut self, buf: &mut [f32], row: usize, coverage: f32, value: f32) {
        if self.active && self.row == row {
            self.value += coverage * value;
            self.coverage += coverage;
        } else {
            self.flush(buf);
            *self = Pending {
                row,
                value: coverage * value,
                coverage,
                active: true,
            };
        }
    }
}

/// Paints rows `vt..vb` (continuous image rows, pixel `r` covering `[r - 0.5, r + 0.5]`) with
/// `value(v)` evaluated at the centre of the covered part of each row. Bands of one hit are
/// painted top to bottom with the same `pending`, so a row shared by two bands gets both.
#[inline(always)]
fn band(buf: &mut [f32], pending: &mut Pending, vt: f64, vb: f64, value: impl Fn(f64) -> f32) {
    let rows = buf.len();
    let vt = vt.max(-0.5);
    let vb = vb.min(rows as f64 - 0.5);
    if vb <= vt {
        return;
    }
    let r0 = ((vt + 0.5).floor() as usize).min(rows - 1);
    let r1 = (((vb + 0.5).ceil() as usize).saturating_sub(1)).clamp(r0, rows - 1);
    if r0 == r1 {
        pending.add(buf, r0, (vb - vt) as f32, value(0.5 * (vt + vb)));
        return;
    }
    let top = r0 as f64 + 0.5;
    pending.add(buf, r0, (top - vt) as f32, value(0.5 * (vt + top)));
    for (r, px) in buf.iter_mut().enumerate().take(r1).skip(r0 + 1) {
        *px = value(r as f64);
    }
    let bottom = r1 as f64 - 0.5;
    pending.add(buf, r1, (vb - bottom) as f32, value(0.5 * (bottom + vb)));
}

impl Column<'_> {
    /// Image row of height `z` at depth `s`.
    #[inline(always)]
    fn row_of(&self, z: f64, s: f64) -> f64 {
        self.cy + self.fy * (self.zc - z) / s
    }

    /// A horizontal surface at height `z` (floor, ceiling, a top) seen at row `v` along the
    /// column direction `(hx, hy)`.
    #[inline(always)]
    fn plane(
        &self,
        v: f64,
        z: f64,
        (hx, hy, hn): (f64, f64, f64),
        mat: &Material,
        shade: f32,
    ) -> f32 {
        let dv = v - self.cy;
        let dv = if dv.abs() < 1e-3 {
            1e-3_f64.copysign(self.zc - z)
        } else {
            dv
        };
        let s = (self.fy * (self.zc - z) / dv).abs();
        let (x, y) = (self.ox + s * hx, self.oy + s * hy);
        let d = (s * hn) as f32;
        let t = &self.scene.textures;
        let o = &mat.offsets;
        let tex = 0.6 * (t.at(0, x + o[0]) + t.at(1, y + o[1]));
        let fade = 1.0 + d / TEXTURE_FADE_M;
        mat.albedo * shade * (fade + self.amp * tex) / (fade * (1.0 + self.falloff * d))
    }

    /// Fills `buf` (one column, `rows` values) with what the ray `o + s (hx, hy)` sees.
    pub fn render(&self, hx: f64, hy: f64, hits: &Hits, buf: &mut [f32]) {
        let scene = self.scene;
        let h_ceil = scene.ceiling_height;
        let hn = hx.hypot(hy);
        let hits = hits.as_slice();
        // Background rows the terminal hit covers entirely need no floor or ceiling.
        let (skip0, skip1) = match hits.last() {
            Some(last) if !last.top && scene.prims[last.prim as usize].terminal => {
                let vt = self.row_of(h_ceil, last.s);
                let vb = self.row_of(0.0, last.s);
                ((vt + 0.5).ceil().max(0.0) as usize, (vb - 0.5).floor())
            }
            _ => (1, -1.0),
        };
        let t = &scene.textures;
        let (amp, falloff) = (self.amp, self.falloff);
        for (r, px) in buf.iter_mut().enumerate() {
            if r >= skip0 && (r as f64) <= skip1 {
                continue;
            }
            let (mat, shade) = if (r as f64) > self.cy {
                (&scene.floor, FLOOR_SHADE)
            } else {
                (&scene.ceiling, CEILING_SHADE)
            };
            let s = self.plane_depth[r];
            let (x, y) = (self.ox + s * hx, self.oy + s * hy);
            let d = (s * hn) as f32;
            let tex = 0.6 * (t.at(0, x + mat.offsets[0]) + t.at(1, y + mat.offsets[1]));
            let fade = 1.0 + d / TEXTURE_FADE_M;
            *px = mat.albedo * shade * (fade + amp * tex) / (fade * (1.0 + falloff * d));
        }
        for hit in hits.iter().rev() {
            if hit.top {
                self.paint_top(hit, hx, hy, hn, buf);
            } else {
                self.paint_face(hit, hn, buf);
            }
        }
    }

    /// The top of a box or cylinder, seen between its far and near top edges.
    fn paint_top(&self, hit: &Hit, hx: f64, hy: f64, hn: f64, buf: &mut [f32]) {
        let prim = &self.scene.prims[hit.prim as usize];
        let z = prim.z1.min(self.scene.ceiling_height);
        if z >= self.zc {
            return; // seen from below: the front face hides it
        }
        let vt = self.row_of(z, hit.s);
        // One row past the near edge, so the front face composites over a covered row.
        let vb = (self.row_of(z, hit.s_near) + 1.0).min(self.row_of(0.0, hit.s));
        let mat = &prim.mat[1];
        let mut pending = Pending::NONE;
        band(buf, &mut pending, vt, vb, |v| {
            self.plane(v, z, (hx, hy, hn), mat, TOP_SHADE)
        });
        pending.flush(buf);
    }

    /// A vertical face: wall piece (with trim and baseboard), lintel, leaf or a solid's side.
    fn paint_face(&self, hit: &Hit, hn: f64, buf: &mut [f32]) {
        let scene = self.scene;
        let prim = &scene.prims[hit.prim as usize];
        let h_ceil = scene.ceiling_height;
        let d = (hit.s * hn) as f32;
        let shade = (1.0 + self.shading * hit.nl) / (1.0 + self.falloff * d);
        let amp = self.amp / (1.0 + d / TEXTURE_FADE_M);
        let side = usize::from(hit.face & 1);
        let t = &scene.textures;
        let s = hit.s;
        let (zc, cy) = (self.zc, self.cy);
        // Height at row v: zc - k (v - cy).
        let k = s / self.fy;
        let inv_h = (1.0 / h_ceil) as f32;
        let mut pending = Pending::NONE;
        // A band of material `mat` between heights z_lo and z_hi.
        let mut paint = |buf: &mut [f32], z_lo: f64, z_hi: f64, mat: &Material| {
            let (z_lo, z_hi) = (z_lo.max(prim.z0).max(0.0), z_hi.min(prim.z1).min(h_ceil));
            if z_hi <= z_lo {
                return;
            }
            let o = &mat.offsets;
            let base = mat.albedo * shade;
            // Texture: f(along) + g(z) (1 + f2(along)), one lookup per row.
            let a0 = 1.0 + amp * 0.5 * t.at(0, hit.along + o[0]);
            let a1 = amp * 0.4 * (1.0 + 0.8 * t.at(2, hit.along + o[2]));
            let oz = o[1];
            band(
                buf,
                &mut pending,
                self.row_of(z_hi, s),
                self.row_of(z_lo, s),
                |v| {
                    let z = zc - k * (v - cy);
                    let tex = a0 + a1 * t.at(1, z + oz);
                    base * tex * (1.0 + VGRAD * (z as f32 * inv_h - 0.5))
                },
            );
        };
        match prim.kind {
            Kind::Wall { trims } => {
                let body = &prim.mat[side];
                let trim = match hit.zone {
                    1 => trims[0],
                    2 => trims[1],
                    _ => None,
                };
                if let Some(trim) = trim {
                    paint(buf, trim.top, prim.z1, body);
                    paint(buf, 0.0, trim.top, &trim.mat[side]);
                } else {
                    paint(buf, self.baseboard, prim.z1, body);
                    paint(buf, 0.0, self.baseboard, &scene.baseboard);
                }
            }
            Kind::Lintel { trim } => {
                let top = prim.z0 + scene.trim_width;
                paint(buf, top, prim.z1, &prim.mat[side]);
                paint(buf, prim.z0, top, &trim[side]);
            }
            Kind::Leaf => paint(buf, prim.z0, prim.z1, &prim.mat[side]),
            Kind::Solid => paint(buf, prim.z0, prim.z1, &prim.mat[0]),
        }
        pending.flush(buf);
    }
}

/// A normalised Gaussian kernel of `sigma` pixels, radius `ceil(2.5 sigma)`; `[1]` for none.
pub(crate) fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    if sigma <= 0.0 {
        return vec![1.0];
    }
    let r = (2.5 * sigma).ceil() as i32;
    let w: Vec<f64> = (-r..=r)
        .map(|k| (-(f64::from(k * k)) / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = w.iter().sum();
    w.iter().map(|v| (v / sum) as f32).collect()
}

/// Separable blur of a column-major `cols x rows` image `img`, in place (`tmp` is scratch of
/// the same size). Edges replicate.
pub(crate) fn blur(img: &mut [f32], tmp: &mut [f32], cols: usize, rows: usize, k: &[f32]) {
    if k.len() <= 1 {
        return;
    }
    let r = k.len() / 2;
    // Down the columns (contiguous): interior rows as shifted slices, which vectorises.
    for (src, dst) in img.chunks_exact(rows).zip(tmp.chunks_exact_mut(rows)) {
        if rows > 2 * r {
            let inner = &mut dst[r..rows - r];
            inner.fill(0.0);
            for (j, w) in k.iter().enumerate() {
                for (d, s) in inner.iter_mut().zip(&src[j..j + rows - 2 * r]) {
                    *d += w * s;
                }
            }
        }
        for i in (0..r.min(rows)).chain(rows.saturating_sub(r).max(r.min(rows))..rows) {
            let mut acc = 0.0;
            for (j, w) in k.iter().enumerate() {
                acc += w * src[(i + j).saturating_sub(r).min(rows - 1)];
            }
            dst[i] = acc;
        }
    }
    // Across the columns: a weighted sum of whole columns, which vectorises.
    for c in 0..cols {
        let dst = &mut img[c * rows..(c + 1) * rows];
        dst.fill(0.0);
        for (j, w) in k.iter().enumerate() {
            let sc = (c + j).saturating_sub(r).min(cols - 1);
            let src = &tmp[sc * rows..(sc + 1) * rows];
            for (d, s) in dst.iter_mut().zip(src) {
                *d += w * s;
            }
        }
    }
}

/// Writes the column-major radiance `img` times `gain`, plus sensor noise of `sigma` gray
/// levels, to the row-major 8-bit `out`.
pub(crate) fn expose<R: Rng + ?Sized>(
    img: &[f32],
    cols: usize,
    rows: usize,
    gain: f32,
    sigma: f32,
    rng: &mut R,
    out: &mut [u8],
) {
    let quantise = |v: f32| (v + 0.5).clamp(0.0, 255.0) as u8;
    let scale = sigma / SUM4_SIGMA;
    let sum4 = |b: u64| {
        ((b & 0xff) + ((b >> 8) & 0xff) + ((b >> 16) & 0xff) + ((b >> 24) & 0xff)) as f32 - 510.0
    };
    for (r, row) in out.chunks_exact_mut(cols).enumerate().take(rows) {
        if sigma > 0.0 {
            for (c, pair) in row.chunks_mut(2).enumerate() {
                let bits = rng.next_u64();
                let noise = [sum4(bits) * scale, sum4(bits >> 32) * scale];
                for (k, px) in pair.iter_mut().enumerate() {
                    *px = quantise(img[(2 * c + k) * rows + r] * gain + noise[k]);
                }
            }
        } else {
            for (c, px) in row.iter_mut().enumerate() {
                *px = quantise(img[c * rows + r] * gain);
            }
        }
    }
}
