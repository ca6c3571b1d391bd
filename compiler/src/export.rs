//! Exports for other tools: the CNF as DIMACS, the DNNF in c2d's `.nnf` format, and the
//! DNNF as Graphviz — optionally annotated with one query's propagated costs and chosen
//! branches, like the paper's Figure 5.
//!
//! Both DIMACS and `.nnf` are boolean, so a variable-logic variable `x` with values
//! `c₁..c_d` becomes d boolean variables, one per assignment `x=cᵢ` (one-hot), numbered
//! consecutively from 1 in CNF-variable order. The CNF adds, for every `x`, the
//! exactly-one constraint that variable logic leaves implicit (one at-least-one clause and
//! pairwise at-most-one clauses); `c` lines name every boolean variable. The `.nnf` file uses
//! the same numbering. Its literals are all positive — a DNNF in variable logic has no
//! negations (the paper's Definition 2) — so a min-cost evaluation with the costs on positive
//! literals (and 0 on the rest) gives exactly the costs of [`crate::eval`].

use crate::dnnf::{Dnnf, Node};
use crate::domain::Domain;
use crate::encode::{Encoding, Lit, VarKind, TRUE};
use crate::names;
use crate::query::{CostModel, INFINITE};
use std::fmt::Write as _;

/// The boolean variable (from 1) of every variable-logic literal.
pub struct OneHot {
    offset: Vec<u32>,
    pub count: u32,
}

impl OneHot {
    pub fn new(enc: &Encoding) -> OneHot {
        let mut offset = Vec::with_capacity(enc.num_vars());
        let mut next = 1u32;
        for &d in &enc.domain_sizes {
            offset.push(next);
            next += d as u32;
        }
        OneHot {
            offset,
            count: next - 1,
        }
    }

    pub fn var(&self, l: Lit) -> u32 {
        self.offset[l.var as usize] + l.value as u32
    }
}

/// The n-level CNF in DIMACS, one-hot, with `c` lines naming the variables.
pub fn dimacs(domain: &Domain, enc: &Encoding) -> String {
    let hot = OneHot::new(enc);
    let mut clauses: Vec<Vec<i64>> = enc
        .clauses
        .iter()
        .map(|c| c.iter().map(|&l| hot.var(l) as i64).collect())
        .collect();
    for (x, &d) in enc.domain_sizes.iter().enumerate() {
        let vars: Vec<i64> = (0..d)
            .map(|c| {
                hot.var(Lit {
                    var: x as u32,
                    value: c,
                }) as i64
            })
            .collect();
        clauses.push(vars.clone());
        for i in 0..vars.len() {
            for j in i + 1..vars.len() {
                clauses.push(vec![-vars[i], -vars[j]]);
            }
        }
    }
    // Names in comments are shown with their control characters escaped: a name holds
    // no white space, so each stays one token, and an ESC never reaches a terminal.
    let mut out = String::new();
    writeln!(
        out,
        "c uplan n-level CNF, one-hot: {}",
        names::quote(domain.name.as_deref().unwrap_or("-"))
    )
    .unwrap();
    writeln!(
        out,
        "c levels {} semantics {}",
        enc.levels,
        enc.semantics.name()
    )
    .unwrap();
    for x in 0..enc.num_vars() as u32 {
        for c in 0..enc.domain_sizes[x as usize] {
            let l = Lit { var: x, value: c };
            let name = enc.lit_name(domain, l);
            writeln!(out, "c var {} {}", hot.var(l), names::quote(&name)).unwrap();
        }
    }
    writeln!(out, "p cnf {} {}", hot.count, clauses.len()).unwrap();
    for c in clauses {
        for l in c {
            write!(out, "{l} ").unwrap();
        }
        out.push_str("0\n");
    }
    out
}

/// The DNNF in c2d's format: `nnf V E N`, then one line per node in topological order —
/// `L lit`, `A k children…`, `O 0 k children…` (True is `A 0`, False `O 0 0`).
pub fn c2d_nnf(enc: &Encoding, dnnf: &Dnnf) -> String {
    let hot = OneHot::new(enc);
    let mut out = String::new();
    writeln!(
        out,
        "nnf {} {} {}",
        dnnf.node_count(),
        dnnf.edge_count(),
        hot.count
    )
    .unwrap();
    for (i, n) in dnnf.nodes.iter().enumerate() {
        let kids = dnnf.kids(i as u32);
        match *n {
            Node::False => out.push_str("O 0 0\n"),
            Node::True => out.push_str("A 0\n"),
            Node::Lit(l) => writeln!(out, "L {}", hot.var(l)).unwrap(),
            Node::And { .. } => {
                write!(out, "A {}", kids.len()).unwrap();
                for k in kids {
                    write!(out, " {k}").unwrap();
                }
                out.push('\n');
            }
            Node::Or { .. } => {
                write!(out, "O 0 {}", kids.len()).unwrap();
                for k in kids {
                    write!(out, " {k}").unwrap();
                }
                out.push('\n');
            }
        }
    }
    out
}

