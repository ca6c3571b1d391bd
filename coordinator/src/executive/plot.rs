//! The picture of `bench coverage`: coverage (%) and failure signals per 1000 ticks against
//! n, one line per domain, as SVG and PNG (fonts and backends: [`crate::plot`]).

use super::measure::{CoverageArgs, Series};
use crate::plot::{DrawResult, Figure, COLOURS};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use uplan_compiler::Result;

const SIZE: (u32, u32) = (1280, 560);

struct Coverage<'a> {
    series: &'a [Series],
    args: &'a CoverageArgs,
}

impl Figure for Coverage<'_> {
    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        render(root, self.series, self.args)
    }
}

/// Draw the two panels for `path` (.svg or .png) into `batch`.
pub fn draw(
    path: &Path,
    series: &[Series],
    args: &CoverageArgs,
    batch: &mut crate::sink::Batch,
) -> Result<()> {
    crate::plot::save(&Coverage { series, args }, path, SIZE, batch)
}

fn render<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &[Series],
    args: &CoverageArgs,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let max_n = series.iter().map(|s| s.rows.len()).max().unwrap_or(1) as f64;
    let root = root.titled(
        &format!(
            "universal(n) plans: coverage and failure signals (P = {} per variable per tick, \
             {} ticks, seed {})",
            args.disturb, args.ticks, args.disturb_seed
        ),
        ("sans-serif", 22),
    )?;
    let panels = root.split_evenly((1, 2));
    let coverage: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.rows
                .iter()
                .map(|r| (r.n as f64, r.coverage(s.states)))
                .collect()
        })
        .collect();
    let failures: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.rows
                .iter()
                .map(|r| (r.n as f64, r.run.failures_per_1000()))
                .collect()
        })
        .collect();
    let top = failures
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(0.0f64, f64::max);
    let min_cov = coverage
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(100.0f64, f64::min);
    let floor = ((min_cov / 10.0).floor() * 10.0 - 5.0).max(0.0);
    panel(
        &panels[0],
        series,
        &coverage,
        max_n,
        (floor, 102.0),
        "coverage (%) of all states, mean over goals",
        "Coverage grows with n until it saturates at M",
        SeriesLabelPosition::LowerRight,
        true,
    )?;
    panel(
        &panels[1],
        series,
        &failures,
        max_n,
        (0.0, (top * 1.1).max(10.0)),
        "failure signals per 1000 ticks",
        "Failure signals of the executive loop",
        SeriesLabelPosition::UpperRight,
        false,
    )?;
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    series: &[Series],
    data: &[Vec<(f64, f64)>],
    max_n: f64,
    y: (f64, f64),
    y_desc: &str,
    caption: &str,
    legend_at: SeriesLabelPosition,
    with_m: bool,
) -> DrawResult<DB> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0.7f64..max_n + 0.3, y.0..y.1)?;
    chart
        .configure_mesh()
        .x_desc("n (levels of the universal(n) plan)")
        .y_desc(y_desc)
        .x_labels(max_n as usize + 2)
        .x_label_formatter(&|x| {
            if (x - x.round()).abs() < 1e-9 {
                format!("{x:.0}")
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    for (i, (s, points)) in series.iter().zip(data).enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let style = ShapeStyle::from(colour).stroke_width(3);
        chart
            .draw_series(LineSeries::new(points.iter().copied(), style))?
            .label(if with_m {
                match s.saturation() {
                    Some(m) => format!("{} (M = {m})", s.name),
                    None => format!("{} (M ≥ {})", s.name, s.rows.len()),
                }
            } else {
                s.name.clone()
            })
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
            });
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 5, colour.filled())))?;
    }
    chart
        .configure_series_labels()
        .position(legend_at)
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
