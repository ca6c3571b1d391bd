//! The figures of `docs/scaling.md`, as SVG and PNG: DNNF size against K (with the linear
//! fit), decision latency against K and depth (with the 3 × depth × RTT bound), and bytes
//! per tick against the DPOP bound.

use super::{Record, Scaling, Status};
use crate::plot::{save_both, DrawResult, Figure, COLOURS};
use crate::sink::Batch;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use uplan_compiler::Result;

mod trees;

const SIZE: (u32, u32) = (1280, 560);

fn colour_of(coupling: &str) -> RGBColor {
    match coupling {
        "none" => COLOURS[0],
        "chain" => COLOURS[1],
        _ => COLOURS[2],
    }
}

/// The figures of a page: those drawn, and a line for each that had no runs to show.
pub struct Figures {
    /// (file stem, caption) of each figure drawn.
    pub drawn: Vec<(String, String)>,
    /// What the page says instead of each figure left out.
    pub left_out: Vec<&'static str>,
}

/// Draw every figure that has runs to show into `img`; returns them (and the lines that
/// stand for the others), or why none could be drawn (no font on this machine). Every
/// figure but the comparison of agent trees (drawn when a flat tree ran) shows the
/// balanced runs alone, and every one the undelayed runs (`--link-delay 0`).
pub fn draw_all(
    img: &Path,
    all: &Scaling,
    batch: &mut Batch,
) -> Result<std::result::Result<Figures, String>> {
    type Draw<'a> = Box<dyn Fn(&Path, &mut Batch) -> Result<()> + 'a>;
    let plain = &all.undelayed();
    let s = &plain.balanced();
    let wanting = wanting(s);
    let mut figs: Vec<(&str, &str, Option<&'static str>, Draw)> = vec![
        (
            "scaling-nodes",
            "DNNF nodes of independent agents (coupling none) against K, with the least-squares line; nodes per agent",
            wanting[0],
            Box::new(|p, b| save_both(&Nodes(s), p, SIZE, b)),
        ),
        (
            "scaling-latency",
            "Tick latency against K with the 3 × depth × RTT bound, and against the depth of the agent tree",
            wanting[1],
            Box::new(|p, b| save_both(&Latency(s), p, SIZE, b)),
        ),
        (
            "scaling-bytes",
            "Bytes per tick against the DPOP lower bound",
            wanting[2],
            Box::new(|p, b| save_both(&Bytes(s), p, SIZE, b)),
        ),
    ];
    if !super::report::trees::pairs(plain).is_empty() {
        figs.push((
            "scaling-trees",
            "A flat agent tree (depth 2) against the balanced one at the same K: tick latency and DNNF nodes",
            None,
            Box::new(|p, b| save_both(&trees::Trees(plain), p, SIZE, b)),
        ));
    }
    if let Err(e) = crate::plot::font() {
        return Ok(Err(e.to_string()));
    }
    let mut out = Figures {
        drawn: Vec::new(),
        left_out: Vec::new(),
    };
    for (stem, caption, missing, draw) in figs {
        match missing {
            Some(line) => out.left_out.push(line),
            None => {
                draw(&img.join(stem), batch)?;
                out.drawn.push((stem.to_string(), caption.to_string()));
            }
        }
    }
    Ok(Ok(out))
}

/// For the figures of DNNF nodes, latency and bytes, in that order, what the page says
/// when `s` (the balanced, undelayed runs) has no runs for it: an empty figure would have
/// axes and a legend of nothing.
pub fn wanting(s: &Scaling) -> [Option<&'static str>; 3] {
    let none = s
        .runs
        .iter()
        .any(|r| r.config.coupling == "none" && r.sizes.is_some());
    let bound = ran(s).any(|r| {
        r.run
            .as_ref()
            .is_some_and(|m| m.dpop_bound_bytes_per_tick > 0.0)
    });
    [
        (!none).then_some(
            "No run of independent agents (coupling none) compiled: no figure of their DNNF \
             nodes against K.",
        ),
        ran(s)
            .next()
            .is_none()
            .then_some("No run ran: no figure of the tick latency."),
        (!bound).then_some(
            "No run with an agent-tree edge (K ≥ 2) ran: no figure of bytes per tick against \
             the DPOP bound.",
        ),
    ]
}

fn ran<'a>(s: &'a Scaling) -> impl Iterator<Item = &'a Record> + 'a {
    s.runs.iter().filter(|r| r.status == Status::Ran)
}

