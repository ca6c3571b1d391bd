//! Caching, the first of the two optimisations the paper takes from Darwiche (2002):
//! `dnnf(N, α)` depends on α only through the values it gives N's *context*, so each
//! dtree node keeps its results by those values.
//!
//! Two things decide what a cache costs. Its key: the values are packed into 64-bit
//! words, each variable in as many bits as its domain needs ([`Packing`]); a boolean
//! context of 190 variables keys by 3 words, not by 190 values. And whether to have a
//! cache at all: a node whose context holds all of its parent's would never find an
//! entry again ([`never_repeated`]).

use crate::dtree::{Dtree, DtreeKind};
use crate::encode::is_subset;
use rustc_hash::FxHashMap as HashMap;

/// How the values of a context pack into 64-bit words: each variable in as many bits as
/// its domain needs, in context order, none split across two words.
#[derive(Clone, Debug)]
pub(crate) struct Packing {
    /// Per context variable, its bit width, in context order.
    bits: Box<[u8]>,
    /// How many words a key takes.
    words: usize,
}

impl Packing {
    pub(crate) fn new(domain_sizes: &[u16], context: &[u32]) -> Packing {
        // UNASSIGNED never occurs in a context value: every context variable is set.
        let bits: Box<[u8]> = context
            .iter()
            .map(|&x| (u16::BITS - (domain_sizes[x as usize].max(2) - 1).leading_zeros()) as u8)
            .collect();
        let words = Self::layout(&bits).last().map_or(1, |&w| w + 1);
        Packing { bits, words }
    }

    /// The word of every variable: the next one when it does not fit in what is left.
    fn layout(bits: &[u8]) -> Vec<usize> {
        let (mut word, mut used) = (0, 0u32);
        bits.iter()
            .map(|&b| {
                if used + b as u32 > 64 {
                    word += 1;
                    used = 0;
                }
                used += b as u32;
                word
            })
            .collect()
    }

    /// α's values on `context`, packed into `out` (cleared first).
    fn pack(&self, context: &[u32], alpha: &[u16], out: &mut Vec<u64>) {
        out.clear();
        let mut word = 0u64;
        let mut used = 0u32;
        for (&x, &b) in context.iter().zip(self.bits.iter()) {
            if used + b as u32 > 64 {
                out.push(word);
                (word, used) = (0, 0);
            }
            word = word << b | alpha[x as usize] as u64;
            used += b as u32;
        }
        out.push(word);
    }

    /// α's values on `context` in one word; only for a packing of one word.
    fn pack_one(&self, context: &[u32], alpha: &[u16]) -> u64 {
        context
            .iter()
            .zip(self.bits.iter())
            .fold(0u64, |k, (&x, &b)| k << b | alpha[x as usize] as u64)
    }

    /// The values that [`Self::pack`] packed into `words`: the tests' proof that no two
    /// values share a key.
    #[cfg(test)]
    fn unpack(&self, words: &[u64]) -> Vec<u16> {
        let layout = Self::layout(&self.bits);
        let mut values = vec![0u16; self.bits.len()];
        // Within a word the first variable sits highest: read each word from its end.
        let mut end = self.bits.len();
        while end > 0 {
            let word_of_end = layout[end - 1];
            let mut w = words[word_of_end];
            let mut i = end;
            while i > 0 && layout[i - 1] == word_of_end {
                let b = self.bits[i - 1];
                values[i - 1] = (w & ((1u64 << b) - 1)) as u16;
                w >>= b;
                i -= 1;
            }
            end = i;
        }
        values
    }
}

/// Values of type `V` by the values α gives one context. A key of one word is that word,
/// and a lookup needs no allocation; a wider one is a boxed slice of words, allocated
/// only to insert (lookups pack into a scratch vector).
pub(crate) enum ContextMap<V> {
    One {
        packing: Packing,
        map: HashMap<u64, V>,
    },
    Many {
        packing: Packing,
        map: HashMap<Box<[u64]>, V>,
    },
}

impl<V: Copy> ContextMap<V> {
    pub(crate) fn new(domain_sizes: &[u16], context: &[u32]) -> Self {
        let packing = Packing::new(domain_sizes, context);
        if packing.words <= 1 {
            ContextMap::One {
                packing,
                map: HashMap::default(),
            }
        } else {
            ContextMap::Many {
                packing,
                map: HashMap::default(),
            }
        }
    }

