//! Queries to a universal(n) plan: a complete current state and a partial goal
//! (SPEC §2), and the lexicographic cost that makes "optimal" precise.

use crate::domain::{Domain, OpId, ValueId, VarId};
use crate::error::{Error, Result};
use crate::names::{self, ASSIGNMENTS};

/// A current state (every variable) and a goal (any subset), by value index.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Query {
    pub state: Vec<ValueId>,
    pub goal: Vec<Option<ValueId>>,
}

impl Query {
    /// A random query over `d`, for tests and benchmarks: a uniform complete state, and a
    /// goal that names each variable with probability `goal_share`, with a uniform value.
    /// The draws come in that order: every state value, then per variable whether it is in
    /// the goal and, if so, its value.
    pub fn random(d: &Domain, goal_share: f64, rng: &mut impl rand::Rng) -> Query {
        Query {
            state: d
                .variables
                .iter()
                .map(|v| rng.gen_range(0..v.values.len()) as ValueId)
                .collect(),
            goal: d
                .variables
                .iter()
                .map(|v| {
                    rng.gen_bool(goal_share)
                        .then(|| rng.gen_range(0..v.values.len()) as ValueId)
                })
                .collect(),
        }
    }

    /// Build a query from `(variable, value)` names. The state must assign every variable
    /// once; the goal any variables, once each. Messages quote the names with their control
    /// characters and backslashes escaped.
    pub fn from_names<'a>(
        domain: &Domain,
        state: impl IntoIterator<Item = (&'a str, &'a str)>,
        goal: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Query> {
        Query::from_names_shown(domain, state, goal, &[])
    }

    /// [`Query::from_names`] for names read from a command-line list
    /// ([`parse_assignments`]): messages quote them as the list spells them, `,` `=` `;`
    /// and `\` escaped.
    pub fn from_list_names<'a>(
        domain: &Domain,
        state: impl IntoIterator<Item = (&'a str, &'a str)>,
        goal: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Query> {
        Query::from_names_shown(domain, state, goal, ASSIGNMENTS)
    }

    /// [`Query::from_names`], with messages showing names escaped as
    /// [`names::show`] does with `specials`.
    fn from_names_shown<'a>(
        domain: &Domain,
        state: impl IntoIterator<Item = (&'a str, &'a str)>,
        goal: impl IntoIterator<Item = (&'a str, &'a str)>,
        specials: &[char],
    ) -> Result<Query> {
        let show = |name: &str| names::show(name, specials).into_owned();
        let n = domain.variables.len();
        let fill = |what: &str, pairs: &mut dyn Iterator<Item = (&'a str, &'a str)>| {
            let mut out: Vec<Option<ValueId>> = vec![None; n];
            for (var, value) in pairs {
                let v = domain.var_by_name(var).ok_or_else(|| {
                    Error::Query(format!("{what}: unknown variable '{}'", show(var)))
                })?;
                let c = domain.value_by_name(v, value).ok_or_else(|| {
                    let values: Vec<String> =
                        domain.variables[v].values.iter().map(|c| show(c)).collect();
                    Error::Query(format!(
                        "{what}: unknown value '{}' for variable '{}' (values: {})",
                        show(value),
                        show(var),
                        values.join(" ")
                    ))
                })?;
                if out[v].is_some() {
                    return Err(Error::Query(format!(
                        "{what}: variable '{}' given twice",
                        show(var)
                    )));
                }
                out[v] = Some(c);
            }
            Ok(out)
        };
        let state = fill("state", &mut state.into_iter())?;
        let goal = fill("goal", &mut goal.into_iter())?;
        let missing: Vec<String> = (0..n)
            .filter(|&v| state[v].is_none())
            .map(|v| show(&domain.variables[v].name))
            .collect();
        if !missing.is_empty() {
            return Err(Error::Query(format!(
                "state: every variable needs a value; missing {}",
                missing.join(", ")
            )));
        }
        Ok(Query {
            state: state.into_iter().map(Option::unwrap).collect(),
            goal,
        })
    }

    /// Parse the command line's `V=C,V=C,...` lists (see [`parse_assignments`]).
    pub fn parse(domain: &Domain, state: &str, goal: &str) -> Result<Query> {
        let s = parse_assignments("state", state)?;
        let g = parse_assignments("goal", goal)?;
        Query::from_list_names(
            domain,
            s.iter().map(|(a, b)| (a.as_str(), b.as_str())),
            g.iter().map(|(a, b)| (a.as_str(), b.as_str())),
        )
    }

    pub fn goal_holds(&self, state: &[ValueId]) -> bool {
        self.goal
            .iter()
            .zip(state)
            .all(|(g, s)| g.is_none_or(|g| g == *s))
    }
}

