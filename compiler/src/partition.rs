//! Hypergraph min-cut bisection, the partitioner behind the dtree (paper, *CNF to DNNF*).
//!
//! The paper maps the CNF to a hypergraph whose vertices are the clauses and whose
//! hyperedges (nets) are the variables: a net connects every clause that mentions its
//! variable. Cutting the vertices in two, a net with pins on both sides is a variable both
//! halves share, and so a variable the compiler must condition on. Minimising the weight of
//! the cut nets therefore minimises the separators the compiler enumerates.
//!
//! The paper used Wagner and Klimmek's probabilistic min-cut. This module uses the
//! standard balanced alternative: random balanced starts refined by
//! Fiduccia–Mattheyses (FM) passes, keeping the best of several restarts. FM moves one
//! vertex at a time, always the unlocked vertex whose move most reduces the cut (negative
//! gains allowed, to climb out of local minima), locks it, and at the end of a pass rolls
//! back to the best prefix of moves. Gains are kept exact by the classic per-net update
//! rules, so a pass costs time linear in the number of pins.
//!
//! Vertices can be *fixed* to a side. The agent-aligned compilation uses this to keep an
//! agent's clauses on its side of the top cuts.

use rand::seq::SliceRandom;
use rand::Rng;
use std::collections::BinaryHeap;

/// A hypergraph: `nets[e]` lists the vertices (pins) of net `e`, which weighs `weights[e]`.
#[derive(Clone, Debug, Default)]
pub struct Hypergraph {
    pub num_vertices: usize,
    pub nets: Vec<Vec<u32>>,
    pub weights: Vec<u32>,
}

/// How hard to search for a good bisection.
#[derive(Clone, Copy, Debug)]
pub struct BisectOptions {
    /// Random starts; the best refined cut wins.
    pub restarts: usize,
    /// Each side holds at least `(1 - imbalance) / 2` of the vertices.
    pub imbalance: f64,
}

impl Default for BisectOptions {
    fn default() -> Self {
        BisectOptions {
            restarts: 4,
            imbalance: 0.2,
        }
    }
}

/// The weight of the nets cut by `side`.
pub fn cut_weight(h: &Hypergraph, side: &[bool]) -> u64 {
    h.nets
        .iter()
        .zip(&h.weights)
        .filter(|(pins, _)| {
            let first = side[pins[0] as usize];
            pins.iter().any(|&p| side[p as usize] != first)
        })
        .map(|(_, &w)| w as u64)
        .sum()
}

/// Split the vertices in two balanced halves with a small cut. `fixed[v]` pins vertex `v`
/// to a side. Each of `orders` is a key for one more start that splits the free vertices
/// at its median (the dtree passes the clauses' place in plan time and in the variable
/// order: a cut between levels shares one level of state variables, a cut between
/// loosely coupled subsystems shares their few common ones). Returns the side of every
/// vertex (`false` = left).
pub fn bisect(
    h: &Hypergraph,
    fixed: &[Option<bool>],
    orders: &[&[u32]],
    opts: BisectOptions,
    rng: &mut impl Rng,
) -> Vec<bool> {
    let n = h.num_vertices;
    assert!(n >= 2, "bisect needs two vertices");
    let adj = adjacency(h);
    let min_size = min_side(n, opts.imbalance);
    let fixed_left = fixed.iter().filter(|f| **f == Some(false)).count();
    let mut best: Option<(u64, Vec<bool>)> = None;
    let free: Vec<usize> = (0..n).filter(|&v| fixed[v].is_none()).collect();
    let starts = opts.restarts.max(1) + orders.len();
    for restart in 0..starts {
        // Random balanced starts leave nearly every net cut, and FM cannot climb out of
        // that when nets are large: a single move then never uncuts anything. So most
        // starts grow a region greedily from a random vertex instead (Karypis and Kumar's
        // greedy graph growing): it begins compact, and FM polishes it.
        let mut side: Vec<bool>;
        let mut fm;
        if let Some(key) = orders.get(restart) {
            let mut by_key = free.clone();
            by_key.shuffle(rng);
            by_key.sort_by_key(|&v| key[v]);
            side = (0..n).map(|v| fixed[v].unwrap_or(true)).collect();
            for &v in by_key.iter().take((n / 2).saturating_sub(fixed_left)) {
                side[v] = false;
            }
            fm = Fm::new(h, &adj, fixed, &side, min_size, random_ties(n, rng));
        } else if restart % 4 == 3 || free.is_empty() {
            side = initial_sides(n, fixed, fixed_left, rng);
            fm = Fm::new(h, &adj, fixed, &side, min_size, random_ties(n, rng));
        } else {
            side = (0..n).map(|v| fixed[v].unwrap_or(true)).collect();
            fm = Fm::new(h, &adj, fixed, &side, 0, random_ties(n, rng));
            let seed = free[rng.gen_range(0..free.len())];
            fm.grow(&mut side, seed, n / 2);
            fm.min_size = min_size;
            fm.reset(&side);
        }
        fm.refine(&mut side);
        let cut = cut_weight(h, &side);
        if best.as_ref().is_none_or(|(c, _)| cut < *c) {
            best = Some((cut, side));
        }
    }
    best.unwrap().1
}

