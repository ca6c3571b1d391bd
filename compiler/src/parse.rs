//! The `.dom` domain language (SPEC §1): S-expressions in the paper's own notation.
//!
//! The paper writes its two-operator example as
//! `(make-op :name do[a->b] :prec (at=a) :post (at=b))`; that text parses verbatim. Parsing
//! runs in two steps: a reader turns the text into S-expressions that remember where each
//! token began, then the forms are checked and resolved into a [`Domain`]. Declarations
//! (`make-var`) may come after the operators that use them, so variables are resolved only
//! once every form has been read.
//!
//! Lists nest at most [`MAX_DEPTH`] deep. A real domain nests two deep (a form and its
//! literal or value lists); the limit keeps input from driving any recursion over the tree
//! (dropping, cloning or printing it) without bound.

use crate::domain::{AgentId, Assignment, Domain, Operator, ValueId, Variable};
use crate::error::{DomainError, Pos};
use crate::query::{max_cost_sum, MAX_COST};
use std::collections::{HashMap, HashSet};

/// How deep lists may nest: `(a (b (c)))` nests three deep. A real domain needs two; a
/// deeper list is refused at its opening parenthesis.
pub const MAX_DEPTH: usize = 256;

/// How many values a variable may have: a value's index is a [`ValueId`].
pub const MAX_VALUES: usize = ValueId::MAX as usize;

/// A token tree with the position of its first character.
#[derive(Clone, Debug)]
enum Sexp {
    Symbol(String, Pos),
    List(Vec<Sexp>, Pos),
}

impl Sexp {
    fn pos(&self) -> Pos {
        match self {
            Sexp::Symbol(_, p) | Sexp::List(_, p) => *p,
        }
    }
}

struct Reader<'a> {
    file: &'a str,
    chars: std::iter::Peekable<std::str::Chars<'a>>,
    pos: Pos,
}

impl<'a> Reader<'a> {
    fn err(&self, pos: Pos, message: impl Into<String>) -> DomainError {
        DomainError::new(self.file, pos, &message.into())
    }

    fn bump(&mut self) -> Option<char> {
        let c = self.chars.next()?;
        if c == '\n' {
            self.pos.line += 1;
            self.pos.col = 1;
        } else {
            self.pos.col += 1;
        }
        Some(c)
    }

    /// Skip white space and `;` comments.
    fn skip_blank(&mut self) {
        while let Some(&c) = self.chars.peek() {
            if c == ';' {
                while let Some(&c) = self.chars.peek() {
                    if c == '\n' {
                        break;
                    }
                    self.bump();
                }
            } else if c.is_whitespace() {
                self.bump();
            } else {
                break;
            }
        }
    }

    /// Read every top-level expression.
    fn read_all(&mut self) -> Result<Vec<Sexp>, DomainError> {
        let mut forms = Vec::new();
        // Open lists: their items so far and where they opened.
        let mut stack: Vec<(Vec<Sexp>, Pos)> = Vec::new();
        loop {
            self.skip_blank();
            let start = self.pos;
            let Some(&c) = self.chars.peek() else {
                break;
            };
            let item = match c {
                '(' => {
                    if stack.len() == MAX_DEPTH {
                        return Err(self.err(
                            start,
                            format!(
                                "this '(' nests lists more than {MAX_DEPTH} deep (the limit; \
                                 a domain needs two)"
                            ),
                        ));
                    }
                    self.bump();
                    stack.push((Vec::new(), start));
                    continue;
                }
                ')' => {
                    self.bump();
                    let Some((items, open)) = stack.pop() else {
                        return Err(self.err(start, "unexpected ')' with no matching '('"));
                    };
                    Sexp::List(items, open)
                }
                _ => {
                    let mut s = String::new();
                    while let Some(&c) = self.chars.peek() {
                        if c.is_whitespace() || c == '(' || c == ')' || c == ';' {
                            break;
                        }
                        s.push(c);
                        self.bump();
                    }
                    Sexp::Symbol(s, start)
                }
            };
            match stack.last_mut() {
                Some((items, _)) => items.push(item),
                None => forms.push(item),
            }
        }
        if let Some((_, open)) = stack.last() {
            return Err(self.err(*open, "unbalanced parentheses: this '(' is never closed"));
        }
        Ok(forms)
    }
}