/// Parse one command-line list `V=C,V=C,...` into its (variable, value) names; `what`
/// begins each message. Items are separated by `,` and split at their first `=`, with the
/// backslash escape of [`crate::names`]: `x=a\,b` gives `x` the value `a,b`, and `\\` is a
/// backslash. Empty items are skipped, as they always were.
pub fn parse_assignments(what: &str, text: &str) -> Result<Vec<(String, String)>> {
    let items = names::split(text, ',').map_err(|e| Error::Query(format!("{what}: {e}")))?;
    items
        .into_iter()
        .map(names::trim)
        .filter(|t| !t.is_empty())
        .map(|t| match names::split_once(t, "=") {
            Some((v, c)) => Ok((
                names::unescape(v).into_owned(),
                names::unescape(c).into_owned(),
            )),
            None => Err(Error::Query(format!(
                "{what}: '{}' is not V=C",
                names::show(&names::unescape(t), ASSIGNMENTS)
            ))),
        })
        .collect()
}

/// The cost that the evaluator and the search baseline both minimise.
///
/// SPEC §2 asks for the plan of least total operator cost and, among those, prefers earlier
/// actions. Both fit in one integer: taking operator `o` at level `i` costs
/// `cost(o) · scale + (i + 1)`, where `scale` exceeds the largest possible sum of the
/// `(i + 1)` terms. The quotient by `scale` is the plan's cost; the remainder, the sum of
/// the levels (from 1) of its actions, breaks ties towards early and few actions — the
/// paper's "performing required actions earlier is preferred" (Figure 5 prices level 0 at 5
/// and level 1 at 10).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CostModel {
    pub scale: u64,
    pub levels: u32,
}

/// The cost of an impossible assignment.
pub const INFINITE: u64 = u64::MAX;

/// Every combined cost stays below this (2^63 − 1), so that adding two never overflows.
const BOUND: u128 = INFINITE as u128 / 2;

/// The most that `operators` operators may cost together: more, and no number of levels
/// fits (even one level's worst plan, every operator once, would reach the bound that
/// every combined cost stays below, 2^63 − 1).
pub const fn max_cost_sum(operators: usize) -> u64 {
    // With n = 1, scale = operators + 1 and the worst plan is (sum + 1) · scale.
    let scale = operators as u128 + 1;
    ((BOUND - 1) / scale - 1) as u64
}

/// The most that one operator may cost: [`max_cost_sum`] of a lone operator, 2^62 − 2.
pub const MAX_COST: u64 = max_cost_sum(1);

/// Does the worst plan of `n` levels over `ops` operators costing `total` together stay
/// below [`BOUND`]? Monotone in `n` and in `total`.
fn fits(ops: u128, total: u128, n: u128) -> bool {
    let scale = ops.saturating_mul(n).saturating_mul(n + 1) / 2 + 1;
    total
        .saturating_mul(n)
        .saturating_add(1)
        .saturating_mul(scale)
        < BOUND
}

