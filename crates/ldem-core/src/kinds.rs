//! Node kinds: the bars' ends described per node by templates that the nodes share, and the
//! bars' entries in one byte.
//!
//! The bars are sorted by their first end, so the bars of node `i` as first end are
//! `bar_start[i]..bar_start[i + 1]`, in increasing order of their second ends `j`. On a
//! lattice of modules most nodes have the same list of offsets `j - i` as many others (the
//! interior corner nodes of a box one list, the centre nodes another, the faces, edges and
//! corners of the body a few more): such a list is a *kind*. A node holds the 2-byte index of
//! its kind, and the vector kernels rebuild each chunk's ends from the kinds into a buffer in
//! the L1 cache rather than read 8 bytes per bar from memory; with at most 256 entries in the
//! table of constants, they read each bar's entry from a 1-byte copy of `Model::class`
//! rather than the 4-byte one. A step then streams 2 bytes per node and 2 per bar (the entry
//! and the flag `own_state`) in place of 13 per bar (`docs/performance.md`, "Compact
//! streams"). With more entries (random fields, moved nodes: about one per bar) the ends
//! are still rebuilt and the entries read from `Model::class`: 5 bytes per bar in place of
//! 13. The ends and entries are those of the model, bit for bit, so no result changes.

use crate::model::BitsHasher;
use rayon::prelude::*;
use std::collections::HashMap;
use std::hash::BuildHasherDefault;

/// The most bars of one node (as first end) a kind holds: 7 on the Nayfeh-Hefzy lattice
/// (three edges and four diagonals from a corner node, fewer at the body's faces; a centre
/// node's four diagonals to the corners above it). A node with more leaves the lattice without
/// kinds.
pub(crate) const KIND_BARS: usize = 8;

/// The kinds of a lattice's nodes ([`NodeKinds::new`]).
#[derive(Clone, Debug)]
pub(crate) struct NodeKinds {
    /// Per node, its kind.
    pub(crate) kind: Vec<u16>,
    /// Per kind, its bars' `[0, j - i]` in their order, then `[0, 0]` up to [`KIND_BARS`]:
    /// a bar's ends are its node `i` added to both.
    pub(crate) offsets: Vec<[[u32; 2]; KIND_BARS]>,
    /// Per kind, its bar count.
    pub(crate) len: Vec<u8>,
    /// `Model::class` in one byte per bar where the table has at most 256 entries; `None`
    /// where it has more (the kernels then read `Model::class`, or, where [`NodeKinds::own`],
    /// nothing).
    pub(crate) class: Option<Vec<u8>>,
    /// Where `class` is `None`: whether every bar's entry is its own index (`Model::class[b]
    /// == b`, as with random fields or moved nodes, where no two bars have the same constants
    /// and the table lists them in bar order). The kernels then give each chunk its bars'
    /// indices as their entries, written into a buffer in the L1 cache, rather than read 4
    /// bytes per bar from memory: the same entries.
    pub(crate) own: bool,
}

impl NodeKinds {
    /// The kinds of the nodes of bars `ends` (sorted by their first end, every second end
    /// above its first) with entries `class`, the bars of node `i` being
    /// `bar_start[i]..bar_start[i + 1]`, and the entries' 1-byte copy where no entry is above
    /// 255; `None` when a node has more than [`KIND_BARS`] bars, or the nodes have more than
    /// 65,536 kinds (a kind is a `u16`).
    pub(crate) fn new(ends: &[[u32; 2]], class: &[u32], bar_start: &[u32]) -> Option<NodeKinds> {
        Self::in_slabs(ends, class, bar_start, 1 << 16)
    }