/// A literal as written, before variables are resolved.
struct RawLit {
    var: String,
    value: String,
    pos: Pos,
}

struct RawVar {
    name: String,
    values: Vec<(String, Pos)>,
    agent: Option<(String, Pos)>,
    pos: Pos,
}

struct RawOp {
    name: String,
    prec: Vec<RawLit>,
    post: Vec<RawLit>,
    post_pos: Option<Pos>,
    cost: u64,
    /// Where `:cost`'s value is, or the form when it has none.
    cost_pos: Pos,
    agent: Option<(String, Pos)>,
    pos: Pos,
}

struct Parser<'a> {
    file: &'a str,
}

impl Parser<'_> {
    fn err(&self, pos: Pos, message: impl Into<String>) -> DomainError {
        DomainError::new(self.file, pos, &message.into())
    }

    fn symbol<'s>(&self, s: &'s Sexp, what: &str) -> Result<&'s str, DomainError> {
        match s {
            Sexp::Symbol(t, _) => Ok(t),
            Sexp::List(_, p) => Err(self.err(*p, format!("expected {what}, found a list"))),
        }
    }

    fn list<'s>(&self, s: &'s Sexp, what: &str) -> Result<&'s [Sexp], DomainError> {
        match s {
            Sexp::List(items, _) => Ok(items),
            Sexp::Symbol(t, p) => {
                Err(self.err(*p, format!("expected {what} in parentheses, found '{t}'")))
            }
        }
    }

    /// Split `(:key value :key value ...)` after the head; each key at most once.
    fn keywords<'s>(
        &self,
        form: &str,
        items: &'s [Sexp],
        allowed: &[&str],
    ) -> Result<HashMap<&'s str, (&'s Sexp, Pos)>, DomainError> {
        let mut out = HashMap::new();
        let mut i = 0;
        while i < items.len() {
            let key = self.symbol(&items[i], "a keyword")?;
            let kpos = items[i].pos();
            if !key.starts_with(':') {
                return Err(self.err(kpos, format!("expected a keyword in {form}, found '{key}'")));
            }
            if !allowed.contains(&key) {
                return Err(self.err(
                    kpos,
                    format!(
                        "unknown keyword '{key}' in {form} (expected one of {})",
                        allowed.join(" ")
                    ),
                ));
            }
            let Some(value) = items.get(i + 1) else {
                return Err(self.err(kpos, format!("keyword '{key}' has no value")));
            };
            if out.insert(key, (value, kpos)).is_some() {
                return Err(self.err(kpos, format!("keyword '{key}' given twice in {form}")));
            }
            i += 2;
        }
        Ok(out)
    }

    fn name(
        &self,
        kw: &HashMap<&str, (&Sexp, Pos)>,
        form: &str,
        pos: Pos,
    ) -> Result<String, DomainError> {
        match kw.get(":name") {
            Some((s, _)) => Ok(self.symbol(s, "a name")?.to_string()),
            None => Err(self.err(pos, format!("{form} needs :name"))),
        }
    }

    fn agent(
        &self,
        kw: &HashMap<&str, (&Sexp, Pos)>,
    ) -> Result<Option<(String, Pos)>, DomainError> {
        kw.get(":agent")
            .map(|(s, _)| Ok((self.symbol(s, "an agent name")?.to_string(), s.pos())))
            .transpose()
    }

    fn literals(&self, s: &Sexp, key: &str) -> Result<Vec<RawLit>, DomainError> {
        let mut out: Vec<RawLit> = Vec::new();
        let mut seen: HashSet<&str> = HashSet::new();
        for item in self.list(s, &format!("the literals of {key}"))? {
            let text = self.symbol(item, "a literal V=C")?;
            let pos = item.pos();
            let Some((var, value)) = text.split_once('=') else {
                return Err(self.err(pos, format!("literal '{text}' has no '=' (write V=C)")));
            };
            if var.is_empty() || value.is_empty() {
                return Err(self.err(
                    pos,
                    format!("literal '{text}' needs a variable and a value"),
                ));
            }
            if !seen.insert(var) {
                return Err(self.err(pos, format!("variable '{var}' appears twice in {key}")));
            }
            out.push(RawLit {
                var: var.to_string(),
                value: value.to_string(),
                pos,
            });
        }
        Ok(out)
    }

    fn make_var(&self, items: &[Sexp], pos: Pos) -> Result<RawVar, DomainError> {
        let kw = self.keywords("make-var", items, &[":name", ":values", ":agent"])?;
        let name = self.name(&kw, "make-var", pos)?;
        if name.contains('=') {
            // A literal splits at its first '=', so no literal could name this variable.
            let at = kw.get(":name").map_or(pos, |(s, _)| s.pos());
            return Err(self.err(
                at,
                format!(
                    "variable name '{name}' contains '=': a literal V=C splits at the first \
                     '=', so no literal could name it"
                ),
            ));
        }
        let Some((vals, vpos)) = kw.get(":values") else {
            return Err(self.err(pos, format!("make-var '{name}' needs :values")));
        };
        let mut values: Vec<(String, Pos)> = Vec::new();
        let mut seen: HashSet<&str> = HashSet::new();
        for v in self.list(vals, "the values")? {
            let c = self.symbol(v, "a value")?;
            if values.len() == MAX_VALUES {
                return Err(self.err(v.pos(), too_many_values(&name)));
            }
            if !seen.insert(c) {
                return Err(self.err(v.pos(), format!("value '{c}' listed twice for '{name}'")));
            }
            values.push((c.to_string(), v.pos()));
        }
        if values.is_empty() {
            return Err(self.err(*vpos, format!("variable '{name}' needs at least one value")));
        }
        Ok(RawVar {
            name,
            values,
            agent: self.agent(&kw)?,
            pos,
        })
    }

    fn make_op(&self, items: &[Sexp], pos: Pos) -> Result<RawOp, DomainError> {
        let kw = self.keywords(
            "make-op",
            items,
            &[":name", ":prec", ":post", ":cost", ":agent"],
        )?;
        let name = self.name(&kw, "make-op", pos)?;
        let prec = match kw.get(":prec") {
            Some((s, _)) => self.literals(s, ":prec")?,
            None => Vec::new(),
        };
        let (post, post_pos) = match kw.get(":post") {
            Some((s, p)) => (self.literals(s, ":post")?, Some(*p)),
            None => (Vec::new(), None),
        };
        if post.is_empty() {
            let at = post_pos.unwrap_or(pos);
            return Err(self.err(at, format!("operator '{name}' needs a non-empty :post")));
        }
        let (cost, cost_pos) = match kw.get(":cost") {
            Some((s, _)) => {
                let t = self.symbol(s, "a cost")?;
                let digits = t.bytes().all(|b| b.is_ascii_digit());
                match t.parse::<u64>() {
                    Ok(c) if c <= MAX_COST => (c, s.pos()),
                    Ok(_) => return Err(self.err(s.pos(), cost_too_large(t))),
                    Err(_) if digits => return Err(self.err(s.pos(), cost_too_large(t))),
                    Err(_) => {
                        return Err(self.err(s.pos(), format!("cost '{t}' is not an integer >= 0")))
                    }
                }
            }
            None => (1, pos),
        };
        Ok(RawOp {
            name,
            prec,
            post,
            post_pos,
            cost,
            cost_pos,
            agent: self.agent(&kw)?,
            pos,
        })
    }
}