impl CostModel {
    /// The cost model for `levels` levels, or an error saying what is too large: the
    /// operators' costs (too much for any number of levels, [`max_cost_sum`]) or `levels`
    /// for these costs (with the largest that fits).
    pub fn new(domain: &Domain, levels: u32) -> Result<CostModel> {
        let ops = domain.operators.len() as u128;
        let n = levels as u128;
        let total: u128 = domain.operators.iter().map(|o| o.cost as u128).sum();
        if !fits(ops, total, n) {
            let count = domain.operators.len();
            if !fits(ops, total, 1) {
                return Err(Error::Invalid(format!(
                    "the operators' costs sum to {total}, too much for even -n 1: {count} \
                     operators may cost at most {} together",
                    max_cost_sum(count)
                )));
            }
            // The largest number of levels that fits: fits(lo), !fits(hi).
            let (mut lo, mut hi) = (1, n);
            while hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                if fits(ops, total, mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return Err(Error::Invalid(format!(
                "-n {levels} is too large for this domain's costs ({count} operators costing \
                 {total} together): -n may be at most {lo}, so that every plan's combined cost \
                 stays below 2^63"
            )));
        }
        Ok(CostModel {
            scale: (ops * n * (n + 1) / 2 + 1) as u64,
            levels,
        })
    }

    /// The combined cost of taking operator `op` (of cost `op_cost`) at `level`.
    pub fn action(&self, op_cost: u64, level: u32) -> u64 {
        op_cost * self.scale + level as u64 + 1
    }

    /// Split a combined cost into (plan cost, tie-break).
    pub fn split(&self, combined: u64) -> (u64, u64) {
        (combined / self.scale, combined % self.scale)
    }

    /// The combined cost of a plan given as (level, operator) pairs.
    pub fn of_plan(&self, domain: &Domain, actions: &[(u32, OpId)]) -> u64 {
        actions
            .iter()
            .map(|&(i, o)| self.action(domain.operators[o].cost, i))
            .sum()
    }
}

/// An n-level plan: which operators act at which level, sorted by (level, operator).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Plan {
    /// Total operator cost (SPEC §2).
    pub cost: u64,
    /// The combined cost (see [`CostModel`]).
    pub combined: u64,
    pub actions: Vec<(u32, OpId)>,
}

impl Plan {
    /// The operators of each of the `levels` levels.
    pub fn levels(&self, levels: u32) -> Vec<Vec<OpId>> {
        let mut out = vec![Vec::new(); levels as usize];
        for &(i, o) in &self.actions {
            out[i as usize].push(o);
        }
        out
    }
}

/// What a universal(n) plan answers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Answer {
    Plan(Plan),
    /// No plan of n levels reaches the goal.
    Unreachable,
}