/// What each boolean variable means, for tools that price literals themselves: a JSON
/// array indexed by boolean variable − 1.
pub fn labels_json(domain: &Domain, enc: &Encoding) -> String {
    let model = CostModel::new(domain, enc.levels).ok();
    let mut vars = Vec::new();
    for x in 0..enc.num_vars() as u32 {
        for c in 0..enc.domain_sizes[x as usize] {
            let l = Lit { var: x, value: c };
            let what = match enc.kind(x) {
                VarKind::State { var, level } => Meaning::State {
                    var: &domain.variables[var].name,
                    level,
                    value: &domain.variables[var].values[c as usize],
                },
                VarKind::Action { op, level } => Meaning::Action {
                    op: &domain.operators[op].name,
                    level,
                    taken: c == TRUE,
                    cost: if c == TRUE {
                        model.map_or(0, |m| m.action(domain.operators[op].cost, level))
                    } else {
                        0
                    },
                },
                VarKind::Acting { level, .. } => Meaning::Acting { level, cost: 0 },
                VarKind::Write { var, level, .. } => Meaning::Write {
                    var: &domain.variables[var].name,
                    level,
                    cost: 0,
                },
            };
            vars.push(Label {
                name: enc.lit_name(domain, l),
                what,
            });
        }
    }
    let labels = Labels {
        levels: enc.levels,
        scale: model.map_or(1, |m| m.scale),
        vars,
    };
    // serde_json, not `format!`: a name may hold `"`, `\` or a control character, which
    // JSON must escape.
    let mut out = serde_json::to_string(&labels).expect("labels serialize");
    out.push('\n');
    out
}

/// The labels file: `{"levels":…,"scale":…,"vars":[…]}`, fields in this order.
#[derive(serde::Serialize)]
struct Labels<'a> {
    levels: u32,
    scale: u64,
    vars: Vec<Label<'a>>,
}

/// One boolean variable: its name first, then `kind` and what that kind has.
#[derive(serde::Serialize)]
struct Label<'a> {
    name: String,
    #[serde(flatten)]
    what: Meaning<'a>,
}

#[derive(serde::Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Meaning<'a> {
    State {
        var: &'a str,
        level: u32,
        value: &'a str,
    },
    Action {
        op: &'a str,
        level: u32,
        taken: bool,
        cost: u64,
    },
    Acting {
        level: u32,
        cost: u64,
    },
    Write {
        var: &'a str,
        level: u32,
        cost: u64,
    },
}

/// One query's evaluation, for annotating a picture.
pub struct Annotation<'a> {
    /// The propagated cost of every node.
    pub costs: &'a [u64],
    /// Nodes on the chosen branch.
    pub chosen: &'a [bool],
    pub scale: u64,
}

/// The DNNF as Graphviz. With an annotation, every node shows its propagated cost (as
/// `cost+tiebreak`), and the drill-down's path is drawn bold.
pub fn dot(domain: &Domain, enc: &Encoding, dnnf: &Dnnf, ann: Option<&Annotation>) -> String {
    let mut out = String::from(
        "digraph universal_plan {\n  rankdir=BT;\n  node [fontname=\"Helvetica\", fontsize=10];\n",
    );
    let show = |c: u64, scale: u64| -> String {
        if c == INFINITE {
            "∞".into()
        } else {
            format!("{}+{}", c / scale, c % scale)
        }
    };
    for (i, n) in dnnf.nodes.iter().enumerate() {
        let (label, shape) = match *n {
            Node::False => ("false".to_string(), "box"),
            Node::True => ("true".to_string(), "box"),
            Node::Lit(l) => (enc.lit_name(domain, l), "box"),
            Node::And { .. } => ("AND".to_string(), "ellipse"),
            Node::Or { .. } => ("OR".to_string(), "diamond"),
        };
        let mut attrs = format!("shape={shape}");
        let mut label = dot_label(&label);
        if let Some(a) = ann {
            if a.chosen[i] {
                attrs.push_str(", penwidth=2.5, color=\"#c0392b\"");
            }
            // `\n`, Graphviz's line break: the cost goes under the name.
            write!(label, "\\n{}", show(a.costs[i], a.scale)).unwrap();
        }
        writeln!(out, "  n{i} [label=\"{label}\", {attrs}];").unwrap();
    }
    for i in 0..dnnf.nodes.len() {
        for &k in dnnf.kids(i as u32) {
            let bold = ann.is_some_and(|a| a.chosen[i] && a.chosen[k as usize]);
            let style = if bold {
                " [penwidth=2.5, color=\"#c0392b\"]"
            } else {
                ""
            };
            writeln!(out, "  n{k} -> n{i}{style};").unwrap();
        }
    }
    out.push_str("}\n");
    out
}

