use super::*;
use crate::query::Answer;
use crate::universal::UniversalPlan;

const HAND: &str = include_str!("../../../tests/fixtures/hand.sas");

fn parse(text: &str) -> SasTask {
    parse_sas("hand.sas", text).unwrap()
}

fn error(text: &str) -> String {
    parse_sas("hand.sas", text).unwrap_err().to_string()
}

fn a(var: VarId, value: ValueId) -> Assignment {
    Assignment { var, value }
}

/// The fixture with line `line` (1-based) replaced by `with` (which may span lines).
fn edit(line: usize, with: &str) -> String {
    let mut lines: Vec<&str> = HAND.lines().collect();
    lines[line - 1] = with;
    lines.join("\n") + "\n"
}

#[test]
fn symbols_have_no_blanks_parentheses_or_equals() {
    assert_eq!(symbol("on(a, b)"), "on_a_b");
    assert_eq!(symbol("  stack a  b "), "stack_a_b");
    assert_eq!(symbol("x=y;z"), "x_y_z");
    assert_eq!(value_symbol("Atom on(a, b)"), "on_a_b");
    assert_eq!(value_symbol("NegatedAtom handempty()"), "not_handempty");
    assert_eq!(value_symbol("<none of those>"), "none");
    assert_eq!(value_symbol("Atom at-robby(rooma)"), "at-robby_rooma");
}

#[test]
fn reads_values_prevails_effects_and_costs() {
    let t = parse(HAND);
    let d = &t.domain;
    let names: Vec<&str> = d.variables.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(names, ["var0", "var1", "var2"]);
    assert_eq!(d.variables[0].values, ["at_room1", "at_room2"]);
    assert_eq!(
        d.variables[1].values,
        ["holding_key", "at_key_room1", "none"]
    );
    assert_eq!(d.variables[2].values, ["open_door", "not_open_door"]);
    assert!(t.use_metric);
    // `wait` has no effect and is left out.
    assert_eq!(t.skipped_operators, 1);
    let ops: Vec<(&str, u64)> = d
        .operators
        .iter()
        .map(|o| (o.name.as_str(), o.cost))
        .collect();
    assert_eq!(
        ops,
        [
            ("move_room1_room2", 2),
            ("move_room2_room1", 2),
            ("pick_key_room1", 1),
            ("open_door", 3),
            ("slam_door", 0)
        ]
    );
    let op = |n| &d.operators[d.op_by_name(n).unwrap()];
    // A prevail condition and an old value both become preconditions.
    assert_eq!(op("move_room1_room2").prec, [a(0, 0), a(2, 0)]);
    assert_eq!(op("move_room1_room2").post, [a(0, 1)]);
    assert_eq!(op("pick_key_room1").prec, [a(0, 0), a(1, 1)]);
    assert_eq!(op("pick_key_room1").post, [a(1, 0)]);
    // Old value -1: no precondition on the variable written.
    assert_eq!(op("open_door").prec, [a(0, 0), a(1, 0)]);
    assert_eq!(op("open_door").post, [a(2, 0)]);
    assert!(op("slam_door").prec.is_empty());
    assert_eq!(op("slam_door").post, [a(2, 1)]);
    assert_eq!(t.initial, [0, 1, 1]);
    assert_eq!(t.goal, [a(0, 1)]);
    let q = t.query();
    assert_eq!(q.state, [0, 1, 1]);
    assert_eq!(q.goal, [Some(1), None, None]);
}

#[test]
fn metric_zero_makes_every_cost_one() {
    let t = parse(&edit(5, "0"));
    assert!(!t.use_metric);
    assert!(t.domain.operators.iter().all(|o| o.cost == 1));
}

#[test]
fn the_task_compiles_and_its_own_query_is_answered() {
    for (text, cost) in [(HAND.to_string(), 6), (edit(5, "0"), 3)] {
        let t = parse(&text);
        let q = t.query();
        let plan =
            UniversalPlan::compile(t.domain, 3, Default::default(), &Default::default()).unwrap();
        let Answer::Plan(p) = plan.evaluator().evaluate(&q) else {
            panic!("no plan")
        };
        assert_eq!(p.cost, cost);
        let names: Vec<&str> = p
            .actions
            .iter()
            .map(|&(_, o)| plan.domain.operators[o].name.as_str())
            .collect();
        assert_eq!(names, ["pick_key_room1", "open_door", "move_room1_room2"]);
    }
}

