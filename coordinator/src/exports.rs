//! `uplan export cnf|nnf|dot`: the n-level CNF as DIMACS, the DNNF in c2d's format, and
//! the DNNF as Graphviz (annotated for one query like the paper's Figure 5).

use crate::input::load;
use crate::SourceArgs;
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};
use uplan_compiler::dnnf::Node;
use uplan_compiler::export;
use uplan_compiler::query::Query;
use uplan_compiler::Result;

/// `uplan export FORMAT`: each format takes only the options that apply to it.
#[derive(Subcommand)]
pub enum ExportCommand {
    /// The n-level CNF, DIMACS, one-hot, with `c` lines naming the variables.
    #[command(after_help = "Example:\n  uplan export cnf domains/paper.dom -n 2 -o paper-2.cnf")]
    Cnf(Common),
    /// The DNNF in c2d's .nnf format (same variable numbering as `cnf`).
    ///
    /// Its literals are all positive, as in the paper's variable logic: that each
    /// variable of the encoding takes exactly one value is left implicit. With
    /// --keep-zero-leaves it agrees with the CNF on every assignment that gives each
    /// variable exactly one value; by default it also leaves out the leaves that
    /// evaluation prices at zero (false actions, intermediate states: the paper's
    /// Figure 5), and what it keeps is min-cost evaluation, which with costs on positive
    /// literals gives the answers of `uplan plan`. A model counter run on it alone does
    /// not count the CNF's models.
    #[command(
        after_help = "Example:\n  uplan export nnf domains/paper.dom -n 2 -o paper-2.nnf --labels paper-2.json"
    )]
    Nnf {
        #[command(flatten)]
        common: Common,
        /// Also write what each boolean variable means (JSON) to this file.
        #[arg(long)]
        labels: Option<PathBuf>,
    },
    /// The DNNF as Graphviz; with --state and --goal, annotated with that query's costs.
    #[command(
        after_help = "Example:\n  uplan export dot domains/paper.dom -n 2 --state at=a --goal at=b | dot -Tpng -o fig5.png"
    )]
    Dot {
        #[command(flatten)]
        common: Common,
        /// The query whose evaluation to draw: the current state, every variable as V=C,...
        /// (`\,` is a comma in a name, `\\` a backslash).
        #[arg(long, requires = "goal")]
        state: Option<String>,
        /// The query's goal, as V=C,... (escaped as --state).
        #[arg(long, requires = "state")]
        goal: Option<String>,
    },
}

/// What every format takes: the input and where to write.
#[derive(Args)]
pub struct Common {
    #[command(flatten)]
    pub source: SourceArgs,
    /// Write here instead of standard output.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

impl ExportCommand {
    fn common(&self) -> &Common {
        match self {
            ExportCommand::Cnf(c)
            | ExportCommand::Nnf { common: c, .. }
            | ExportCommand::Dot { common: c, .. } => c,
        }
    }
}

pub fn run(cmd: &ExportCommand) -> Result<()> {
    let Common { source, output } = cmd.common();
    let labels = match cmd {
        ExportCommand::Nnf { labels, .. } => labels.as_deref(),
        _ => None,
    };
    let outputs: Vec<(&str, &Path)> = [("-o", output.as_deref()), ("--labels", labels)]
        .into_iter()
        .filter_map(|(what, p)| Some((what, p?)))
        .collect();
    crate::sink::refuse_same_files(&[("the input", &source.input)], &outputs)?;
    for (what, path) in &outputs {
        crate::sink::refuse_unwritable_file(what, path)?;
    }
    let plan = load(source)?;
    let text = match cmd {
        ExportCommand::Cnf(_) => export::dimacs(&plan.domain, &plan.encoding),
        ExportCommand::Nnf { .. } => export::c2d_nnf(&plan.encoding, &plan.dnnf),
        ExportCommand::Dot { state, goal, .. } => match (state, goal) {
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
    // The .nnf and its labels are replaced together or not at all.
    let mut batch = crate::sink::Batch::default();
    if let Some(path) = labels {
        let json = export::labels_json(&plan.domain, &plan.encoding);
        batch.write(path, json.as_bytes())?;
    }
    match output {
        Some(path) => {
            batch.write(path, text.as_bytes())?;
            batch.commit()
        }
        None => {
            batch.commit()?;
            crate::sink::print(text)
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
