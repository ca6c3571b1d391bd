//! The domain model: state variables, operators and the agents that own them.
//!
//! This is the paper's "state variable approach to representing a domain" (section
//! *Compiling Domains*): every state variable ranges over a finite set of values, and an
//! operator has a precondition and an effect, each a set of variable assignments. It is the
//! SAS+ view of planning, which is why Fast Downward's translator output maps onto it.
//!
//! Ownership (`:agent`) is not in the paper; it serves the distributed action selector. A
//! variable is *shared* when operators of more than one agent mention it, and an operator is
//! *private* when it mentions no shared variable.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Index of a state variable in [`Domain::variables`].
pub type VarId = usize;
/// Index of an operator in [`Domain::operators`].
pub type OpId = usize;
/// Index of an agent in [`Domain::agents`].
pub type AgentId = usize;
/// Index of a value in [`Variable::values`].
pub type ValueId = u16;

/// One assignment `V=C`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Assignment {
    pub var: VarId,
    pub value: ValueId,
}

/// A multi-valued state variable.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Variable {
    pub name: String,
    pub values: Vec<String>,
    /// The owning agent: declared with `:agent`, or inferred when every operator that
    /// writes the variable belongs to one agent.
    pub agent: Option<AgentId>,
}

/// A planning operator.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Operator {
    pub name: String,
    /// Precondition: at most one assignment per variable, sorted by variable.
    pub prec: Vec<Assignment>,
    /// Effect: at least one assignment, at most one per variable, sorted by variable.
    pub post: Vec<Assignment>,
    pub cost: u64,
    pub agent: Option<AgentId>,
}

impl Operator {
    /// Does this operator mention `var` in its precondition or its effect?
    pub fn mentions(&self, var: VarId) -> bool {
        self.prec.iter().chain(&self.post).any(|a| a.var == var)
    }

    /// Does this operator write `var`?
    pub fn writes(&self, var: VarId) -> bool {
        self.post.iter().any(|a| a.var == var)
    }

    /// SPEC §2: two actions interfere when one's `:post` mentions a variable that the
    /// other's `:prec` or `:post` mentions.
    pub fn interferes(&self, other: &Operator) -> bool {
        self.post.iter().any(|a| other.mentions(a.var))
            || other.post.iter().any(|a| self.mentions(a.var))
    }

    /// Is the precondition true in `state` (one value per variable)?
    pub fn applicable(&self, state: &[ValueId]) -> bool {
        self.prec.iter().all(|a| state[a.var] == a.value)
    }
}

/// How many actions may share a level.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Semantics {
    /// Any set of pairwise non-interfering actions (SPEC §2, the default).
    #[default]
    Forall,
    /// At most one action per level.
    Sequential,
}

impl Semantics {
    pub fn name(self) -> &'static str {
        match self {
            Semantics::Forall => "forall",
            Semantics::Sequential => "sequential",
        }
    }

    /// May `a` and `b` (distinct) act at the same level?
    pub fn compatible(self, a: &Operator, b: &Operator) -> bool {
        match self {
            Semantics::Forall => !a.interferes(b),
            Semantics::Sequential => false,
        }
    }
}

impl std::str::FromStr for Semantics {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "forall" => Ok(Semantics::Forall),
            "sequential" => Ok(Semantics::Sequential),
            _ => Err(format!(
                "unknown semantics '{}' (expected forall or sequential)",
                crate::names::quote(s)
            )),
        }
    }
}

/// A validated planning domain.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Domain {
    pub name: Option<String>,
    pub variables: Vec<Variable>,
    pub operators: Vec<Operator>,
    pub agents: Vec<String>,
}

impl Domain {
    pub fn var_by_name(&self, name: &str) -> Option<VarId> {
        self.variables.iter().position(|v| v.name == name)
    }

    pub fn op_by_name(&self, name: &str) -> Option<OpId> {
        self.operators.iter().position(|o| o.name == name)
    }

    pub fn value_by_name(&self, var: VarId, name: &str) -> Option<ValueId> {
        self.variables[var]
            .values
            .iter()
            .position(|c| c == name)
            .map(|i| i as ValueId)
    }

    /// Operators that write `var`, in declaration order.
    pub fn writers(&self, var: VarId) -> impl Iterator<Item = OpId> + '_ {
        self.operators
            .iter()
            .enumerate()
            .filter(move |(_, o)| o.writes(var))
            .map(|(i, _)| i)
    }

    /// SPEC §5: a variable is shared when operators of more than one agent mention it.
    pub fn is_shared(&self, var: VarId) -> bool {
        let mut owners = self
            .operators
            .iter()
            .filter(|o| o.mentions(var))
            .map(|o| o.agent);
        match owners.next() {
            None => false,
            Some(first) => owners.any(|a| a != first),
        }
    }

    /// SPEC §5: an operator is private when it mentions no shared variable.
    pub fn is_private(&self, op: OpId) -> bool {
        let o = &self.operators[op];
        !o.prec.iter().chain(&o.post).any(|a| self.is_shared(a.var))
    }

    /// A stable digest of everything that determines the compiled plan's meaning: names,
    /// values, operators, costs and owners. Two domains with equal fingerprints answer every
    /// query alike.
    pub fn fingerprint(&self) -> [u8; 32] {
        let mut h = Sha256::new();
        let mut put = |s: &str| {
            h.update((s.len() as u64).to_le_bytes());
            h.update(s.as_bytes());
        };
        put("uplan-domain-v1");
        put(self.name.as_deref().unwrap_or(""));
        for a in &self.agents {
            put(a);
        }
        for v in &self.variables {
            put(&v.name);
            put(&format!("{:?}", v.agent));
            for c in &v.values {
                put(c);
            }
        }
        for o in &self.operators {
            put(&o.name);
            put(&format!(
                "{:?}|{:?}|{}|{:?}",
                o.prec, o.post, o.cost, o.agent
            ));
        }
        h.finalize().into()
    }

    /// Number of complete states: the product of the domain sizes (saturating).
    pub fn state_count(&self) -> u128 {
        self.variables
            .iter()
            .fold(1u128, |acc, v| acc.saturating_mul(v.values.len() as u128))
    }

    /// Render an assignment as `V=C`.
    pub fn show(&self, a: Assignment) -> String {
        let v = &self.variables[a.var];
        format!("{}={}", v.name, v.values[a.value as usize])
    }
}
