//! Fast Downward's translator output (`output.sas`, file version 3) as a domain input.
//!
//! Fast Downward's translator grounds a PDDL task into a *finite-domain representation*:
//! multi-valued state variables and operators with preconditions and effects on them —
//! exactly the state-variable view of [`crate::domain`]. The file is a sequence of
//! sections, each a keyword line, its contents, and a closing keyword line:
//!
//! ```text
//! begin_version 3 end_version          the file version: only 3 is read
//! begin_metric  0|1 end_metric         1: operators cost what they say; 0: every one costs 1
//! N                                    number of variables, then N times:
//!   begin_variable
//!   NAME                               e.g. var0
//!   AXIOM-LAYER                        -1 for an ordinary variable (others are derived)
//!   K                                  number of values, then K value names, one a line:
//!   Atom on(a, b) | NegatedAtom on(a, b) | <none of those>
//!   end_variable
//! M                                    mutex groups: M times begin_mutex_group,
//!                                      a count, VAR VALUE pairs, end_mutex_group
//! begin_state V0 V1 ... end_state      the initial value of each variable
//! begin_goal G (VAR VALUE)×G end_goal  the goal, a partial assignment
//! O                                    number of operators, then O times:
//!   begin_operator
//!   NAME ARGS                          the rest of the line, e.g. "stack a b"
//!   P (VAR VALUE)×P                    prevail conditions: unchanged, required values
//!   E                                  number of effects, each on its own line:
//!   C (CVAR CVALUE)×C VAR OLD NEW      C effect conditions; OLD = -1: any old value
//!   COST
//!   end_operator
//! A                                    number of axiom rules (begin_rule ... end_rule)
//! ```
//!
//! Numbers and keywords are separated by any white space; names take the rest of their
//! line. The mapping onto a [`Domain`]:
//!
//! - A variable keeps its name; its values are the atom names made into symbols (no white
//!   space, parentheses, `,`, `=` or `;`): `Atom on(a, b)` → `on_a_b`,
//!   `NegatedAtom on(a, b)` → `not_on_a_b`, `<none of those>` → `none`. Clashes get `_2`,
//!   `_3`, ... so names stay unique. Operator names are made into symbols the same way
//!   (`stack a b` → `stack_a_b`).
//! - The precondition is the prevail conditions plus every effect's old value other than
//!   -1; the effect is the effects' new values. An operator without effects can never
//!   matter to a plan and is left out.
//! - Costs are the file's with `metric 1`, and all 1 with `metric 0`.
//! - The initial state and the goal become [`SasTask::query`], the default query.
//! - Mutex groups are read and checked, then ignored (SPEC §2 assumes no invariants).
//! - Conditional effects, derived variables and axioms have no counterpart in SPEC §1 and
//!   are refused with an error naming their line.
//!
//! Every error is a [`DomainError`] at `FILE:LINE:COLUMN`; a truncated file names the line
//! where it ends and the section that was left open.

use crate::domain::{Assignment, Domain, Operator, ValueId, VarId, Variable};
use crate::error::{DomainError, Pos};
use crate::query::{max_cost_sum, Query, MAX_COST};
use std::collections::HashSet;

/// The only file version read (Fast Downward 20.06 and later write it).
pub const SAS_FILE_VERSION: i64 = 3;

/// A SAS+ task: the domain, and the task's own initial state and goal.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SasTask {
    pub domain: Domain,
    /// One value per variable.
    pub initial: Vec<ValueId>,
    /// The goal, sorted by variable.
    pub goal: Vec<Assignment>,
    /// The file's metric flag: `false` means every operator costs 1.
    pub use_metric: bool,
    /// Operators left out because they have no effect.
    pub skipped_operators: usize,
}

impl SasTask {
    /// The task's initial state and goal as a query.
    pub fn query(&self) -> Query {
        let mut goal = vec![None; self.domain.variables.len()];
        for a in &self.goal {
            goal[a.var] = Some(a.value);
        }
        Query {
            state: self.initial.clone(),
            goal,
        }
    }
}

