//! `uplan gen`: families of multi-agent domains, scaled to K agents, for distributed runs
//! and scaling experiments (SPEC §5).
//!
//! Every family gives each agent `a0 .. a{K-1}` the same small private subsystem (2–3
//! variables of 2–3 values, 3–4 operators) and one *task* that needs a resource: the agent
//! acquires a resource, uses it, and releases it. How the resources are laid out is the
//! coupling:
//!
//! * `none` — every agent has a resource of its own (`R-aI`, values `FREE aI`): no variable
//!   is shared and the agents are fully independent. The per-agent shape is the same as
//!   under `star`, so `none` is the baseline for measuring what coupling costs.
//! * `chain` — agents `aI` and `aI+1` share the resource `R-aI-aJ` (values `FREE aI aJ`,
//!   owned by `aI`): K−1 shared variables. An inner agent can use either neighbour link,
//!   so it has one acquire/use/release triple per link.
//! * `star` — one hub `R` owned by `a0` (values `FREE BUSY`) that every agent, `a0`
//!   included, acquires and releases; each agent records that it holds the hub in a private
//!   flag `has-R-aI` (`f t`). The hub stays binary whatever K is, so the separator between
//!   agents stays small; a holder-valued hub would need K+1 values. Only acquire and
//!   release mention the hub; the use operators test the private flag and stay private.
//!
//! With K = 1 there is nobody to couple with, and `chain` and `star` produce the structure
//! of `none` (the domain keeps the requested name).
//!
//! Every variable declares its `:agent`; an operator that writes a variable of another
//! agent carries an explicit `:agent`, every other operator belongs to the owner of the
//! variables it writes (SPEC §1). The seed varies operator costs and a few per-agent
//! choices (where a rover samples and transmits, where a robot inspects, where a satellite
//! calibrates) but never the number or the shape of variables and operators. Agent `aI`'s
//! choices depend only on the family, the seed and I — not on K or the coupling.

use std::collections::{BTreeSet, HashMap};
use std::fmt::Write as _;
use uplan_compiler::Error;

/// The families `uplan gen` knows.
pub const FAMILIES: &[&str] = &["rovers", "workshop", "satellites"];

/// The largest number of agents `uplan gen` produces.
pub const MAX_AGENTS: usize = 256;

/// `uplan gen` arguments
#[derive(clap::Args, Debug, Clone)]
pub struct GenArgs {
    /// Family name: rovers | workshop | satellites
    pub name: String,
    /// Number of agents (a0 .. a{K-1}), 1 to 256.
    #[arg(long, default_value_t = 2)]
    pub agents: usize,
    /// How agents share resources: none (independent), chain (aI with aI+1), star (all with a0).
    #[arg(long, default_value = "chain", value_name = "none|chain|star")]
    pub coupling: String,
    /// Seed of the per-agent costs and choices (never changes the domain's shape).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where to write the domain (default: standard output).
    #[arg(short, long)]
    pub output: Option<std::path::PathBuf>,
}

/// How the agents of a generated domain share resources.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Coupling {
    /// No shared variable: fully independent agents.
    None,
    /// Agent i and agent i+1 share a resource: K−1 shared variables.
    Chain,
    /// Every agent shares one hub resource with agent 0.
    Star,
}

impl Coupling {
    #[cfg(test)]
    pub const ALL: [Coupling; 3] = [Coupling::None, Coupling::Chain, Coupling::Star];

    pub fn name(self) -> &'static str {
        match self {
            Coupling::None => "none",
            Coupling::Chain => "chain",
            Coupling::Star => "star",
        }
    }
}

impl std::fmt::Display for Coupling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Coupling {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Coupling::None),
            "chain" => Ok(Coupling::Chain),
            "star" => Ok(Coupling::Star),
            _ => Err(format!(
                "unknown coupling '{}' (expected none, chain or star)",
                uplan_compiler::names::quote(s)
            )),
        }
    }
}

