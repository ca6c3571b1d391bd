//! `uplan bench scaling --quick`: real `uplan launch` runs with K = 1, 2, 4 agent processes
//! over Zenoh, for every coupling. Only structural claims are asserted — what holds on any
//! machine however loaded; no wall-clock time is.

use serde_json::Value;
use std::process::Command;
use uplan_tests::{bin, root, Scratch};

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// `uplan bench scaling --from-json SAVED --out DIR`, run in the workspace root (where
/// docs/scaling.json is), which must succeed: the page.
fn page_from_json(saved: &str, dir: &std::path::Path) -> String {
    let out = Command::new(bin("uplan"))
        .current_dir(root())
        .args(["bench", "scaling", "--from-json", saved, "--out"])
        .arg(dir)
        .output()
        .expect("run uplan bench scaling --from-json");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    std::fs::read_to_string(dir.join("scaling.md")).expect("scaling.md")
}

#[test]
fn quick_scaling_holds_its_structural_claims() {
    let scratch = Scratch::new("scaling");
    bin("uplan-agent");
    let docs = scratch.path("docs");
    let out = Command::new(bin("uplan"))
        .args(["bench", "scaling", "--quick", "--json", "--out"])
        .arg(&docs)
        .output()
        .expect("run uplan bench scaling");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "bench scaling failed: {stderr}");
    let v: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 9, "3 couplings × K in {{1, 2, 4}}: {stderr}");

    for r in runs {
        let tag = format!("{} K={} n={}", r["coupling"], r["agents"], r["levels"]);
        assert_eq!(r["status"], "ran", "{tag}: {}", r["reason"]);
        let (s, m) = (&r["sizes"], &r["run"]);
        let k = r["agents"].as_u64().unwrap();
        // Every tick coordinated, at the centralized cost, by the plan that was measured.
        let ticks = m["ticks"].as_u64().unwrap();
        assert_eq!(ticks, 5, "{tag}");
        assert_eq!(m["coordinated_ticks"].as_u64(), Some(ticks), "{tag}");
        assert_eq!(m["cost_matches"].as_u64(), Some(ticks), "{tag}");
        assert_eq!(m["same_plan"], true, "{tag}");
        // The run's query has an n-level plan at tick 0.
        assert!(m["plan_ticks"].as_u64().unwrap() >= 1, "{tag}");
        // One part per agent; a tree edge per agent but the root.
        assert_eq!(s["part_nodes"].as_array().unwrap().len() as u64, k, "{tag}");
        let per_edge = |key: &str| -> Vec<u64> {
            s[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|e| e.as_u64().unwrap())
                .collect()
        };
        let (entries, instances) = (per_edge("edge_entries"), per_edge("edge_instances"));
        assert_eq!(entries.len() as u64, k - 1, "{tag}");
        assert_eq!(instances.len() as u64, k - 1, "{tag}");
        // A table holds one cost per entry; entries merge separator instances.
        assert!(entries.iter().zip(&instances).all(|(e, i)| e <= i), "{tag}");
        // As the senders counted: one table and one choice per edge per tick, one
        // decision per agent, and the tables are the ones the parts compute for each
        // tick's state (same digest; cost arrays of the same bytes), no more than DPOP's
        // tables of one cost per separator instance.
        let w = &m["wire"];
        assert!(w["observed_ticks"].as_u64().unwrap() >= 1, "{tag}");
        assert_eq!(w["tables_as_recomputed"], true, "{tag}");
        assert_eq!(f(&w["tables"]), (k - 1) as f64, "{tag}");
        assert_eq!(f(&w["choices"]), (k - 1) as f64, "{tag}");
        assert_eq!(f(&w["decisions"]), k as f64, "{tag}");
        let bound = f(&m["dpop_bound_bytes_per_tick"]);
        let payload = f(&w["table_payload_bytes"]);
        assert_eq!(payload, f(&m["recomputed_table_bytes_per_tick"]), "{tag}");
        assert!(
            payload <= bound,
            "{tag}: {payload} B over the bound {bound} B"
        );
        assert_eq!(bound > 0.0, k > 1, "{tag}");
        assert_eq!(entries == instances, payload == bound, "{tag}");
        // Around each table's costs, an envelope of at most 24 bytes (agent::wire).
        let envelopes = f(&w["table_bytes"]) - payload;
        assert!(
            envelopes <= 24.0 * (k - 1) as f64,
            "{tag}: {envelopes} bytes of envelope"
        );
        // The run measured its own round trip, right after its ticks, and its latency
        // bound is 3 × depth × that; the sweep's pooled one is kept beside it.
        let (d, own) = (&r["derived"], f(&m["rtt_p50_us"]));
        assert!(own > 0.0, "{tag}: {m}");
        assert_eq!(f(&d["rtt_us"]), own, "{tag}");
        let depth = f(&s["depth"]);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
        let bound = f(&d["latency_bound_us"]);
        assert!(close(bound, 3.0 * depth * own), "{tag}: {bound}");
        let pooled = 3.0 * depth * f(&v["rtt"]["p50_us"]);
        let kept = f(&d["pooled_latency_bound_us"]);
        assert!(close(kept, pooled), "{tag}: {kept} against {pooled}");
        // Memory was measured, one figure per agent process.
        assert_eq!(
            m["agent_rss_kib"].as_array().unwrap().len() as u64,
            k,
            "{tag}"
        );
    }

    // Independent agents: total size affine in K, size per agent flat.
    let fit = v["fits"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["coupling"] == "none")
        .expect("a fit for coupling none");
    assert_eq!(fit["points"], 3);
    assert!(f(&fit["r2"]) >= 0.99, "{fit}");
    assert!(f(&fit["max_rel_residual"]) <= 0.1, "{fit}");
    assert!(f(&fit["per_agent_spread"]) <= 1.25, "{fit}");
    assert!(f(&fit["slope"]) > 0.0, "{fit}");

    // The page is generated, and says how.
    let md = std::fs::read_to_string(docs.join("scaling.md")).expect("scaling.md");
    assert!(
        md.contains("Generated by `uplan bench scaling --quick"),
        "{md}"
    );
    assert!(md.contains("## Where the limits are"));
    if !md.contains("Not drawn:") {
        for stem in ["scaling-nodes", "scaling-latency", "scaling-bytes"] {
            for ext in ["svg", "png"] {
                let p = docs.join("img").join(format!("{stem}.{ext}"));
                assert!(
                    std::fs::metadata(&p).is_ok_and(|m| m.len() > 1000),
                    "{}",
                    p.display()
                );
            }
        }
    }

    // The page can be written again from the saved result, without measuring; a file that is not a result is refused as invalid input.
    let saved = scratch.file("quick.json", &out.stdout);
    let md2 = page_from_json(&saved, &scratch.path("again"));
    // The measuring command already wrote a page (--out), so that is the one quoted.
    assert!(
        md2.contains("Generated by `uplan bench scaling --quick"),
        "{md2}"
    );
    assert_eq!(
        md.split("## What the runs show").nth(1),
        md2.split("## What the runs show").nth(1),
        "the same result must give the same page"
    );
    // A result saved before runs measured their own round trip still makes a page: its
    // bounds are worked out again from the sweep's pooled RTT.
    let mut older = v.clone();
    for r in older["runs"].as_array_mut().unwrap() {
        r["run"].as_object_mut().unwrap().remove("rtt_p50_us");
        for k in ["rtt_us", "pooled_latency_bound_us"] {
            r["derived"].as_object_mut().unwrap().remove(k);
        }
    }
    let older = scratch.file("older.json", older.to_string().as_bytes());
    let md3 = page_from_json(&older, &scratch.path("older"));
    assert!(
        md3.contains("The bound uses the sweep's pooled RTT."),
        "{md3}"
    );
    assert!(md2.contains("Each run's bound uses the RTT measured right after that run"));
    // Flat-tree runs beside the balanced ones: the page compares each with the balanced
    // run of the same configuration, and every other section reads the balanced runs
    // alone. (Made from the measured runs, halving their latency: what the comparison
    // says is worked out from the numbers, so made-up ones check it.)
    let mut both = v.clone();
    let flat: Vec<Value> = runs
        .iter()
        .filter(|r| r["agents"] == 4)
        .map(|r| {
            let mut r = r.clone();
            r["agent_tree"] = "flat".into();
            r["sizes"]["depth"] = 2.into();
            let p50 = f(&r["run"]["tick_latency_us_p50"]);
            r["run"]["tick_latency_us_p50"] = (p50 / 2.0).into();
            r
        })
        .collect();
    both["runs"].as_array_mut().unwrap().extend(flat);
    let both = scratch.file("both.json", both.to_string().as_bytes());
    let md4 = page_from_json(&both, &scratch.path("both"));
    let deeper = runs
        .iter()
        .filter(|r| r["agents"] == 4 && r["sizes"]["depth"].as_u64().unwrap() > 2)
        .count();
    assert!(
        md4.contains(&format!(
            "Of {deeper} configurations where the flat tree is shallower, its tick latency p50 \
             is lower in **{deeper}**; flat ÷ balanced has a median of **0.50**"
        )),
        "{md4}"
    );
    assert_eq!(md4.matches("| 4 | 2, 2 |").count() + deeper, 3, "{md4}");
    let tables = |md: &str| {
        let after = md
            .split("## Every configuration")
            .nth(1)
            .unwrap_or("")
            .to_string();
        after.split("## Figures").next().unwrap_or("").to_string()
    };
    assert_eq!(
        tables(&md4),
        tables(&md2),
        "flat runs stay out of every section but the comparison"
    );
    assert!(!md2.contains("Depth at equal K") && !md2.contains("scaling-trees"));
    assert!(
        md4.contains("(img/scaling-trees.svg)") || md4.contains("Not drawn:"),
        "{md4}"
    );
    // A second result, of delayed links, joins the first on one page: the runs of
    // `--link-delay` have their section, *Slow links*, and stay out of every other.
    // (Made from the measured runs, as above.)
    let mut slow = v.clone();
    slow["command"] = "uplan bench scaling --quick --link-delay 2ms".into();
    for r in slow["runs"].as_array_mut().unwrap() {
        r["link_delay_us"] = 2000.into();
        let m = &mut r["run"];
        m["ticks"] = 4.into();
        // What a run of 4 ticks counts, as --from-json checks.
        for count in ["coordinated_ticks", "cost_matches", "plan_ticks"] {
            m[count] = m[count].as_u64().unwrap().min(4).into();
        }
        let seen = &mut m["wire"]["observed_ticks"];
        *seen = seen.as_u64().unwrap().min(4).into();
    }
    let slow = scratch.file("slow.json", slow.to_string().as_bytes());
    let md5 = page_from_json(&format!("{saved},{slow}"), &scratch.path("slow"));
    // The page says what was run, with the paths as given.
    let slow_out = scratch.path("slow");
    assert!(
        md5.contains(&format!(
            "` and `uplan bench scaling --quick --link-delay 2ms --json > {slow}` then \
             `uplan bench scaling --from-json {saved},{slow} --out {}` (",
            slow_out.display()
        )),
        "{md5}"
    );
    assert!(
        md5.contains(&format!(
            "the figures in `{}/img/scaling-*` come from the same run",
            slow_out.display()
        )),
        "{md5}"
    );
    assert!(md5.contains("**Slow links: the same protocol when the network sets the pace.**"));
    assert!(md5.contains(
        "Of 9 runs (4 ticks each), the tick latency p99 is within 3 × depth × (RTT + 2 · 2ms)"
    ));
    // The header says how long the runs of each sweep were.
    assert!(
        md5.contains("(5 ticks per run, 4 with a link delay, seed 0,"),
        "{md5}"
    );
    assert!(md2.contains("(5 ticks per run, seed 0,"), "{md2}");
    assert_eq!(
        tables(&md5),
        tables(&md2),
        "delayed runs stay out of every other section"
    );
    assert!(!md2.contains("Slow links"));
    let junk = scratch.file("junk.json", "{\"runs\": 3}");
    let out = Command::new(bin("uplan"))
        .args(["bench", "scaling", "--from-json", &junk, "--out"])
        .arg(scratch.path("junk"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a bench scaling result"));
}

/// A saved result that no run makes is invalid input, exit status 2, naming the file and
/// the record: a run that "ran" without what it measured once panicked (exit status 101),
/// and a depth of ten million ran the figures out of memory. The output directory is not
/// made.
#[test]
fn a_saved_result_that_no_run_makes_is_refused() {
    let scratch = Scratch::new("scaling-saved");
    let committed = std::fs::read(root().join("docs/scaling.json")).unwrap();
    let committed: Value = serde_json::from_slice(&committed).unwrap();
    let mut ran_without_run = committed.clone();
    ran_without_run["runs"][3]["run"] = Value::Null;
    let mut deep = committed.clone();
    deep["runs"][0]["sizes"]["depth"] = 10_000_000.into();
    let mut other = committed;
    other["protocol"] = 999.into();
    for (name, v, wanted) in [
        (
            "ran.json",
            ran_without_run,
            "runs[3] (none K = 8 n = 1): status is 'ran' but run is null",
        ),
        (
            "deep.json",
            deep,
            "runs[0] (none K = 1 n = 1): sizes.depth is 10000000",
        ),
        ("other.json", other, "measured with wire protocol 999"),
    ] {
        let saved = scratch.file(name, v.to_string());
        let out = scratch.path("out");
        let o = uplan_tests::uplan_within(
            &[
                "bench",
                "scaling",
                "--from-json",
                &saved,
                "--out",
                out.to_str().unwrap(),
            ],
            std::time::Duration::from_secs(60),
        );
        uplan_tests::status(&o, 2, &[&format!("uplan: {saved}: "), wanted]);
        assert!(!out.exists(), "{name}");
    }
}

/// `--link-delay`: a real run whose every table and choice the agents held back, each
/// one counted, and whose ticks still come out coordinated at the centralized cost.
#[test]
fn a_link_delay_holds_back_every_message_between_agents() {
    let _scratch = Scratch::new("scaling-delay");
    bin("uplan-agent");
    let out = Command::new(bin("uplan"))
        .args([
            "bench",
            "scaling",
            "--agents",
            "2",
            "--coupling",
            "chain",
            "-n",
            "1",
            "--ticks",
            "3",
            "--pings",
            "10",
            "--link-delay",
            "2ms",
            "--json",
        ])
        .output()
        .expect("run uplan bench scaling");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let v: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert!(
        v["command"].as_str().unwrap().contains(" --link-delay 2ms"),
        "{v}"
    );
    let r = &v["runs"][0];
    assert_eq!(r["status"], "ran", "{}", r["reason"]);
    assert_eq!(r["link_delay_us"], 2000);
    let m = &r["run"];
    let ticks = m["ticks"].as_u64().unwrap();
    assert_eq!(m["coordinated_ticks"].as_u64(), Some(ticks), "{m}");
    assert_eq!(m["cost_matches"].as_u64(), Some(ticks), "{m}");
    // One edge: a table up and a choice down per tick, every one delayed.
    let per_tick = f(&m["wire"]["tables"]) + f(&m["wire"]["choices"]);
    assert_eq!(per_tick, 2.0, "{m}");
    assert_eq!(m["delayed_messages"].as_u64(), Some(2 * ticks), "{m}");
    // The bound is of the delayed round trip: the run's own RTT plus twice the delay.
    let d = &r["derived"];
    assert_eq!(f(&d["rtt_us"]), f(&m["rtt_p50_us"]) + 4000.0, "{d}");
}

/// docs/scaling.md is generated, not typed: written again from the results saved beside
/// it, with the command its header quotes, it comes out the same. The figures section
/// is left out of the comparison, since it says "Not drawn" on a host without a font.
#[test]
fn the_committed_scaling_page_is_what_its_saved_results_give() {
    let scratch = Scratch::new("scaling-page");
    let docs = root().join("docs");
    let committed = std::fs::read_to_string(docs.join("scaling.md")).expect("docs/scaling.md");
    let out = scratch.path("docs");
    let again = page_from_json("docs/scaling.json,docs/scaling-slow.json", &out);
    let text = |md: &str| -> String {
        let (head, tail) = md.split_once("## Figures").expect("a figures section");
        let tail = tail
            .split_once("## How it is measured")
            .expect("a methods section")
            .1;
        // The command and the figures name the directory it wrote to.
        head.replace(&out.display().to_string(), "docs") + tail
    };
    assert!(committed.contains(
        "then `uplan bench scaling --from-json docs/scaling.json,docs/scaling-slow.json --out \
         docs` ("
    ));
    let (committed, again) = (text(&committed), text(&again));
    if committed != again {
        let line = committed
            .lines()
            .zip(again.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(committed.lines().count().min(again.lines().count()));
        panic!(
            "docs/scaling.md differs from its saved results at line {} (regenerate it: \
             uplan bench scaling --from-json docs/scaling.json,docs/scaling-slow.json --out docs)",
            line + 1
        );
    }
}
