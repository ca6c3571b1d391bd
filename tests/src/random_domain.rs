//! Random small domains for property tests (proptest), written as `.dom` text and
//! parsed back: the oracle tests (`correctness.rs`) check monolithic plans of them, the
//! split tests (`split.rs`) their distribution into parts.

use proptest::prelude::*;
use std::fmt::Write as _;
use uplan_compiler::domain::Domain;

/// The property tests' configuration: 64 cases unless `PROPTEST_CASES` says otherwise;
/// failures print the whole case, so no regression file is written.
pub fn config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|c| c.parse().ok())
            .unwrap_or(64),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

#[derive(Clone, Debug)]
pub struct GenOp {
    pub prec: Vec<(usize, u16)>,
    pub post: Vec<(usize, u16)>,
    pub cost: Option<u64>,
    /// The operator's agent, when the domain has agents.
    pub agent: u8,
}

#[derive(Clone, Debug)]
pub struct GenDomain {
    pub radix: Vec<u16>,
    /// Write `make-var` forms (otherwise variables come from operator mentions).
    pub declare: bool,
    /// Give every operator an `:agent` (one of three), so that the monolithic compile
    /// takes agent-aligned tries and, under `sequential`, an acting tree.
    pub agents: bool,
    /// With `declare` and `agents`, the `:agent` written on each variable, if any: an
    /// owner that need not be its writers' agent, so that an agent's operators may
    /// touch only variables that others own.
    pub owners: Vec<Option<u8>>,
    pub ops: Vec<GenOp>,
}

fn lits(radix: Vec<u16>, nonempty: bool) -> impl Strategy<Value = Vec<(usize, u16)>> {
    let per_var: Vec<BoxedStrategy<Option<u16>>> = radix
        .iter()
        .map(|&r| prop_oneof![Just(None), (0..r).prop_map(Some)].boxed())
        .collect();
    per_var
        .prop_map(|choice| {
            choice
                .into_iter()
                .enumerate()
                .filter_map(|(v, c)| c.map(|c| (v, c)))
                .collect::<Vec<_>>()
        })
        .prop_filter("post must name a literal", move |l: &Vec<(usize, u16)>| {
            !nonempty || !l.is_empty()
        })
}

/// Random small domains: one to four variables of one to three values, one to six
/// operators, with or without `make-var` forms and agents.
pub fn gen_domain() -> impl Strategy<Value = GenDomain> {
    (
        prop::collection::vec(1u16..=3, 1..=4),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_flat_map(|(radix, declare, agents)| {
            let owner = prop_oneof![Just(None), (0u8..3).prop_map(Some)];
            let owners = prop::collection::vec(owner, radix.len());
            let op = (
                lits(radix.clone(), false),
                lits(radix.clone(), true),
                prop_oneof![Just(None), (0u64..=3).prop_map(Some)],
                0u8..3,
            )
                .prop_map(|(prec, post, cost, agent)| GenOp {
                    prec,
                    post,
                    cost,
                    agent,
                });
            (owners, prop::collection::vec(op, 1..=6)).prop_map(move |(owners, ops)| GenDomain {
                radix: radix.clone(),
                declare,
                agents,
                owners,
                ops,
            })
        })
}

impl GenDomain {
    /// The domain as `.dom` text.
    pub fn text(&self) -> String {
        let mut s = String::from("(domain random)\n");
        let val = |v: usize, c: u16| format!("v{v}=c{c}");
        if self.declare {
            for (v, &r) in self.radix.iter().enumerate() {
                let values: Vec<String> = (0..r).map(|c| format!("c{c}")).collect();
                let _ = write!(s, "(make-var :name v{v} :values ({})", values.join(" "));
                match self.owners[v] {
                    Some(a) if self.agents => {
                        let _ = writeln!(s, " :agent a{a})");
                    }
                    _ => s.push_str(")\n"),
                }
            }
        }
        for (i, o) in self.ops.iter().enumerate() {
            let _ = write!(s, "(make-op :name op{i}");
            if !o.prec.is_empty() || i % 2 == 0 {
                let p: Vec<String> = o.prec.iter().map(|&(v, c)| val(v, c)).collect();
                let _ = write!(s, " :prec ({})", p.join(" "));
            }
            let p: Vec<String> = o.post.iter().map(|&(v, c)| val(v, c)).collect();
            let _ = write!(s, " :post ({})", p.join(" "));
            if let Some(c) = o.cost {
                let _ = write!(s, " :cost {c}");
            }
            if self.agents {
                let _ = write!(s, " :agent a{}", o.agent);
            }
            s.push_str(")\n");
        }
        s
    }
}

/// The parsed domain must say what the generated text says.
pub fn check_parsed(g: &GenDomain, d: &Domain) -> Result<(), String> {
    if d.operators.len() != g.ops.len() {
        return Err(format!(
            "{} operators parsed, {} written",
            d.operators.len(),
            g.ops.len()
        ));
    }
    let name_of = |v: usize, c: u16| -> String {
        let var = &d.variables[v];
        format!("{}={}", var.name, var.values[c as usize])
    };
    for (i, (o, go)) in d.operators.iter().zip(&g.ops).enumerate() {
        if o.name != format!("op{i}") {
            return Err(format!("operator {i} parsed as {}", o.name));
        }
        for (what, parsed, written) in [("prec", &o.prec, &go.prec), ("post", &o.post, &go.post)] {
            let mut a: Vec<String> = parsed.iter().map(|a| name_of(a.var, a.value)).collect();
            let mut b: Vec<String> = written.iter().map(|&(v, c)| format!("v{v}=c{c}")).collect();
            a.sort();
            b.sort();
            if a != b {
                return Err(format!("op{i}: {what} parsed as {a:?}, written {b:?}"));
            }
        }
        if o.cost != go.cost.unwrap_or(1) {
            return Err(format!(
                "op{i}: cost parsed as {}, written {:?}",
                o.cost, go.cost
            ));
        }
        let agent = o.agent.map(|a| d.agents[a].clone());
        let written = g.agents.then(|| format!("a{}", go.agent));
        if agent != written {
            return Err(format!(
                "op{i}: agent parsed as {agent:?}, written {written:?}"
            ));
        }
    }
    if g.declare {
        if d.variables.len() != g.radix.len() {
            return Err(format!(
                "{} variables parsed, {} declared",
                d.variables.len(),
                g.radix.len()
            ));
        }
        for (v, var) in d.variables.iter().enumerate() {
            let Some(k) = var
                .name
                .strip_prefix('v')
                .and_then(|k| k.parse::<usize>().ok())
            else {
                return Err(format!("unexpected variable {}", var.name));
            };
            let want: Vec<String> = (0..g.radix[k]).map(|c| format!("c{c}")).collect();
            if var.values != want {
                return Err(format!(
                    "variable {} (#{v}) has values {:?}, declared {want:?}",
                    var.name, var.values
                ));
            }
            if let Some(a) = g.owners[k].filter(|_| g.agents) {
                let owner = var.agent.map(|x| d.agents[x].as_str());
                if owner != Some(format!("a{a}").as_str()) {
                    return Err(format!(
                        "variable {} owned by {owner:?}, declared a{a}",
                        var.name
                    ));
                }
            }
        }
    }
    Ok(())
}