    /// The value filed under α's values on `context`, or, when there is none, the key to
    /// file one under. A wide key is packed into `scratch` for the lookup and boxed only on
    /// a miss, the box that [`Self::insert`] then keeps. The key is the caller's to hold:
    /// a node keeps it across the compilation of its children, who use the scratch too.
    pub(crate) fn find(
        &self,
        context: &[u32],
        alpha: &[u16],
        scratch: &mut Vec<u64>,
    ) -> Result<V, ContextKey> {
        match self {
            ContextMap::One { packing, map } => {
                let key = packing.pack_one(context, alpha);
                map.get(&key).copied().ok_or(ContextKey::One(key))
            }
            ContextMap::Many { packing, map } => {
                packing.pack(context, alpha, scratch);
                map.get(&scratch[..])
                    .copied()
                    .ok_or_else(|| ContextKey::Many(scratch[..].into()))
            }
        }
    }

    /// File `value` under a key that [`Self::find`] of this map returned.
    pub(crate) fn insert(&mut self, key: ContextKey, value: V) {
        match (self, key) {
            (ContextMap::One { map, .. }, ContextKey::One(key)) => {
                map.insert(key, value);
            }
            (ContextMap::Many { map, .. }, ContextKey::Many(key)) => {
                map.insert(key, value);
            }
            _ => unreachable!("a key of another map's packing"),
        }
    }

    pub(crate) fn len(&self) -> usize {
        match self {
            ContextMap::One { map, .. } => map.len(),
            ContextMap::Many { map, .. } => map.len(),
        }
    }

    /// The same map with its keys always boxed, as those wider than 64 bits are.
    #[cfg(test)]
    pub(crate) fn into_many(self) -> Self {
        match self {
            ContextMap::One { packing, map } => {
                assert!(map.is_empty(), "only an empty map changes its keys");
                ContextMap::Many {
                    packing,
                    map: HashMap::default(),
                }
            }
            many => many,
        }
    }
}

/// The packed values of one context, as a [`ContextMap`] files them.
pub(crate) enum ContextKey {
    One(u64),
    Many(Box<[u64]>),
}

/// The cache of one dtree node: `dnnf(N, α)` by the values α gives N's context.
pub(crate) enum ContextCache {
    /// Not cached: the node is never reached twice under the same context values
    /// ([`never_repeated`]), so a cache would only take memory.
    Never,
    Cached(ContextMap<crate::dnnf::NodeId>),
}

impl ContextCache {
    /// The cache of every dtree node.
    pub(crate) fn for_every_node(domain_sizes: &[u16], dtree: &Dtree) -> Vec<ContextCache> {
        never_repeated(dtree)
            .into_iter()
            .zip(&dtree.nodes)
            .map(|(never, node)| match never {
                true => ContextCache::Never,
                false => ContextCache::Cached(ContextMap::new(domain_sizes, &node.context)),
            })
            .collect()
    }

    pub(crate) fn len(&self) -> usize {
        match self {
            ContextCache::Never => 0,
            ContextCache::Cached(map) => map.len(),
        }
    }
}

