use super::inject::{Injector, Send, SplitMix64};
use super::*;
use crate::wire::Counters;

fn names() -> Vec<String> {
    ["r1", "r2", "r3"].map(String::from).to_vec()
}

#[test]
fn every_kind_parses() {
    let s = Spec::parse(
        "drop=0.3, delay=20ms, dup=0.1:r1>r2, reorder=0.1@3..5, delay=1ms..2.5ms:r2<>r1@4..,\
         kill=r1@3, restart=r2@6, stop=r3@2..4, router-restart@9",
    )
    .unwrap();
    assert_eq!(s.messages.len(), 5);
    assert_eq!(s.messages[0].kind, MessageKind::Drop);
    assert_eq!(s.messages[0].p, 0.3);
    assert_eq!(s.messages[0].ticks, Ticks::ALL);
    assert_eq!(
        s.messages[1].delay,
        (Duration::from_millis(20), Duration::from_millis(20))
    );
    assert_eq!(
        s.messages[2].link,
        Some(Link {
            from: "r1".into(),
            to: "r2".into(),
            both: false
        })
    );
    assert_eq!(
        s.messages[3].ticks,
        Ticks {
            from: 3,
            to: Some(5)
        }
    );
    let d = &s.messages[4];
    assert_eq!(
        d.delay,
        (Duration::from_millis(1), Duration::from_micros(2500))
    );
    assert!(d.link.as_ref().unwrap().both);
    assert_eq!(d.ticks, Ticks { from: 4, to: None });
    assert_eq!(
        s.processes,
        vec![
            ProcessFault::Kill {
                agent: "r1".into(),
                at: 3
            },
            ProcessFault::Restart {
                agent: "r2".into(),
                at: 6
            },
            ProcessFault::Stop {
                agent: "r3".into(),
                from: 2,
                to: 4
            },
            ProcessFault::RouterRestart { at: 9 },
        ]
    );
    let r = s.resolve(&names()).unwrap();
    assert_eq!(r.messages[2].link.as_ref().unwrap().from, 0);
    assert_eq!(
        r.processes[2],
        ProcessFault::Stop {
            agent: 2,
            from: 2,
            to: 4
        }
    );
    assert!(Spec::parse("").unwrap().is_empty());
    assert!(Spec::parse("none").unwrap().is_empty());
}

#[test]
fn errors_name_the_item_and_the_fix() {
    for (spec, needle) in [
        ("drop=1.5", "'1.5' is not a probability"),
        ("drop=x", "not a probability"),
        ("delay=20", "needs a unit"),
        ("delay=-3ms", "not a duration"),
        ("delay=5ms..1ms", "must not end below"),
        ("drop=0.1@5..2", "must not end before"),
        ("drop=0.1@x", "not a tick number"),
        ("drop=0.1:r1", "not a link"),
        ("drop=0.1:r1>r1", "two different agents"),
        ("kill=r1", "kill needs a tick"),
        ("stop=r1@3", "closed range"),
        ("stop=r1@3..", "closed range"),
        ("explode=r1@3", "unknown fault 'explode'"),
        ("drop=0.1,,dup=0.1", "empty item"),
        ("router-restart", "expected drop=P"),
    ] {
        let e = Spec::parse(spec).unwrap_err().to_string();
        assert!(e.starts_with("--faults: "), "{spec}: {e}");
        assert!(e.contains(needle), "{spec}: {e}");
    }
    let e = Spec::parse("kill=r9@1")
        .unwrap()
        .resolve(&names())
        .unwrap_err();
    assert!(
        e.0.contains("no agent 'r9'") && e.0.contains("r1, r2, r3"),
        "{e}"
    );
    // r2 and r3 are both children of r1: they exchange nothing.
    let s = Spec::parse("drop=1:r2>r3")
        .unwrap()
        .resolve(&names())
        .unwrap();
    let e = s
        .check_links(&[None, Some(0), Some(0)], &names())
        .unwrap_err();
    assert!(e.0.contains("exchange no messages"), "{e}");
    assert!(Spec::parse("drop=1:r1<>r3")
        .unwrap()
        .resolve(&names())
        .unwrap()
        .check_links(&[None, Some(0), Some(0)], &names())
        .is_ok());
}

