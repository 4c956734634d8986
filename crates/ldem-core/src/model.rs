//! A model: a lattice with per-bar and per-node parameters, ready for the solver.
//!
//! The constants of a bar (family, reference length, `EA`, peak and ultimate strain, fracture
//! area) are stored once per distinct value: every bar holds a 4-byte index into a table of
//! the distinct constants ([`BarTable`]), so a lattice whose bars share a few values (a
//! homogeneous material on the regular lattice: a few dozen distinct tuples, the lengths
//! differing only in round-off) stores 4 bytes per bar instead of 41. Two bars share an entry
//! only if every constant has the same bits, so every value the solver reads is the one it
//! would read from per-bar arrays (`docs/performance.md`). With random fields or perturbed
//! coordinates almost every bar has its own entry (45 bytes per bar).

use crate::lattice::{Family, Lattice};
use crate::material::Material;
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// The constants of one bar.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarConstants {
    /// The bar's family.
    pub family: Family,
    /// Reference length \[m\].
    pub l0: f64,
    /// Undamaged axial stiffness `EA` \[N\].
    pub ea: f64,
    /// Peak strain.
    pub eps_p: f64,
    /// Strain at which tension is lost, `kr eps_p` for the linear law.
    pub eps_r: f64,
    /// Fracture area `A_f` \[m^2\].
    pub fracture_area: f64,
}

impl BarConstants {
    /// The bits that decide whether two bars share a table entry.
    fn key(&self) -> (u8, [u64; 5]) {
        (
            self.family as u8,
            [
                self.l0.to_bits(),
                self.ea.to_bits(),
                self.eps_p.to_bits(),
                self.eps_r.to_bits(),
                self.fracture_area.to_bits(),
            ],
        )
    }
}

/// The distinct bar constants of a model, one array per field (entry `c` of each array is
/// class `c`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BarTable {
    /// Families.
    pub family: Vec<Family>,
    /// Reference length \[m\] and undamaged axial stiffness `EA` \[N\] of each entry, side by
    /// side (the vector kernels read both with one load: `docs/performance.md`); also
    /// [`BarTable::l0`] and [`BarTable::ea`].
    pub l0_ea: Vec<[f64; 2]>,
    /// Peak strains.
    pub eps_p: Vec<f64>,
    /// Strains at which tension is lost.
    pub eps_r: Vec<f64>,
    /// Fracture areas `A_f` \[m^2\].
    pub fracture_area: Vec<f64>,
}

impl BarTable {
    /// An empty table with room for `n` entries.
    fn with_capacity(n: usize) -> BarTable {
        BarTable {
            family: Vec::with_capacity(n),
            l0_ea: Vec::with_capacity(n),
            eps_p: Vec::with_capacity(n),
            eps_r: Vec::with_capacity(n),
            fracture_area: Vec::with_capacity(n),
        }
    }
    /// Frees the room beyond the entries.
    fn shrink_to_fit(&mut self) {
        self.family.shrink_to_fit();
        self.l0_ea.shrink_to_fit();
        self.eps_p.shrink_to_fit();
        self.eps_r.shrink_to_fit();
        self.fracture_area.shrink_to_fit();
    }
    /// Number of entries.
    pub fn len(&self) -> usize {
        self.l0_ea.len()
    }
    /// Whether there is no entry.
    pub fn is_empty(&self) -> bool {
        self.l0_ea.is_empty()
    }
    /// The reference length of entry `c` \[m\].
    #[inline(always)]
    pub fn l0(&self, c: usize) -> f64 {
        self.l0_ea[c][0]
    }
    /// The undamaged axial stiffness `EA` of entry `c` \[N\].
    #[inline(always)]
    pub fn ea(&self, c: usize) -> f64 {
        self.l0_ea[c][1]
    }
    /// Entry `c`.
    pub fn get(&self, c: usize) -> BarConstants {
        BarConstants {
            family: self.family[c],
            l0: self.l0(c),
            ea: self.ea(c),
            eps_p: self.eps_p[c],
            eps_r: self.eps_r[c],
            fracture_area: self.fracture_area[c],
        }
    }
    pub(crate) fn push(&mut self, k: BarConstants) {
        self.family.push(k.family);
        self.l0_ea.push([k.l0, k.ea]);
        self.eps_p.push(k.eps_p);
        self.eps_r.push(k.eps_r);
        self.fracture_area.push(k.fracture_area);
    }
    fn set(&mut self, c: usize, k: BarConstants) {
        self.family[c] = k.family;
        self.l0_ea[c] = [k.l0, k.ea];
        self.eps_p[c] = k.eps_p;
        self.eps_r[c] = k.eps_r;
        self.fracture_area[c] = k.fracture_area;
    }
}

/// A multiplicative hash of the bits of a key (FxHash's step), a word at a time: the keys
/// (the model's constants, the kinds' offsets) are fixed-size and not adversarial, and the
/// default SipHash would cost more than the model's arithmetic and most of the kinds' making.
#[derive(Default, Clone, Copy)]
pub(crate) struct BitsHasher(u64);