    /// [`NodeKinds::new`] with the nodes in slabs of `slab` (any length gives the same kinds,
    /// numbered the same).
    fn in_slabs(
        ends: &[[u32; 2]],
        class: &[u32],
        bar_start: &[u32],
        slab: usize,
    ) -> Option<NodeKinds> {
        // In parallel (most of the time of both is the first writes to new pages): the entries
        // in a byte each, and the nodes' kinds slab by slab, each slab numbering its own
        // kinds in the order they first appear; the slabs' kinds are then numbered in slab
        // order, which is their order of first appearance over all the nodes, as one pass in
        // node order would number them.
        let slab = slab.max(1);
        // Both streamed by every step: advised huge pages before their first writes
        // (`crate::pages`).
        let class8 = if class.par_iter().all(|&c| c <= u32::from(u8::MAX)) {
            let mut class8 = vec![0u8; class.len()];
            crate::pages::advise(&class8);
            class8
                .par_chunks_mut(slab)
                .zip(class.par_chunks(slab))
                .for_each(|(o, c)| {
                    for (o, &c) in o.iter_mut().zip(c) {
                        // At most 255 (tested above).
                        *o = c as u8;
                    }
                });
            Some(class8)
        } else {
            None
        };
        let own = class8.is_none() && class.par_iter().enumerate().all(|(b, &c)| c as usize == b);
        let nn = bar_start.len().saturating_sub(1);
        let mut kind = vec![0u16; nn];
        crate::pages::advise(&kind);
        let slabs: Vec<Vec<Key>> = kind
            .par_chunks_mut(slab)
            .enumerate()
            .map(|(s, out)| slab_kinds(ends, bar_start, s * slab, out))
            .collect::<Option<_>>()?;
        let mut all = Kinds::default();
        // Per slab, its kinds' numbers among all.
        let global: Vec<Vec<u16>> = slabs
            .iter()
            .map(|keys| keys.iter().map(|&key| all.number(key)).collect())
            .collect::<Option<_>>()?;
        kind.par_chunks_mut(slab).zip(&global).for_each(|(out, g)| {
            for k in out {
                *k = g[*k as usize];
            }
        });
        Some(NodeKinds {
            kind,
            offsets: all.keys.iter().map(|k| k.0).collect(),
            len: all.keys.iter().map(|k| k.1).collect(),
            class: class8,
            own,
        })
    }

    /// How many kinds there are.
    #[cfg(test)]
    pub(crate) fn count(&self) -> usize {
        self.len.len()
    }

    /// The ends of the bars of nodes `from..to`, in order (the plain form of the vector
    /// kernels' rebuilding).
    #[cfg(test)]
    pub(crate) fn ends(&self, from: usize, to: usize) -> Vec<[u32; 2]> {
        let mut ends = Vec::new();
        for i in from..to {
            let k = self.kind[i] as usize;
            let i = i as u32;
            ends.extend(
                self.offsets[k][..self.len[k] as usize]
                    .iter()
                    .map(|&[_, d]| [i, i + d]),
            );
        }
        ends
    }
}

/// The flag of a constrained node in [`NodeClasses::class`].
pub(crate) const CONSTRAINED: u8 = 0x80;

/// The most classes of [`NodeClasses`]: the class is the low 7 bits of a node's byte.
const NODE_CLASSES: usize = CONSTRAINED as usize;

/// The node update's constants, `dt / m` and `m`, in one byte per node: a lattice's nodes
/// have a few distinct masses (the interior corners and centres, the faces, edges and
/// corners of the body), so each node holds the index of its pair in a table and whether it
/// is constrained. The vector kernels' node update then streams 1 byte per node in place of
/// `dt / m`, the mass and the constraint's index (8 + 8 + 4 bytes; `docs/performance.md`,
/// "Compact streams"). The pairs are the solver's, bit for bit, so no result changes.
#[derive(Clone, Debug)]
pub(crate) struct NodeClasses {
    /// Per node, the index of its `(dt / m, m)` in `table`, [`CONSTRAINED`] added for a
    /// constrained node.
    pub(crate) class: Vec<u8>,
    /// Per class, `(dt / m, m)`.
    pub(crate) table: Vec<[f64; 2]>,
}

impl NodeClasses {
    /// The classes of nodes with `dt / m` `dt_over_m` and masses `mass`, a node `i` being
    /// constrained where `constrained(i)`; `None` when the nodes have more than 128 distinct
    /// pairs.
    pub(crate) fn new(
        dt_over_m: &[f64],
        mass: &[f64],
        constrained: &(impl Fn(usize) -> bool + Sync),
    ) -> Option<NodeClasses> {
        Self::in_slabs(dt_over_m, mass, constrained, 1 << 16)
    }