/// FM passes from a given split, `side`, with ties broken by vertex order: no randomness,
/// so a caller can try one more start of its own choosing and keep the better cut.
pub fn refine(h: &Hypergraph, fixed: &[Option<bool>], side: &[bool], imbalance: f64) -> Vec<bool> {
    let n = h.num_vertices;
    let adj = adjacency(h);
    let ties = (0..n as u32).rev().collect();
    let mut side = side.to_vec();
    Fm::new(h, &adj, fixed, &side, min_side(n, imbalance), ties).refine(&mut side);
    side
}

/// The nets of each vertex.
fn adjacency(h: &Hypergraph) -> Vec<Vec<u32>> {
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); h.num_vertices];
    for (e, pins) in h.nets.iter().enumerate() {
        for &p in pins {
            adj[p as usize].push(e as u32);
        }
    }
    adj
}

/// The fewest vertices a side may keep: `(1 - imbalance) / 2` of them, at least one.
fn min_side(n: usize, imbalance: f64) -> usize {
    (((1.0 - imbalance) / 2.0) * n as f64).floor().max(1.0) as usize
}

/// Random priorities among equal gains, one per vertex.
fn random_ties(n: usize, rng: &mut impl Rng) -> Vec<u32> {
    (0..n).map(|_| rng.gen()).collect()
}

/// A random balanced split that respects the fixed vertices.
fn initial_sides(
    n: usize,
    fixed: &[Option<bool>],
    fixed_left: usize,
    rng: &mut impl Rng,
) -> Vec<bool> {
    let mut side: Vec<bool> = (0..n).map(|v| fixed[v].unwrap_or(false)).collect();
    let mut free: Vec<usize> = (0..n).filter(|&v| fixed[v].is_none()).collect();
    free.shuffle(rng);
    let target_left = (n / 2).saturating_sub(fixed_left);
    for (k, v) in free.into_iter().enumerate() {
        side[v] = k >= target_left;
    }
    // Guarantee two non-empty sides even when everything free went one way.
    if !side.iter().any(|&s| s) || side.iter().all(|&s| s) {
        if let Some(v) = (0..n).find(|&v| fixed[v].is_none()) {
            side[v] = !side[v];
        }
    }
    side
}

/// State of Fiduccia–Mattheyses refinement.
struct Fm<'a> {
    h: &'a Hypergraph,
    adj: &'a [Vec<u32>],
    fixed: &'a [Option<bool>],
    /// Pins of each net on the left (0) and right (1).
    count: Vec<[u32; 2]>,
    gain: Vec<i64>,
    locked: Vec<bool>,
    size: [usize; 2],
    min_size: usize,
    /// Random priorities break ties between equal gains.
    tiebreak: Vec<u32>,
    heaps: [BinaryHeap<(i64, u32, u32)>; 2],
}

impl<'a> Fm<'a> {
    fn new(
        h: &'a Hypergraph,
        adj: &'a [Vec<u32>],
        fixed: &'a [Option<bool>],
        side: &[bool],
        min_size: usize,
        tiebreak: Vec<u32>,
    ) -> Self {
        let n = h.num_vertices;
        let mut fm = Fm {
            h,
            adj,
            fixed,
            count: vec![[0, 0]; h.nets.len()],
            gain: vec![0; n],
            locked: vec![false; n],
            size: [0, 0],
            min_size,
            tiebreak,
            heaps: [BinaryHeap::new(), BinaryHeap::new()],
        };
        fm.reset(side);
        fm
    }

