use super::*;

const PAPER: &str = "(make-op :name do[a->b]\n         :prec (at=a) :post (at=b))\n\n\
                     (make-op :name do[b->a]\n         :prec (at=b) :post (at=a))\n";

fn err(text: &str) -> DomainError {
    parse_domain("t.dom", text).expect_err("should be rejected")
}

#[test]
fn parses_the_papers_example_verbatim() {
    let d = parse_domain("paper.dom", PAPER).unwrap();
    assert_eq!(d.variables.len(), 1);
    assert_eq!(d.variables[0].name, "at");
    assert_eq!(d.variables[0].values, vec!["a", "b"]);
    assert_eq!(d.operators[0].name, "do[a->b]");
    assert_eq!(d.operators[1].prec, vec![Assignment { var: 0, value: 1 }]);
    assert_eq!(d.operators[1].cost, 1);
}

#[test]
fn declarations_may_follow_their_use_and_fix_value_order() {
    let d = parse_domain(
        "t.dom",
        "(make-op :name o :post (x=b)) ; comment\n(make-var :name x :values (a b c))",
    )
    .unwrap();
    assert_eq!(d.variables[0].values, vec!["a", "b", "c"]);
    assert_eq!(d.operators[0].post[0].value, 1);
}

/// Values are numbered as the text mentions them, whether an operator writes its :post
/// or its :prec first.
#[test]
fn undeclared_values_are_numbered_in_the_order_of_the_text() {
    let d = parse_domain(
        "t.dom",
        "(make-op :name o :post (x=c) :prec (x=b))\n(make-op :name p :prec (x=a) :post (y=t))",
    )
    .unwrap();
    assert_eq!(d.variables[0].values, vec!["c", "b", "a"]);
    assert_eq!(d.variables[1].name, "y");
}

#[test]
fn a_domain_of_nothing_is_refused() {
    for text in ["", "; a comment\n", "(domain d)\n"] {
        let e = err(text);
        assert!(
            e.to_string()
                .starts_with("t.dom:1:1: no variables and no operators"),
            "{e}"
        );
    }
    assert!(parse_domain("t.dom", "(make-var :name x :values (a))").is_ok());
}

#[test]
fn errors_name_the_line_and_column() {
    let e = err("(make-op :name o\n  :post (x=a)\n");
    assert_eq!((e.pos.line, e.pos.col), (1, 1));
    assert!(e.message.contains("never closed"), "{e}");
    let e = err("(make-op :name o :post (x=a)))");
    assert_eq!((e.pos.line, e.pos.col), (1, 30));
    let e = err("(make-op :name o\n :bogus 3 :post (x=a))");
    assert_eq!(e.to_string(), "t.dom:2:2: unknown keyword ':bogus' in make-op (expected one of :name :prec :post :cost :agent)");
    let e = err("(make-op :name o :post (xa))");
    assert!(e.message.contains("no '='"), "{e}");
    assert_eq!(e.pos.col, 25);
}

#[test]
fn deep_nesting_is_refused_at_its_opening_parenthesis() {
    // A million levels: without the limit the tree's recursive drop overflows the
    // stack of this (ordinary) test thread.
    let deep = format!("{}{}", "(".repeat(1_000_000), ")".repeat(1_000_000));
    let e = err(&deep);
    assert_eq!(
        e.pos,
        Pos {
            line: 1,
            col: MAX_DEPTH as u32 + 1
        }
    );
    assert!(e.message.contains("more than 256 deep"), "{e}");
    // The same inside a form, on a later line.
    let e = err(&format!(
        "(make-op :name o :post (x=a)\n  :cost {}1{})",
        "(".repeat(1_000_000),
        ")".repeat(1_000_000)
    ));
    assert_eq!(
        e.pos,
        Pos {
            line: 2,
            col: 9 + MAX_DEPTH as u32 - 1
        }
    );
    // The limit itself is fine for the reader (the form is then wrong, not too deep).
    let at_limit = format!("{}{}", "(".repeat(MAX_DEPTH), ")".repeat(MAX_DEPTH));
    assert!(!err(&at_limit).message.contains("deep"));
}

#[test]
fn messages_escape_the_control_characters_they_quote() {
    let e = err("(make-op :name a :post (x=1)\0)\n");
    assert_eq!(
        e.to_string(),
        "t.dom:1:29: expected a keyword in make-op, found '\\u{0}'"
    );
    let e = err("(make-op :name o :post (x=a) :cost \u{1b}[2J\u{7f})");
    assert_eq!(e.message, "cost '\\u{1b}[2J\\u{7f}' is not an integer >= 0");
    let e = err("(make-var :name x\u{202e} :values (a))(make-op :name o :post (x\u{202e}=b))");
    assert!(e.message.contains("variable 'x\\u{202e}'"), "{e}");
    assert!(!e.to_string().chars().any(char::is_control), "{e}");
}

