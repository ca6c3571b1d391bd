//! The split is exact: all parts evaluated together answer like the whole DNNF.

use super::*;
use crate::parse::parse_domain;
use crate::query::Answer;

fn bundled(name: &str) -> Domain {
    let path = format!("{}/../domains/{name}", env!("CARGO_MANIFEST_DIR"));
    parse_domain(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// The whole DNNF of the agent-aligned dtree and the parts evaluated together answer
/// like the monolithic plan. (The full check, joint plans replayed, is in the tests crate.)
fn check_costs(d: Domain, levels: u32) {
    check_costs_of(&d, levels, &Default::default());
}

fn check_costs_of(d: &Domain, levels: u32, opts: &CompileOptions) -> Distribution {
    let dist = Distribution::compile(d.clone(), levels, Semantics::Forall, opts).unwrap();
    let mono =
        UniversalPlan::compile(d.clone(), levels, Semantics::Forall, &Default::default()).unwrap();
    let mut rng = StdRng::seed_from_u64(9);
    let mut eval = mono.evaluator();
    for _ in 0..100 {
        let q = Query::random(d, 0.4, &mut rng);
        let want = match eval.evaluate(&q) {
            Answer::Plan(p) => p.combined,
            Answer::Unreachable => INFINITE,
        };
        assert_eq!(dist.evaluate(&q)[dist.root].cost, want, "{q:?}");
    }
    dist
}

/// `GroupSplit::Flat` peels one agent at a time off the top of the dtree: every other
/// agent is a child of the root, and the split is as exact as the balanced one.
#[test]
fn a_flat_agent_tree_has_one_root_and_its_children() {
    // Five agents in a ring: each writes its own bit and reads its neighbour's.
    let ring: String = (0..5)
        .map(|i| {
            format!(
                "(make-var :name x{i} :values (0 1) :agent a{i})\n\
                 (make-op :name set{i} :prec (x{i}=0 x{j}=1) :post (x{i}=1) :agent a{i})\n\
                 (make-op :name clear{i} :prec (x{i}=1) :post (x{i}=0) :agent a{i} :cost 2)\n",
                j = (i + 1) % 5
            )
        })
        .collect();
    let ring = parse_domain("ring.dom", &ring).unwrap();
    for (name, d, levels) in [
        ("satellites.dom", bundled("satellites.dom"), 2),
        ("ring", ring, 3),
    ] {
        let mut opts = CompileOptions::default();
        opts.dtree.group_split = crate::dtree::GroupSplit::Flat;
        let dist = check_costs_of(&d, levels, &opts);
        assert_eq!(dist.depth(), 2, "{name}");
        for p in &dist.parts {
            if p.agent != dist.root {
                assert_eq!(p.parent, Some(dist.root), "{name}: {}", p.name);
            }
        }
        assert_eq!(dist.parts[dist.root].children.len(), d.agents.len() - 1);
    }
}

#[test]
fn agent_tree_follows_the_agents() {
    let d = bundled("satellites.dom");
    let dist = Distribution::compile(d.clone(), 2, Semantics::Forall, &Default::default()).unwrap();
    assert_eq!(dist.parts.len(), d.agents.len());
    let roots = dist.parts.iter().filter(|p| p.parent.is_none()).count();
    assert_eq!(roots, 1);
    assert_eq!(dist.parts[dist.root].entries(), 1);
    for p in &dist.parts {
        for &c in &p.children {
            assert_eq!(dist.parts[c].parent, Some(p.agent));
        }
    }
    assert!(dist.depth() >= 2);
}

#[test]
fn independent_agents_need_no_separator() {
    let d = parse_domain(
        "t",
        "(make-var :name x :values (a b) :agent p)(make-var :name y :values (a b) :agent q)\n\
         (make-op :name fx :prec (x=a) :post (x=b))(make-op :name fy :prec (y=a) :post (y=b))",
    )
    .unwrap();
    let dist = Distribution::compile(d.clone(), 2, Semantics::Forall, &Default::default()).unwrap();
    for p in &dist.parts {
        assert!(p.separator.is_empty(), "{} has a separator", p.name);
        assert_eq!(p.entries(), 1);
    }
    check_costs(d, 2);
}

#[test]
fn part_files_round_trip_and_refuse_garbage() {
    let dist = Distribution::compile(
        bundled("rovers.dom"),
        2,
        Semantics::Forall,
        &Default::default(),
    )
    .unwrap();
    let bytes = dist.parts[0].to_bytes();
    let back = Part::from_bytes(&bytes).unwrap();
    assert_eq!(back.dnnf, dist.parts[0].dnnf);
    assert!(Part::from_bytes(&bytes[..bytes.len() / 2]).is_err());
    assert!(Part::from_bytes(b"garbage").is_err());
    assert!(Distribution::compile(
        bundled("paper.dom"),
        1,
        Semantics::Forall,
        &Default::default()
    )
    .is_err());
}

/// A small part of two coupled agents: `q` acts only once `p` has.
fn small_part() -> (Part, Vec<u8>) {
    let d = parse_domain(
        "t",
        "(make-var :name x :values (a b) :agent p)(make-var :name y :values (a b) :agent q)\n\
         (make-op :name fx :prec (x=a) :post (x=b))\n\
         (make-op :name fy :prec (x=b y=a) :post (y=b))",
    )
    .unwrap();
    let dist = Distribution::compile(d, 2, Semantics::Forall, &Default::default()).unwrap();
    let part = dist.parts[1 - dist.root].clone();
    assert!(
        !part.separator.is_empty(),
        "the child part meets its parent"
    );
    let bytes = part.to_bytes();
    (part, bytes)
}

/// `Part::from_bytes`, with a panic turned into a failure that says which input caused it.
fn refused(bytes: &[u8], what: &str) -> String {
    match std::panic::catch_unwind(|| Part::from_bytes(bytes)) {
        Ok(Ok(_)) => panic!("{what}: accepted"),
        Ok(Err(e)) => e,
        Err(_) => panic!("{what}: the reader panicked"),
    }
}

/// Every single-bit flip of a part file is refused: all by the checksum, but for those in
/// the magic tag or the checksum's own key. (Before it, 15 of 150 random flips of a part
/// loaded.)
#[test]
fn every_single_bit_flip_of_a_part_is_refused() {
    let (part, bytes) = small_part();
    assert_eq!(Part::from_bytes(&bytes).unwrap().dnnf, part.dnnf);
    let (by_checksum, flips) = frame::flip_every_bit(&bytes, &FORMAT, refused);
    assert_eq!(flips, 8 * bytes.len());
    assert!(
        by_checksum >= flips - 8 * (24 + 10),
        "{by_checksum} of {flips}"
    );
}

#[test]
fn a_part_cut_short_or_with_bytes_after_it_is_refused() {
    let (_, bytes) = small_part();
    assert!(refused(&[], "empty").contains("empty file"));
    for len in 1..bytes.len() {
        let e = refused(&bytes[..len], &format!("{len} bytes"));
        assert!(e.starts_with("truncated:"), "{len} bytes: {e}");
    }
    for extra in [&b"\0"[..], b"\xa0", b"garbage after the part"] {
        let mut longer = bytes.clone();
        longer.extend_from_slice(extra);
        let e = refused(&longer, "trailing bytes");
        let want = format!("corrupt: {} unexpected bytes after the part", extra.len());
        assert!(e.contains(&want), "{e}");
    }
}

/// A plan file, JSON or a PNG is not a part file; a part of another version is refused
/// by name, an older one (5, before the checksum) with a request to compile it again.
#[test]
fn foreign_and_other_version_parts_are_refused_by_name() {
    let (part, _) = small_part();
    let plan = crate::planfile::to_bytes(
        &UniversalPlan::compile(
            part.domain.clone(),
            2,
            Semantics::Forall,
            &Default::default(),
        )
        .unwrap(),
    );
    let foreign: [(&str, &[u8]); 3] = [
        ("a plan file", &plan),
        ("JSON", b"{\"magic\":\"x\"}\n"),
        ("PNG", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR"),
    ];
    for (what, bytes) in foreign {
        let e = refused(bytes, what);
        assert!(e.starts_with("not a uplan part file"), "{what}: {e}");
    }
    #[derive(Serialize)]
    struct Sealed<'a> {
        magic: &'a str,
        version: u64,
        part: &'a Part,
        checksum: Checksum,
    }
    for v in [u64::from(VERSION) + 1, u64::MAX] {
        let bytes = frame::seal(&Sealed {
            magic: MAGIC,
            version: v,
            part: &part,
            checksum: Checksum,
        });
        let e = refused(&bytes, &format!("version {v}"));
        assert!(e.contains("written by a newer uplan"), "{v}: {e}");
    }
    // Version 5 wrote no checksum.
    #[derive(Serialize)]
    struct Version5<'a> {
        magic: &'a str,
        version: u32,
        part: &'a Part,
    }
    let mut v5 = Vec::new();
    let file = Version5 {
        magic: MAGIC,
        version: 5,
        part: &part,
    };
    ciborium::into_writer(&file, &mut v5).unwrap();
    let e = refused(&v5, "version 5");
    assert!(
        e.contains("older uplan (part file version 5") && e.contains("compile the parts again"),
        "{e}"
    );
}

/// A parent part says how long each child's table is, and its entry literals stay within
/// it: a sealed part that says otherwise — well framed, checksum and all — is refused.
#[test]
fn a_part_whose_children_do_not_fit_its_entry_literals_is_refused() {
    let (child, _) = small_part();
    let dist = Distribution::compile(
        child.domain.clone(),
        2,
        Semantics::Forall,
        &Default::default(),
    )
    .unwrap();
    let parent = &dist.parts[dist.root];
    assert_eq!(parent.children, [1 - dist.root]);
    assert_eq!(parent.child_entries, [child.entries() as u16]);
    assert!(child.entries() > 1, "an entry literal above 0 to cut off");
    type Edit = fn(&mut Part);
    let edits: [(&str, Edit); 5] = [
        ("no length", |p| p.child_entries.clear()),
        ("an empty table", |p| p.child_entries[0] = 0),
        ("itself as a child", |p| p.children[0] = p.agent),
        ("no such agent", |p| p.children[0] = 7),
        ("a shorter table", |p| p.child_entries[0] = 1),
    ];
    for (what, edit) in edits {
        let mut p = parent.clone();
        edit(&mut p);
        let e = refused(&p.to_bytes(), what);
        assert!(e.starts_with("corrupt part: "), "{what}: {e}");
    }
    assert!(Part::from_bytes(&parent.to_bytes()).is_ok());
}

#[test]
fn bundled_multi_agent_domain_splits_exactly() {
    check_costs(bundled("rovers.dom"), 2);
}

/// Every entry of every part is reached from the root: through the root part's DAG, the
/// entry literals it reaches, the DAGs of those entries, and so on down. No table slot is
/// sent for a cost that no one reads. (The conditioner registers a child's entry before
/// the other child of the same conjunction is compiled, so a False there could leave one
/// behind; with propagation none is left in any domain measured — these, and `uplan gen`
/// chain and star at K = 8, n = 2, 3 — and this checks it stays so.)
#[test]
fn every_entry_is_reached_from_the_root() {
    use crate::dnnf::Node;
    for (name, levels) in [("rovers.dom", 2), ("rovers.dom", 3), ("satellites.dom", 2)] {
        let d = bundled(name);
        let dist = Distribution::compile(d.clone(), levels, Semantics::Forall, &Default::default())
            .unwrap();
        let nv = dist.parts[0].encoding.num_vars() as u32;
        let mut reached: Vec<Vec<bool>> = dist
            .parts
            .iter()
            .map(|p| vec![false; p.entries()])
            .collect();
        reached[dist.root][0] = true;
        let mut todo = vec![dist.root];
        while let Some(p) = todo.pop() {
            let part = &dist.parts[p];
            // Children precede parents: one backward sweep from the reached entries.
            let mut live = vec![false; part.dnnf.nodes.len()];
            for k in (0..part.entries()).filter(|&k| reached[p][k]) {
                live[part.entries[k] as usize] = true;
            }
            for n in (0..live.len()).rev() {
                if !live[n] {
                    continue;
                }
                for &c in part.dnnf.kids(n as NodeId) {
                    live[c as usize] = true;
                }
                if let Node::Lit(l) = part.dnnf.nodes[n] {
                    if l.var >= nv {
                        reached[(l.var - nv) as usize][l.value as usize] = true;
                    }
                }
            }
            todo.extend(part.children.iter().copied());
        }
        for (p, r) in reached.iter().enumerate() {
            let dead = r.iter().filter(|&&x| !x).count();
            assert_eq!(
                dead,
                0,
                "{name} n={levels}: part {p} has {dead} of {}",
                r.len()
            );
        }
        check_costs(d, levels);
    }
}

/// Merged entries against one entry per separator instance (DPOP's table, the baseline
/// compiled from the same dtree): every instance costs the same in both, and every part,
/// drilled down from the entry that prices the instance the baseline chose, makes the
/// same decision — the same actions and the same own level-0 actions, which the merged
/// entries must keep apart. The merged tables are smaller where the instances outnumber
/// the distinct DNNFs, as in the coupled families.
#[test]
fn merged_entries_price_and_decide_like_one_entry_per_instance() {
    let (mut merged_somewhere, mut decided) = (false, 0);
    for (name, levels) in [("rovers.dom", 2), ("rovers.dom", 3), ("satellites.dom", 2)] {
        let d = bundled(name);
        let enc = encode(&d, levels, Semantics::Forall);
        let groups = clause_groups(&d, &enc);
        let opts = DtreeOptions {
            groups: Some(groups.clone()),
            ..Default::default()
        };
        let dtree = Dtree::build(&enc, &opts, &mut StdRng::seed_from_u64(3));
        let merged = compile_parts(&d, &enc, &dtree, &groups, false, true).unwrap();
        let plain = compile_parts(&d, &enc, &dtree, &groups, false, false).unwrap();
        let root = merged.iter().position(|p| p.parent.is_none()).unwrap();
        for (m, p) in merged.iter().zip(&plain) {
            assert_eq!(p.entries(), p.instances(), "{name}: the baseline is DPOP's");
            assert_eq!(
                m.instances(),
                p.instances(),
                "{name}: same instances reached"
            );
            // The baseline's entries are its instances, in the order reached; a merged
            // entry keeps the values of the first instance it prices.
            for (k, values) in m.entry_instances.iter().enumerate() {
                let first = m.instance_entry.iter().position(|&e| e as usize == k);
                let first = first.expect("every entry prices an instance");
                let baseline = p.instance_entry[first] as usize;
                assert_eq!(values, &p.entry_instances[baseline], "{name}: entry {k}");
            }
            assert!(m.entries() <= m.instances(), "{name}");
            merged_somewhere |= m.entries() < m.instances();
        }
        let mut me: Vec<PartEvaluator> = merged.iter().map(PartEvaluator::new).collect();
        let mut pe: Vec<PartEvaluator> = plain.iter().map(PartEvaluator::new).collect();
        let mut rng = StdRng::seed_from_u64(11);
        for _ in 0..60 {
            let q = Query::random(&d, 0.4, &mut rng);
            let mt = tables_up(&merged, root, &mut me, &q);
            let pt = tables_up(&plain, root, &mut pe, &q);
            for (p, part) in merged.iter().enumerate() {
                assert_eq!(
                    part.instance_costs(&mt[p]),
                    pt[p],
                    "{name}: part {p}, {q:?}"
                );
            }
            // Drill down from the root: the baseline chooses instances, the merged plan
            // the entries that price them.
            let mut todo = vec![(root, Some(0u32), Some(0u32))];
            while let Some((p, em, ep)) = todo.pop() {
                let dm = me[p].decide(em);
                let dp = pe[p].decide(ep);
                assert_eq!(dm.cost, dp.cost, "{name}: part {p}, {q:?}");
                assert_eq!(dm.actions, dp.actions, "{name}: part {p}, {q:?}");
                assert_eq!(dm.own_level0, dp.own_level0, "{name}: part {p}, {q:?}");
                decided += 1;
                for (&(c, km), &(_, kp)) in dm.children.iter().zip(&dp.children) {
                    let translated = kp.map(|i| merged[c].instance_entry[i as usize] as u32);
                    assert_eq!(km, translated, "{name}: part {c}, {q:?}");
                    todo.push((c, km, kp));
                }
            }
        }
    }
    assert!(decided > 100, "only {decided} decisions compared");
    assert!(
        merged_somewhere,
        "no entries merged: the test shows nothing"
    );
}

/// A variable that many agents write gets a write tree (`crate::encode`), and its nodes
/// go to the agents' parts like their writers: the split stays exact, and the agents
/// meet at narrow separators, not at one holding every agent's writers.
#[test]
fn write_trees_split_exactly_and_narrowly() {
    let agents = crate::encode::WRITE_TREE_AGENTS;
    let dist = check_costs_of(&crate::encode::relay_domain(agents), 2, &Default::default());
    assert!(!dist.plan.encoding.write_nodes.is_empty());
    let widest = dist.parts.iter().map(|p| p.separator.len()).max().unwrap();
    // The plain encoding's separators held one side's acquire and release actions at
    // both levels: 4 per agent below the cut.
    assert!(widest <= 8, "a separator of {widest} variables");
}

/// Among many agents, the agents of every part's subtree are a run of the declared order:
/// the write tree's blocks follow that order, and a subtree that took blocks from two
/// halves would meet the rest through two of its nodes per level, not one. With this seed
/// the random starts alone split 100 agents crosswise; the declared-order start mends it.
#[test]
fn a_write_tree_of_many_agents_splits_along_its_blocks() {
    let d = crate::encode::relay_domain(100);
    let dist = Distribution::compile(d, 1, Semantics::Forall, &Default::default()).unwrap();
    fn agents_below(dist: &Distribution, p: usize, out: &mut Vec<usize>) {
        out.push(dist.parts[p].agent);
        for &c in &dist.parts[p].children {
            agents_below(dist, c, out);
        }
    }
    for p in 0..dist.parts.len() {
        let mut agents = Vec::new();
        agents_below(&dist, p, &mut agents);
        agents.sort_unstable();
        let (lo, hi) = (agents[0], *agents.last().unwrap());
        assert_eq!(
            hi - lo + 1,
            agents.len(),
            "{}: agents {agents:?}",
            dist.parts[p].name
        );
    }
}