/// `uplan gen`: write the generated domain to `--output` (atomically) or print it.
pub fn run(args: &GenArgs) -> Result<(), Error> {
    let coupling: Coupling = args.coupling.parse().map_err(Error::Invalid)?;
    let text = generate(&args.name, args.agents, coupling, args.seed).map_err(Error::Invalid)?;
    match &args.output {
        Some(path) => crate::sink::write(path, text.as_bytes()),
        None => crate::sink::print(text),
    }
}

/// The `.dom` text of family `name` with `agents` agents and the given coupling.
pub fn generate(
    name: &str,
    agents: usize,
    coupling: Coupling,
    seed: u64,
) -> Result<String, String> {
    let family = FAMILY_SPECS
        .iter()
        .find(|f| f.name == name)
        .ok_or_else(|| {
            format!(
                "unknown domain family '{}' (expected one of: {})",
                uplan_compiler::names::quote(name),
                FAMILIES.join(", ")
            )
        })?;
    if agents == 0 {
        return Err("--agents must be at least 1".into());
    }
    if agents > MAX_AGENTS {
        return Err(format!(
            "--agents {agents} is too many (at most {MAX_AGENTS})"
        ));
    }
    let built = build(family, agents, coupling, seed);
    let text = render(family, &built, agents, coupling, seed);
    // A generator bug must not reach the user as a broken domain file.
    uplan_compiler::parse::parse_domain(&built.domain_name, &text)
        .map_err(|e| format!("internal error: the generated domain does not parse: {e}"))?;
    Ok(text)
}

// ---------------------------------------------------------------------------------------
// The model of a generated domain

/// A literal `V=C`.
type Lit = (String, String);

fn lit(var: &str, value: &str) -> Lit {
    (var.to_string(), value.to_string())
}

struct Var {
    name: String,
    values: Vec<String>,
    owner: usize,
}

struct Op {
    name: String,
    prec: Vec<Lit>,
    post: Vec<Lit>,
    cost: u64,
    agent: usize,
}

/// One agent's private subsystem, as a family builds it.
struct Core {
    vars: Vec<Var>,
    ops: Vec<Op>,
    /// Extra preconditions of acquiring and releasing a resource (a robot must be at the rack).
    handle_prec: Vec<Lit>,
    /// The task that needs a resource: its preconditions besides holding one, its effect
    /// and its cost.
    use_prec: Vec<Lit>,
    use_post: Vec<Lit>,
    use_cost: u64,
}

/// What a family is called, what its resource is called, and how it builds one agent.
struct FamilySpec {
    name: &'static str,
    /// What one agent is ("rover").
    noun: &'static str,
    /// The resource: its name, its free value, and the busy value of a binary hub.
    resource: &'static str,
    free: &'static str,
    busy: &'static str,
    /// Names of the acquire, use and release operators.
    acquire: &'static str,
    use_op: &'static str,
    release: &'static str,
    /// The agent's mission: variable prefix and final value (`sample-aI=sent`).
    mission: (&'static str, &'static str),
    /// Header lines describing one agent (`aI` stands for the agent).
    about: &'static [&'static str],
    core: fn(&str, &mut Mix) -> Core,
}

const FAMILY_SPECS: &[FamilySpec] = &[
    FamilySpec {
        name: "rovers",
        noun: "rover",
        resource: "relay",
        free: "free",
        busy: "busy",
        acquire: "acquire",
        use_op: "transmit",
        release: "release",
        mission: ("sample", "sent"),
        about: &[
            "Each agent aI is a planetary rover: pos-aI (base ridge crater), driven round the",
            "loop base -> ridge -> crater -> base, and sample-aI (none held sent). It picks up",
            "a sample at one site and transmits it from another position; transmitting needs",
            "a relay, which the rover acquires before and releases after (cost 0).",
        ],
        core: rovers_core,
    },
    FamilySpec {
        name: "workshop",
        noun: "robot",
        resource: "tool",
        free: "rack",
        busy: "out",
        acquire: "take",
        use_op: "machine",
        release: "return",
        mission: ("part", "inspected"),
        about: &[
            "Each agent aI is a machining robot: at-aI (bay rack) and part-aI (rough machined",
            "inspected). Machining the part at the bay needs a tool in hand; the robot takes a",
            "tool at the rack and returns it there. Inspecting a machined part needs no tool.",
        ],
        core: workshop_core,
    },
    FamilySpec {
        name: "satellites",
        noun: "satellite",
        resource: "downlink",
        free: "idle",
        busy: "busy",
        acquire: "reserve",
        use_op: "send",
        release: "release",
        mission: ("image", "sent"),
        about: &[
            "Each agent aI is an imaging satellite: point-aI (earth target), cal-aI (f t) and",
            "image-aI (none taken sent). It calibrates, slews to its target, takes an image",
            "(which uses up the calibration), slews back to earth and sends the image; sending",
            "needs a downlink, which the satellite reserves before and releases after.",
        ],
        core: satellites_core,
    },
];