/// The dtree nodes whose cache could never hit: those whose context holds all of their
/// parent's *cluster*, the parent's context and separator.
///
/// Why such a cache never hits: the parent P is reached at most once per value of its
/// context (it is cached, or by induction never reached twice), and under one value of
/// its context it reaches a child C once per instance of its separator. When C's context
/// holds both, every call of C comes with context values no earlier call had. In a
/// distributed compile this is common: the variables an agent shares with the rest run
/// down its whole subtree, each node of it keeps them all in its context, and each such
/// node's cache held one entry per separator instance that was never read. For rovers
/// star K = 32, n = 3 (the hub's actions in every spoke's context), leaving them uncached
/// took the distributed compile from 6.8 GB and 66 s to 4.1 GB and 37 s.
pub(crate) fn never_repeated(dtree: &Dtree) -> Vec<bool> {
    let mut never = vec![false; dtree.nodes.len()];
    for parent in &dtree.nodes {
        let DtreeKind::Internal { left, right } = parent.kind else {
            continue;
        };
        let cluster = parent.context.len() + parent.separator.len();
        for c in [left, right] {
            // A child's context lies within its parent's cluster (the dtree's invariant,
            // which the subset tests also check): holding all of it is a question of size.
            let context = &dtree.nodes[c].context;
            never[c] = context.len() == cluster
                && is_subset(&parent.context, context)
                && is_subset(&parent.separator, context);
        }
    }
    never
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNASSIGNED: u16 = u16::MAX;

    /// Every assignment of `context` over `sizes`, as α vectors.
    fn assignments(sizes: &[u16], context: &[u32]) -> Vec<Vec<u16>> {
        let mut out = vec![vec![UNASSIGNED; sizes.len()]];
        for &x in context {
            out = out
                .into_iter()
                .flat_map(|a| {
                    (0..sizes[x as usize]).map(move |v| {
                        let mut a = a.clone();
                        a[x as usize] = v;
                        a
                    })
                })
                .collect();
        }
        out
    }

    /// Insert every α of `all` under its index, check each is found again and that the
    /// entries give back the values.
    fn round_trip(c: &mut ContextMap<u32>, context: &[u32], all: &[Vec<u16>]) {
        let mut scratch = Vec::new();
        for (i, a) in all.iter().enumerate() {
            match c.find(context, a, &mut scratch) {
                Ok(v) => panic!("a collision at {a:?}: {v}"),
                Err(key) => c.insert(key, i as u32),
            }
        }
        for (i, a) in all.iter().enumerate() {
            assert_eq!(c.find(context, a, &mut scratch).ok(), Some(i as u32));
        }
        assert_eq!(c.len(), all.len());
    }

    #[test]
    fn context_keys_tell_every_instance_apart() {
        // Domain sizes 2, 3, 4, 5 need 1, 2, 2, 3 bits; a context of them packs.
        let sizes = [2, 3, 4, 5, 7];
        let context = [0, 1, 2, 3, 4];
        let mut c = ContextMap::new(&sizes, &context);
        assert!(matches!(c, ContextMap::One { .. }));
        let all = assignments(&sizes, &context);
        round_trip(&mut c, &context, &all);
        assert_eq!(c.len(), 2 * 3 * 4 * 5 * 7);
        let packing = Packing::new(&sizes, &context);
        let mut words = Vec::new();
        for a in &all {
            packing.pack(&context, a, &mut words);
            assert_eq!(
                words,
                [packing.pack_one(&context, a)],
                "one word, either way"
            );
            assert_eq!(packing.unpack(&words), context.map(|x| a[x as usize]));
        }
    }

    #[test]
    fn a_context_wider_than_64_bits_packs_into_several_words() {
        // 30 ternary variables, 2 bits each, then 7 booleans: 67 bits. The ternaries and
        // 4 booleans fill the first word (64 bits); the other 3 booleans take a second.
        let mut sizes = vec![3u16; 30];
        sizes.extend([2u16; 7]);
        let context: Vec<u32> = (0..37).collect();
        let packing = Packing::new(&sizes, &context);
        assert_eq!(packing.words, 2);
        let mut c = ContextMap::new(&sizes, &context);
        assert!(matches!(c, ContextMap::Many { .. }));
        // Every value of the last ternary and of the booleans, the rest fixed to a pattern
        // that differs at every position.
        let all: Vec<Vec<u16>> = assignments(&sizes, &[29, 30, 31, 32, 33, 34, 35, 36])
            .into_iter()
            .map(|mut a| {
                for (x, v) in a.iter_mut().enumerate().take(29) {
                    *v = (x % 3) as u16;
                }
                a
            })
            .collect();
        round_trip(&mut c, &context, &all);
        assert_eq!(c.len(), 3 * 128);
        let mut words = Vec::new();
        for a in &all {
            packing.pack(&context, a, &mut words);
            assert_eq!(words.len(), 2);
            assert_eq!(&packing.unpack(&words), a, "unpacked");
        }
    }

    #[test]
    fn a_wide_domain_takes_its_own_bits() {
        // 5 variables of 65 535 values (16 bits each) need two words, 4 and 1.
        let sizes = [u16::MAX; 5];
        let context = [0, 1, 2, 3, 4];
        let packing = Packing::new(&sizes, &context);
        assert_eq!(packing.words, 2);
        let a = vec![65534, 1, 40000, 7, 65533];
        let mut words = Vec::new();
        packing.pack(&context, &a, &mut words);
        assert_eq!(words.len(), 2);
        assert_eq!(packing.unpack(&words), a);
    }

    #[test]
    fn an_empty_context_keys_by_one_word() {
        let mut c: ContextMap<u32> = ContextMap::new(&[2, 2], &[]);
        let mut scratch = Vec::new();
        let Err(key) = c.find(&[], &[0, 1], &mut scratch) else {
            panic!("found in an empty map");
        };
        c.insert(key, 9);
        assert_eq!(c.find(&[], &[1, 0], &mut scratch).ok(), Some(9));
        assert_eq!(c.len(), 1);
    }
}