impl std::hash::Hasher for BitsHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for c in bytes.chunks(8) {
            let mut w = [0u8; 8];
            w[..c.len()].copy_from_slice(c);
            self.write_u64(u64::from_le_bytes(w));
        }
    }
    fn write_u8(&mut self, v: u8) {
        self.write_u64(u64::from(v));
    }
    fn write_u32(&mut self, v: u32) {
        self.write_u64(u64::from(v));
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// The table entries by their constants' bits ([`BarConstants::key`]): open addressing with
/// linear probing over `u64` slots, each an entry's index + 1 in its low 32 bits and its key's
/// hash's low 32 bits above (0: an empty slot), at most half full. 8 bytes a slot (16 to 32
/// per entry), where a map from the 48-byte keys to the indices took 57 a slot and twice as
/// many slots while it grew: with random fields, where every bar has an entry of its own, that
/// map was the largest array of the case's preparation (`docs/performance.md`, "Random
/// fields: the preparation"). An entry is found by its key's bits as the map found it: the
/// same table.
struct Interner {
    slots: Vec<u64>,
    len: usize,
}

/// The hash of a key: [`BitsHasher`]'s steps over its words, then a finalizer (MurmurHash3's
/// `fmix64`) so that both the slot (from bit 32 up) and the tag (the low 32 bits) depend on
/// every bit of the key.
fn key_hash(key: &(u8, [u64; 5])) -> u64 {
    use std::hash::Hasher;
    let mut h = BitsHasher::default();
    h.write_u8(key.0);
    for &w in &key.1 {
        h.write_u64(w);
    }
    let mut x = h.finish();
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^ (x >> 33)
}

/// `n` zero slots, written: each page of a large allocation is then faulted in once, by the
/// write. `vec![0; n]` takes pages that the system maps to its shared zero page until they
/// are written; a search reads a slot before an entry is put there, so each page was faulted
/// in twice, and the second fault (copying the zero page) flushes the page's translation on
/// every core running the process (an interrupt to each): 9 % of the samples of a random-field
/// case's preparation at 12 M bars, where other threads prepare beside it
/// (`docs/performance.md`, "Random fields: the preparation").
#[allow(
    clippy::slow_vector_initialization,
    reason = "the point: written zeros, not the zero pages of `vec![0; n]`"
)]
fn written_zeros(n: usize) -> Vec<u64> {
    let mut slots = Vec::with_capacity(n);
    slots.resize(n, 0);
    slots
}

impl Interner {
    /// Room for `n` entries without growing.
    fn with_capacity(n: usize) -> Interner {
        Interner {
            slots: written_zeros((2 * n).next_power_of_two().max(16)),
            len: 0,
        }
    }

    /// The entries of `table`, each equal key at its first entry.
    fn of(table: &BarTable) -> Interner {
        let mut interner = Interner::with_capacity(table.len());
        for c in 0..table.len() {
            let key = table.get(c).key();
            let hash = key_hash(&key);
            if let Err(slot) = interner.find(table, &key, hash) {
                interner.put(slot, hash, c as u32);
            }
        }
        interner
    }

    /// The slot of `key`'s entry (`Ok`, the entry's index) or of the empty slot where it
    /// belongs (`Err`).
    fn find(&self, table: &BarTable, key: &(u8, [u64; 5]), hash: u64) -> Result<u32, usize> {
        let mask = self.slots.len() - 1;
        let tag = hash & 0xffff_ffff;
        let mut at = (hash >> 32) as usize & mask;
        loop {
            let s = self.slots[at];
            if s == 0 {
                return Err(at);
            }
            let c = (s & 0xffff_ffff) as u32 - 1;
            if s >> 32 == tag && table.get(c as usize).key() == *key {
                return Ok(c);
            }
            at = (at + 1) & mask;
        }
    }

    fn put(&mut self, slot: usize, hash: u64, c: u32) {
        debug_assert!(c < u32::MAX);
        self.slots[slot] = (hash << 32) | (u64::from(c) + 1);
        self.len += 1;
    }

    /// Doubles the slots when the next entry would fill more than half of them; the entries'
    /// hashes from the table.
    fn reserve_one(&mut self, table: &BarTable) {
        if 2 * (self.len + 1) <= self.slots.len() {
            return;
        }
        let grown = written_zeros(2 * self.slots.len());
        let old = std::mem::replace(&mut self.slots, grown);
        for s in old.into_iter().filter(|&s| s != 0) {
            let c = (s & 0xffff_ffff) as usize - 1;
            let key = table.get(c).key();
            // Every key is new to the grown slots: the search ends on an empty one.
            let at = self.find(table, &key, key_hash(&key)).unwrap_err();
            self.slots[at] = s;
        }
    }

    fn class(&mut self, table: &mut BarTable, k: BarConstants) -> u32 {
        self.class_hashed(table, k, key_hash(&k.key()))
    }