fn var(name: String, values: &[&str], owner: usize) -> Var {
    Var {
        name,
        values: values.iter().map(|s| s.to_string()).collect(),
        owner,
    }
}

fn op(name: String, prec: Vec<Lit>, post: Vec<Lit>, cost: u64) -> Op {
    Op {
        name,
        prec,
        post,
        cost,
        agent: usize::MAX, // set by the caller
    }
}

fn rovers_core(a: &str, rng: &mut Mix) -> Core {
    let pos = format!("pos-{a}");
    let sample = format!("sample-{a}");
    let site = *rng.pick(&["ridge", "crater"]);
    let others: Vec<&str> = ["base", "ridge", "crater"]
        .into_iter()
        .filter(|p| *p != site)
        .collect();
    let tx = *rng.pick(&others);
    let drive = |from: &str, to: &str, cost: u64| {
        op(
            format!("drive[{a},{from},{to}]"),
            vec![lit(&pos, from)],
            vec![lit(&pos, to)],
            cost,
        )
    };
    let ops = vec![
        drive("base", "ridge", rng.range(1, 3)),
        drive("ridge", "crater", rng.range(1, 3)),
        drive("crater", "base", rng.range(1, 3)),
        op(
            format!("sample[{a}]"),
            vec![lit(&pos, site), lit(&sample, "none")],
            vec![lit(&sample, "held")],
            1,
        ),
    ];
    Core {
        vars: vec![
            var(pos.clone(), &["base", "ridge", "crater"], 0),
            var(sample.clone(), &["none", "held", "sent"], 0),
        ],
        ops,
        handle_prec: vec![],
        use_prec: vec![lit(&pos, tx), lit(&sample, "held")],
        use_post: vec![lit(&sample, "sent")],
        use_cost: rng.range(1, 3),
    }
}

fn workshop_core(a: &str, rng: &mut Mix) -> Core {
    let at = format!("at-{a}");
    let part = format!("part-{a}");
    let to_rack = rng.range(1, 3);
    let to_bay = rng.range(1, 3);
    let inspect_at = *rng.pick(&["bay", "rack"]);
    let ops = vec![
        op(
            format!("goto-rack[{a}]"),
            vec![lit(&at, "bay")],
            vec![lit(&at, "rack")],
            to_rack,
        ),
        op(
            format!("goto-bay[{a}]"),
            vec![lit(&at, "rack")],
            vec![lit(&at, "bay")],
            to_bay,
        ),
        op(
            format!("inspect[{a}]"),
            vec![lit(&at, inspect_at), lit(&part, "machined")],
            vec![lit(&part, "inspected")],
            rng.range(1, 2),
        ),
    ];
    Core {
        vars: vec![
            var(at.clone(), &["bay", "rack"], 0),
            var(part.clone(), &["rough", "machined", "inspected"], 0),
        ],
        ops,
        handle_prec: vec![lit(&at, "rack")],
        use_prec: vec![lit(&at, "bay"), lit(&part, "rough")],
        use_post: vec![lit(&part, "machined")],
        use_cost: rng.range(2, 3),
    }
}