/// Make a name from the file into a symbol of the domain language: every run of white
/// space, parentheses, `,`, `=` and `;` becomes one `_`, none at either end.
pub fn symbol(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    let mut gap = false;
    for c in name.chars() {
        if c.is_whitespace() || matches!(c, '(' | ')' | ',' | '=' | ';') {
            gap = true;
        } else {
            if gap && !out.is_empty() {
                out.push('_');
            }
            gap = false;
            out.push(c);
        }
    }
    out
}

/// The symbol for a value name: `Atom P` → `P`, `NegatedAtom P` → `not_P`,
/// `<none of those>` → `none`.
pub fn value_symbol(name: &str) -> String {
    let name = name.trim();
    if let Some(atom) = name.strip_prefix("Atom ") {
        symbol(atom)
    } else if let Some(atom) = name.strip_prefix("NegatedAtom ") {
        format!("not_{}", symbol(atom))
    } else if name == "<none of those>" {
        "none".to_string()
    } else {
        symbol(name)
    }
}

/// Give `name` (or `fallback` when it is empty) a `_2`, `_3`, ... suffix until it is not in
/// `taken`, and take it.
fn unique(taken: &mut HashSet<String>, name: String, fallback: impl FnOnce() -> String) -> String {
    let base = if name.is_empty() { fallback() } else { name };
    let mut candidate = base.clone();
    let mut k = 2;
    while taken.contains(&candidate) {
        candidate = format!("{base}_{k}");
        k += 1;
    }
    taken.insert(candidate.clone());
    candidate
}

/// A position-keeping reader over the file's lines.
struct Cursor<'a> {
    file: &'a str,
    lines: Vec<&'a str>,
    /// Current line (0-based) and byte offset in it.
    line: usize,
    off: usize,
    /// The innermost open section and where it began, for end-of-file messages.
    section: Option<(&'static str, Pos)>,
}

impl<'a> Cursor<'a> {
    fn new(file: &'a str, text: &'a str) -> Self {
        Cursor {
            file,
            lines: text.lines().collect(),
            line: 0,
            off: 0,
            section: None,
        }
    }

    fn pos(&self) -> Pos {
        let col = match self.lines.get(self.line) {
            Some(l) => l[..self.off].chars().count() + 1,
            None => 1,
        };
        Pos {
            line: self.line as u32 + 1,
            col: col as u32,
        }
    }

    fn err(&self, pos: Pos, message: impl Into<String>) -> DomainError {
        DomainError::new(self.file, pos, &message.into())
    }

    /// Move to the next character that is not white space, across lines.
    fn skip_blank(&mut self) {
        while let Some(l) = self.lines.get(self.line) {
            let rest = &l[self.off..];
            let trimmed = rest.trim_start();
            if trimmed.is_empty() {
                self.line += 1;
                self.off = 0;
            } else {
                self.off += rest.len() - trimmed.len();
                return;
            }
        }
    }

    fn at_end(&mut self) -> bool {
        self.skip_blank();
        self.line >= self.lines.len()
    }

    /// The error for a file that ends where `what` was expected.
    fn truncated(&self, what: &str) -> DomainError {
        // Point at the last line of the file, just past its text.
        let pos = match self.lines.iter().rposition(|l| !l.trim().is_empty()) {
            Some(i) => Pos {
                line: i as u32 + 1,
                col: self.lines[i].trim_end().chars().count() as u32 + 1,
            },
            None => Pos { line: 1, col: 1 },
        };
        let inside = match self.section {
            Some((s, p)) => format!(" inside {s} (opened at line {})", p.line),
            None => String::new(),
        };
        self.err(
            pos,
            format!("the file is truncated: it ends{inside} where {what} was expected"),
        )
    }

    /// The next white-space separated word.
    fn word(&mut self, what: &str) -> Result<(&'a str, Pos), DomainError> {
        if self.at_end() {
            return Err(self.truncated(what));
        }
        let pos = self.pos();
        let rest = &self.lines[self.line][self.off..];
        let len = rest.find(char::is_whitespace).unwrap_or(rest.len());
        self.off += len;
        Ok((&rest[..len], pos))
    }