    /// [`NodeClasses::new`] with the nodes in slabs of `slab` (any length gives the same
    /// classes, numbered the same: in the order they first appear, as for the kinds).
    fn in_slabs(
        dt_over_m: &[f64],
        mass: &[f64],
        constrained: &(impl Fn(usize) -> bool + Sync),
        slab: usize,
    ) -> Option<NodeClasses> {
        assert_eq!(dt_over_m.len(), mass.len(), "one dt / m per node");
        let slab = slab.max(1);
        let mut class = vec![0u8; mass.len()];
        // Streamed by every step: advised huge pages before its first writes (`crate::pages`).
        crate::pages::advise(&class);
        let slabs: Vec<Vec<[u64; 2]>> = class
            .par_chunks_mut(slab)
            .enumerate()
            .map(|(s, out)| {
                let mut keys: Vec<[u64; 2]> = Vec::new();
                let mut last = usize::MAX;
                for (n, o) in out.iter_mut().enumerate() {
                    let i = s * slab + n;
                    let key = [dt_over_m[i].to_bits(), mass[i].to_bits()];
                    // Most nodes have their row neighbour's pair: compared first.
                    let k = if keys.get(last) == Some(&key) {
                        last
                    } else if let Some(k) = keys.iter().position(|&q| q == key) {
                        k
                    } else {
                        if keys.len() == NODE_CLASSES {
                            return None;
                        }
                        keys.push(key);
                        keys.len() - 1
                    };
                    last = k;
                    *o = k as u8;
                }
                Some(keys)
            })
            .collect::<Option<_>>()?;
        // Per slab, its classes' numbers among all, in slab order.
        let mut all: Vec<[u64; 2]> = Vec::new();
        let mut global = Vec::with_capacity(slabs.len());
        for keys in &slabs {
            let mut g = Vec::with_capacity(keys.len());
            for key in keys {
                let k = match all.iter().position(|q| q == key) {
                    Some(k) => k,
                    None if all.len() < NODE_CLASSES => {
                        all.push(*key);
                        all.len() - 1
                    }
                    None => return None,
                };
                g.push(k as u8);
            }
            global.push(g);
        }
        class
            .par_chunks_mut(slab)
            .zip(&global)
            .enumerate()
            .for_each(|(s, (out, g))| {
                for (n, c) in out.iter_mut().enumerate() {
                    *c = g[*c as usize]
                        | if constrained(s * slab + n) {
                            CONSTRAINED
                        } else {
                            0
                        };
                }
            });
        Some(NodeClasses {
            class,
            table: all
                .iter()
                .map(|&[h, m]| [f64::from_bits(h), f64::from_bits(m)])
                .collect(),
        })
    }
}

/// A kind's key: its bars' `[0, j - i]` (then `[0, 0]`) and its bar count.
type Key = ([[u32; 2]; KIND_BARS], u8);

/// Kinds numbered in the order they are first met.
#[derive(Default)]
struct Kinds {
    index: HashMap<Key, u16, BuildHasherDefault<BitsHasher>>,
    /// Per number, its kind.
    keys: Vec<Key>,
}

impl Kinds {
    /// The number of `key`, a new one if it is new; `None` past 65,536 kinds.
    fn number(&mut self, key: Key) -> Option<u16> {
        if let Some(&k) = self.index.get(&key) {
            return Some(k);
        }
        let k = u16::try_from(self.keys.len()).ok()?;
        self.index.insert(key, k);
        self.keys.push(key);
        Some(k)
    }
}

