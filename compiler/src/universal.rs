//! The universal(n) plan: the product of the whole pipeline (paper, Definition 1).
//!
//! "A universal(n) plan is a structure that can be evaluated in linear time to generate an
//! optimal n level plan to reach any set of goals from any current situation if such a plan
//! exists." Here that structure is the compiled [`Dnnf`] together with what is needed to
//! read it: the domain (names, costs), the encoding's variable layout, and the options it
//! was compiled with.

use crate::compile::{compile, compile_with_agents, CompileOptions, CompileStats, Compiled};
use crate::dnnf::Dnnf;
use crate::domain::{Domain, Semantics};
use crate::encode::{encode, Encoding};
use crate::error::{Error, Result};
use crate::eval::Evaluator;
use crate::query::CostModel;
use crate::search::Search;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// A compiled domain, ready to answer queries.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct UniversalPlan {
    pub domain: Domain,
    pub encoding: Encoding,
    pub dnnf: Dnnf,
    pub keep_zero_leaves: bool,
    pub seed: u64,
    pub stats: CompileStats,
}

impl UniversalPlan {
    /// Encode and compile `domain` for `levels` levels. When the domain declares two or
    /// more agents, every other dtree tried is agent-aligned (`compile::tries`).
    pub fn compile(
        domain: Domain,
        levels: u32,
        semantics: Semantics,
        opts: &CompileOptions,
    ) -> Result<UniversalPlan> {
        if levels == 0 {
            return Err(Error::Invalid("-n must be at least 1".into()));
        }
        CostModel::new(&domain, levels)?;
        let encoding = encode(&domain, levels, semantics);
        let Compiled { dnnf, stats, .. } = if domain.agents.len() > 1 {
            let groups = crate::distribute::clause_groups(&domain, &encoding);
            compile_with_agents(&encoding, opts, groups)
        } else {
            compile(&encoding, opts)
        };
        Ok(UniversalPlan {
            domain,
            encoding,
            dnnf,
            keep_zero_leaves: opts.keep_zero_leaves,
            seed: opts.seed,
            stats,
        })
    }

    pub fn levels(&self) -> u32 {
        self.encoding.levels
    }

    pub fn semantics(&self) -> Semantics {
        self.encoding.semantics
    }

    pub fn cost_model(&self) -> CostModel {
        // Checked when the plan was compiled or loaded.
        CostModel::new(&self.domain, self.levels()).expect("cost model checked at construction")
    }

    pub fn evaluator(&self) -> Evaluator<'_> {
        let costs: Vec<u64> = self.domain.operators.iter().map(|o| o.cost).collect();
        Evaluator::new(&self.dnnf, &self.encoding, &costs, self.cost_model())
    }

    /// The online search baseline over the same domain, levels and semantics.
    pub fn search(&self) -> Search<'_> {
        Search::new(
            &self.domain,
            self.levels(),
            self.semantics(),
            self.cost_model(),
        )
    }

    /// The domain's fingerprint, hex (SPEC §3).
    pub fn domain_fingerprint(&self) -> String {
        hex(&self.domain.fingerprint())
    }

    /// A digest of everything that decides an answer: the domain, n, the semantics and
    /// the DNNF itself. Distributed messages carry it (SPEC §5).
    pub fn fingerprint(&self) -> String {
        let mut h = Sha256::new();
        h.update(self.domain.fingerprint());
        h.update(self.levels().to_le_bytes());
        h.update(self.semantics().name());
        let mut bytes = Vec::new();
        ciborium::into_writer(&self.dnnf, &mut bytes).expect("in-memory CBOR");
        h.update(&bytes);
        hex(&h.finalize()[..16])
    }
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
