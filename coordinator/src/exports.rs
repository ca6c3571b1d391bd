//! `uplan export cnf|nnf|dot`: the n-level CNF as DIMACS, the DNNF in c2d's format, and
//! the DNNF as Graphviz (annotated for one query like the paper's Figure 5).

use crate::input::load;
use crate::SourceArgs;
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use uplan_compiler::dnnf::Node;
use uplan_compiler::export;
use uplan_compiler::query::Query;
use uplan_compiler::{Error, Result};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Format {
    /// The n-level CNF, DIMACS, one-hot, with `c` lines naming the variables.
    Cnf,
    /// The DNNF in c2d's .nnf format (same variable numbering as `cnf`).
    Nnf,
    /// The DNNF as Graphviz; with --state and --goal, annotated with that query's costs.
    Dot,
}

#[derive(Args)]
#[command(after_help = "Examples:\n  \
    uplan export cnf domains/paper.dom -n 2 -o paper-2.cnf\n  \
    uplan export dot domains/paper.dom -n 2 --state at=a --goal at=b | dot -Tpng -o fig5.png")]
pub struct ExportArgs {
    pub format: Format,
    #[command(flatten)]
    pub source: SourceArgs,
    /// Write here instead of standard output.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// With nnf: also write what each boolean variable means (JSON) to this file.
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// With dot: the query whose evaluation to draw.
    #[arg(long, requires = "goal")]
    pub state: Option<String>,
    #[arg(long, requires = "state")]
    pub goal: Option<String>,
}

pub fn run(a: &ExportArgs) -> Result<()> {
    let plan = load(&a.source)?;
    let text = match a.format {
        Format::Cnf => export::dimacs(&plan.domain, &plan.encoding),
        Format::Nnf => export::c2d_nnf(&plan.encoding, &plan.dnnf),
        Format::Dot => match (&a.state, &a.goal) {
            (Some(s), Some(g)) => {
                let q = Query::parse(&plan.domain, s, g)?;
                let mut eval = plan.evaluator();
                eval.propagate(&q);
                let chosen = chosen_nodes(&plan.dnnf, eval.costs());
                let ann = export::Annotation {
                    costs: eval.costs(),
                    chosen: &chosen,
                    scale: plan.cost_model().scale,
                };
                export::dot(&plan.domain, &plan.encoding, &plan.dnnf, Some(&ann))
            }
            _ => export::dot(&plan.domain, &plan.encoding, &plan.dnnf, None),
        },
    };
    if let Some(path) = &a.labels {
        crate::bench::write_atomically(path, &export::labels_json(&plan.domain, &plan.encoding))?;
    }
    match &a.output {
        Some(path) => crate::bench::write_atomically(path, &text),
        None => {
            use std::io::Write;
            std::io::stdout()
                .write_all(text.as_bytes())
                .map_err(|e| Error::io("standard output", e))
        }
    }
}

/// The nodes the drill-down visits: every child of a chosen AND, the first cheapest child
/// of a chosen OR (the evaluator's rule).
fn chosen_nodes(dnnf: &uplan_compiler::dnnf::Dnnf, costs: &[u64]) -> Vec<bool> {
    let mut chosen = vec![false; dnnf.nodes.len()];
    if costs[dnnf.root as usize] == uplan_compiler::query::INFINITE {
        return chosen;
    }
    let mut stack = vec![dnnf.root];
    while let Some(n) = stack.pop() {
        chosen[n as usize] = true;
        let kids = dnnf.kids(n);
        match dnnf.nodes[n as usize] {
            Node::And { .. } => stack.extend_from_slice(kids),
            Node::Or { .. } => {
                if let Some(&k) = kids
                    .iter()
                    .find(|&&k| costs[k as usize] == costs[n as usize])
                {
                    stack.push(k);
                }
            }
            _ => {}
        }
    }
    chosen
}
