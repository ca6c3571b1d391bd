//! # uplan-compiler
//!
//! Barrett's *Domain Compilation for Embedded Real-Time Planning*, as a library: a planning
//! domain is compiled offline into a **universal(n) plan**, a DNNF that answers "what
//! should happen in the next n levels to reach goal G from state S, at least cost?" for
//! *any* S and G, in time linear in its size.
//!
//! The modules follow the pipeline of the paper, one stage each:
//!
//! | stage | module | paper |
//! |---|---|---|
//! | domain model | [`domain`] | the state-variable representation |
//! | `.dom` reader | [`parse`] | the `make-op` notation |
//! | n-level CNF | [`encode`] | *Domains to CNF* |
//! | hypergraph min-cut | [`partition`] | *CNF to DNNF*: partitioning |
//! | partition tree | [`dtree`] | *CNF to DNNF*: the equation tree and `N.Sep` |
//! | conditioning | [`compile`] | *CNF to DNNF*: the `dnnf(N, α)` equations |
//! | unit propagation | `propagate` | — (c2d's unit resolution, to prune instances) |
//! | the DAG | [`dnnf`] | Definition 2 |
//! | never-selected nodes | [`prune`] | *Future Work*: removing what no query selects |
//! | evaluation | [`eval`] | *Evaluating DNNF* |
//! | the product | [`universal`] | Definition 1 |
//! | plan files | [`planfile`] | — |
//! | DIMACS, c2d `.nnf`, Graphviz | [`export`] | Figure 5 as a picture |
//! | `output.sas` reader | [`sas`] | Fast Downward's SAS+ translator output |
//! | search baseline | [`search`] | what compilation replaces |
//! | one part per agent | [`distribute`] | *Future Work*: distributed execution |
//! | names in command-line lists | [`names`] | — |
//!
//! ```
//! use uplan_compiler::{parse::parse_domain, universal::UniversalPlan, query::{Query, Answer}};
//! let domain = parse_domain("paper.dom",
//!     "(make-op :name do[a->b] :prec (at=a) :post (at=b))
//!      (make-op :name do[b->a] :prec (at=b) :post (at=a))").unwrap();
//! let plan = UniversalPlan::compile(domain, 2, Default::default(), &Default::default()).unwrap();
//! let query = Query::parse(&plan.domain, "at=a", "at=b").unwrap();
//! let Answer::Plan(p) = plan.evaluator().evaluate(&query) else { panic!() };
//! assert_eq!(p.actions, vec![(0, plan.domain.op_by_name("do[a->b]").unwrap())]);
//! ```

pub mod compile;
pub mod distribute;
pub mod dnnf;
pub mod domain;
pub mod dtree;
pub mod encode;
pub mod error;
pub mod eval;
pub mod export;
pub mod names;
pub mod parse;
pub mod partition;
pub mod planfile;
mod propagate;
pub mod prune;
pub mod query;
pub mod sas;
pub mod search;
pub mod universal;

pub use error::{Error, Result};