/// Apply one level of actions to `state` (assumed admissible).
pub fn apply(domain: &Domain, state: &mut [ValueId], ops: impl IntoIterator<Item = OpId>) {
    let mut writes: Vec<(VarId, ValueId)> = Vec::new();
    for o in ops {
        writes.extend(domain.operators[o].post.iter().map(|a| (a.var, a.value)));
    }
    for (v, c) in writes {
        state[v] = c;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse_domain;

    #[test]
    fn queries_name_what_is_wrong() {
        let d = parse_domain("t", "(make-op :name o :prec (x=a) :post (x=b y=c))").unwrap();
        assert!(Query::parse(&d, "x=a,y=c", "x=b").is_ok());
        let e = |s, g| Query::parse(&d, s, g).unwrap_err().to_string();
        assert!(e("x=a", "").contains("missing y"));
        assert!(e("x=a,y=c", "x=z").contains("unknown value 'z'"));
        assert!(e("x=a,y=c,w=a", "").contains("unknown variable 'w'"));
        assert!(e("x=a,y=c,x=b", "").contains("twice"));
        assert!(e("x=a,yc", "").contains("not V=C"));
        assert!(e("x=a,y=c", "x=\u{1b}[2J").contains("unknown value '\\u{1b}[2J'"));
    }

    #[test]
    fn values_with_commas_equals_and_backslashes_are_escaped() {
        let d = parse_domain(
            "t",
            r"(make-var :name x :values (a,b c=d e\f))(make-var :name y :values (f t))
              (make-op :name o :prec (x=a,b) :post (x=c=d y=t))",
        )
        .unwrap();
        let q = Query::parse(&d, r"x=a\,b, y=f", r"x=c=d,y=t").unwrap();
        assert_eq!((q.state, q.goal), (vec![0, 0], vec![Some(1), Some(1)]));
        // `\=` is the same `=` as a bare one in a value; `\\` is one backslash.
        let q = Query::parse(&d, r"x=e\\f,y=t", r"x=c\=d").unwrap();
        assert_eq!((q.state, q.goal), (vec![2, 1], vec![Some(1), None]));
        let e = |s, g| Query::parse(&d, s, g).unwrap_err().to_string();
        // Without the escape the comma separates, and `b` is not V=C.
        assert_eq!(e("x=a,b,y=f", ""), "state: 'b' is not V=C");
        // Names are quoted as they would be typed.
        assert_eq!(
            e(r"x=a\,c,y=f", ""),
            r"state: unknown value 'a\,c' for variable 'x' (values: a\,b c\=d e\\f)"
        );
        assert_eq!(e(r"x=a\,b,y=f,x\,z", ""), r"state: 'x\,z' is not V=C");
        assert_eq!(
            e(r"x=a\,b,y=f", r"y=t\"),
            r"goal: a lone '\' at character 4 escapes nothing; write '\\' for a backslash"
        );
        // A batch query's names are not a list: only the backslash is escaped there.
        let e = Query::from_names(&d, [("x", "a,c")], []).unwrap_err();
        assert_eq!(
            e.to_string(),
            r"state: unknown value 'a,c' for variable 'x' (values: a,b c=d e\\f)"
        );
    }

    #[test]
    fn cost_model_orders_cost_then_earliness() {
        let d = parse_domain(
            "t",
            "(make-op :name a :post (x=b) :cost 2)(make-op :name b :post (y=b) :cost 0)",
        )
        .unwrap();
        let m = CostModel::new(&d, 3).unwrap();
        assert_eq!(m.scale, 2 * 6 + 1);
        // Every zero-cost action at every level together is still cheaper than cost 1.
        let all_free: u64 = (0..3).map(|i| m.action(0, i) * 2).sum();
        assert!(all_free < m.action(1, 0));
        assert!(m.action(2, 0) < m.action(2, 1));
        assert_eq!(m.split(m.action(2, 1) + m.action(0, 2)), (2, 5));
    }

    #[test]
    fn too_large_says_whether_the_costs_or_the_levels_are() {
        // Every cost is 1: the problem is -n, and the message says how far it may go.
        let d = parse_domain(
            "t",
            "(make-op :name a :post (x=b))(make-op :name b :post (x=a))",
        )
        .unwrap();
        let e = CostModel::new(&d, u32::MAX).unwrap_err().to_string();
        let at_most = 1_664_510;
        assert_eq!(
            e,
            format!(
                "-n 4294967295 is too large for this domain's costs (2 operators costing 2 \
                 together): -n may be at most {at_most}, so that every plan's combined cost \
                 stays below 2^63"
            )
        );
        assert!(CostModel::new(&d, at_most).is_ok());
        assert!(CostModel::new(&d, at_most + 1).is_err());
        // Costs too large for any -n: a domain built in memory, or read from a plan file or
        // a .sas task, is checked here (a .dom file already at its :cost).
        let mut huge = d.clone();
        huge.operators[0].cost = max_cost_sum(2);
        huge.operators[1].cost = 0;
        assert!(CostModel::new(&huge, 1).is_ok());
        huge.operators[1].cost = 1;
        let e = CostModel::new(&huge, 1).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "the operators' costs sum to {}, too much for even -n 1: 2 operators may cost \
                 at most {} together",
                max_cost_sum(2) + 1,
                max_cost_sum(2)
            )
        );
        assert_eq!(MAX_COST, (1 << 62) - 2);
        // The sums the check multiplies cannot overflow, whatever the costs and levels.
        huge.operators[0].cost = u64::MAX;
        huge.operators[1].cost = u64::MAX;
        assert!(CostModel::new(&huge, u32::MAX).is_err());
    }
}