fn satellites_core(a: &str, rng: &mut Mix) -> Core {
    let point = format!("point-{a}");
    let cal = format!("cal-{a}");
    let image = format!("image-{a}");
    let to_target = rng.range(1, 3);
    let to_earth = rng.range(1, 3);
    let cal_at = *rng.pick(&["earth", "target"]);
    let ops = vec![
        op(
            format!("slew-to-target[{a}]"),
            vec![lit(&point, "earth")],
            vec![lit(&point, "target")],
            to_target,
        ),
        op(
            format!("slew-to-earth[{a}]"),
            vec![lit(&point, "target")],
            vec![lit(&point, "earth")],
            to_earth,
        ),
        op(
            format!("calibrate[{a}]"),
            vec![lit(&point, cal_at), lit(&cal, "f")],
            vec![lit(&cal, "t")],
            1,
        ),
        op(
            format!("take-image[{a}]"),
            vec![lit(&point, "target"), lit(&cal, "t"), lit(&image, "none")],
            vec![lit(&cal, "f"), lit(&image, "taken")],
            rng.range(1, 2),
        ),
    ];
    Core {
        vars: vec![
            var(point.clone(), &["earth", "target"], 0),
            var(cal.clone(), &["f", "t"], 0),
            var(image.clone(), &["none", "taken", "sent"], 0),
        ],
        ops,
        handle_prec: vec![],
        use_prec: vec![lit(&point, "earth"), lit(&image, "taken")],
        use_post: vec![lit(&image, "sent")],
        use_cost: rng.range(2, 3),
    }
}

/// How an agent holds one resource it may use.
enum Slot {
    /// A holder-valued resource variable: `R=aI` while aI holds it.
    Holder(String),
    /// A binary hub with a private flag: `has-R-aI=t` while aI holds it.
    Flag { hub: String, flag: String },
}

struct Section {
    vars: Vec<Var>,
    ops: Vec<Op>,
}

struct Built {
    domain_name: String,
    sections: Vec<Section>,
    /// The variables operators of more than one agent mention, in declaration order.
    shared: Vec<String>,
    private_ops: usize,
    num_vars: usize,
    num_ops: usize,
}

fn agent_name(i: usize) -> String {
    format!("a{i}")
}