#[test]
fn a_variable_name_may_not_contain_equals_but_a_value_may() {
    let e = err("(make-var :name x=y :values (1 2))\n(make-op :name a :post (x=y=1))\n");
    assert_eq!(
        e.to_string(),
        "t.dom:1:17: variable name 'x=y' contains '=': a literal V=C splits at the first \
         '=', so no literal could name it"
    );
    // A literal splits at its first '=', so a value with '=' in it can be named, declared
    // or not.
    let text = "(make-var :name x :values (a=b c))(make-op :name o :post (x=a=b y=c=d))";
    let d = parse_domain("t.dom", text).unwrap();
    assert_eq!(d.variables[0].values, vec!["a=b", "c"]);
    assert_eq!(d.variables[1].values, vec!["c=d"]);
    assert_eq!(d.operators[0].post[0], Assignment { var: 0, value: 0 });
}

#[test]
fn a_variable_with_too_many_values_is_refused_at_the_first_one_too_many() {
    // 70 000 values, one a line: the 65 536th (line 65 537) is one too many. Looking
    // values up by scanning took quadratic time here (about 13 s).
    let values: Vec<String> = (0..70_000).map(|i| format!("v{i}")).collect();
    let e = err(&format!(
        "(make-var :name x :values (\n{}))",
        values.join("\n")
    ));
    assert_eq!(
        e.to_string(),
        "t.dom:65537:1: variable 'x' has more than 65535 values (the limit); this is one \
         too many"
    );
    // The same for a variable that takes its values from the operators.
    let ops: Vec<String> = values
        .iter()
        .map(|v| format!("(make-op :name o{v} :post (x={v}))"))
        .collect();
    let e = err(&ops.join("\n"));
    assert_eq!(
        e.pos,
        Pos {
            line: 65536,
            col: 31
        }
    );
    assert!(e.message.contains("more than 65535 values"), "{e}");
    // The limit itself is fine, and a value it lacks is named without listing them all.
    let limit = &values[..MAX_VALUES];
    let text = format!("(make-var :name x :values ({}))", limit.join(" "));
    let d = parse_domain("t.dom", &text).unwrap();
    assert_eq!(d.variables[0].values.len(), 65535);
    let e = err(&format!("{text}(make-op :name o :post (x=w))"));
    assert!(e.message.ends_with("v19 ... and 65515 more)"), "{e}");
}

#[test]
fn a_cost_too_large_for_any_number_of_levels_is_refused_at_its_cost() {
    let e = err("(make-op :name a :prec (x=1) :post (y=1) :cost 9223372036854775807)\n");
    assert_eq!(
        e.to_string(),
        "t.dom:1:48: cost 9223372036854775807 is too large: an operator may cost at most \
         4611686018427387902"
    );
    let e = err("(make-op :name a :post (y=1) :cost 99999999999999999999999)");
    assert!(e.message.contains("too large"), "{e}");
    // The largest cost compiles for one level.
    let d = parse_domain(
        "t.dom",
        &format!("(make-op :name a :post (y=1) :cost {MAX_COST})"),
    )
    .unwrap();
    assert!(crate::query::CostModel::new(&d, 1).is_ok());
    // Costs that are each fine but too much together: named where the sum goes over.
    let half = 1u64 << 61;
    let e = err(&format!(
        "(make-op :name a :post (y=1) :cost {half})\n(make-op :name b :post (y=2) :cost {half})"
    ));
    assert_eq!(
        e.to_string(),
        format!(
            "t.dom:2:36: the operators' costs add up to {} here, more than {}, the most \
             that 2 operators may cost together",
            2 * half,
            max_cost_sum(2)
        )
    );
}

#[test]
fn rejects_what_spec_forbids() {
    assert!(
        err("(make-var :name x :values (a b))(make-op :name o :post (x=c))")
            .message
            .contains("not declared")
    );
    assert!(
        err("(make-op :name o :post (x=a))(make-op :name o :post (x=b))")
            .message
            .contains("defined twice")
    );
    assert!(
        err("(make-var :name x :values (a))(make-var :name x :values (a))")
            .message
            .contains("declared twice")
    );
    assert!(err("(make-op :name o :prec (x=a) :post ())")
        .message
        .contains("non-empty :post"));
    assert!(err("(make-op :name o)").message.contains("non-empty :post"));
    assert!(err("(make-op :name o :post (x=a x=b))")
        .message
        .contains("twice"));
    assert!(err("(make-op :name o :post (x=a) :cost -1)")
        .message
        .contains("integer"));
    assert!(err("(frobnicate)").message.contains("unknown form"));
    assert!(err("(domain a)(domain b)").message.contains("twice"));
}

#[test]
fn ownership_follows_written_variables() {
    let d = parse_domain(
        "t.dom",
        "(make-var :name x :values (a b) :agent r1)\n\
         (make-var :name y :values (a b) :agent r2)\n\
         (make-op :name o :prec (y=a) :post (x=b))\n\
         (make-op :name p :post (y=b) :agent r2)",
    )
    .unwrap();
    assert_eq!(d.agents, vec!["r1", "r2"]);
    assert_eq!(d.operators[0].agent, Some(0));
    assert!(d.is_shared(1));
    assert!(!d.is_shared(0));
    assert!(!d.is_private(0));
    let e = err("(make-var :name x :values (a) :agent r1)(make-op :name o :post (z=a))");
    assert!(e.message.contains("single owner"), "{e}");
}
