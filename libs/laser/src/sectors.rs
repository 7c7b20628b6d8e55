//! Sectoring: one representative point per angular sector, the nearest (DESIGN.md section 5).

use geometry::Vector2;
use std::f64::consts::PI;

/// `count` equal sectors over the full circle; sector `k` covers the bearings
/// `[-pi + k w, -pi + (k + 1) w)` with `w = 2 pi / count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SectorLayout {
    count: usize,
}

impl SectorLayout {
    /// `count` is clamped to at least 1 (configs are validated to 4..=4096 before this).
    pub fn new(count: usize) -> Self {
        SectorLayout {
            count: count.max(1),
        }
    }

    pub fn count(&self) -> usize {
        self.count
    }

    pub fn width_rad(&self) -> f64 {
        2.0 * PI / self.count as f64
    }

    /// Bearing of the centre of sector `k`.
    pub fn center_rad(&self, k: usize) -> f64 {
        -PI + (k as f64 + 0.5) * self.width_rad()
    }

    /// Sector of a bearing (any real angle, taken modulo 2 pi; `pi` is `-pi`, sector 0).
    pub fn index(&self, bearing_rad: f64) -> usize {
        let shifted = bearing_rad + PI;
        // `rem_euclid` is an `fmod` call and returns its argument unchanged on [0, 2 pi), where
        // every `atan2` bearing but pi lands: skip it there.
        let wrapped = if (0.0..2.0 * PI).contains(&shifted) {
            shifted
        } else {
            shifted.rem_euclid(2.0 * PI)
        };
        let u = wrapped / self.width_rad();
        // `u` is finite and >= 0 here; `as` saturates, `min` keeps rounding at 2 pi in range.
        (u as usize).min(self.count - 1)
    }
}

/// The nearest point of each sector, in the frame the points were given in.
#[derive(Debug, Clone, PartialEq)]
pub struct SectorScan {
    layout: SectorLayout,
    nearest: Vec<Option<Vector2<f64>>>,
}

impl SectorScan {
    pub fn new(layout: SectorLayout) -> Self {
        SectorScan {
            layout,
            nearest: vec![None; layout.count()],
        }
    }

    pub fn layout(&self) -> SectorLayout {
        self.layout
    }

    pub fn clear(&mut self) {
        self.nearest.iter_mut().for_each(|p| *p = None);
    }

    /// Keeps `p` if it is the nearest of its sector so far. Non-finite points and the origin are
    /// ignored.
    pub fn insert(&mut self, p: Vector2<f64>) {
        let d2 = p.norm_squared();
        if !(d2.is_finite() && d2 > 0.0) {
            return;
        }
        let k = self.layout.index(p.y.atan2(p.x));
        if let Some(slot) = self.nearest.get_mut(k) {
            match slot {
                Some(q) if q.norm_squared() <= d2 => {}
                _ => *slot = Some(p),
            }
        }
    }

    /// [`Self::insert`] for a point whose polar coordinates are known (no `atan2`).
    pub fn insert_polar(&mut self, rho_m: f64, theta_rad: f64, p: Vector2<f64>) {
        self.insert_polar_with(rho_m, theta_rad, || p);
    }

    /// [`Self::insert_polar`] computing the cartesian point only if it is kept: most beams of
    /// a scan are not the nearest of their sector, and this spares them their `sin_cos`.
    pub fn insert_polar_with(
        &mut self,
        rho_m: f64,
        theta_rad: f64,
        point: impl FnOnce() -> Vector2<f64>,
    ) {
        if !(rho_m.is_finite() && rho_m > 0.0 && theta_rad.is_finite()) {
            return;
        }
        let d2 = rho_m * rho_m;
        let k = self.layout.index(theta_rad);
        if let Some(slot) = self.nearest.get_mut(k) {
            match slot {
                Some(q) if q.norm_squared() <= d2 => {}
                _ => *slot = Some(point()),
            }
        }
    }

    /// Per sector, the nearest point or `None` when the sector saw nothing.
    pub fn sectors(&self) -> &[Option<Vector2<f64>>] {
        &self.nearest
    }

    /// The range of sector `k`'s point, `None` when empty or out of range.
    pub fn range_m(&self, k: usize) -> Option<f64> {
        self.nearest.get(k).copied().flatten().map(|p| p.norm())
    }

    /// The occupied sectors' points.
    pub fn points(&self) -> impl Iterator<Item = Vector2<f64>> + '_ {
        self.nearest.iter().filter_map(|p| *p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_covers_the_circle() {
        let l = SectorLayout::new(8);
        assert_eq!(l.index(-PI), 0);
        assert_eq!(l.index(PI), 0);
        assert_eq!(l.index(PI - 1e-9), 7);
        assert_eq!(l.index(0.0), 4);
        assert_eq!(l.index(-1e-12), 3);
        assert_eq!(l.index(2.0 * PI + 0.1), 4);
        for k in 0..8 {
            assert_eq!(l.index(l.center_rad(k)), k);
        }
    }

    #[test]
    fn keeps_the_nearest_point_per_sector() {
        let mut s = SectorScan::new(SectorLayout::new(4));
        s.insert(Vector2::new(2.0, 0.1));
        s.insert(Vector2::new(1.0, -0.1)); // sector 1 ([-pi/2, 0))
        s.insert(Vector2::new(1.5, 0.2)); // nearer than (2, 0.1), same sector 2
        s.insert(Vector2::new(3.0, 0.0));
        s.insert(Vector2::new(f64::NAN, 1.0));
        s.insert(Vector2::new(0.0, 0.0));
        assert_eq!(s.sectors()[0], None);
        assert_eq!(s.sectors()[1], Some(Vector2::new(1.0, -0.1)));
        assert_eq!(s.sectors()[2], Some(Vector2::new(1.5, 0.2)));
        assert_eq!(s.sectors()[3], None);
        assert_eq!(s.points().count(), 2);
        s.clear();
        assert_eq!(s.points().count(), 0);
    }

    /// The `fmod`-free path gives the sector the plain `rem_euclid` formula gives.
    #[test]
    fn index_matches_the_rem_euclid_formula() {
        for count in [4, 7, 72, 360, 4096] {
            let l = SectorLayout::new(count);
            let plain = |b: f64| {
                let u = (b + PI).rem_euclid(2.0 * PI) / l.width_rad();
                (u as usize).min(count - 1)
            };
            let edges = (0..=count).map(|k| -PI + k as f64 * l.width_rad());
            let specials = [-PI, PI, 0.0, -0.0, 1e-300, -1e-300, 3.0 * PI, -7.0, 100.0];
            for b in edges
                .flat_map(|e| [e, e.next_up(), e.next_down()])
                .chain(specials)
                .chain((0..20_000).map(|i| -10.0 + f64::from(i) * 1e-3))
            {
                assert_eq!(l.index(b), plain(b), "count {count}, bearing {b}");
            }
            assert_eq!(l.index(f64::NAN), plain(f64::NAN));
        }
    }

    proptest::proptest! {
        #[test]
        fn every_bearing_has_a_sector_containing_it(count in 1usize..5000, bearing in -100.0..100.0f64) {
            let l = SectorLayout::new(count);
            let k = l.index(bearing);
            proptest::prop_assert!(k < count);
            // the sector's centre is within half a sector width of the bearing (mod 2 pi)
            let d = geometry::wrap_angle(bearing - l.center_rad(k)).abs();
            proptest::prop_assert!(d <= l.width_rad() / 2.0 + 1e-9);
        }
    }
}