#[test]
fn links_and_windows_select_messages() {
    let s = Spec::parse("drop=1:r2>r1@3..4, dup=1:r1<>r3")
        .unwrap()
        .resolve(&names())
        .unwrap();
    let d = &s.messages[0];
    assert!(d.applies(&1, &0, 3) && d.applies(&1, &0, 4));
    assert!(!d.applies(&1, &0, 5) && !d.applies(&0, &1, 3) && !d.applies(&1, &0, 2));
    let u = &s.messages[1];
    assert!(u.applies(&0, &2, 0) && u.applies(&2, &0, 99) && !u.applies(&0, &1, 0));
    assert_eq!(s.sent_by(1).len(), 1);
    assert_eq!(s.sent_by(0).len(), 1);
    assert_eq!(s.sent_by(2).len(), 1);
}

fn inject(
    spec: &str,
    me: usize,
    seed: u64,
    msgs: &[(usize, u64, u8)],
) -> (Vec<Vec<Send>>, Counters) {
    let s = Spec::parse(spec).unwrap().resolve(&names()).unwrap();
    let mut inj = Injector::new(s.sent_by(me), me, seed).unwrap();
    let mut c = Counters::default();
    let out = msgs
        .iter()
        .map(|&(to, tick, b)| inj.outgoing(to, tick, vec![b], &mut c))
        .collect();
    (out, c)
}

#[test]
fn drop_dup_delay_and_reorder_do_what_they_say() {
    let now = |b: u8| Send {
        after: Duration::ZERO,
        bytes: vec![b],
    };
    let (out, c) = inject("drop=1@1", 1, 0, &[(0, 0, 1), (0, 1, 2), (0, 2, 3)]);
    assert_eq!(out, vec![vec![now(1)], vec![], vec![now(3)]]);
    assert_eq!(c.fault_dropped, 1);
    let (out, c) = inject("dup=1", 1, 0, &[(0, 0, 1)]);
    assert_eq!(out, vec![vec![now(1), now(1)]]);
    assert_eq!(c.fault_duplicated, 1);
    let (out, c) = inject("delay=20ms", 1, 0, &[(0, 0, 1)]);
    assert_eq!(out[0][0].after, Duration::from_millis(20));
    assert_eq!(c.fault_delayed, 1);
    // Held until the next message on the link, which overtakes it.
    let (out, c) = inject("reorder=1@0", 1, 0, &[(0, 0, 1), (0, 1, 2)]);
    assert_eq!(out, vec![vec![], vec![now(2), now(1)]]);
    assert_eq!(c.fault_reordered, 1);
    // Another agent's link is untouched.
    let s = Spec::parse("drop=1:r2>r1")
        .unwrap()
        .resolve(&names())
        .unwrap();
    assert!(Injector::new(s.sent_by(2), 2, 0).is_none());
}

#[test]
fn the_same_seed_replays_the_same_faults() {
    let msgs: Vec<(usize, u64, u8)> = (0..200).map(|i| (0, i, i as u8)).collect();
    let spec = "drop=0.3,dup=0.2,reorder=0.1,delay=1ms..9ms";
    let (a, ca) = inject(spec, 1, 42, &msgs);
    let (b, cb) = inject(spec, 1, 42, &msgs);
    assert_eq!(a, b);
    assert_eq!(ca, cb);
    let (c, _) = inject(spec, 1, 43, &msgs);
    assert_ne!(a, c);
    // Rates near what was asked for.
    assert!((40..80).contains(&ca.fault_dropped), "{ca:?}");
    let mut r = SplitMix64::new(1);
    let mean = (0..10_000).map(|_| r.unit()).sum::<f64>() / 10_000.0;
    assert!((mean - 0.5).abs() < 0.02);
}

/// Agents whose names hold the spec's separators, and a backslash.
fn odd_names() -> Vec<String> {
    ["a,b", "x@y", "p>q", "k=v", r"back\slash", "c:d<e"]
        .map(String::from)
        .to_vec()
}