fn levels_of(s: &Scaling, coupling: &str) -> Vec<u32> {
    let mut v: Vec<u32> = s
        .runs
        .iter()
        .filter(|r| r.config.coupling == coupling && r.sizes.is_some())
        .map(|r| r.config.levels)
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

fn k_range(s: &Scaling) -> std::ops::Range<f64> {
    let max = s.runs.iter().map(|r| r.config.agents).max().unwrap_or(1) as f64;
    0.8..max * 1.25
}

fn k_label(x: &f64) -> String {
    format!("{x:.0}")
}

fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    at: SeriesLabelPosition,
) -> DrawResult<DB> {
    chart
        .configure_series_labels()
        .position(at)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
}

/// One coupling's points as dots of its colour, with a legend entry.
fn dots<'a, DB: DrawingBackend + 'a, CT: CoordTranslate<From = (f64, f64)>>(
    chart: &mut ChartContext<'a, DB, CT>,
    coupling: &str,
    pts: &[(f64, f64)],
) -> DrawResult<DB> {
    if pts.is_empty() {
        return Ok(());
    }
    let colour = colour_of(coupling);
    chart
        .draw_series(pts.iter().map(|&p| Circle::new(p, 5, colour.filled())))?
        .label(coupling)
        .legend(move |(x, y)| Circle::new((x + 12, y), 5, colour.filled()));
    Ok(())
}

struct Nodes<'a>(&'a Scaling);

impl Figure for Nodes<'_> {
    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let s = self.0;
        root.fill(&WHITE)?;
        let root = root.titled(
            "Independent agents (coupling none): DNNF size against K",
            ("sans-serif", 22),
        )?;
        let panels = root.split_evenly((1, 2));
        let levels = levels_of(s, "none");
        let data: Vec<(u32, Vec<(f64, f64)>)> = levels
            .iter()
            .map(|&n| {
                let pts = s
                    .runs
                    .iter()
                    .filter(|r| r.config.coupling == "none" && r.config.levels == n)
                    .filter_map(|r| {
                        r.sizes
                            .as_ref()
                            .map(|z| (r.config.agents as f64, z.total_nodes as f64))
                    })
                    .collect();
                (n, pts)
            })
            .collect();
        let kmax = k_range(s).end;
        let fit_top = s
            .fits
            .iter()
            .filter(|f| f.coupling == "none")
            .map(|f| f.intercept + f.slope * kmax)
            .fold(10.0f64, f64::max);
        let top = data
            .iter()
            .flat_map(|d| d.1.iter().map(|p| p.1))
            .fold(fit_top, f64::max);
        let mut chart = ChartBuilder::on(&panels[0])
            .caption("total nodes against K", ("sans-serif", 19))
            .margin(14)
            .x_label_area_size(46)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..kmax, 0f64..top * 1.05)?;
        chart
            .configure_mesh()
            .x_desc("K (agents)")
            .y_desc("DNNF nodes, all parts")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for (i, (n, pts)) in data.iter().enumerate() {
            let colour = COLOURS[(i + 3) % COLOURS.len()];
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 5, colour.filled())))?;
            if let Some(f) = s
                .fits
                .iter()
                .find(|f| f.coupling == "none" && f.levels == *n)
            {
                let line = [(0.0, f.intercept), (kmax, f.intercept + f.slope * kmax)];
                chart
                    .draw_series(DashedLineSeries::new(line, 8, 5, colour.stroke_width(2)))?
                    .label(format!(
                        "n = {n}: {:.1}·K {} {:.0}, R² = {:.4}",
                        f.slope,
                        if f.intercept < 0.0 { "−" } else { "+" },
                        f.intercept.abs(),
                        f.r2
                    ))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                    });
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;

        let per: Vec<(u32, Vec<(f64, f64)>)> = data
            .iter()
            .map(|(n, pts)| (*n, pts.iter().map(|p| (p.0, p.1 / p.0)).collect()))
            .collect();
        let ptop = per
            .iter()
            .flat_map(|d| d.1.iter().map(|p| p.1))
            .fold(10.0f64, f64::max);
        let mut chart = ChartBuilder::on(&panels[1])
            .caption("nodes per agent against K", ("sans-serif", 19))
            .margin(14)
            .x_label_area_size(46)
            .y_label_area_size(70)
            .build_cartesian_2d(k_range(s).log_scale(), 0f64..ptop * 1.3)?;
        chart
            .configure_mesh()
            .x_desc("K (agents, log scale)")
            .y_desc("DNNF nodes ÷ K")
            .x_label_formatter(&k_label)
            .y_label_formatter(&|y| format!("{y:.0}"))
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for (i, (n, pts)) in per.iter().enumerate() {
            let colour = COLOURS[(i + 3) % COLOURS.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(3)))?
                .label(format!("n = {n}"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                });
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 5, colour.filled())))?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}

