//! The corrected scan on `PlanarScan`'s fixed angular grid.
//!
//! After motion correction every beam has its own direction (`theta_i` moves by `w * tau_i`), but
//! `PlanarScan` keeps the device's grid `first_angle_rad + i * angle_step_rad` so that the hole
//! detector can treat it as an ordinary scan. Each corrected beam goes to the grid cell nearest
//! its corrected direction:
//!
//! - two beams in one cell (the scan is compressed where the robot turns against the mirror):
//!   the nearer return wins, and a return wins over a no-return, so an obstacle is never hidden;
//! - a cell no beam fell into (the scan is stretched): it takes the value of the previous cell
//!   (the next one for cell 0), so a stretched wall does not get one-beam holes; the hole
//!   detector's median would remove them anyway, and a door's edge moves by at most one cell;
//! - beams that fall outside the grid (the ends of a scan taken while turning) are dropped;
//! - a beam lost on the line (unknown) makes its cell lost unless a return fell there too:
//!   an unknown beam may have been an obstacle, so it is never turned into a no-return.
//!
//! The error of this nearest-cell representation is at most half a step in bearing (0.125 deg
//! for a UTM-class laser), below the laser's own angular resolution.

use ipc_types::BeamMask;
use laser::Beam;
use std::f64::consts::TAU;

/// Marks a cell no beam fell into yet (ranges are >= 0).
const UNFILLED: f32 = -1.0;
/// Marks a cell only lost beams fell into.
const LOST: f32 = -2.0;