#[test]
fn clashing_names_are_made_unique() {
    let text = HAND
        .replacen(
            "2\nAtom at(room1)\n",
            "3\nAtom at(room1)\nAtom at (room1)\n",
            1,
        )
        .replace("move room2 room1", "move room1 room2");
    let t = parse(&text);
    assert_eq!(
        t.domain.variables[0].values,
        ["at_room1", "at_room1_2", "at_room2"]
    );
    assert!(t.domain.op_by_name("move_room1_room2_2").is_some());
}

#[test]
fn conditional_effects_are_refused_at_their_line() {
    let e = error(&edit(51, "1 2 0 0 0 1"));
    assert!(e.starts_with("hand.sas:51:1: "), "{e}");
    assert!(
        e.contains("conditional effect") && e.contains("move room1 room2"),
        "{e}"
    );
}

#[test]
fn axioms_and_derived_variables_are_refused() {
    let n = HAND.lines().count();
    let e = error(&edit(n, "1\nbegin_rule\n0\n0 1 0\nend_rule"));
    assert!(e.starts_with(&format!("hand.sas:{n}:1: ")), "{e}");
    assert!(e.contains("axiom"), "{e}");
    let e = error(&edit(10, "0"));
    assert!(
        e.starts_with("hand.sas:10:1: ") && e.contains("derived"),
        "{e}"
    );
}

#[test]
fn truncated_files_name_the_line_and_the_open_section() {
    let lines: Vec<&str> = HAND.lines().collect();
    // Every proper prefix of whole lines is refused, none panics.
    for k in 0..lines.len() {
        let text = lines[..k].join("\n");
        let e = parse_sas("hand.sas", &text).unwrap_err();
        assert!(e.pos.line as usize <= k.max(1), "{k}: {e}");
        assert!(e.message.contains("truncated"), "{k}: {e}");
    }
    // Cut inside `open door`, after its prevail conditions.
    let e = error(&(lines[..74].join("\n") + "\n"));
    assert!(e.starts_with("hand.sas:74:4: "), "{e}");
    assert!(e.contains("begin_operator (opened at line 70)"), "{e}");
    assert!(e.contains("the number of effects"), "{e}");
    // And inside a line.
    let e = error(&(lines[..75].join("\n") + "\n0 2"));
    assert!(
        e.starts_with("hand.sas:76:4: ") && e.contains("old value of var2"),
        "{e}"
    );
}

#[test]
fn malformed_files_name_what_is_wrong() {
    let cases = [
        (edit(2, "2"), "2:1", "version 2 is not supported"),
        (edit(5, "2"), "5:1", "metric flag"),
        (edit(1, "begin_versio"), "1:1", "expected 'begin_version'"),
        (
            edit(38, "7"),
            "38:1",
            "initial value of var1 7 is out of range",
        ),
        (
            edit(43, "3 1"),
            "43:1",
            "variable of a goal fact 3 is out of range",
        ),
        (edit(43, "0 x"), "43:3", "an integer), found 'x'"),
        (edit(49, "0 0"), "51:3", "prevail condition and an effect"),
        (edit(75, "2\n0 2 -1 0\n0 2 -1 1"), "77:3", "two effects"),
        (edit(76, "0 2 -2 0"), "76:5", "old value -2"),
        (edit(77, "-3"), "77:1", "negative cost"),
        (
            edit(77, "9223372036854775807"),
            "77:1",
            "operator 'open door' costs 9223372036854775807, too much: an operator may cost \
             at most 4611686018427387902",
        ),
        (
            edit(77, "4611686018427387902"),
            "77:1",
            "the operators' costs add up to 4611686018427387907 here, more than \
             1537228672809129300, the most that 5 operators may cost together",
        ),
        (HAND.to_string() + "extra\n", "93:1", "unexpected 'extra'"),
        // Control characters in quoted input are escaped, never echoed raw.
        (
            edit(1, "\u{1b}[2J\0"),
            "1:1",
            "expected 'begin_version', found '\\u{1b}[2J\\u{0}'",
        ),
    ];
    for (text, at, what) in cases {
        let e = error(&text);
        assert!(e.starts_with(&format!("hand.sas:{at}: ")), "{e}");
        assert!(e.contains(what), "{e}");
    }
}