fn build(family: &FamilySpec, agents: usize, coupling: Coupling, seed: u64) -> Built {
    let effective = if agents == 1 {
        Coupling::None
    } else {
        coupling
    };
    let res = family.resource;
    let mut sections = Vec::with_capacity(agents);
    for i in 0..agents {
        let a = agent_name(i);
        let mut rng = Mix::new(seed, family.name, i);
        let core = (family.core)(&a, &mut rng);
        let mut vars = core.vars;
        for v in &mut vars {
            v.owner = i;
        }
        // The resources this agent owns, and the ones it uses.
        let mut slots = Vec::new();
        match effective {
            Coupling::None => {
                let r = format!("{res}-{a}");
                vars.push(var(r.clone(), &[family.free, &a], i));
                slots.push(Slot::Holder(r));
            }
            Coupling::Chain => {
                if i > 0 {
                    slots.push(Slot::Holder(format!("{res}-{}-{a}", agent_name(i - 1))));
                }
                if i + 1 < agents {
                    let b = agent_name(i + 1);
                    let r = format!("{res}-{a}-{b}");
                    vars.push(var(r.clone(), &[family.free, &a, &b], i));
                    slots.push(Slot::Holder(r));
                }
            }
            Coupling::Star => {
                if i == 0 {
                    vars.push(var(res.to_string(), &[family.free, family.busy], 0));
                }
                let flag = format!("has-{res}-{a}");
                vars.push(var(flag.clone(), &["f", "t"], i));
                slots.push(Slot::Flag {
                    hub: res.to_string(),
                    flag,
                });
            }
        }
        let mut ops = core.ops;
        for slot in &slots {
            let (label, held, take, give) = match slot {
                Slot::Holder(r) => (
                    r.clone(),
                    lit(r, &a),
                    (vec![lit(r, family.free)], vec![lit(r, &a)]),
                    vec![lit(r, family.free)],
                ),
                Slot::Flag { hub, flag } => (
                    hub.clone(),
                    lit(flag, "t"),
                    (
                        vec![lit(hub, family.free)],
                        vec![lit(hub, family.busy), lit(flag, "t")],
                    ),
                    vec![lit(hub, family.free), lit(flag, "f")],
                ),
            };
            let mut acquire_prec = core.handle_prec.clone();
            acquire_prec.extend(take.0);
            ops.push(op(
                format!("{}[{a},{label}]", family.acquire),
                acquire_prec,
                take.1,
                1,
            ));
            let mut use_prec = vec![held.clone()];
            use_prec.extend(core.use_prec.iter().cloned());
            ops.push(op(
                format!("{}[{a},{label}]", family.use_op),
                use_prec,
                core.use_post.clone(),
                core.use_cost,
            ));
            let mut release_prec = core.handle_prec.clone();
            release_prec.push(held);
            ops.push(op(
                format!("{}[{a},{label}]", family.release),
                release_prec,
                give,
                0,
            ));
        }
        for o in &mut ops {
            o.agent = i;
        }
        sections.push(Section { vars, ops });
    }

    // Sharing, as SPEC §5 defines it: mentioned by operators of more than one agent.
    let mut mentioned: HashMap<&str, BTreeSet<usize>> = HashMap::new();
    for o in sections.iter().flat_map(|s| &s.ops) {
        for (v, _) in o.prec.iter().chain(&o.post) {
            mentioned.entry(v.as_str()).or_default().insert(o.agent);
        }
    }
    let shared: Vec<String> = sections
        .iter()
        .flat_map(|s| &s.vars)
        .filter(|v| mentioned.get(v.name.as_str()).is_some_and(|a| a.len() > 1))
        .map(|v| v.name.clone())
        .collect();
    let private_ops = sections
        .iter()
        .flat_map(|s| &s.ops)
        .filter(|o| {
            !o.prec
                .iter()
                .chain(&o.post)
                .any(|(v, _)| shared.contains(v))
        })
        .count();
    let num_vars = sections.iter().map(|s| s.vars.len()).sum();
    let num_ops = sections.iter().map(|s| s.ops.len()).sum();
    Built {
        domain_name: format!("{}-{agents}-{coupling}", family.name),
        sections,
        shared,
        private_ops,
        num_vars,
        num_ops,
    }
}