    fn reset(&mut self, side: &[bool]) {
        for c in &mut self.count {
            *c = [0, 0];
        }
        for (e, pins) in self.h.nets.iter().enumerate() {
            for &p in pins {
                self.count[e][side[p as usize] as usize] += 1;
            }
        }
        self.size = [0, 0];
        for &s in side {
            self.size[s as usize] += 1;
        }
        for heap in &mut self.heaps {
            heap.clear();
        }
        for (v, &s) in side.iter().enumerate() {
            self.locked[v] = self.fixed[v].is_some();
            let from = s as usize;
            let mut g = 0i64;
            for &e in &self.adj[v] {
                let w = self.h.weights[e as usize] as i64;
                let c = self.count[e as usize];
                if c[from] == 1 && c[1 - from] > 0 {
                    g += w;
                } else if c[1 - from] == 0 && c[from] > 1 {
                    g -= w;
                }
            }
            self.gain[v] = g;
            if !self.locked[v] {
                self.heaps[from].push((g, self.tiebreak[v], v as u32));
            }
        }
    }

    /// The best movable vertex, or none when no move keeps the balance.
    fn pick(&mut self, side: &[bool]) -> Option<usize> {
        let mut best: Option<(i64, u32, usize)> = None;
        for from in 0..2 {
            if self.size[from] <= self.min_size {
                continue;
            }
            let heap = &mut self.heaps[from];
            while let Some(&(g, t, v)) = heap.peek() {
                let v = v as usize;
                if self.locked[v] || side[v] as usize != from || self.gain[v] != g {
                    heap.pop();
                    continue;
                }
                if best.is_none_or(|(bg, bt, _)| (g, t) > (bg, bt)) {
                    best = Some((g, t, v));
                }
                break;
            }
        }
        best.map(|(_, _, v)| v)
    }

    fn bump(&mut self, u: usize, side: &[bool], delta: i64) {
        if self.locked[u] || delta == 0 {
            return;
        }
        self.gain[u] += delta;
        self.heaps[side[u] as usize].push((self.gain[u], self.tiebreak[u], u as u32));
    }

    /// Grow the left side from `seed` to `target` vertices, always taking the right-side
    /// vertex whose move costs least.
    fn grow(&mut self, side: &mut [bool], seed: usize, target: usize) {
        if self.size[0] < target && side[seed] && !self.locked[seed] {
            self.apply(seed, side);
        }
        while self.size[0] < target {
            let heap = &mut self.heaps[1];
            let Some((g, _, v)) = heap.pop() else { break };
            let v = v as usize;
            if self.locked[v] || !side[v] || self.gain[v] != g {
                continue;
            }
            self.apply(v, side);
        }
    }

    /// Move `v` to the other side, updating gains by the FM rules.
    fn apply(&mut self, v: usize, side: &mut [bool]) {
        let from = side[v] as usize;
        let to = 1 - from;
        self.locked[v] = true;
        for &e in &self.adj[v] {
            let e = e as usize;
            let w = self.h.weights[e] as i64;
            let pins = &self.h.nets[e];
            // Before the move: a net wholly on `from` becomes cut, so every other pin gains;
            // a net with one pin on `to` loses that pin's chance to uncut it.
            if self.count[e][to] == 0 {
                for &u in pins {
                    self.bump(u as usize, side, w);
                }
            } else if self.count[e][to] == 1 {
                if let Some(&u) = pins.iter().find(|&&u| side[u as usize] as usize == to) {
                    self.bump(u as usize, side, -w);
                }
            }
            self.count[e][from] -= 1;
            self.count[e][to] += 1;
            // After the move: a net now wholly on `to` can no longer be uncut by moving its
            // pins; a net with one pin left on `from` can be uncut by moving that pin.
            if self.count[e][from] == 0 {
                for &u in pins {
                    if u as usize != v {
                        self.bump(u as usize, side, -w);
                    }
                }
            } else if self.count[e][from] == 1 {
                if let Some(&u) = pins
                    .iter()
                    .find(|&&u| u as usize != v && side[u as usize] as usize == from)
                {
                    self.bump(u as usize, side, w);
                }
            }
        }
        side[v] = to == 1;
        self.size[from] -= 1;
        self.size[to] += 1;
        self.gain[v] = -self.gain[v];
    }