#[test]
fn escaped_names_hold_separators_and_backslashes() {
    let s = Spec::parse(
        r"kill=a\,b@2, restart=x\@y@4, stop=back\\slash@3..5, stop=k\=v@1..2,
          drop=0.5:p\>q>a\,b@1..3, dup=1:k\=v<>c\:d\<e, delay=2ms:back\\slash<>x\@y",
    )
    .unwrap();
    let agents: Vec<&str> = s
        .processes
        .iter()
        .map(|p| match p {
            ProcessFault::Kill { agent, .. }
            | ProcessFault::Restart { agent, .. }
            | ProcessFault::Stop { agent, .. } => agent.as_str(),
            ProcessFault::RouterRestart { .. } => "",
        })
        .collect();
    assert_eq!(agents, ["a,b", "x@y", r"back\slash", "k=v"]);
    assert_eq!(
        s.processes[2],
        ProcessFault::Stop {
            agent: r"back\slash".into(),
            from: 3,
            to: 5
        }
    );
    let links: Vec<(&str, &str, bool)> = s
        .messages
        .iter()
        .map(|m| {
            let l = m.link.as_ref().unwrap();
            (l.from.as_str(), l.to.as_str(), l.both)
        })
        .collect();
    assert_eq!(
        links,
        [
            ("p>q", "a,b", false),
            ("k=v", "c:d<e", true),
            (r"back\slash", "x@y", true)
        ]
    );
    assert_eq!(
        s.messages[0].ticks,
        Ticks {
            from: 1,
            to: Some(3)
        }
    );
    let r = s.resolve(&odd_names()).unwrap();
    assert_eq!(r.processes[0], ProcessFault::Kill { agent: 0, at: 2 });
    assert_eq!(r.messages[0].link.as_ref().unwrap().from, 2);
    // Escapes in keywords and numbers read as the characters they escape; each item
    // is kept as typed.
    let (escaped, plain) = (
        Spec::parse(r"kil\l=r1@\3, router\-restart@9").unwrap(),
        Spec::parse("kill=r1@3, router-restart@9").unwrap(),
    );
    assert_eq!(escaped.processes, plain.processes);
    assert_eq!(
        escaped.typed.processes,
        [r"kil\l=r1@\3", r"router\-restart@9"]
    );
}

#[test]
fn unescaped_separators_and_lone_backslashes_are_refused() {
    for (spec, needle) in [
        // The comma separates: `kill=a` is an item of its own.
        ("kill=a,b@2", "'kill=a': kill needs a tick"),
        ("kill=k=v@2", r"'k=v' is not an agent name: write it 'k\=v'"),
        ("stop=c:d@1..2", r"write it 'c\:d'"),
        (
            "drop=1:p>q>r1",
            r"'q>r1' is not an agent name: write it 'q\>r1'",
        ),
        ("drop=1:a<b>r1", r"write it 'a\<b'"),
        (
            r"kill=back\slash\",
            r"a lone '\' at character 16 escapes nothing",
        ),
        ("kill=@2", "an agent name is missing"),
    ] {
        let e = Spec::parse(spec).unwrap_err().to_string();
        assert!(e.starts_with("--faults: "), "{spec}: {e}");
        assert!(e.contains(needle), "{spec}: {e}");
    }
}

#[test]
fn messages_quote_names_as_they_are_typed() {
    let names = odd_names();
    let e = Spec::parse(r"kill=a\,c@1")
        .unwrap()
        .resolve(&names)
        .unwrap_err();
    assert_eq!(
        e.0,
        r"no agent 'a\,c' in this domain (agents: a\,b, x\@y, p\>q, k\=v, back\\slash, c\:d\<e)"
    );
    // a,b and x@y are both children of p>q.
    let parents = [Some(2), Some(2), None, Some(2), Some(2), Some(2)];
    let s = Spec::parse(r"drop=1:a\,b>x\@y")
        .unwrap()
        .resolve(&names)
        .unwrap();
    assert_eq!(
        s.check_links(&parents, &names).unwrap_err().0,
        r"'drop=1:a\,b>x\@y': agents 'a\,b' and 'x\@y' exchange no messages: only a parent and its child do"
    );
}

/// A spec's items are quoted as typed, but a control character in one is escaped: an
/// ESC in `--faults` must not reach a terminal from the error message.
#[test]
fn control_characters_in_an_item_are_escaped() {
    for (spec, message) in [
        (
            "kill=a\u{1b}[2J",
            r"--faults: 'kill=a\u{1b}[2J': kill needs a tick: kill=AGENT@TICK",
        ),
        (
            "drop=\u{7}",
            r"--faults: 'drop=\u{7}': '\u{7}' is not a probability in [0, 1]",
        ),
        (
            "delay=\u{1b}ms",
            r"--faults: 'delay=\u{1b}ms': '\u{1b}ms' is not a duration between 0 and 1 hour",
        ),
        (
            "drop=1:a\u{9b}b",
            r"--faults: 'drop=1:a\u{9b}b': 'a\u{9b}b' is not a link: write A>B or A<>B",
        ),
        (
            "x\u{202e}=1",
            r"--faults: 'x\u{202e}=1': unknown fault 'x\u{202e}'",
        ),
        // Typed text that only looks like an escape stays as typed; beside a real
        // control, a typed backslash is doubled, so it cannot pass for an escape.
        (
            r"kill=a\,b\u{1b}",
            r"--faults: 'kill=a\,b\u{1b}': kill needs a tick",
        ),
        (
            "kill=a\\,b\u{1b}",
            r"--faults: 'kill=a\\,b\u{1b}': kill needs a tick",
        ),
    ] {
        let e = Spec::parse(spec).unwrap_err().to_string();
        assert!(e.starts_with(message), "{spec:?}: {e}");
        assert!(!e.chars().any(char::is_control), "{spec:?}: {e:?}");
    }
}