/// `text` as the inside of a DOT quoted label that shows it as typed: a control character
/// (which has no DOT escape, and a line break in which would split the statement) written
/// visibly as [`quote`](crate::names::quote) does, then `\` and `"` escaped. Graphviz
/// reads `\"` as a quote and, in a label, `\\` as a backslash; a lone backslash would
/// start an escape (`\n`, `\N`, …) or, last, swallow the closing quote.
fn dot_label(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in crate::names::quote(text).chars() {
        if matches!(c, '\\' | '"') {
            out.push('\\');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse_domain;
    use crate::universal::UniversalPlan;

    fn paper() -> UniversalPlan {
        let d = parse_domain(
            "paper",
            "(make-op :name do[a->b] :prec (at=a) :post (at=b))\n\
             (make-op :name do[b->a] :prec (at=b) :post (at=a))",
        )
        .unwrap();
        UniversalPlan::compile(d, 2, Default::default(), &Default::default()).unwrap()
    }

    #[test]
    fn dimacs_counts_and_names() {
        let p = paper();
        let text = dimacs(&p.domain, &p.encoding);
        // 3 state variables at 2 values + 4 action variables at 2 values.
        let header = text.lines().find(|l| l.starts_with("p cnf")).unwrap();
        let clauses = p.encoding.clauses.len() + 7 * 2;
        assert_eq!(header, format!("p cnf 14 {clauses}"));
        assert!(text.contains("c var 1 at@0=a"));
        assert!(text
            .lines()
            .filter(|l| !l.starts_with('c') && !l.starts_with('p'))
            .all(|l| l.ends_with(" 0")));
    }

    /// A name's control character is shown escaped in the comments, and the lines stay
    /// one per variable.
    #[test]
    fn dimacs_comments_escape_control_characters() {
        let d = parse_domain(
            "esc",
            "(domain d\x1b[2J)\n(make-op :name go :post (x\x07=b))",
        )
        .unwrap();
        let p = UniversalPlan::compile(d, 1, Default::default(), &Default::default()).unwrap();
        let text = dimacs(&p.domain, &p.encoding);
        assert!(!text.contains(['\x1b', '\x07']), "{text}");
        assert!(
            text.starts_with("c uplan n-level CNF, one-hot: d\\u{1b}[2J\n"),
            "{text}"
        );
        assert!(text.contains("c var 1 x\\u{7}@0=b\n"), "{text}");
    }

    #[test]
    fn nnf_lines_match_the_dag() {
        let p = paper();
        let text = c2d_nnf(&p.encoding, &p.dnnf);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            format!("nnf {} {} 14", p.dnnf.node_count(), p.dnnf.edge_count())
        );
        assert_eq!(lines.len(), p.dnnf.node_count() + 1);
        // The last line is the root (c2d's convention).
        assert_eq!(p.dnnf.root as usize, p.dnnf.node_count() - 1);
    }

    #[test]
    fn labels_are_json_whatever_the_names_hold() {
        // A `"`, a `\` and an ESC in an operator name: each must be escaped, not written raw.
        let d = parse_domain("odd", "(make-op :name a\"b\\c\x1b :prec (x=0) :post (x=1))").unwrap();
        let p = UniversalPlan::compile(d, 1, Default::default(), &Default::default()).unwrap();
        let text = labels_json(&p.domain, &p.encoding);
        let v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        let taken = &v["vars"][5];
        assert_eq!(taken["op"], "a\"b\\c\x1b");
        assert_eq!(taken["name"], "a\"b\\c\x1b@0=t");
        assert_eq!(taken["kind"], "action");
        assert_eq!(taken["taken"], true);
        // Same fields, same order, as the format has always had.
        assert!(text.starts_with(r#"{"levels":1,"scale":"#), "{text}");
        assert!(text.contains(r#"{"name":"x@0=0","kind":"state","var":"x","level":0,"value":"0"}"#));
        assert!(text.ends_with("}]}\n"));
    }

    #[test]
    fn dot_labels_escape_backslashes_quotes_and_controls() {
        assert_eq!(dot_label(r"x@1=a\"), r"x@1=a\\");
        assert_eq!(dot_label(r#"a"b\nc"#), r#"a\"b\\nc"#);
        // The ESC shows as `\u{1b}`, its backslashes escaped in turn.
        assert_eq!(dot_label("a\x1bb"), r"a\\u{1b}b");
        assert_eq!(dot_label("do[a->b] é"), "do[a->b] é");
        let d = parse_domain("odd", "(make-op :name op\x1b :prec (x=0) :post (x=a\\))").unwrap();
        let p = UniversalPlan::compile(d, 1, Default::default(), &Default::default()).unwrap();
        let text = dot(&p.domain, &p.encoding, &p.dnnf, None);
        assert!(text.contains(r#"[label="x@1=a\\", shape=box]"#), "{text}");
        // One statement a line, and no raw control character.
        assert!(!text.chars().any(|c| c.is_control() && c != '\n'));
        for line in text.lines().filter(|l| l.contains("label=")) {
            assert!(
                line.ends_with(';') && line.matches("label=\"").count() == 1,
                "{line}"
            );
        }
    }
}