    /// Asks the CPU for the slot where the search for a key of hash `hash` starts (a hint
    /// only: it changes nothing).
    #[inline]
    fn prefetch(&self, hash: u64) {
        let at = (hash >> 32) as usize & (self.slots.len() - 1);
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a prefetch reads no value and cannot fault; the address is in `slots`.
        unsafe {
            use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
            _mm_prefetch::<_MM_HINT_T0>(self.slots.as_ptr().add(at).cast());
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = at;
    }

    /// [`Interner::class`] of constants `k` whose key's hash is `hash`.
    fn class_hashed(&mut self, table: &mut BarTable, k: BarConstants, hash: u64) -> u32 {
        let key = k.key();
        match self.find(table, &key, hash) {
            Ok(c) => c,
            Err(_) => {
                self.reserve_one(table);
                // The slot again: growing moved the slots.
                let slot = self.find(table, &key, hash).unwrap_err();
                let c = table.len() as u32;
                table.push(k);
                self.put(slot, hash, c);
                c
            }
        }
    }
}

/// Nodes and bars with everything the solver needs, one array per field.
///
/// Bytes: per node 8 (mass) + 24 (reference position); per bar 8 (ends) + 4 (class), and 41
/// per distinct set of bar constants.
#[derive(Clone, Debug)]
pub struct Model {
    /// Reference positions \[m\].
    pub positions: Vec<[f64; 3]>,
    /// Lumped masses \[kg\].
    pub mass: Vec<f64>,
    /// Bar end nodes.
    pub ends: Vec<[u32; 2]>,
    /// The entry of every bar in `table`.
    pub(crate) class: Vec<u32>,
    /// The distinct bar constants.
    pub(crate) table: BarTable,
    /// Mass-proportional damping factor `Df` \[1/s\].
    pub damping: f64,
    /// The softening branch of every bar.
    pub softening: crate::law::Softening,
}

/// Per-bar material values that override the homogeneous material (random fields).
#[derive(Clone, Debug, Default)]
pub struct BarFields {
    /// Young's modulus per bar \[Pa\], if it varies.
    pub young_modulus: Option<Vec<f64>>,
    /// Fracture energy per bar \[N/m\], if it varies.
    pub fracture_energy: Option<Vec<f64>>,
}

/// A bar whose parameters break the stability condition `kr >= 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnstableBar {
    /// Bar index.
    pub bar: usize,
    /// Its `kr`.
    pub kr: f64,
}

/// The constants of bar `b` of a lattice with a material and optional per-bar fields
/// (`docs/model.md` §2 to §4): `EA = factor * (phi or 2 delta/sqrt3 phi) * E L^2`,
/// `A_f = factor * c * L^2`, `eps_p` from the material's peak-strain form with the bar's own
/// `E` and `Gf`, `kr = 2 Gf A_f / (EA eps_p^2 l0)`, `eps_r = kr eps_p`.
pub fn bar_constants(
    lattice: &Lattice,
    material: &Material,
    fields: &BarFields,
    b: usize,
) -> BarConstants {
    constants_of(
        &material.constants(),
        lattice.module_size,
        material,
        BarInputs::of(lattice, material, fields, b),
    )
}

/// What a bar's constants depend on besides the material: its family, its own `E` and
/// `Gf` (fields, or the material's), its boundary factor and its reference length.
#[derive(Clone, Copy)]
struct BarInputs {
    family: Family,
    e: f64,
    gf: f64,
    factor: f64,
    l0: f64,
}

impl BarInputs {
    fn of(lattice: &Lattice, material: &Material, fields: &BarFields, b: usize) -> BarInputs {
        BarInputs {
            family: lattice.family[b],
            e: fields
                .young_modulus
                .as_ref()
                .map_or(material.young_modulus, |v| v[b]),
            gf: fields
                .fracture_energy
                .as_ref()
                .map_or(material.fracture_energy, |v| v[b]),
            factor: lattice.boundary_factor[b],
            l0: lattice.bar_length(b),
        }
    }

    /// The same bits (so the same constants).
    fn same(&self, o: &BarInputs) -> bool {
        self.family == o.family
            && self.e.to_bits() == o.e.to_bits()
            && self.gf.to_bits() == o.gf.to_bits()
            && self.factor.to_bits() == o.factor.to_bits()
            && self.l0.to_bits() == o.l0.to_bits()
    }
}

/// The constants of a bar of module size `l` from its [`BarInputs`].
fn constants_of(
    c: &crate::material::LatticeConstants,
    l: f64,
    material: &Material,
    inputs: BarInputs,
) -> BarConstants {
    let BarInputs {
        family,
        e,
        gf,
        factor,
        l0,
    } = inputs;
    let diag = family.is_diagonal();
    let ea_factor = if diag {
        c.diagonal_stiffness_factor()
    } else {
        c.normal_stiffness_factor()
    };
    let ea = factor * ea_factor * e * l * l;
    let af = factor * material.fracture_area_coefficient(diag) * l * l;
    let eps_p = material.peak_strain_of(e, gf);
    let kr = 2.0 * gf * af / (ea * eps_p * eps_p * l0);
    BarConstants {
        family,
        l0,
        ea,
        eps_p,
        eps_r: kr * eps_p,
        fracture_area: af,
    }
}