fn render(family: &FamilySpec, b: &Built, agents: usize, coupling: Coupling, seed: u64) -> String {
    let res = family.resource;
    let mut out = String::new();
    let w = &mut out;
    let _ = writeln!(
        w,
        "; {} -- generated by `uplan gen {} --agents {agents} --coupling {coupling} --seed {seed}`.",
        b.domain_name, family.name
    );
    let _ = writeln!(
        w,
        "; A multi-agent {} family for distributed runs (SPEC section 5), not from the paper.",
        family.name
    );
    if agents == 1 {
        let _ = writeln!(w, "; Agent: a0 (one {}).", family.noun);
    } else {
        let _ = writeln!(
            w,
            "; Agents: a0 .. a{} ({agents} {}s).",
            agents - 1,
            family.noun
        );
    }
    for line in family.about {
        let _ = writeln!(w, "; {line}");
    }
    let coupling_text: Vec<String> = match (agents, coupling) {
        (1, Coupling::None) => vec![format!(
            "Coupling none: the single {} has a {res} of its own ({res}-a0); nothing is shared.",
            family.noun
        )],
        (1, _) => vec![
            format!(
                "Coupling {coupling} with one agent: nobody to share with, so the {} has a {res} of",
                family.noun
            ),
            format!("its own ({res}-a0), exactly as with coupling none; nothing is shared."),
        ],
        (_, Coupling::None) => vec![
            format!(
                "Coupling none: every {} aI has a {res} of its own, {res}-aI ({} aI); nothing is",
                family.noun, family.free
            ),
            "shared and the agents are fully independent.".into(),
        ],
        (_, Coupling::Chain) => vec![
            format!(
                "Coupling chain: neighbours aI and aJ = aI+1 share {res}-aI-aJ ({} aI aJ), owned by",
                family.free
            ),
            format!(
                "aI; an inner {} may use either neighbour's {res}. Operators of aJ that write it",
                family.noun
            ),
            "carry an explicit :agent aJ.".into(),
        ],
        (_, Coupling::Star) => vec![
            format!(
                "Coupling star: one {res} ({} {}) owned by a0 is shared by every agent; aI holds it",
                family.free, family.busy
            ),
            format!(
                "while its private flag has-{res}-aI is t. {}[aI,{res}] and {}[aI,{res}] mention",
                family.acquire, family.release
            ),
            format!(
                "the {res}, and those of aI other than a0 carry an explicit :agent aI; {}[aI,{res}]",
                family.use_op
            ),
            "tests only the private flag.".into(),
        ],
    };
    for line in coupling_text {
        let _ = writeln!(w, "; {line}");
    }
    let shared_text = if b.shared.is_empty() {
        "none".to_string()
    } else if b.shared.len() <= 4 {
        b.shared.join(" ")
    } else {
        format!(
            "{} {} ... {}",
            b.shared[0],
            b.shared[1],
            b.shared[b.shared.len() - 1]
        )
    };
    let _ = writeln!(
        w,
        "; Size: {} variables, {} operators ({} private); shared variables ({}): {shared_text}.",
        b.num_vars,
        b.num_ops,
        b.private_ops,
        b.shared.len()
    );
    let _ = writeln!(
        w,
        "; Every variable declares its :agent; an operator without :agent belongs to the owner"
    );
    let _ = writeln!(
        w,
        "; of the variables it writes. The mission of {} aI is {}-aI={}. The seed changes",
        family.noun, family.mission.0, family.mission.1
    );
    let _ = writeln!(
        w,
        "; costs and per-agent choices, never the shape of the domain."
    );
    let _ = writeln!(w);
    let _ = writeln!(w, "(domain {})", b.domain_name);

    let owner: HashMap<&str, usize> = b
        .sections
        .iter()
        .flat_map(|s| &s.vars)
        .map(|v| (v.name.as_str(), v.owner))
        .collect();
    let lits = |ls: &[Lit]| -> String {
        ls.iter()
            .map(|(v, c)| format!("{v}={c}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    for (i, s) in b.sections.iter().enumerate() {
        let a = agent_name(i);
        let _ = writeln!(w);
        let _ = writeln!(w, "; --- {} {a} ---", family.noun);
        for v in &s.vars {
            let _ = writeln!(
                w,
                "(make-var :name {} :values ({}) :agent {})",
                v.name,
                v.values.join(" "),
                agent_name(v.owner)
            );
        }
        for o in &s.ops {
            let _ = write!(w, "(make-op :name {}", o.name);
            if !o.prec.is_empty() {
                let _ = write!(w, " :prec ({})", lits(&o.prec));
            }
            let _ = write!(w, " :post ({}) :cost {}", lits(&o.post), o.cost);
            if o.post.iter().any(|(v, _)| owner[v.as_str()] != o.agent) {
                let _ = write!(w, " :agent {}", agent_name(o.agent));
            }
            let _ = writeln!(w, ")");
        }
    }
    out
}

/// SplitMix64: a tiny generator whose output is fixed forever, so a seed names the same
/// domain in every uplan version (rand's `StdRng` promises no such thing).
struct Mix(u64);

impl Mix {
    /// The stream of agent `agent` in `family`: independent of K and of the coupling.
    fn new(seed: u64, family: &str, agent: usize) -> Mix {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in family.bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        let mut m = Mix(seed);
        let s = m.next() ^ h;
        let mut m = Mix(s ^ (agent as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93));
        m.next();
        m
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `lo..=hi`.
    fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo + 1)
    }

    fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[(self.next() % xs.len() as u64) as usize]
    }
}

#[cfg(test)]
mod tests;