/// The n the latency panel shows: the one with the most chain and star runs.
fn headline_n(s: &Scaling) -> Option<u32> {
    let mut best: Option<(usize, u32)> = None;
    for r in ran(s) {
        let n = r.config.levels;
        let count = ran(s)
            .filter(|q| q.config.levels == n && q.config.coupling != "none")
            .count();
        if best.is_none_or(|b| count > b.0 || (count == b.0 && n < b.1)) {
            best = Some((count, n));
        }
    }
    best.map(|b| b.1)
}

struct Latency<'a>(&'a Scaling);

impl Figure for Latency<'_> {
    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let s = self.0;
        root.fill(&WHITE)?;
        let n = headline_n(s).unwrap_or(1);
        let root = root.titled(
            &format!(
                "Decision latency (world: tick out → last decision in), Zenoh RTT p50 = {:.0} µs",
                s.rtt.p50_us
            ),
            ("sans-serif", 22),
        )?;
        let panels = root.split_evenly((1, 2));
        let runs: Vec<&Record> = ran(s).filter(|r| r.config.levels == n).collect();
        let val =
            |r: &Record, f: fn(&super::runner::Measured) -> f64| r.run.as_ref().map_or(0.0, f);
        let top = runs
            .iter()
            .map(|r| {
                val(r, |m| m.tick_latency_us_p99)
                    .max(r.derived.as_ref().map_or(0.0, |d| d.latency_bound_us))
            })
            .fold(1000.0f64, f64::max);
        let bottom = runs
            .iter()
            .map(|r| val(r, |m| m.tick_latency_us_p50))
            .fold(top, f64::min)
            .max(10.0);
        let mut chart = ChartBuilder::on(&panels[0])
            .caption(
                format!("against K (n = {n}); dashed: 3 × depth × RTT"),
                ("sans-serif", 19),
            )
            .margin(14)
            .x_label_area_size(46)
            .y_label_area_size(70)
            .build_cartesian_2d(
                k_range(s).log_scale(),
                (bottom * 0.5..top * 2.0).log_scale(),
            )?;
        chart
            .configure_mesh()
            .x_desc("K (agents, log scale)")
            .y_desc("µs (log scale)")
            .x_label_formatter(&k_label)
            .y_label_formatter(&|y| format!("{y:.0}"))
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for coupling in ["none", "chain", "star"] {
            let rs: Vec<&&Record> = runs
                .iter()
                .filter(|r| r.config.coupling == coupling)
                .collect();
            if rs.is_empty() {
                continue;
            }
            let colour = colour_of(coupling);
            let p50: Vec<(f64, f64)> = rs
                .iter()
                .map(|r| (r.config.agents as f64, val(r, |m| m.tick_latency_us_p50)))
                .collect();
            let p99: Vec<(f64, f64)> = rs
                .iter()
                .map(|r| (r.config.agents as f64, val(r, |m| m.tick_latency_us_p99)))
                .collect();
            let bound: Vec<(f64, f64)> = rs
                .iter()
                .filter_map(|r| {
                    r.derived
                        .as_ref()
                        .map(|d| (r.config.agents as f64, d.latency_bound_us))
                })
                .collect();
            chart
                .draw_series(LineSeries::new(p50.iter().copied(), colour.stroke_width(3)))?
                .label(format!("{coupling}: p50 (dots), p99 (rings)"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                });
            chart.draw_series(p50.iter().map(|&p| Circle::new(p, 5, colour.filled())))?;
            chart.draw_series(
                p99.iter()
                    .map(|&p| Circle::new(p, 6, colour.stroke_width(2))),
            )?;
            chart.draw_series(DashedLineSeries::new(bound, 8, 5, colour.stroke_width(2)))?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;

        // Right: every run, p50 ÷ RTT against depth, with the bound 3·D and the floor 2·D − 1.
        let all: Vec<&Record> = ran(s).collect();
        let dmax = all
            .iter()
            .filter_map(|r| r.sizes.as_ref().map(|z| z.depth))
            .max()
            .unwrap_or(1) as f64;
        let ratio = |r: &Record| val(r, |m| m.tick_latency_us_p50) / s.rtt.p50_us.max(1.0);
        let rtop = all.iter().map(|r| ratio(r)).fold(3.0 * dmax, f64::max);
        let rbottom = all.iter().map(|r| ratio(r)).fold(1.0, f64::min).max(0.1);
        let mut chart = ChartBuilder::on(&panels[1])
            .caption(
                "p50 ÷ RTT against agent-tree depth (all n)",
                ("sans-serif", 19),
            )
            .margin(14)
            .x_label_area_size(46)
            .y_label_area_size(70)
            .build_cartesian_2d(0.5f64..dmax + 0.5, (rbottom * 0.7..rtop * 1.5).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("depth of the agent tree")
            .y_desc("tick latency p50 ÷ RTT p50 (log scale)")
            .y_label_formatter(&|y| format!("{y:.0}"))
            .light_line_style(WHITE.mix(0.0))
            .x_labels(dmax as usize + 2)
            .x_label_formatter(&|x| {
                if (x - x.round()).abs() < 1e-9 {
                    format!("{x:.0}")
                } else {
                    String::new()
                }
            })
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        chart
            .draw_series(DashedLineSeries::new(
                (1..=dmax as usize).map(|d| (d as f64, 3.0 * d as f64)),
                8,
                5,
                BLACK.stroke_width(2),
            ))?
            .label("3 · depth (the bound)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(2)));
        let grey = RGBColor(120, 120, 120);
        chart
            .draw_series(LineSeries::new(
                (1..=dmax as usize).map(|d| (d as f64, 2.0 * d as f64 - 1.0)),
                grey.stroke_width(1),
            ))?
            .label("2 · depth − 1 (message floor)")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], grey.stroke_width(1))
            });
        for coupling in ["none", "chain", "star"] {
            let pts: Vec<(f64, f64)> = all
                .iter()
                .filter(|r| r.config.coupling == coupling)
                .filter_map(|r| r.sizes.as_ref().map(|z| (z.depth as f64, ratio(r))))
                .collect();
            dots(&mut chart, coupling, &pts)?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}