    /// The rest of the line from the next non-blank character: a name.
    fn name(&mut self, what: &str) -> Result<(&'a str, Pos), DomainError> {
        if self.at_end() {
            return Err(self.truncated(what));
        }
        let pos = self.pos();
        let text = self.lines[self.line][self.off..].trim_end();
        self.line += 1;
        self.off = 0;
        Ok((text, pos))
    }

    fn keyword(&mut self, kw: &str) -> Result<Pos, DomainError> {
        let (w, pos) = self.word(&format!("'{kw}'"))?;
        if w != kw {
            return Err(self.err(pos, format!("expected '{kw}', found '{w}'")));
        }
        Ok(pos)
    }

    /// Open a section: its keyword, remembered for end-of-file messages.
    fn open(&mut self, kw: &'static str) -> Result<Pos, DomainError> {
        let pos = self.keyword(kw)?;
        self.section = Some((kw, pos));
        Ok(pos)
    }

    fn close(&mut self, kw: &str) -> Result<(), DomainError> {
        self.keyword(kw)?;
        self.section = None;
        Ok(())
    }

    fn int(&mut self, what: &str) -> Result<(i64, Pos), DomainError> {
        let (w, pos) = self.word(what)?;
        match w.parse::<i64>() {
            Ok(v) => Ok((v, pos)),
            Err(_) => Err(self.err(pos, format!("expected {what} (an integer), found '{w}'"))),
        }
    }

    /// An integer in `0..bound` (`0..` when `bound` is `None`).
    fn index(&mut self, what: &str, bound: Option<usize>) -> Result<(usize, Pos), DomainError> {
        let (v, pos) = self.int(what)?;
        let ok = v >= 0 && bound.is_none_or(|b| (v as u64) < b as u64);
        if !ok {
            let range = match bound {
                Some(0) => "there are none".to_string(),
                Some(b) => format!("0..{}", b - 1),
                None => "0 or more".to_string(),
            };
            return Err(self.err(pos, format!("{what} {v} is out of range ({range})")));
        }
        Ok((v as usize, pos))
    }
}

/// A variable as read, before names are made into symbols.
struct RawVar<'a> {
    name: &'a str,
    values: Vec<&'a str>,
}

/// An operator as read: its precondition is the prevail conditions and the old values.
struct RawOp<'a> {
    name: &'a str,
    prec: Vec<Assignment>,
    post: Vec<Assignment>,
    cost: u64,
    cost_pos: Pos,
}

/// Read a `VAR VALUE` pair and check it against the variables.
fn fact(c: &mut Cursor<'_>, vars: &[RawVar<'_>], what: &str) -> Result<Assignment, DomainError> {
    let (var, _) = c.index(&format!("the variable of {what}"), Some(vars.len()))?;
    let (value, _) = c.index(
        &format!("the value of {what} on {}", vars[var].name),
        Some(vars[var].values.len()),
    )?;
    Ok(Assignment {
        var,
        value: value as ValueId,
    })
}

/// Add `a` to `list` unless its variable is there already; `Err` names the clash.
fn put(list: &mut Vec<Assignment>, a: Assignment) -> Result<(), VarId> {
    if list.iter().any(|b| b.var == a.var) {
        return Err(a.var);
    }
    list.push(a);
    Ok(())
}