/// A chunk's table of [`Model::new`] with its bars' classes and its entries' hashes.
type Chunk = (BarTable, Vec<u32>, Vec<u64>);

/// Entries above which [`merge_chunks`] first looks for repeated hashes: a deterministic
/// case's chunks hold a few dozen entries each, a random field's one per bar.
const MERGE_CHECK_ABOVE: usize = 1 << 16;

/// The whole table and every bar's class from the chunks' tables, in chunk order: an entry's
/// place is that of its first bar in bar order, as one pass over the bars would give.
///
/// Where the chunks hold more than `check_above` entries in all and no two of their hashes
/// are equal (sorted on every thread), no two entries are (equal keys have equal hashes;
/// within a chunk the entries are distinct already): every entry is new, and the table is the
/// chunks' tables one after the other, each chunk's classes moved by the entries before it,
/// copied in parallel. Otherwise (a repeated hash: a repeated entry, or two keys with the same
/// 64-bit hash) the entries are interned in one pass ([`merge_in_order`]). The same table and
/// classes either way.
fn merge_chunks(mut parts: Vec<Chunk>, nb: usize, check_above: usize) -> (BarTable, Vec<u32>) {
    let entries: usize = parts.iter().map(|p| p.0.len()).sum();
    if entries <= check_above || parts.len() < 2 {
        return merge_in_order(parts, nb);
    }
    let mut hashes: Vec<u64> = parts
        .par_iter()
        .flat_map_iter(|p| p.2.iter().copied())
        .collect();
    hashes.par_sort_unstable();
    let distinct = hashes.par_windows(2).all(|w| w[0] != w[1]);
    drop(hashes);
    if !distinct {
        return merge_in_order(parts, nb);
    }
    // Joined, the chunks' hashes are not needed, and each array of their tables is freed once
    // the whole table's is made: the chunks' tables and the whole one are never all held at
    // once (0.2 GB more at 12 M bars where they were).
    parts.par_iter_mut().for_each(|p| p.2 = Vec::new());
    let mut off = vec![0usize; parts.len() + 1];
    let mut bars = vec![0usize; parts.len() + 1];
    for (k, p) in parts.iter().enumerate() {
        off[k + 1] = off[k] + p.0.len();
        bars[k + 1] = bars[k] + p.1.len();
    }
    debug_assert_eq!(bars[parts.len()], nb);
    macro_rules! joined {
        ($field:ident) => {{
            let whole = by_chunk(&off, |k, out| {
                written(out, parts[k].0.$field.iter().copied())
            });
            parts.par_iter_mut().for_each(|p| p.0.$field = Vec::new());
            whole
        }};
    }
    let table = BarTable {
        family: joined!(family),
        l0_ea: joined!(l0_ea),
        eps_p: joined!(eps_p),
        eps_r: joined!(eps_r),
        fracture_area: joined!(fracture_area),
    };
    let class = by_chunk(&bars, |k, out| {
        // Below `u32::MAX`: every entry's index is a class.
        written(out, parts[k].1.iter().map(|&e| e + off[k] as u32))
    });
    (table, class)
}

/// [`merge_chunks`] in one pass: each chunk's entries interned in order into the whole
/// table, each chunk's table freed once merged.
fn merge_in_order(parts: Vec<Chunk>, nb: usize) -> (BarTable, Vec<u32>) {
    // Room for every chunk's entries (at most their sum are distinct): neither the table
    // nor the index grows (a growing table held its old and new arrays at once, the
    // preparation's peak with random fields, where every bar has an entry of its own).
    let entries = parts.iter().map(|p| p.0.len()).sum();
    let mut table = BarTable::with_capacity(entries);
    let mut interner = Interner::with_capacity(entries);
    let mut class = Vec::with_capacity(nb);
    // The index is large where every bar has an entry (128 MiB at 8 M entries) and each
    // search starts at a random slot: the slots of the entries `AHEAD` on are asked for
    // while an entry is searched, so that the searches' reads from memory overlap.
    const AHEAD: usize = 16;
    for (local, cls, hashes) in parts {
        let to: Vec<u32> = (0..local.len())
            .map(|e| {
                if let Some(&h) = hashes.get(e + AHEAD) {
                    interner.prefetch(h);
                }
                interner.class_hashed(&mut table, local.get(e), hashes[e])
            })
            .collect();
        class.extend(cls.iter().map(|&e| to[e as usize]));
    }
    table.shrink_to_fit();
    (table, class)
}