    fn refine(&mut self, side: &mut [bool]) {
        for _pass in 0..12 {
            let mut moves: Vec<usize> = Vec::new();
            let mut total = 0i64;
            let mut best = 0i64;
            let mut best_len = 0;
            while let Some(v) = self.pick(side) {
                total += self.gain[v];
                self.apply(v, side);
                moves.push(v);
                if total > best {
                    best = total;
                    best_len = moves.len();
                }
                // Long runs of non-improving moves rarely pay off; stop the pass early.
                if moves.len() > best_len + 64 + side.len() / 4 {
                    break;
                }
            }
            for &v in &moves[best_len..] {
                side[v] = !side[v];
            }
            if best <= 0 {
                break;
            }
            self.reset(side);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    /// Two cliques of 8 vertices joined by one net: the min balanced cut is that net.
    fn two_clusters() -> Hypergraph {
        let mut nets = Vec::new();
        for base in [0u32, 8] {
            for a in 0..8 {
                for b in a + 1..8 {
                    nets.push(vec![base + a, base + b]);
                }
            }
        }
        nets.push(vec![3, 12]);
        let weights = vec![1; nets.len()];
        Hypergraph {
            num_vertices: 16,
            nets,
            weights,
        }
    }

    #[test]
    fn finds_the_obvious_cut() {
        let h = two_clusters();
        let mut rng = StdRng::seed_from_u64(7);
        let side = bisect(&h, &[None; 16], &[], BisectOptions::default(), &mut rng);
        assert_eq!(cut_weight(&h, &side), 1);
        assert!((0..8).all(|v| side[v] == side[0]));
    }

    #[test]
    fn respects_fixed_vertices_and_balance() {
        let h = two_clusters();
        let mut fixed = vec![None; 16];
        fixed[0] = Some(true);
        fixed[15] = Some(true);
        let mut rng = StdRng::seed_from_u64(1);
        let side = bisect(&h, &fixed, &[], BisectOptions::default(), &mut rng);
        assert!(side[0] && side[15]);
        let right = side.iter().filter(|&&s| s).count();
        assert!((6..=10).contains(&right), "unbalanced: {right}");
    }

    #[test]
    fn fm_gains_stay_exact() {
        // Random hypergraphs: after every move the incremental gains equal recomputed ones.
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..50 {
            let n = rng.gen_range(2..30);
            let nets: Vec<Vec<u32>> = (0..rng.gen_range(1..40))
                .map(|_| {
                    let mut pins: Vec<u32> = (0..rng.gen_range(2..6))
                        .map(|_| rng.gen_range(0..n))
                        .collect();
                    pins.sort();
                    pins.dedup();
                    pins
                })
                .filter(|p| p.len() >= 2)
                .collect();
            let weights = nets.iter().map(|_| rng.gen_range(1..5)).collect();
            let h = Hypergraph {
                num_vertices: n as usize,
                nets,
                weights,
            };
            let adj = adjacency(&h);
            let fixed = vec![None; h.num_vertices];
            let mut side: Vec<bool> = (0..h.num_vertices).map(|_| rng.gen()).collect();
            let mut fm = Fm::new(
                &h,
                &adj,
                &fixed,
                &side,
                0,
                random_ties(h.num_vertices, &mut rng),
            );
            for _ in 0..h.num_vertices {
                let v = rng.gen_range(0..h.num_vertices);
                if fm.locked[v] {
                    continue;
                }
                let before = cut_weight(&h, &side) as i64;
                let g = fm.gain[v];
                fm.apply(v, &mut side);
                assert_eq!(before - cut_weight(&h, &side) as i64, g);
                // Unlocked gains must match a fresh computation.
                let fresh = Fm::new(
                    &h,
                    &adj,
                    &fixed,
                    &side,
                    0,
                    random_ties(h.num_vertices, &mut rng),
                );
                for u in 0..h.num_vertices {
                    if !fm.locked[u] {
                        assert_eq!(fm.gain[u], fresh.gain[u]);
                    }
                }
            }
        }
    }
}