/// The error for a cost above [`MAX_COST`], which no number of levels can take.
fn cost_too_large(t: &str) -> String {
    format!("cost {t} is too large: an operator may cost at most {MAX_COST}")
}

/// The error for the first value beyond [`MAX_VALUES`].
fn too_many_values(var: &str) -> String {
    format!("variable '{var}' has more than {MAX_VALUES} values (the limit); this is one too many")
}

/// A variable's values for a message: all of them, or the first few when there are many.
fn some_values(values: &[String]) -> String {
    const SHOWN: usize = 20;
    if values.len() <= SHOWN {
        return values.join(" ");
    }
    format!(
        "{} ... and {} more",
        values[..SHOWN].join(" "),
        values.len() - SHOWN
    )
}

/// Parse a domain file's text. `file` names it in error messages.
pub fn parse_domain(file: &str, text: &str) -> Result<Domain, DomainError> {
    let mut reader = Reader {
        file,
        chars: text.chars().peekable(),
        pos: Pos { line: 1, col: 1 },
    };
    let forms = reader.read_all()?;
    let p = Parser { file };

    let mut name: Option<(String, Pos)> = None;
    let mut raw_vars: Vec<RawVar> = Vec::new();
    let mut raw_ops: Vec<RawOp> = Vec::new();
    // Where each variable was declared and each operator defined, by name.
    let mut var_at: HashMap<String, Pos> = HashMap::new();
    let mut op_at: HashMap<String, Pos> = HashMap::new();
    for form in &forms {
        let items = p.list(form, "a top-level form")?;
        let Some(head) = items.first() else {
            return Err(p.err(form.pos(), "empty form '()'"));
        };
        let head_name = p.symbol(head, "a form name")?;
        let rest = &items[1..];
        match head_name {
            "domain" => {
                if let Some((_, first)) = &name {
                    return Err(p.err(
                        form.pos(),
                        format!("(domain ...) given twice (first at {first})"),
                    ));
                }
                let [n] = rest else {
                    return Err(p.err(form.pos(), "expected (domain NAME)"));
                };
                name = Some((p.symbol(n, "a domain name")?.to_string(), form.pos()));
            }
            "make-var" => {
                let v = p.make_var(rest, form.pos())?;
                if let Some(first) = var_at.insert(v.name.clone(), v.pos) {
                    return Err(p.err(
                        v.pos,
                        format!("variable '{}' declared twice (first at {first})", v.name),
                    ));
                }
                raw_vars.push(v);
            }
            "make-op" => {
                let o = p.make_op(rest, form.pos())?;
                if let Some(first) = op_at.insert(o.name.clone(), o.pos) {
                    return Err(p.err(
                        o.pos,
                        format!("operator '{}' defined twice (first at {first})", o.name),
                    ));
                }
                raw_ops.push(o);
            }
            other => {
                return Err(p.err(
                    head.pos(),
                    format!("unknown form '{other}' (expected domain, make-var or make-op)"),
                ))
            }
        }
    }
    // An empty file, or one of comments and `(domain ...)` alone, is a wrong path or a cut
    // file far more often than a domain of nothing (which has nothing to plan).
    if raw_vars.is_empty() && raw_ops.is_empty() {
        return Err(p.err(
            Pos { line: 1, col: 1 },
            "no variables and no operators: a domain has at least one (make-var ...) or \
             (make-op ...)",
        ));
    }
    // Costs that not even one level can take (query::CostModel), named at the operator
    // where their sum goes over; whether -n N fits is for the compiler to say.
    let most = max_cost_sum(raw_ops.len());
    let mut sum: u64 = 0;
    for o in &raw_ops {
        // No overflow: sum <= most < 2^63 and o.cost <= MAX_COST < 2^62.
        sum += o.cost;
        if sum > most {
            return Err(p.err(
                o.cost_pos,
                format!(
                    "the operators' costs add up to {sum} here, more than {most}, the most \
                     that {} operators may cost together",
                    raw_ops.len()
                ),
            ));
        }
    }
    resolve(&p, name.map(|(n, _)| n), raw_vars, raw_ops)
}

