//! The brute-force oracle (`oracle.rs`) itself, on optima computed by hand: before it
//! judges the compiler, it is judged on cases small enough to check on paper.

mod oracle;

use oracle::{validate, Key, Model, Oracle};
use uplan_compiler::domain::Semantics;
use uplan_compiler::parse::parse_domain;
use uplan_compiler::query::Query;

fn oracle_best(text: &str, sem: Semantics, n: u32, state: &str, goal: &str) -> Option<Key> {
    let d = parse_domain("hand.dom", text).unwrap();
    let q = Query::parse(&d, state, goal).unwrap();
    Oracle::new(&d, sem).reach(&q.state, n).best(&q.goal)
}

#[test]
fn oracle_matches_hand_computed_optima() {
    use Semantics::{Forall, Sequential};
    // Two independent moves: one level under forall, two under sequential.
    let indep = "(make-var :name x :values (a b)) (make-var :name y :values (a b))
                 (make-op :name fx :prec (x=a) :post (x=b))
                 (make-op :name fy :prec (y=a) :post (y=b))";
    assert_eq!(
        oracle_best(indep, Forall, 1, "x=a,y=a", "x=b,y=b"),
        Some((2, 2))
    );
    assert_eq!(
        oracle_best(indep, Forall, 3, "x=a,y=a", "x=b,y=b"),
        Some((2, 2))
    );
    assert_eq!(
        oracle_best(indep, Sequential, 1, "x=a,y=a", "x=b,y=b"),
        None
    );
    assert_eq!(
        oracle_best(indep, Sequential, 2, "x=a,y=a", "x=b,y=b"),
        Some((2, 3))
    );
    assert_eq!(oracle_best(indep, Forall, 2, "x=a,y=a", ""), Some((0, 0)));
    assert_eq!(oracle_best(indep, Forall, 2, "x=b,y=a", "x=a"), None);
    // gx reads y, which fy writes: they interfere, so gx must come first, a level earlier.
    let clash = "(make-var :name x :values (a b)) (make-var :name y :values (a b))
                 (make-op :name gx :prec (y=a) :post (x=b))
                 (make-op :name fy :prec (y=a) :post (y=b))";
    assert_eq!(oracle_best(clash, Forall, 1, "x=a,y=a", "x=b,y=b"), None);
    assert_eq!(
        oracle_best(clash, Forall, 2, "x=a,y=a", "x=b,y=b"),
        Some((2, 3))
    );
    assert_eq!(
        oracle_best(clash, Forall, 3, "x=a,y=a", "x=b,y=b"),
        Some((2, 3))
    );
    // Interference through posts alone: both write x.
    let both = "(make-var :name x :values (a b)) (make-var :name y :values (a b))
                (make-var :name z :values (a b))
                (make-op :name p :post (x=b y=b)) (make-op :name q :post (x=b z=b))
                (make-op :name r :prec (x=a) :post (x=a))";
    assert_eq!(oracle_best(both, Forall, 1, "x=a,y=a,z=a", "y=b,z=b"), None);
    assert_eq!(
        oracle_best(both, Forall, 2, "x=a,y=a,z=a", "y=b,z=b"),
        Some((2, 3))
    );
    // Cost first, then earliness; zero-cost actions still count in the secondary key.
    let costs = "(make-var :name x :values (a b c)) (make-var :name y :values (a b))
                 (make-op :name direct :prec (x=a) :post (x=c) :cost 3)
                 (make-op :name s1 :prec (x=a) :post (x=b) :cost 1)
                 (make-op :name s2 :prec (x=b) :post (x=c) :cost 1)
                 (make-op :name z :post (y=b) :cost 0)";
    assert_eq!(
        oracle_best(costs, Forall, 1, "x=a,y=a", "x=c"),
        Some((3, 1))
    );
    assert_eq!(
        oracle_best(costs, Forall, 2, "x=a,y=a", "x=c"),
        Some((2, 3))
    );
    assert_eq!(
        oracle_best(costs, Forall, 3, "x=a,y=a", "x=c"),
        Some((2, 3))
    );
    assert_eq!(
        oracle_best(costs, Forall, 2, "x=a,y=a", "y=b"),
        Some((0, 1))
    );
    assert_eq!(
        oracle_best(costs, Forall, 1, "x=a,y=a", "x=c,y=b"),
        Some((3, 2))
    );
    assert_eq!(
        oracle_best(costs, Sequential, 2, "x=a,y=a", "x=c,y=b"),
        Some((3, 3))
    );
    assert_eq!(
        oracle_best(costs, Sequential, 3, "x=a,y=a", "x=c,y=b"),
        Some((2, 6))
    );

    // The validator rejects what SPEC §2 forbids.
    let d = parse_domain("hand.dom", clash).unwrap();
    let (gx, fy) = (0, 1);
    let start = vec![0, 0];
    let goal = vec![Some(1), Some(1)];
    let forall = Model::new(&d, Forall);
    assert_eq!(
        validate(&forall, 2, &start, &goal, &[(0, gx), (1, fy)]),
        Ok((2, 3))
    );
    assert!(
        validate(&forall, 1, &start, &goal, &[(0, gx), (0, fy)]).is_err(),
        "interference"
    );
    assert!(
        validate(&forall, 2, &start, &goal, &[(0, fy), (1, gx)]).is_err(),
        "precondition"
    );
    assert!(
        validate(&forall, 2, &start, &goal, &[(0, gx)]).is_err(),
        "goal"
    );
    assert!(
        validate(&forall, 2, &start, &goal, &[(1, fy), (0, gx)]).is_err(),
        "order"
    );
    assert!(
        validate(&forall, 2, &start, &goal, &[(0, gx), (2, fy)]).is_err(),
        "level"
    );
    let d = parse_domain("hand.dom", indep).unwrap();
    let seq_i = Model::new(&d, Sequential);
    assert!(
        validate(&seq_i, 1, &start, &goal, &[(0, 0), (0, 1)]).is_err(),
        "sequential"
    );
    assert_eq!(
        validate(&Model::new(&d, Forall), 1, &start, &goal, &[(0, 0), (0, 1)]),
        Ok((2, 2))
    );
}