/// An array of `start[last]` values, its part `start[k]..start[k + 1]` written by `fill(k,
/// part)` from its start, which returns how many it wrote (all of them, or this panics), the
/// parts in parallel.
fn by_chunk<T: Send>(
    start: &[usize],
    fill: impl Fn(usize, &mut [MaybeUninit<T>]) -> usize + Sync,
) -> Vec<T> {
    let n = start.last().copied().unwrap_or(0);
    let mut v = Vec::with_capacity(n);
    let mut pieces = Vec::with_capacity(start.len().saturating_sub(1));
    let mut rest = &mut v.spare_capacity_mut()[..n];
    for w in start.windows(2) {
        let (piece, tail) = rest.split_at_mut(w[1] - w[0]);
        pieces.push(piece);
        rest = tail;
    }
    pieces.into_par_iter().enumerate().for_each(|(k, piece)| {
        let len = piece.len();
        let written = fill(k, piece);
        assert_eq!(written, len, "part {k}: values written");
    });
    // SAFETY: every part of `..n` was given to `fill`, which wrote each of its values (the
    // count checked above; a panic there leaves `v` empty).
    unsafe { v.set_len(n) };
    v
}

/// Writes the values of `it` into `out` from its start, as many as both hold; returns how
/// many.
fn written<T>(out: &mut [MaybeUninit<T>], it: impl Iterator<Item = T>) -> usize {
    let mut n = 0;
    for (o, x) in out.iter_mut().zip(it) {
        o.write(x);
        n += 1;
    }
    n
}

impl Model {
    /// Applies a material (and optional per-bar fields) to a lattice (`docs/model.md` §2 to §4):
    /// every bar's [`bar_constants`], stored once per distinct value.
    pub fn new(lattice: &Lattice, material: &Material, fields: &BarFields) -> Model {
        Model::new_merged(lattice, material, fields, MERGE_CHECK_ABOVE)
    }

    /// [`Model::new`], its chunks' tables joined without interning where they hold more than
    /// `check_above` entries and no repeated hash ([`merge_chunks`]).
    fn new_merged(
        lattice: &Lattice,
        material: &Material,
        fields: &BarFields,
        check_above: usize,
    ) -> Model {
        let l = lattice.module_size;
        let nb = lattice.bar_count();
        let c = material.constants();
        // Chunks of bars interned in parallel, each into a table of its own; the chunks'
        // tables then merged in chunk order. An entry's place is that of its first bar in bar
        // order, as one pass over the bars would give: the same model on any thread count.
        // A chunk of 2^18 bars: where each has an entry of its own (random fields), the chunk's
        // arrays are 2 to 4 MiB, each allocated and freed as pages of its own (the command's
        // `M_MMAP_THRESHOLD` of 1 MiB), so that the memory of a merged chunk's table returns
        // to the system while the others are merged (with 2^16, chunks of 0.5 to 1 MiB stayed
        // in the allocator's arenas: every chunk's table and the merged one at once).
        const CHUNK: usize = 1 << 18;
        let parts: Vec<(BarTable, Vec<u32>, Vec<u64>)> = (0..nb.div_ceil(CHUNK))
            .into_par_iter()
            .map(|k| {
                let n = nb.min((k + 1) * CHUNK) - k * CHUNK;
                // Room for every bar of the chunk: neither grows (growing, the index was made
                // again from the table's entries at every doubling); the table is shrunk to its
                // entries after.
                let mut table = BarTable::with_capacity(n);
                let mut interner = Interner::with_capacity(n);
                // The entry of each family's last bar: a bar with the same inputs has the
                // same constants, so the same entry (most bars of a family share them),
                // without computing and hashing them again.
                let mut last: [Option<BarInputs>; 3] = [None; 3];
                let mut entry = [0u32; 3];
                // The bars in batches of `AHEAD`: first each bar's inputs, and for those not
                // like their family's last, the constants and their hash, whose slot in the
                // index is asked for; then the batch's entries in bar order, the same as bar by
                // bar (a search of an index larger than the cache waited on its first slot).
                const AHEAD: usize = 16;
                let mut batch: Vec<(usize, Option<(BarConstants, u64)>)> = Vec::new();
                let mut class = Vec::with_capacity(n);
                for from in (k * CHUNK..k * CHUNK + n).step_by(AHEAD) {
                    batch.clear();
                    for b in from..(from + AHEAD).min(k * CHUNK + n) {
                        let inputs = BarInputs::of(lattice, material, fields, b);
                        let f = inputs.family as usize;
                        if last[f].is_some_and(|seen| seen.same(&inputs)) {
                            batch.push((f, None));
                        } else {
                            let kc = constants_of(&c, l, material, inputs);
                            let h = key_hash(&kc.key());
                            interner.prefetch(h);
                            last[f] = Some(inputs);
                            batch.push((f, Some((kc, h))));
                        }
                    }
                    for &(f, made) in &batch {
                        if let Some((kc, h)) = made {
                            entry[f] = interner.class_hashed(&mut table, kc, h);
                        }
                        class.push(entry[f]);
                    }
                }
                table.shrink_to_fit();
                // The entries' hashes for the merge below, here on every thread.
                let hashes: Vec<u64> = (0..table.len())
                    .map(|e| key_hash(&table.get(e).key()))
                    .collect();
                (table, class, hashes)
            })
            .collect();
        let (table, class) = merge_chunks(parts, nb, check_above);
        Model {
            positions: lattice.positions.clone(),
            // Streamed by every step: in an advised allocation (`crate::pages`).
            mass: crate::pages::collected_with(lattice.mass_factor.len(), |i| {
                lattice.mass_factor[i] * material.density * l * l * l
            }),
            ends: lattice.ends.clone(),
            class,
            table,
            damping: material.damping,
            softening: crate::law::Softening::Linear,
        }
    }

