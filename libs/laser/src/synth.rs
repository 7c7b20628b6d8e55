//! Tiny ray caster for the unit tests and the benchmark (compiled into both with `#[path]`):
//! walls are segments, a door is a gap between two of them.

#![allow(dead_code)] // each includer uses a different part
use geometry::Pose2;

#[derive(Debug, Clone, Copy)]
pub struct Segment {
    pub a: [f64; 2],
    pub b: [f64; 2],
}

pub fn seg(a: [f64; 2], b: [f64; 2]) -> Segment {
    Segment { a, b }
}

/// Range from `laser` along the beam at `angle` (laser frame) to the nearest segment, or 0 when
/// nothing is hit within `max_range`.
pub fn raycast(world: &[Segment], laser: &Pose2, angle: f64, max_range: f64) -> f64 {
    let th = laser.theta + angle;
    let (dy, dx) = th.sin_cos();
    let mut best = f64::INFINITY;
    for s in world {
        let (ex, ey) = (s.b[0] - s.a[0], s.b[1] - s.a[1]);
        let den = dx * ey - dy * ex;
        if den.abs() < 1e-12 {
            continue;
        }
        let (wx, wy) = (s.a[0] - laser.x, s.a[1] - laser.y);
        let t = (wx * ey - wy * ex) / den;
        let u = (wx * dy - wy * dx) / den;
        if t > 1e-9 && (0.0..=1.0).contains(&u) && t < best {
            best = t;
        }
    }
    if best <= max_range { best } else { 0.0 }
}

/// A 6 x 4 m room with a 0.9 m door in the wall `x = 6` (jambs at y = 1.55 and 2.45), and the
/// next room's far wall at x = 9 visible through it.
pub fn room_with_door() -> Vec<Segment> {
    vec![
        seg([0.0, 0.0], [6.0, 0.0]),
        seg([6.0, 0.0], [6.0, 1.55]),
        seg([6.0, 2.45], [6.0, 4.0]),
        seg([6.0, 4.0], [0.0, 4.0]),
        seg([0.0, 4.0], [0.0, 0.0]),
        // next room
        seg([6.0, 0.0], [9.0, 0.0]),
        seg([9.0, 0.0], [9.0, 4.0]),
        seg([9.0, 4.0], [6.0, 4.0]),
    ]
}

/// The same room with the door closed.
pub fn room_without_door() -> Vec<Segment> {
    vec![
        seg([0.0, 0.0], [6.0, 0.0]),
        seg([6.0, 0.0], [6.0, 4.0]),
        seg([6.0, 4.0], [0.0, 4.0]),
        seg([0.0, 4.0], [0.0, 0.0]),
    ]
}