/// Turn the raw forms into a [`Domain`]: assign value indices, infer undeclared variables'
/// values in order of first mention, and settle ownership.
fn resolve(
    p: &Parser<'_>,
    name: Option<String>,
    raw_vars: Vec<RawVar>,
    raw_ops: Vec<RawOp>,
) -> Result<Domain, DomainError> {
    // Every lookup by name goes through a hash map: a domain may have many variables,
    // values, operators or agents, and a linear search per mention would be quadratic.
    let mut agents: Vec<String> = Vec::new();
    let mut agent_index: HashMap<String, AgentId> = HashMap::new();
    let mut agent_id = |a: &str| -> AgentId {
        if let Some(&i) = agent_index.get(a) {
            return i;
        }
        agents.push(a.to_string());
        agent_index.insert(a.to_string(), agents.len() - 1);
        agents.len() - 1
    };

    let mut variables: Vec<Variable> = Vec::new();
    let mut declared: Vec<bool> = Vec::new();
    // Each variable's values by name, beside `variables`.
    let mut value_index: Vec<HashMap<String, ValueId>> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    for v in &raw_vars {
        index.insert(v.name.clone(), variables.len());
        variables.push(Variable {
            name: v.name.clone(),
            values: v.values.iter().map(|(c, _)| c.clone()).collect(),
            agent: v.agent.as_ref().map(|(a, _)| agent_id(a)),
        });
        declared.push(true);
        value_index.push(
            v.values
                .iter()
                .enumerate()
                .map(|(i, (c, _))| (c.clone(), i as ValueId))
                .collect(),
        );
    }
    // Undeclared variables take their values from the operators, in order of first mention:
    // as the text has them, whichever of :prec and :post an operator writes first.
    for o in &raw_ops {
        let mut mentions: Vec<&RawLit> = o.prec.iter().chain(&o.post).collect();
        mentions.sort_by_key(|l| l.pos);
        for l in mentions {
            let id = *index.entry(l.var.clone()).or_insert_with(|| {
                variables.push(Variable {
                    name: l.var.clone(),
                    values: Vec::new(),
                    agent: None,
                });
                declared.push(false);
                value_index.push(HashMap::new());
                variables.len() - 1
            });
            if value_index[id].contains_key(&l.value) {
                continue;
            }
            let var = &mut variables[id];
            if declared[id] {
                return Err(p.err(
                    l.pos,
                    format!(
                        "value '{}' is not declared for variable '{}' (declared: {})",
                        l.value,
                        l.var,
                        some_values(&var.values)
                    ),
                ));
            }
            if var.values.len() == MAX_VALUES {
                return Err(p.err(l.pos, too_many_values(&l.var)));
            }
            value_index[id].insert(l.value.clone(), var.values.len() as ValueId);
            var.values.push(l.value.clone());
        }
    }

    let lit = |l: &RawLit| -> Assignment {
        let var = index[&l.var];
        Assignment {
            var,
            value: value_index[var][&l.value],
        }
    };
    let mut operators = Vec::new();
    for o in &raw_ops {
        let mut prec: Vec<Assignment> = o.prec.iter().map(lit).collect();
        let mut post: Vec<Assignment> = o.post.iter().map(lit).collect();
        prec.sort();
        post.sort();
        operators.push(Operator {
            name: o.name.clone(),
            prec,
            post,
            cost: o.cost,
            agent: o.agent.as_ref().map(|(a, _)| agent_id(a)),
        });
    }

    // Ownership. An operator without :agent belongs to the owner of the variables it
    // writes when they all have one (SPEC §1); a variable without :agent belongs to the
    // agent of the operators that write it when there is exactly one.
    let any_agent = !agents.is_empty();
    if any_agent {
        for (o, raw) in operators.iter_mut().zip(&raw_ops) {
            if o.agent.is_some() {
                continue;
            }
            let owners: Vec<Option<AgentId>> =
                o.post.iter().map(|a| variables[a.var].agent).collect();
            match owners.first() {
                Some(Some(a)) if owners.iter().all(|b| *b == Some(*a)) => o.agent = Some(*a),
                _ => {
                    let at = raw.post_pos.unwrap_or(raw.pos);
                    return Err(p.err(
                        at,
                        format!(
                            "operator '{}' has no :agent and the variables it writes do not \
                             have a single owner",
                            o.name
                        ),
                    ));
                }
            }
        }
        // The one agent whose operators write each variable: `Some(Some(a))`, or
        // `Some(None)` once two agents do; `None` while no operator does.
        let mut writer: Vec<Option<Option<AgentId>>> = vec![None; variables.len()];
        for o in &operators {
            for a in &o.post {
                let w = &mut writer[a.var];
                match *w {
                    None => *w = Some(o.agent),
                    Some(first) if first != o.agent => *w = Some(None),
                    Some(_) => {}
                }
            }
        }
        for (v, w) in variables.iter_mut().zip(writer) {
            if v.agent.is_none() {
                if let Some(first) = w {
                    v.agent = first;
                }
            }
        }
    }
    Ok(Domain {
        name,
        variables,
        operators,
        agents,
    })
}

#[cfg(test)]
mod tests;