    /// Puts every bar's ends in increasing order and sorts the bars by (first, second) end,
    /// the order the solver needs; returns the permutation applied (new index -> old index).
    pub fn sort_bars(&mut self) -> Vec<usize> {
        for e in self.ends.iter_mut() {
            if e[0] > e[1] {
                e.swap(0, 1);
            }
        }
        let mut order: Vec<usize> = (0..self.bar_count()).collect();
        order.sort_by_key(|&b| self.ends[b]);
        fn permute<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
            *v = order.iter().map(|&b| v[b]).collect();
        }
        permute(&mut self.ends, &order);
        permute(&mut self.class, &order);
        order
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of bars.
    pub fn bar_count(&self) -> usize {
        self.ends.len()
    }

    /// The table entry of every bar.
    pub fn classes(&self) -> &[u32] {
        &self.class
    }

    /// The distinct bar constants ([`Model::classes`] index it).
    pub fn table(&self) -> &BarTable {
        &self.table
    }

    /// The constants of bar `b`.
    pub fn constants(&self, b: usize) -> BarConstants {
        self.table.get(self.class[b] as usize)
    }

    /// The family of bar `b`.
    #[inline]
    pub fn family(&self, b: usize) -> Family {
        self.table.family[self.class[b] as usize]
    }

    /// The reference length of bar `b` \[m\].
    #[inline]
    pub fn l0(&self, b: usize) -> f64 {
        self.table.l0(self.class[b] as usize)
    }

    /// The undamaged axial stiffness `EA` of bar `b` \[N\].
    #[inline]
    pub fn ea(&self, b: usize) -> f64 {
        self.table.ea(self.class[b] as usize)
    }

    /// The peak strain of bar `b`.
    #[inline]
    pub fn eps_p(&self, b: usize) -> f64 {
        self.table.eps_p[self.class[b] as usize]
    }

    /// The strain at which bar `b` loses tension.
    #[inline]
    pub fn eps_r(&self, b: usize) -> f64 {
        self.table.eps_r[self.class[b] as usize]
    }

    /// The fracture area `A_f` of bar `b` \[m^2\].
    #[inline]
    pub fn fracture_area(&self, b: usize) -> f64 {
        self.table.fracture_area[self.class[b] as usize]
    }

    /// Changes the constants of some bars: `change(b, constants)` returns the new constants of
    /// bar `b`, or `None` to leave it as it is. Bars given equal constants share an entry.
    pub fn update_bars(
        &mut self,
        mut change: impl FnMut(usize, BarConstants) -> Option<BarConstants>,
    ) {
        let mut interner = Interner::of(&self.table);
        for b in 0..self.bar_count() {
            if let Some(k) = change(b, self.constants(b)) {
                self.class[b] = interner.class(&mut self.table, k);
            }
        }
        self.compact();
    }

    /// Drops the table entries no bar uses any more, keeping the others in their order.
    fn compact(&mut self) {
        let mut used = vec![u32::MAX; self.table.len()];
        for &c in &self.class {
            used[c as usize] = 0;
        }
        let mut table = BarTable::default();
        for (c, u) in used.iter_mut().enumerate() {
            if *u == 0 {
                *u = table.len() as u32;
                table.push(self.table.get(c));
            }
        }
        if table.len() == self.table.len() {
            return;
        }
        for c in self.class.iter_mut() {
            *c = used[*c as usize];
        }
        self.table = table;
    }

    /// `kr` of bar `b`: `eps_r / eps_p` of the linear law that dissipates the same energy.
    pub fn kr(&self, b: usize) -> f64 {
        let (eps_p, eps_r) = (self.eps_p(b), self.eps_r(b));
        match self.softening {
            crate::law::Softening::Linear => eps_r / eps_p,
            crate::law::Softening::Bilinear {
                knee_force,
                knee_strain,
            } => 1.0 + (eps_r / eps_p - 1.0) * (knee_force + knee_strain),
        }
    }

    /// The bars with `kr < 1` (unstable: the bar would snap back), and the worst one.
    pub fn unstable_bars(&self) -> (usize, Option<UnstableBar>) {
        let mut n = 0;
        let mut worst: Option<UnstableBar> = None;
        for b in 0..self.bar_count() {
            let kr = self.kr(b);
            if kr < 1.0 || kr.is_nan() {
                n += 1;
                if worst.is_none_or(|w| kr < w.kr) {
                    worst = Some(UnstableBar { bar: b, kr });
                }
            }
        }
        (n, worst)
    }

