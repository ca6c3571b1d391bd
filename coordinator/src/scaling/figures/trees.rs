//! The figure of the comparison of agent trees: each configuration that ran with both a
//! balanced and a flat tree is one point, the flat run against the balanced one, for the
//! tick latency (left) and the DNNF nodes (right). On the diagonal the shape changed
//! nothing; below it the flat tree did better.

use super::{dots, legend};
use crate::plot::{DrawResult, Figure};
use crate::scaling::report::trees::{pairs, Pair, Side};
use crate::scaling::Scaling;
use plotters::coord::Shift;
use plotters::prelude::*;

pub struct Trees<'a>(pub &'a Scaling);

/// One panel: `value` of the flat run against that of the balanced run, log-log.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    pairs: &[Pair],
    caption: &str,
    unit: &str,
    value: fn(&Side) -> f64,
) -> DrawResult<DB> {
    let all = pairs
        .iter()
        .flat_map(|p| [value(&p.balanced), value(&p.flat)])
        .filter(|&v| v > 0.0);
    let (lo, hi) = all.fold((f64::INFINITY, 1.0f64), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let range = (lo.min(hi) * 0.7)..(hi * 1.4);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 19))
        .margin(14)
        .x_label_area_size(46)
        .y_label_area_size(76)
        .build_cartesian_2d(range.clone().log_scale(), range.clone().log_scale())?;
    chart
        .configure_mesh()
        .x_labels(5)
        .y_labels(5)
        .x_desc(format!("balanced tree, {unit} (log scale)"))
        .y_desc(format!("flat tree (depth 2), {unit} (log scale)"))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .light_line_style(WHITE.mix(0.0))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            [(range.start, range.start), (range.end, range.end)],
            BLACK.stroke_width(1),
        ))?
        .label("equal")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(1)));
    for coupling in ["none", "chain", "star"] {
        let pts: Vec<(f64, f64)> = pairs
            .iter()
            .filter(|p| p.balanced.record.config.coupling == coupling)
            .map(|p| (value(&p.balanced), value(&p.flat)))
            .filter(|&(b, f)| b > 0.0 && f > 0.0)
            .collect();
        dots(&mut chart, coupling, &pts)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)
}

impl Figure for Trees<'_> {
    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let root = root.titled(
            "Same K, same query: a flat agent tree (depth 2) against the balanced one",
            ("sans-serif", 22),
        )?;
        let panels = root.split_evenly((1, 2));
        // Only pairs whose depths differ say anything about depth.
        let all = pairs(self.0);
        let deeper: Vec<Pair> = all.iter().filter(|p| p.shallower()).copied().collect();
        panel(
            &panels[0],
            &deeper,
            "tick latency p50, where the flat tree is shallower",
            "µs",
            |side| side.run.tick_latency_us_p50,
        )?;
        panel(
            &panels[1],
            &all,
            "DNNF nodes, summed over the parts",
            "nodes",
            |side| side.sizes.total_nodes as f64,
        )
    }
}