struct Bytes<'a>(&'a Scaling);

impl Figure for Bytes<'_> {
    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let s = self.0;
        root.fill(&WHITE)?;
        let root = root.titled(
            "Bytes per tick against the DPOP bound (Σ over tree edges of one cost per separator instance)",
            ("sans-serif", 22),
        )?;
        type Pick = fn(&super::runner::Measured) -> f64;
        let kinds: [(&str, Pick, usize); 3] = [
            ("tables' cost payload", |m| m.wire.table_payload_bytes, 0),
            ("table messages", |m| m.wire.table_bytes, 1),
            ("every message", |m| m.bytes_per_tick, 2),
        ];
        let pts: Vec<(f64, [f64; 3], &str)> = ran(s)
            .filter_map(|r| {
                let m = r.run.as_ref()?;
                let b = m.dpop_bound_bytes_per_tick;
                (b > 0.0).then(|| {
                    (
                        b,
                        [kinds[0].1(m), kinds[1].1(m), kinds[2].1(m)],
                        r.config.coupling.as_str(),
                    )
                })
            })
            .collect();
        let lo = pts
            .iter()
            .map(|p| p.0)
            .fold(f64::INFINITY, f64::min)
            .clamp(1.0, 1e9);
        let hi = pts
            .iter()
            .map(|p| p.1.iter().copied().fold(p.0, f64::max))
            .fold(lo * 10.0, f64::max);
        let mut chart = ChartBuilder::on(&root)
            .margin(18)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(
                (lo * 0.5..hi * 2.0).log_scale(),
                (lo * 0.5..hi * 2.0).log_scale(),
            )?;
        chart
            .configure_mesh()
            .x_desc("DPOP lower bound, bytes per tick (log scale)")
            .y_desc("measured bytes per tick (log scale)")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        let ends = [lo * 0.5, hi * 2.0];
        chart
            .draw_series(LineSeries::new(ends.map(|x| (x, x)), BLACK.stroke_width(1)))?
            .label("= bound")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(1)));
        chart
            .draw_series(DashedLineSeries::new(
                ends.map(|x| (x, 1.5 * x)),
                8,
                5,
                BLACK.stroke_width(2),
            ))?
            .label("1.5 × bound")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(2)));
        for (name, _, i) in kinds {
            for coupling in ["none", "chain", "star"] {
                let colour = colour_of(coupling);
                let mine: Vec<(f64, f64)> = pts
                    .iter()
                    .filter(|p| p.2 == coupling)
                    .map(|p| (p.0, p.1[i]))
                    .collect();
                if mine.is_empty() {
                    continue;
                }
                let label = format!("{coupling}: {name}");
                match i {
                    0 => chart
                        .draw_series(
                            mine.iter()
                                .map(|&p| TriangleMarker::new(p, 6, colour.filled())),
                        )?
                        .label(label)
                        .legend(move |(x, y)| TriangleMarker::new((x + 12, y), 6, colour.filled())),
                    1 => chart
                        .draw_series(mine.iter().map(|&p| Circle::new(p, 5, colour.filled())))?
                        .label(label)
                        .legend(move |(x, y)| Circle::new((x + 12, y), 5, colour.filled())),
                    _ => chart
                        .draw_series(
                            mine.iter()
                                .map(|&p| Cross::new(p, 6, colour.stroke_width(2))),
                        )?
                        .label(label)
                        .legend(move |(x, y)| Cross::new((x + 12, y), 6, colour.stroke_width(2))),
                };
            }
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}