/// Parse the text of an `output.sas` file. `file` names it in error messages.
pub fn parse_sas(file: &str, text: &str) -> Result<SasTask, DomainError> {
    let mut c = Cursor::new(file, text);

    c.open("begin_version")?;
    let (version, vpos) = c.int("the file version")?;
    if version != SAS_FILE_VERSION {
        return Err(c.err(
            vpos,
            format!("SAS+ file version {version} is not supported (only version {SAS_FILE_VERSION} is read)"),
        ));
    }
    c.close("end_version")?;

    c.open("begin_metric")?;
    let (metric, mpos) = c.int("the metric flag")?;
    if metric != 0 && metric != 1 {
        return Err(c.err(
            mpos,
            format!("the metric flag must be 0 or 1, not {metric}"),
        ));
    }
    c.close("end_metric")?;

    let (nvars, _) = c.index("the number of variables", None)?;
    let mut vars: Vec<RawVar<'_>> = Vec::new();
    for _ in 0..nvars {
        c.open("begin_variable")?;
        let (name, _) = c.name("a variable name")?;
        let (layer, lpos) = c.int("the axiom layer")?;
        if layer != -1 {
            return Err(c.err(
                lpos,
                format!(
                    "variable '{name}' is derived (axiom layer {layer}); axioms are not supported"
                ),
            ));
        }
        let (range, rpos) = c.index("the number of values", None)?;
        if range == 0 || range > ValueId::MAX as usize {
            return Err(c.err(
                rpos,
                format!(
                    "variable '{name}' has {range} values (1..{} are supported)",
                    ValueId::MAX
                ),
            ));
        }
        let mut values = Vec::new();
        for _ in 0..range {
            values.push(c.name("a value name")?.0);
        }
        c.close("end_variable")?;
        vars.push(RawVar { name, values });
    }

    let (groups, _) = c.index("the number of mutex groups", None)?;
    for _ in 0..groups {
        c.open("begin_mutex_group")?;
        let (k, _) = c.index("the size of the mutex group", None)?;
        for _ in 0..k {
            fact(&mut c, &vars, "a mutex fact")?;
        }
        c.close("end_mutex_group")?;
    }

    c.open("begin_state")?;
    let mut initial = Vec::new();
    for v in &vars {
        let (value, _) = c.index(
            &format!("the initial value of {}", v.name),
            Some(v.values.len()),
        )?;
        initial.push(value as ValueId);
    }
    c.close("end_state")?;

    c.open("begin_goal")?;
    let (k, _) = c.index("the number of goal facts", None)?;
    let mut goal = Vec::new();
    for _ in 0..k {
        let pos = c.pos();
        let a = fact(&mut c, &vars, "a goal fact")?;
        put(&mut goal, a).map_err(|v| {
            c.err(
                pos,
                format!("variable {} appears twice in the goal", vars[v].name),
            )
        })?;
    }
    goal.sort();
    c.close("end_goal")?;

    let (nops, _) = c.index("the number of operators", None)?;
    let mut raw_ops = Vec::new();
    for _ in 0..nops {
        c.open("begin_operator")?;
        let (name, _) = c.name("an operator name")?;
        let mut prevail = Vec::new();
        let mut olds = Vec::new();
        let mut post = Vec::new();
        let (prevails, _) = c.index("the number of prevail conditions", None)?;
        for _ in 0..prevails {
            let pos = c.pos();
            let a = fact(&mut c, &vars, "a prevail condition")?;
            put(&mut prevail, a).map_err(|v| {
                c.err(
                    pos,
                    format!(
                        "operator '{name}': variable {} has two prevail conditions",
                        vars[v].name
                    ),
                )
            })?;
        }
        let (effects, _) = c.index("the number of effects", None)?;
        for _ in 0..effects {
            let (conds, cpos) = c.index("the number of effect conditions", None)?;
            if conds != 0 {
                return Err(c.err(
                    cpos,
                    format!(
                        "operator '{name}' has a conditional effect ({conds} effect \
                         conditions); conditional effects are not supported"
                    ),
                ));
            }
            let (var, vpos) = c.index("the variable of an effect", Some(vars.len()))?;
            let size = vars[var].values.len();
            let (old, opos) = c.int(&format!("the old value of {}", vars[var].name))?;
            if old < -1 || old >= size as i64 {
                return Err(c.err(
                    opos,
                    format!(
                        "the old value {old} of {} is out of range (-1 or 0..{})",
                        vars[var].name,
                        size - 1
                    ),
                ));
            }
            let (new, _) = c.index(&format!("the new value of {}", vars[var].name), Some(size))?;
            let clash = |c: &Cursor<'_>, what: &str| {
                c.err(
                    vpos,
                    format!("operator '{name}': variable {} {what}", vars[var].name),
                )
            };
            if prevail.iter().any(|a: &Assignment| a.var == var) {
                return Err(clash(&c, "has a prevail condition and an effect"));
            }
            put(
                &mut post,
                Assignment {
                    var,
                    value: new as ValueId,
                },
            )
            .map_err(|_| clash(&c, "has two effects"))?;
            if old >= 0 {
                olds.push(Assignment {
                    var,
                    value: old as ValueId,
                });
            }
        }
        let (cost, cpos) = c.int("the operator cost")?;
        if cost < 0 {
            return Err(c.err(cpos, format!("operator '{name}' has negative cost {cost}")));
        }
        if metric == 1 && cost as u64 > MAX_COST {
            return Err(c.err(
                cpos,
                format!(
                    "operator '{name}' costs {cost}, too much: an operator may cost at most \
                     {MAX_COST}"
                ),
            ));
        }
        c.close("end_operator")?;
        let mut prec = prevail;
        prec.extend(olds);
        raw_ops.push(RawOp {
            name,
            prec,
            post,
            cost: cost as u64,
            cost_pos: cpos,
        });
    }

    let (axioms, apos) = c.index("the number of axiom rules", None)?;
    if axioms != 0 {
        return Err(c.err(
            apos,
            format!("the task has {axioms} axiom rules; axioms are not supported"),
        ));
    }
    if !c.at_end() {
        let pos = c.pos();
        let (w, _) = c.word("")?;
        return Err(c.err(pos, format!("unexpected '{w}' after the axiom section")));
    }

    // Costs that not even one level can take (query::CostModel), named at the operator
    // where their sum goes over. With metric 0 every operator costs 1.
    if metric == 1 {
        let kept: Vec<&RawOp<'_>> = raw_ops.iter().filter(|o| !o.post.is_empty()).collect();
        let count = kept.len();
        let most = max_cost_sum(count);
        let mut sum: u64 = 0;
        for o in kept {
            // No overflow: sum <= most < 2^63 and o.cost <= MAX_COST < 2^62.
            sum += o.cost;
            if sum > most {
                return Err(c.err(
                    o.cost_pos,
                    format!(
                        "the operators' costs add up to {sum} here, more than {most}, the \
                         most that {count} operators may cost together"
                    ),
                ));
            }
        }
    }
    Ok(build(vars, initial, goal, raw_ops, metric == 1))
}