    /// Total mass \[kg\].
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// `Gf A_f` of bar `b`, the energy it dissipates when it breaks: `EA eps_p eps_r l0 / 2`
    /// for the linear law, the area under the envelope for another.
    pub fn fracture_energy_of(&self, b: usize) -> f64 {
        match self.softening {
            crate::law::Softening::Linear => {
                0.5 * self.ea(b) * self.eps_p(b) * self.eps_r(b) * self.l0(b)
            }
            _ => {
                let p = self.params(b);
                let broken = crate::law::BarState {
                    secant: 0.0,
                    eps_max: p.eps_r,
                };
                crate::law::dissipated(&p, &broken, self.l0(b))
            }
        }
    }

    /// Gives every bar the softening branch `softening`, each still dissipating its
    /// `Gf A_f`: the strain at which tension is lost becomes
    /// [`crate::law::Softening::ultimate_strain`] of the linear law's (`docs/model.md` §4 for
    /// the linear law; `docs/softening.md`). Call it once, on a model made by
    /// [`Model::new`] (with the linear law).
    pub fn set_softening(&mut self, softening: crate::law::Softening) {
        if self.softening != crate::law::Softening::Linear {
            return;
        }
        for c in 0..self.table.len() {
            let mut k = self.table.get(c);
            k.eps_r = softening.ultimate_strain(k.eps_p, k.eps_r);
            self.table.set(c, k);
        }
        self.softening = softening;
    }

    /// The law parameters of bar `b`.
    pub fn params(&self, b: usize) -> crate::law::BarParams {
        let c = self.class[b] as usize;
        crate::law::BarParams {
            ea: self.table.ea(c),
            eps_p: self.table.eps_p[c],
            eps_r: self.table.eps_r[c],
            softening: self.softening,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::BoxSpec;
    use crate::material::{FractureArea, PeakStrain};

    fn material() -> Material {
        Material {
            young_modulus: 30e9,
            poisson_ratio: 0.25,
            density: 2400.0,
            fracture_energy: 100.0,
            failure_factor: 5.0,
            damping: 1000.0,
            fracture_area: FractureArea::Balanced,
            peak_strain: PeakStrain::Classic,
        }
    }

    /// Every bar's constants, computed one bar at a time as the per-bar arrays held them.
    fn per_bar(lattice: &Lattice, m: &Material, fields: &BarFields) -> Vec<BarConstants> {
        (0..lattice.bar_count())
            .map(|b| bar_constants(lattice, m, fields, b))
            .collect()
    }

    fn bits(k: &BarConstants) -> (u8, [u64; 5]) {
        k.key()
    }

    #[test]
    fn a_homogeneous_box_shares_few_entries_and_keeps_every_bit() {
        let lattice = BoxSpec {
            modules: [30, 7, 5],
            module_size: 0.01,
        }
        .generate();
        let m = material();
        let fields = BarFields::default();
        let model = Model::new(&lattice, &m, &fields);
        let want = per_bar(&lattice, &m, &fields);
        for (b, w) in want.iter().enumerate() {
            assert_eq!(bits(&model.constants(b)), bits(w), "bar {b}");
        }
        // Families x boundary factors (1, 1/2, 1/4) x the round-off variants of the lengths:
        // a few dozen, far fewer than the bars.
        let n = model.table().len();
        assert!((3..=200).contains(&n), "{n} entries");
        assert!(
            n * 50 < model.bar_count(),
            "{n} entries for {} bars",
            model.bar_count()
        );
        // No two entries alike.
        let mut keys: Vec<_> = (0..n).map(|c| bits(&model.table().get(c))).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), n);
    }

    #[test]
    fn random_fields_give_every_bar_its_own_values() {
        let lattice = BoxSpec {
            modules: [6, 3, 3],
            module_size: 0.01,
        }
        .generate();
        let m = material();
        let nb = lattice.bar_count();
        let fields = BarFields {
            young_modulus: Some((0..nb).map(|b| 30e9 * (1.0 + 1e-3 * b as f64)).collect()),
            fracture_energy: None,
        };
        let model = Model::new(&lattice, &m, &fields);
        assert_eq!(model.table().len(), nb);
        for (b, w) in per_bar(&lattice, &m, &fields).iter().enumerate() {
            assert_eq!(bits(&model.constants(b)), bits(w), "bar {b}");
        }
    }