/// Writes `beams` (corrected, laser frame; beam `i` lost if `lost` has it) into `out` on the
/// grid `first + i * step`, `i < out.len()`, and the lost cells into `out_lost`. `step` may be
/// negative (clockwise scans). Returns the beams dropped off the grid.
pub fn resample(
    beams: &[Beam],
    lost: &BeamMask,
    first_rad: f64,
    step_rad: f64,
    out: &mut [f32],
    out_lost: &mut BeamMask,
) -> usize {
    out.fill(UNFILLED);
    out_lost.clear();
    let n = out.len();
    if n == 0 || !(step_rad.is_finite() && step_rad != 0.0 && first_rad.is_finite()) {
        out.fill(0.0);
        return beams.len();
    }
    let sign = step_rad.signum();
    let step = step_rad.abs();
    let cells_per_turn = (TAU / step).round() as i64;
    let mut dropped = 0;
    for (i, b) in beams.iter().enumerate() {
        if !b.theta_rad.is_finite() {
            dropped += 1;
            continue;
        }
        let rel = (sign * (b.theta_rad - first_rad)).rem_euclid(TAU);
        let mut k = (rel / step).round() as i64;
        if k >= cells_per_turn {
            k -= cells_per_turn;
        }
        let Some(cell) = usize::try_from(k).ok().and_then(|k| out.get_mut(k)) else {
            dropped += 1;
            continue;
        };
        let r = if lost.contains(i) {
            LOST
        } else if b.rho_m.is_finite() && b.rho_m > 0.0 {
            b.rho_m as f32
        } else {
            0.0
        };
        // Precedence: the nearest return, then lost, then no return.
        *cell = match (*cell, r) {
            (c, r) if c > 0.0 && r > 0.0 => c.min(r),
            (c, _) if c > 0.0 => c,
            (_, r) if r > 0.0 => r,
            (LOST, _) | (_, LOST) => LOST,
            (_, r) => r,
        };
    }
    // Unfilled cells copy their predecessor; a leading run copies the first filled cell.
    let first_filled = out.iter().position(|&r| r != UNFILLED);
    match first_filled {
        None => out.fill(0.0),
        Some(f) => {
            let v = out[f];
            out[..f].fill(v);
            for i in f + 1..n {
                if out[i] == UNFILLED {
                    out[i] = out[i - 1];
                }
            }
        }
    }
    for (i, r) in out.iter_mut().enumerate() {
        if *r == LOST {
            *r = 0.0;
            out_lost.insert(i);
        }
    }
    dropped
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ipc_types::BeamMask;

    fn beam(rho: f64, theta: f64) -> Beam {
        Beam {
            rho_m: rho,
            theta_rad: theta,
        }
    }

    #[test]
    fn static_scan_is_unchanged() {
        let (first, step) = (-2.356, 0.004_363);
        let beams: Vec<Beam> = (0..1081)
            .map(|i| {
                beam(
                    if i % 50 == 0 {
                        0.0
                    } else {
                        1.0 + i as f64 * 1e-3
                    },
                    geometry::wrap_angle(first + i as f64 * step),
                )
            })
            .collect();
        let mut out = vec![0.0; 1081];
        assert_eq!(
            resample(
                &beams,
                &BeamMask::default(),
                first,
                step,
                &mut out,
                &mut BeamMask::default()
            ),
            0
        );
        for (i, (b, r)) in beams.iter().zip(&out).enumerate() {
            assert_eq!(*r, b.rho_m as f32, "cell {i}");
        }
    }

    /// A scan whose directions are stretched by 1.6 % (turning with the mirror) leaves some
    /// cells empty: they are filled, so a wall stays a wall; compressed cells keep the nearest.
    #[test]
    fn stretched_and_compressed_scans() {
        let (first, step) = (-1.0, 0.01);
        let stretched: Vec<Beam> = (0..150)
            .map(|i| beam(2.0, first + i as f64 * step * 1.016))
            .collect();
        let mut out = vec![0.0; 200];
        resample(
            &stretched,
            &BeamMask::default(),
            first,
            step,
            &mut out,
            &mut BeamMask::default(),
        );
        assert!(out[..152].iter().all(|&r| r == 2.0), "{out:?}");
        let compressed: Vec<Beam> = (0..100)
            .map(|i| {
                beam(
                    if i == 50 { 1.0 } else { 3.0 },
                    first + i as f64 * step * 0.9,
                )
            })
            .collect();
        let mut out = vec![0.0; 100];
        resample(
            &compressed,
            &BeamMask::default(),
            first,
            step,
            &mut out,
            &mut BeamMask::default(),
        );
        let k = (50.0f64 * 0.9).round() as usize;
        assert_eq!(out[k], 1.0);
        assert_eq!(out.iter().filter(|&&r| r == 1.0).count(), 1);
    }

    #[test]
    fn a_return_beats_a_no_return_and_off_grid_beams_are_dropped() {
        let mut out = vec![0.0; 4];
        let beams = [
            beam(0.0, 0.0),
            beam(2.0, 0.001),
            beam(1.0, 0.1),
            beam(5.0, -0.5),
            beam(5.0, 0.9),
            beam(f64::NAN, 0.2),
        ];
        let dropped = resample(
            &beams,
            &BeamMask::default(),
            0.0,
            0.1,
            &mut out,
            &mut BeamMask::default(),
        );
        assert_eq!(dropped, 2);
        // cell 2 is the no-return of the NaN range, cell 3 copies it
        assert_eq!(out, [2.0, 1.0, 0.0, 0.0]);
    }

    /// A lost beam leaves its cell lost, unless a return fell there too; an empty cell after
    /// it copies it, so a stretched scan does not make a lost stretch look like a known one.
    #[test]
    fn lost_beams_stay_lost_unless_a_return_shares_the_cell() {
        let beams = [
            beam(0.0, 0.0),   // lost, alone: cell 0 lost
            beam(0.0, 0.1),   // lost...
            beam(2.0, 0.101), // ...with a return: cell 1 is the return
            beam(0.0, 0.2),   // lost...
            beam(0.0, 0.201), // ...with a no-return: cell 2 lost
            // cell 3 empty: copies cell 2, lost
            beam(0.0, 0.4), // no return
        ];
        let mut lost = BeamMask::default();
        for i in [0, 1, 3] {
            lost.insert(i);
        }
        let mut out = vec![9.0; 5];
        let mut out_lost = BeamMask::default();
        resample(&beams, &lost, 0.0, 0.1, &mut out, &mut out_lost);
        assert_eq!(out, [0.0, 2.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            (0..5).map(|i| out_lost.contains(i)).collect::<Vec<_>>(),
            [true, false, true, true, false]
        );
    }

    /// A 270 degree scan crossing +-pi with a negative step maps onto its cells.
    #[test]
    fn wrapping_and_clockwise_grids() {
        let (first, step) = (2.5, -0.25);
        let beams: Vec<Beam> = (0..20)
            .map(|i| {
                beam(
                    1.0 + i as f64,
                    geometry::wrap_angle(first + i as f64 * step),
                )
            })
            .collect();
        let mut out = vec![0.0; 20];
        assert_eq!(
            resample(
                &beams,
                &BeamMask::default(),
                first,
                step,
                &mut out,
                &mut BeamMask::default()
            ),
            0
        );
        for (i, r) in out.iter().enumerate() {
            assert_eq!(*r, 1.0 + i as f32);
        }
    }
}