/// Name everything with symbols and assemble the [`Domain`].
fn build(
    vars: Vec<RawVar<'_>>,
    initial: Vec<ValueId>,
    goal: Vec<Assignment>,
    raw_ops: Vec<RawOp<'_>>,
    use_metric: bool,
) -> SasTask {
    let mut var_names = HashSet::new();
    let variables: Vec<Variable> = vars
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let name = unique(&mut var_names, symbol(v.name), || format!("var{i}"));
            let mut taken = HashSet::new();
            let values = v
                .values
                .iter()
                .enumerate()
                .map(|(j, c)| unique(&mut taken, value_symbol(c), || format!("value{j}")))
                .collect();
            Variable {
                name,
                values,
                agent: None,
            }
        })
        .collect();
    let mut op_names = HashSet::new();
    let mut operators = Vec::new();
    let mut skipped_operators = 0;
    for (i, o) in raw_ops.into_iter().enumerate() {
        if o.post.is_empty() {
            skipped_operators += 1;
            continue;
        }
        let (mut prec, mut post) = (o.prec, o.post);
        prec.sort();
        post.sort();
        operators.push(Operator {
            name: unique(&mut op_names, symbol(o.name), || format!("op{i}")),
            prec,
            post,
            cost: if use_metric { o.cost } else { 1 },
            agent: None,
        });
    }
    SasTask {
        domain: Domain {
            name: None,
            variables,
            operators,
            agents: Vec::new(),
        },
        initial,
        goal,
        use_metric,
        skipped_operators,
    }
}

#[cfg(test)]
mod tests;
