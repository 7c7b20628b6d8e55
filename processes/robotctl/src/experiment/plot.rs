//! The paper's Fig. 6 as SVG: the room, its obstacles and doors, the trajectory with and without
//! relocation, the initial door estimate and the relocated estimates with 2-sigma ellipses.

use super::trial::{TrialRecord, ellipse};
use anyhow::{Context as _, Result};
use plotters::prelude::*;
use sim::World;
use std::path::Path;

pub fn draw(
    path: &Path,
    world: &World,
    with: &TrialRecord,
    without: Option<&TrialRecord>,
) -> Result<()> {
    let obstacles = world.obstacles();
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for s in &obstacles.segments {
        for p in [s.a, s.b] {
            (x0, y0, x1, y1) = (x0.min(p.x), y0.min(p.y), x1.max(p.x), y1.max(p.y));
        }
    }
    let margin = 0.3;
    let (w, h) = (x1 - x0 + 2.0 * margin, y1 - y0 + 2.0 * margin);
    let px = 1200u32;
    let py = ((f64::from(px) * h / w).round() as u32).max(200) + 60;
    let root = SVGBackend::new(path, (px, py)).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!(
        "{}: trajectory with and without relocation (seed {})",
        world.name(),
        with.seed
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d((x0 - margin)..(x1 + margin), (y0 - margin)..(y1 + margin))?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .light_line_style(WHITE)
        .draw()?;

    let wall = ShapeStyle::from(&BLACK).stroke_width(3);
    for s in &obstacles.segments {
        chart.draw_series(LineSeries::new([(s.a.x, s.a.y), (s.b.x, s.b.y)], wall))?;
    }
    for c in world.cylinders() {
        let pts: Vec<(f64, f64)> = (0..=36)
            .map(|i| {
                let a = f64::from(i) * std::f64::consts::TAU / 36.0;
                (
                    c.center.x + c.radius * a.cos(),
                    c.center.y + c.radius * a.sin(),
                )
            })
            .collect();
        chart.draw_series(std::iter::once(Polygon::new(pts, BLACK.mix(0.5).filled())))?;
    }
    for b in world.boxes() {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(b.min.x, b.min.y), (b.max.x, b.max.y)],
            BLACK.mix(0.3).filled(),
        )))?;
    }
    for d in world.doors() {
        let color = if d.target { GREEN } else { MAGENTA };
        chart.draw_series(
            d.jambs
                .iter()
                .map(|j| Circle::new((j.x, j.y), 4, color.filled())),
        )?;
    }

    if let Some(without) = without {
        chart
            .draw_series(LineSeries::new(
                without.trajectory.iter().map(|p| (p[0], p[1])),
                ShapeStyle::from(&RED).stroke_width(2),
            ))?
            .label("without relocation")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED));
    }
    chart
        .draw_series(LineSeries::new(
            with.trajectory.iter().map(|p| (p[0], p[1])),
            ShapeStyle::from(&BLUE).stroke_width(2),
        ))?
        .label("with relocation")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE));

    // Door estimates: the first (vision's x0 propagated by odometry) in orange, relocated ones
    // in blue, each with its 2-sigma position ellipse.
    for (i, e) in with.estimates.iter().enumerate() {
        let color = if i == 0 || !e.relocated {
            RGBColor(230, 120, 0)
        } else {
            BLUE
        };
        let (a, b, phi) = ellipse(&e.cov_world, 2.0);
        let pts: Vec<(f64, f64)> = (0..=36)
            .map(|k| {
                let t = f64::from(k) * std::f64::consts::TAU / 36.0;
                let (u, v) = (a * t.cos(), b * t.sin());
                (
                    e.door_world[0] + u * phi.cos() - v * phi.sin(),
                    e.door_world[1] + u * phi.sin() + v * phi.cos(),
                )
            })
            .collect();
        chart.draw_series(std::iter::once(PathElement::new(pts, color)))?;
        chart.draw_series(std::iter::once(Cross::new(
            (e.door_world[0], e.door_world[1]),
            3,
            color,
        )))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