/// The kinds of a slab of nodes, `from..from + out.len()`, in the order they first appear in
/// it, each node's number among them into `out`; `None` when a node has more than
/// [`KIND_BARS`] bars or the slab more than 65,536 kinds.
fn slab_kinds(
    ends: &[[u32; 2]],
    bar_start: &[u32],
    from: usize,
    out: &mut [u16],
) -> Option<Vec<Key>> {
    let mut kinds = Kinds::default();
    let mut last: Option<u16> = None;
    for (n, o) in out.iter_mut().enumerate() {
        let i = from + n;
        let (a, b) = (bar_start[i] as usize, bar_start[i + 1] as usize);
        if b - a > KIND_BARS {
            return None;
        }
        let mut t = [[0u32; 2]; KIND_BARS];
        for (t, e) in t.iter_mut().zip(&ends[a..b]) {
            *t = [0, e[1] - e[0]];
        }
        let key = (t, (b - a) as u8);
        // Most nodes have their row neighbour's kind: compared first, without a hash.
        if let Some(k) = last
            && kinds.keys[k as usize] == key
        {
            *o = k;
            continue;
        }
        let k = kinds.number(key)?;
        *o = k;
        last = Some(k);
    }
    Some(kinds.keys)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::BoxSpec;
    use crate::material::paper_material_1;
    use crate::model::{BarFields, Model};
    use crate::solver::bar_start;

    /// A homogeneous 6 x 4 x 5 box of material 1.
    fn small_box() -> Model {
        let lattice = BoxSpec {
            modules: [6, 4, 5],
            module_size: 0.01,
        }
        .generate();
        Model::new(&lattice, &paper_material_1(), &BarFields::default())
    }

    /// The kinds give back the model's ends and entries, bit for bit, over any node range.
    #[test]
    fn kinds_rebuild_every_bar() {
        let model = small_box();
        let nn = model.node_count();
        let starts = bar_start(&model.ends, nn);
        let kinds = NodeKinds::new(&model.ends, &model.class, &starts).expect("a box has kinds");
        // A box's nodes have far fewer kinds than nodes (the interior corners share one, the
        // centres another): a wrong key (one kind per node) would fail this.
        assert!(
            kinds.count() * 4 < nn,
            "{} kinds of {nn} nodes",
            kinds.count()
        );
        assert_eq!(kinds.ends(0, nn), model.ends);
        let (a, b) = (nn / 3, 2 * nn / 3);
        assert_eq!(
            kinds.ends(a, b),
            model.ends[starts[a] as usize..starts[b] as usize]
        );
        let class: Vec<u32> = kinds
            .class
            .as_ref()
            .expect("a homogeneous box has few entries")
            .iter()
            .map(|&c| c as u32)
            .collect();
        assert_eq!(class, model.class);
        // Made in slabs of any length (7 nodes, and the whole lattice as one), the kinds and
        // their numbers are the same.
        let whole = NodeKinds::in_slabs(&model.ends, &model.class, &starts, usize::MAX).unwrap();
        let small = NodeKinds::in_slabs(&model.ends, &model.class, &starts, 7).unwrap();
        assert_eq!(
            (&small.kind, &small.offsets, &small.len, &small.class),
            (&whole.kind, &whole.offsets, &whole.len, &whole.class)
        );
        assert_eq!(kinds.kind, whole.kind);
    }

    /// A table of more than 256 entries (a modulus per bar) leaves the kinds, which rebuild
    /// every bar's ends as before, without the 1-byte entries.
    #[test]
    fn kinds_of_a_lattice_with_an_entry_per_bar_rebuild_its_ends() {
        let lattice = BoxSpec {
            modules: [6, 4, 5],
            module_size: 0.01,
        }
        .generate();
        let m = paper_material_1();
        let nb = lattice.bar_count();
        let fields = BarFields {
            young_modulus: Some(
                (0..nb)
                    .map(|b| m.young_modulus * (1.0 + 1e-3 * b as f64))
                    .collect(),
            ),
            fracture_energy: None,
        };
        let model = Model::new(&lattice, &m, &fields);
        assert!(model.table.len() > 256, "{} entries", model.table.len());
        let nn = model.node_count();
        let starts = bar_start(&model.ends, nn);
        let kinds = NodeKinds::new(&model.ends, &model.class, &starts).expect("a box has kinds");
        assert!(kinds.class.is_none(), "no 1-byte copy of {nb} entries");
        assert!(kinds.own, "every bar's entry its own");
        assert_eq!(kinds.ends(0, nn), model.ends);
        // Two bars sharing an entry: not their own.
        let mut shared = model.class.clone();
        shared[nb - 1] = shared[nb - 2];
        let kinds = NodeKinds::new(&model.ends, &shared, &starts).expect("a box has kinds");
        assert!(kinds.class.is_none() && !kinds.own);
        assert_eq!(
            kinds.kind,
            small_box_kinds(),
            "the kinds of the homogeneous box"
        );
    }

    /// The kinds of [`small_box`]'s nodes.
    fn small_box_kinds() -> Vec<u16> {
        let model = small_box();
        let starts = bar_start(&model.ends, model.node_count());
        NodeKinds::new(&model.ends, &model.class, &starts)
            .unwrap()
            .kind
    }

    /// The classes give back every node's `dt / m` and mass bit for bit and its constraint
    /// flag, numbered the same whatever the slabs.
    #[test]
    fn node_classes_rebuild_every_node() {
        let model = small_box();
        let nn = model.node_count();
        let dt = 1.3e-7;
        let h: Vec<f64> = model.mass.iter().map(|&m| dt / m).collect();
        // Every fifth node constrained.
        let constrained = |i: usize| i % 5 == 2;
        let nc = NodeClasses::new(&h, &model.mass, &constrained).expect("a box has few masses");
        // A box's nodes have a few masses (interior corners and centres, faces, edges,
        // corners): a wrong key (one class per node) would fail this.
        assert!(nc.table.len() <= 16, "{} classes", nc.table.len());
        assert!(nc.table.len() >= 4, "{} classes", nc.table.len());
        assert_eq!(nc.class.len(), nn);
        for i in 0..nn {
            let c = nc.class[i];
            assert_eq!(c & CONSTRAINED != 0, constrained(i), "node {i}");
            let [hc, mc] = nc.table[(c & !CONSTRAINED) as usize];
            assert_eq!(
                (hc.to_bits(), mc.to_bits()),
                (h[i].to_bits(), model.mass[i].to_bits()),
                "node {i}"
            );
        }
        for slab in [1, 7, 100, usize::MAX] {
            let other = NodeClasses::in_slabs(&h, &model.mass, &constrained, slab).unwrap();
            assert_eq!(other.class, nc.class, "slabs of {slab}");
            let bits = |t: &[[f64; 2]]| -> Vec<[u64; 2]> {
                t.iter().map(|p| p.map(f64::to_bits)).collect()
            };
            assert_eq!(bits(&other.table), bits(&nc.table), "slabs of {slab}");
        }
    }

    /// No classes for more than 128 distinct pairs: 128 are held, 129 are not, in one slab or
    /// in many.
    #[test]
    fn node_classes_refuse_more_than_128_pairs() {
        for n in [128usize, 129] {
            let mass: Vec<f64> = (0..2 * n).map(|i| 1.0 + (i % n) as f64).collect();
            let h: Vec<f64> = mass.iter().map(|m| 0.5 / m).collect();
            for slab in [3, usize::MAX] {
                let nc = NodeClasses::in_slabs(&h, &mass, &|_| false, slab);
                assert_eq!(nc.is_some(), n <= 128, "{n} pairs, slabs of {slab}");
                if let Some(nc) = nc {
                    assert_eq!(nc.table.len(), n);
                }
            }
        }
    }

    /// No kinds where they cannot hold the lattice (a node with more than `KIND_BARS` bars),
    /// and no 1-byte entries where an entry is above 255.
    #[test]
    fn kinds_refuse_what_they_cannot_hold() {
        let ends: Vec<[u32; 2]> = (1..=9).map(|j| [0, j]).collect();
        let starts = bar_start(&ends, 10);
        assert!(NodeKinds::new(&ends, &[0; 9], &starts).is_none());
        let ends: Vec<[u32; 2]> = (0..9).map(|i| [i, i + 1]).collect();
        let starts = bar_start(&ends, 10);
        let kinds = NodeKinds::new(&ends, &[0; 9], &starts).expect("one bar per node");
        // The chain's nodes have two kinds: one bar to the next node, and none (the last).
        assert_eq!(kinds.count(), 2);
        assert!(kinds.class.is_some());
        // An entry above 255: the same kinds, no 1-byte entries.
        let mut class = [0u32; 9];
        class[4] = 256;
        let wide = NodeKinds::new(&ends, &class, &starts).expect("the same kinds");
        assert!(wide.class.is_none());
        assert_eq!(wide.kind, kinds.kind);
        class[4] = 255;
        let c = NodeKinds::new(&ends, &class, &starts).unwrap().class;
        assert_eq!(c.as_deref(), Some(&[0, 0, 0, 0, 255, 0, 0, 0, 0][..]));
    }
}