    #[test]
    fn updating_bars_interns_and_drops_unused_entries() {
        let lattice = BoxSpec {
            modules: [8, 3, 3],
            module_size: 0.01,
        }
        .generate();
        let mut model = Model::new(&lattice, &material(), &BarFields::default());
        let before: Vec<BarConstants> =
            (0..model.bar_count()).map(|b| model.constants(b)).collect();
        let n0 = model.table().len();
        // Double eps_p of the even bars: at most twice the entries, the odd bars unchanged.
        model.update_bars(|b, mut k| {
            (b % 2 == 0).then(|| {
                k.eps_p *= 2.0;
                k
            })
        });
        for (b, k) in before.iter().enumerate() {
            let now = model.constants(b);
            let want = if b % 2 == 0 { 2.0 * k.eps_p } else { k.eps_p };
            assert_eq!(now.eps_p.to_bits(), want.to_bits(), "bar {b}");
            assert_eq!(now.l0.to_bits(), k.l0.to_bits(), "bar {b}");
        }
        assert!(model.table().len() <= 2 * n0);
        // Every bar back to its first values: the entries of the doubled strains are unused
        // and dropped.
        model.update_bars(|b, _| Some(before[b]));
        assert_eq!(model.table().len(), n0);
        assert!(model.classes().iter().all(|&c| (c as usize) < n0));
        for (b, k) in before.iter().enumerate() {
            assert_eq!(bits(&model.constants(b)), bits(k), "bar {b}");
        }
    }
    /// The table and classes one pass over the bars in bar order gives (a map from the
    /// constants' bits to the first entry made for them): the order [`Model::new`] promises.
    fn one_pass(want: &[BarConstants]) -> (Vec<(u8, [u64; 5])>, Vec<u32>) {
        let mut index = std::collections::HashMap::new();
        let mut table = Vec::new();
        let class = want
            .iter()
            .map(|k| {
                *index.entry(k.key()).or_insert_with(|| {
                    table.push(k.key());
                    (table.len() - 1) as u32
                })
            })
            .collect();
        (table, class)
    }

    #[test]
    fn chunks_merged_give_the_one_pass_table_with_values_shared_across_chunks() {
        // 48 x 24 x 24 modules: 388,656 bars, two chunks of interning. E takes 1,500
        // values in turn, so that every chunk holds entries that the one before already made.
        let lattice = BoxSpec {
            modules: [48, 24, 24],
            module_size: 0.01,
        }
        .generate();
        let nb = lattice.bar_count();
        assert!(nb > 1 << 18, "{nb} bars: more than one chunk");
        let m = material();
        let fields = BarFields {
            young_modulus: Some(
                (0..nb)
                    .map(|b| 30e9 * (1.0 + 1e-4 * (b % 1500) as f64))
                    .collect(),
            ),
            fracture_energy: None,
        };
        // And every bar's own: E different for each, so that the chunks' tables are joined
        // without interning.
        let own = BarFields {
            young_modulus: Some((0..nb).map(|b| 30e9 * (1.0 + 1e-7 * b as f64)).collect()),
            fracture_energy: None,
        };
        let pools: Vec<_> = [1, 3]
            .map(|t| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .unwrap()
            })
            .into();
        for fields in [BarFields::default(), fields, own] {
            let want = per_bar(&lattice, &m, &fields);
            let (table, class) = one_pass(&want);
            // With and without the check for repeated hashes (these tables hold fewer
            // entries than it takes by itself, but the last), on 1 and 3 threads.
            for (pool, check_above) in pools.iter().flat_map(|p| [(p, usize::MAX), (p, 0)]) {
                let model = pool.install(|| Model::new_merged(&lattice, &m, &fields, check_above));
                assert_eq!(model.table().len(), table.len());
                for (c, k) in table.iter().enumerate() {
                    assert_eq!(bits(&model.table().get(c)), *k, "entry {c}");
                }
                assert_eq!(model.classes(), &class[..]);
            }
        }
    }

    #[test]
    fn the_interner_finds_every_entry_again_as_it_grows() {
        // 3,000 distinct constants, each offered three times in a scrambled order, into an
        // interner that starts with 16 slots (it doubles 9 times): each gets one entry, in
        // the order first offered, and every later offer finds it.
        let k = |v: u64| BarConstants {
            family: Family::CornerNormal,
            l0: 0.01,
            ea: 1.0 + v as f64,
            eps_p: 1e-4,
            eps_r: 1e-3,
            fracture_area: 1e-4,
        };
        let offers: Vec<u64> = (0..9000u64).map(|t| (t * 7919) % 3000).collect();
        let mut table = BarTable::default();
        let mut interner = Interner::with_capacity(0);
        let got: Vec<u32> = offers
            .iter()
            .map(|&v| interner.class(&mut table, k(v)))
            .collect();
        let want: Vec<BarConstants> = offers.iter().map(|&v| k(v)).collect();
        let (keys, class) = one_pass(&want);
        assert_eq!(got, class);
        assert_eq!(table.len(), 3000);
        for (c, key) in keys.iter().enumerate() {
            assert_eq!(bits(&table.get(c)), *key, "entry {c}");
        }
        assert!(2 * interner.len <= interner.slots.len());
        // Built again from the table: the same entries found.
        let again = Interner::of(&table);
        for (c, key) in keys.iter().enumerate() {
            assert_eq!(again.find(&table, key, key_hash(key)), Ok(c as u32));
        }
    }
}