/// A fault that would strike after the run's last tick is refused, naming it; one that
/// starts in the run and lasts beyond it is not.
#[test]
fn faults_after_the_last_tick_are_refused() {
    let names = names();
    let check = |spec: &str| {
        Spec::parse(spec)
            .unwrap()
            .resolve(&names)
            .unwrap()
            .check_ticks(3)
    };
    // Each quoted as typed, among others that are fine.
    for (spec, message) in [
        (
            "kill=r1@3",
            "--faults: 'kill=r1@3' strikes at tick 3, after the run's last tick, 2 (--ticks 3)",
        ),
        ("restart=r2@50", "'restart=r2@50' strikes at tick 50, after"),
        (
            "kill=r1@1, stop=r3@3..9",
            "'stop=r3@3..9' strikes at tick 3, after",
        ),
        (" router-restart@4 ", "'router-restart@4' strikes at tick 4"),
        ("dup=1,drop=0.5@3..", "'drop=0.5@3..' strikes at tick 3"),
        ("delay=1ms:r1>r2@7", "'delay=1ms:r1>r2@7' strikes at tick 7"),
        (
            "delay=1ms:r1>r2@1..9, delay=2ms:r1<>r3@4..5",
            "'delay=2ms:r1<>r3@4..5' strikes at tick 4",
        ),
    ] {
        let e = check(spec).unwrap_err().to_string();
        assert!(
            e.starts_with("--faults: ") && e.contains(message),
            "{spec}: {e}"
        );
        assert!(e.ends_with("it would never happen"), "{spec}: {e}");
    }
    for spec in ["kill=r1@2", "stop=r3@2..9", "drop=0.5@1..", "dup=1", "none"] {
        assert!(check(spec).is_ok(), "{spec}");
    }
}

/// A window to u64::MAX, the last tick there is, is accepted, holds that tick, and never
/// ends: its end does not wrap to tick 0.
#[test]
fn a_window_may_end_at_the_last_tick_there_is() {
    let max = u64::MAX;
    let s = Spec::parse(&format!("drop=1@5..{max}")).unwrap();
    let w = s.messages[0].ticks;
    assert_eq!(
        w,
        Ticks {
            from: 5,
            to: Some(max)
        }
    );
    assert!(w.contains(max) && !w.contains(0));
    assert_eq!(w.end(), None);
    assert_eq!(
        Ticks {
            from: 5,
            to: Some(9)
        }
        .end(),
        Some(10)
    );
    assert_eq!(Ticks { from: 5, to: None }.end(), None);
}

/// Two stops of one agent that share a tick are refused, naming both items and the one
/// window that says it: executed, the first to end continued the agent while the other
/// said it was stopped.
#[test]
fn overlapping_stops_of_one_agent_are_refused_naming_both() {
    let e = Spec::parse("stop=r1@1..1,stop=r1@1..3").unwrap_err();
    assert_eq!(
        e.to_string(),
        "--faults: 'stop=r1@1..3': it overlaps 'stop=r1@1..1' (both stop agent 'r1' in tick \
         1): the first to end would continue 'r1' while the other says it is stopped; write \
         one window, stop=r1@1..3"
    );
    for (spec, needle) in [
        ("stop=r1@2..5,stop=r1@4..9", "tick 4): "),
        ("stop=r1@4..9,stop=r1@2..5", "window, stop=r1@2..9"),
        (
            "stop=r1@1..9,kill=r2@3,stop=r1@3..4",
            "overlaps 'stop=r1@1..9'",
        ),
        // Named as typed, and the window escaped as it is typed.
        (r"stop=a\,b@1..2, stop=a\,b@2..3", r"stop=a\,b@1..3"),
    ] {
        let e = Spec::parse(spec).unwrap_err().to_string();
        assert!(e.contains(needle), "{spec}: {e}");
    }
    // Windows that only touch, stops of different agents, and overlapping message
    // faults (which compose) are fine.
    for spec in [
        "stop=r1@1..2,stop=r1@3..4",
        "stop=r1@1..5,stop=r2@1..5",
        "drop=0.5@1..5,drop=0.5@3..8",
        "delay=1ms@1..5,delay=2ms@3..8",
    ] {
        assert!(Spec::parse(spec).is_ok(), "{spec}");
    }
}

/// Overlapping message faults compose, as the language's docs say: a message is lost
/// if any drop says so, and delays add up.
#[test]
fn overlapping_message_faults_compose() {
    let (out, _) = inject(
        "delay=20ms@0..1,delay=5ms@1..2",
        1,
        0,
        &[(0, 0, 1), (0, 1, 2), (0, 2, 3)],
    );
    let after: Vec<u64> = out.iter().map(|s| s[0].after.as_millis() as u64).collect();
    assert_eq!(after, vec![20, 25, 5]);
    let (out, c) = inject("drop=0@0..1,drop=1@1..2", 1, 0, &[(0, 0, 1), (0, 1, 2)]);
    assert_eq!((out[0].len(), out[1].len(), c.fault_dropped), (1, 0, 1));
}

/// A kill or restart of an agent within its own stop, or a stop of a killed agent, is
/// refused, naming both items. Executed, the stop's SIGCONT went to a process that was
/// gone, or to a new one that was never stopped and decided while the window said it was
/// stopped; a stop of a killed agent was logged as a SIGSTOP and a SIGCONT of no process.
#[test]
fn a_stop_that_outlives_its_process_or_has_none_is_refused() {
    let e = Spec::parse("stop=r1@1..3,kill=r1@2").unwrap_err();
    assert_eq!(
        e.to_string(),
        "--faults: 'stop=r1@1..3' and 'kill=r1@2': agent 'r1' is killed at tick 2, within its \
         stop: the stop's SIGCONT would find no process to continue; end the stop before \
         tick 2, or strike after tick 3"
    );
    for (spec, needle) in [
        // Either order; the window's ends are within it.
        (
            "restart=r1@3,stop=r1@1..3",
            "'restart=r1@3' and 'stop=r1@1..3': agent 'r1' is restarted at tick 3",
        ),
        ("stop=r1@1..3,restart=r1@1", "never stopped"),
        ("kill=r2@9,stop=r2@4..9", "killed at tick 9"),
    ] {
        let e = Spec::parse(spec).unwrap_err().to_string();
        assert!(e.contains(needle), "{spec}: {e}");
    }
    // A stop of an agent killed before it and not restarted since.
    let e = Spec::parse("kill=r1@1,stop=r1@3..5").unwrap_err();
    assert_eq!(
        e.to_string(),
        "--faults: 'kill=r1@1' and 'stop=r1@3..5': agent 'r1' is stopped at tick 3 while it \
         is killed: there is no process to stop; restart it before tick 3, or leave the stop \
         out"
    );
    // A kill of an agent killed before it (or earlier in the same tick) and not
    // restarted since; with a restart between, fine.
    let e = Spec::parse("kill=r1@1,kill=r1@2").unwrap_err();
    assert_eq!(
        e.to_string(),
        "--faults: 'kill=r1@1' and 'kill=r1@2': agent 'r1' is killed at tick 2 while it is \
         killed since tick 1: there is no process to kill; restart it before tick 2, or \
         leave the second kill out"
    );
    assert!(Spec::parse("kill=r1@3,kill=r1@3").is_err());
    assert!(Spec::parse("kill=r1@2,restart=r1@1,kill=r1@1").is_err());
    for spec in ["kill=r1@1,restart=r1@2,kill=r1@3", "kill=r1@1,kill=r2@1"] {
        assert!(Spec::parse(spec).is_ok(), "{spec}");
    }
    let e = Spec::parse("stop=r1@6..7,restart=r1@1,kill=r1@4").unwrap_err();
    assert!(e.0.contains("'stop=r1@6..7' and 'kill=r1@4'"), "{e}");
    // After the stop (its continue comes first at that tick), before it, or another
    // agent's: fine.
    for spec in [
        "stop=r1@1..3,kill=r1@4",
        "stop=r1@1..3,restart=r1@4",
        "kill=r1@1,restart=r1@2,stop=r1@3..5",
        "stop=r1@6..7,kill=r1@1,restart=r1@4",
        "stop=r1@1..3,kill=r2@2,restart=r2@3",
        "stop=r1@1..3,router-restart@2",
    ] {
        assert!(Spec::parse(spec).is_ok(), "{spec}");
    }
}
