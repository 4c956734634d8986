//! Bodies of any shape on the cubic lattice: the modules of a box that a shape keeps, and the
//! lattice they make (`docs/specimens.md`, "Bodies").
//!
//! A [`Body`] is a box of `nx * ny * nz` modules of side `L` with a flag per module. Nodes and
//! bars exist where modules exist, and the boundary rules of the box generalise by counting the
//! modules that exist around each node and bar:
//!
//! - a corner node gets `rho L^3 / 16` from each of the (up to 8) modules around it; a centre
//!   node gets `rho L^3 / 2` from its module. In a box this is `docs/model.md` §3's
//!   `0.5 (1/2)^k rho L^3`, `k` the number of boundary coordinates of the node (8, 4, 2 or 1
//!   modules of 16ths);
//! - a corner-lattice normal bar along axis `a` is an edge of the (up to 4) modules around it:
//!   it carries `(modules that exist) / 4` of the interior `EA` and fracture area (1, 1/2, 1/4
//!   on a box's interior, faces and edges), and exists when one of them does;
//! - a centre-lattice normal bar exists when both modules it joins exist; the 8 diagonals of a
//!   module exist with it; both keep full stiffness.
//!
//! Nodes are numbered as in [`crate::lattice::BoxSpec::generate`] (slab by slab along x, the
//! corner nodes of a plane then the centre nodes of the slab) with the absent nodes left out,
//! and bars are sorted by their ends, so that a full box gives exactly the box generator's
//! lattice.

use crate::lattice::{Family, Lattice};
use rayon::prelude::*;

/// A coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    X = 0,
    Y = 1,
    Z = 2,
}

impl Axis {
    /// All axes in order.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// The index of the axis (0, 1, 2).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The axis with index 0, 1 or 2.
    pub fn from_index(i: usize) -> Option<Axis> {
        Axis::ALL.get(i).copied()
    }

    /// `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }
}

/// A box of modules with a flag per module: the modules of the body.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// Modules of the bounding box along x, y, z.
    modules: [usize; 3],
    /// Module side `L` \[m\].
    module_size: f64,
    /// One flag per module, index `(i ny + j) nz + k`.
    present: Vec<bool>,
}

/// Why a body cannot be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BodyError {
    /// A count is zero or the box is too large to index.
    #[error("{0:?} modules: every count must be at least 1 and the box at most 2^31 modules")]
    BadModules([usize; 3]),
    /// A mask has the wrong number of values.
    #[error("the mask has {got} values; {modules:?} modules need {want}")]
    MaskSize {
        /// Values given.
        got: usize,
        /// Values needed.
        want: usize,
        /// The modules.
        modules: [usize; 3],
    },
}

impl Body {
    /// The full box.
    pub fn full(modules: [usize; 3], module_size: f64) -> Result<Body, BodyError> {
        let n = Self::module_count(modules)?;
        Ok(Body {
            modules,
            module_size,
            present: vec![true; n],
        })
    }

    /// A body from one flag per module, index `(i ny + j) nz + k` (C order of an
    /// `[nx][ny][nz]` array).
    pub fn from_mask(
        modules: [usize; 3],
        module_size: f64,
        present: Vec<bool>,
    ) -> Result<Body, BodyError> {
        let n = Self::module_count(modules)?;
        if present.len() != n {
            return Err(BodyError::MaskSize {
                got: present.len(),
                want: n,
                modules,
            });
        }
        Ok(Body {
            modules,
            module_size,
            present,
        })
    }

    fn module_count(modules: [usize; 3]) -> Result<usize, BodyError> {
        let n = modules
            .iter()
            .try_fold(1usize, |acc, &m| acc.checked_mul(m))
            .filter(|&n| n > 0 && n < (1 << 31) && modules.iter().all(|&m| m > 0));
        n.ok_or(BodyError::BadModules(modules))
    }

    /// Modules of the bounding box.
    pub fn modules(&self) -> [usize; 3] {
        self.modules
    }

    /// Module side `L` \[m\].
    pub fn module_size(&self) -> f64 {
        self.module_size
    }

    /// Dimensions of the bounding box `n L` \[m\].
    pub fn dimensions(&self) -> [f64; 3] {
        self.modules.map(|n| n as f64 * self.module_size)
    }

    /// Whether every module of the box is present.
    pub fn is_full(&self) -> bool {
        self.present.iter().all(|&p| p)
    }

    /// The flags, index `(i ny + j) nz + k`.
    pub fn mask(&self) -> &[bool] {
        &self.present
    }

    /// Number of modules present.
    pub fn present_count(&self) -> usize {
        self.present.iter().filter(|&&p| p).count()
    }

    fn index(&self, m: [usize; 3]) -> usize {
        (m[0] * self.modules[1] + m[1]) * self.modules[2] + m[2]
    }

    /// Whether module `m` exists (false outside the box; coordinates may be negative).
    pub fn has(&self, m: [i64; 3]) -> bool {
        if (0..3).any(|a| m[a] < 0 || m[a] >= self.modules[a] as i64) {
            return false;
        }
        self.present[self.index(m.map(|v| v as usize))]
    }

    /// The centre of module `m` \[m\].
    pub fn centre(&self, m: [usize; 3]) -> [f64; 3] {
        m.map(|v| (v as f64 + 0.5) * self.module_size)
    }

    /// Removes every module whose centre satisfies `remove`.
    pub fn remove_where(&mut self, mut remove: impl FnMut([f64; 3]) -> bool) {
        let [nx, ny, nz] = self.modules;
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    let idx = self.index([i, j, k]);
                    if self.present[idx] && remove(self.centre([i, j, k])) {
                        self.present[idx] = false;
                    }
                }
            }
        }
    }

    /// Keeps only the modules whose centre satisfies `keep`.
    pub fn keep_where(&mut self, mut keep: impl FnMut([f64; 3]) -> bool) {
        self.remove_where(|c| !keep(c));
    }

    /// Modules present in the slab `i` (modules with x index `i`).
    pub fn slab_count(&self, i: usize) -> usize {
        let [_, ny, nz] = self.modules;
        let start = self.index([i, 0, 0]);
        self.present[start..start + ny * nz]
            .iter()
            .filter(|&&p| p)
            .count()
    }

    /// Modules present around corner node `c` (of the 8 that share it).
    fn modules_at_corner(&self, c: [usize; 3]) -> usize {
        let mut n = 0;
        for di in 0..2 {
            for dj in 0..2 {
                for dk in 0..2 {
                    let m = [c[0] as i64 - di, c[1] as i64 - dj, c[2] as i64 - dk];
                    n += usize::from(self.has(m));
                }
            }
        }
        n
    }

    /// Modules present around the corner-lattice edge from `c` along `axis` (of the 4 that
    /// share it).
    fn modules_at_edge(&self, c: [usize; 3], axis: usize) -> usize {
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        let mut n = 0;
        for da in 0..2 {
            for db in 0..2 {
                let mut m = c.map(|v| v as i64);
                m[a] -= da;
                m[b] -= db;
                n += usize::from(self.has(m));
            }
        }
        n
    }

    /// The lattice of the body (see the module docs for its rules and numbering).
    ///
    /// The nodes are numbered in one pass; the bars are made slab by slab (the corner nodes of
    /// the plane `x = i L`, then the centre nodes of the slab after it) in parallel, each node's
    /// bars to higher-numbered nodes in the order of those, so that they come out sorted by
    /// their ends (as `lattice::sort_bars` would leave them), without a sort: the same lattice
    /// on any number of threads.
    pub fn generate(&self) -> Lattice {
        let mut lat = Lattice {
            module_size: self.module_size,
            ..Lattice::default()
        };
        let ids = self.number_nodes(&mut lat);
        // Bars per slab (counted first, so that every slab writes its own part of the arrays,
        // which are allocated once).
        let nx = self.modules[0];
        let counts: Vec<usize> = (0..=nx)
            .into_par_iter()
            .map(|i| {
                let mut n = 0;
                self.slab_bars(&ids, i, |_| n += 1);
                n
            })
            .collect();
        let total: usize = counts.iter().sum();
        lat.ends = vec![[0; 2]; total];
        lat.family = vec![Family::CornerNormal; total];
        lat.boundary_factor = vec![0.0; total];
        let mut parts = Vec::with_capacity(counts.len());
        let (mut e, mut f, mut b) = (
            &mut lat.ends[..],
            &mut lat.family[..],
            &mut lat.boundary_factor[..],
        );
        for &n in &counts {
            let (e0, e1) = std::mem::take(&mut e).split_at_mut(n);
            let (f0, f1) = std::mem::take(&mut f).split_at_mut(n);
            let (b0, b1) = std::mem::take(&mut b).split_at_mut(n);
            parts.push((e0, f0, b0));
            (e, f, b) = (e1, f1, b1);
        }
        parts
            .into_par_iter()
            .enumerate()
            .for_each(|(i, (e, f, b))| {
                let mut k = 0;
                self.slab_bars(&ids, i, |bar| {
                    (e[k], f[k], b[k]) = (bar.ends, bar.family, bar.factor);
                    k += 1;
                });
            });
        lat
    }

    /// The body's nodes, numbered as [`Body::generate`] numbers them, without bars: what a
    /// part of the lattice needs of the whole (the node sets of a test, the random
    /// coordinates, the bounds) before it makes its own bars ([`Body::part_lattice`]). 32
    /// bytes per node in the lattice and 4 in the numbering.
    pub fn nodes(&self) -> BodyNodes {
        let mut lattice = Lattice {
            module_size: self.module_size,
            ..Lattice::default()
        };
        let ids = self.number_nodes(&mut lattice);
        BodyNodes { lattice, ids }
    }

    /// Per node `i`, the number of bars whose first end is below `i` (`nodes + 1` entries):
    /// the bars' numbering of [`Body::generate`], counted slab by slab without making them.
    pub fn bar_start(&self, nodes: &BodyNodes) -> Vec<u32> {
        let ids = &nodes.ids;
        let nn = nodes.lattice.node_count();
        let per_slab: Vec<Vec<u32>> = (0..ids.slab_start.len() - 1)
            .into_par_iter()
            .map(|i| {
                let lo = ids.slab_start[i];
                let mut counts = vec![0u32; ids.slab_start[i + 1] - lo];
                self.slab_bars(ids, i, |b| counts[b.ends[0] as usize - lo] += 1);
                counts
            })
            .collect();
        let mut start = Vec::with_capacity(nn + 1);
        let mut total = 0u32;
        start.push(0);
        for c in per_slab.iter().flatten() {
            total += c;
            start.push(total);
        }
        start
    }

    /// The lattice of the part of the body that owns the nodes `lo..hi` (`docs/parallel.md`):
    /// the nodes `base..end` (numbered from `base`), its halo bars (those of lower nodes that
    /// end on its nodes), then its own bars (those whose first end it owns), every bar as
    /// [`Body::generate`] makes it, with the part's place in the whole (`bar_start` from
    /// [`Body::bar_start`]; `loading` the whole lattice's, for the part's constraints). Only
    /// the slabs that hold its bars are made.
    pub fn part_lattice(
        &self,
        nodes: &BodyNodes,
        bar_start: &[u32],
        loading: &crate::solver::Loading,
        index: usize,
        lo: usize,
        hi: usize,
    ) -> (Lattice, crate::part::Part) {
        let ids = &nodes.ids;
        let mut bars: Vec<NewBar> = Vec::new();
        let mut halo_ids = Vec::new();
        if lo < hi {
            // A slab's bars end in it or on the next plane of corners, so the halo bars of
            // `lo..hi` start in the slab of `lo` or the one before.
            let first = ids.slab_of(lo).saturating_sub(1);
            let last = ids.slab_of(hi - 1);
            let slabs: Vec<(Vec<NewBar>, Vec<u32>)> = (first..=last)
                .into_par_iter()
                .map(|i| {
                    let (mut own, mut halo) = (Vec::new(), Vec::new());
                    // The `k`-th bar of node `f` is bar `bar_start[f] + k` of the whole.
                    let (mut f, mut k) = (usize::MAX, 0u32);
                    self.slab_bars(ids, i, |b| {
                        let [a, j] = b.ends.map(|e| e as usize);
                        if a != f {
                            (f, k) = (a, 0);
                        }
                        if (lo..hi).contains(&a) {
                            own.push(b);
                        } else if a < lo && (lo..hi).contains(&j) {
                            halo.push(bar_start[a] + k);
                            own.push(b);
                        }
                        k += 1;
                    });
                    (own, halo)
                })
                .collect();
            for (b, h) in slabs {
                bars.extend(b);
                halo_ids.extend(h);
            }
        }
        let halo_bars = halo_ids.len();
        let base = bars[..halo_bars]
            .iter()
            .map(|b| b.ends[0] as usize)
            .min()
            .unwrap_or(lo)
            .min(lo);
        let end = bars[halo_bars..]
            .iter()
            .map(|b| b.ends[1] as usize + 1)
            .max()
            .unwrap_or(hi)
            .max(hi);
        let all = &nodes.lattice;
        let lattice = Lattice {
            positions: all.positions[base..end].to_vec(),
            mass_factor: all.mass_factor[base..end].to_vec(),
            ends: bars
                .iter()
                .map(|b| b.ends.map(|e| e - base as u32))
                .collect(),
            family: bars.iter().map(|b| b.family).collect(),
            boundary_factor: bars.iter().map(|b| b.factor).collect(),
            module_size: self.module_size,
        };
        let part = crate::part::Part {
            index,
            base,
            lo,
            hi,
            end,
            halo_bars,
            bar_lo: bar_start[lo] as usize,
            bar_hi: bar_start[hi] as usize,
            constraints: crate::part::constraints_in(loading, lo, hi),
            halo_ids,
        };
        (lattice, part)
    }

    /// The nodes, numbered in one pass: their positions and masses into `lat`, and the number
    /// of every corner and centre node (corners indexed `(i (ny + 1) + j) (nz + 1) + k`,
    /// centres as their module), [`NodeIds::NONE`] where the node is absent.
    fn number_nodes(&self, lat: &mut Lattice) -> NodeIds {
        let [nx, ny, nz] = self.modules;
        let l = self.module_size;
        let mut ids = NodeIds {
            corner: vec![NodeIds::NONE; (nx + 1) * (ny + 1) * (nz + 1)],
            centre: vec![NodeIds::NONE; nx * ny * nz],
            ny,
            nz,
            slab_start: Vec::with_capacity(nx + 2),
        };
        let mut next = 0u32;
        for i in 0..=nx {
            ids.slab_start.push(next as usize);
            for j in 0..=ny {
                for k in 0..=nz {
                    let n = self.modules_at_corner([i, j, k]);
                    if n > 0 {
                        let c = ids.corner_at(i, j, k);
                        ids.corner[c] = next;
                        next += 1;
                        lat.positions
                            .push([i as f64 * l, j as f64 * l, k as f64 * l]);
                        lat.mass_factor.push(n as f64 / 16.0);
                    }
                }
            }
            if i < nx {
                for j in 0..ny {
                    for k in 0..nz {
                        let idx = self.index([i, j, k]);
                        if self.present[idx] {
                            ids.centre[idx] = next;
                            next += 1;
                            lat.positions.push([
                                (i as f64 + 0.5) * l,
                                (j as f64 + 0.5) * l,
                                (k as f64 + 0.5) * l,
                            ]);
                            lat.mass_factor.push(0.5);
                        }
                    }
                }
            }
        }
        ids.slab_start.push(next as usize);
        ids
    }

    /// The bars of slab `i` (those whose lower-numbered end is a corner node of the plane
    /// `x = i L` or a centre node of the modules `i`), in order of their ends, to `emit`:
    ///
    /// - from a corner node: the corner-lattice normal bars along `+x`, `+y`, `+z` (the
    ///   edges with a module around them, of factor `modules / 4`) and the diagonals to the
    ///   centres of the present modules `i` around it (numbered after the plane's corners);
    /// - from a centre node: the centre-lattice normal bars to the present modules at `+x`,
    ///   `+y`, `+z` and the diagonals to the module's 4 corners in the plane `x = (i + 1) L`
    ///   (its 4 corners at `x = i L` are numbered before it: those bars are theirs).
    fn slab_bars(&self, ids: &NodeIds, i: usize, mut emit: impl FnMut(NewBar)) {
        let [nx, ny, nz] = self.modules;
        let n = self.modules;
        // A node's bars, sorted by their other end (at most 7).
        let mut own: Vec<NewBar> = Vec::with_capacity(8);
        let mut flush = |own: &mut Vec<NewBar>| {
            own.sort_unstable_by_key(|b| b.ends[1]);
            for b in own.drain(..) {
                emit(b);
            }
        };
        for j in 0..=ny {
            for k in 0..=nz {
                let a = ids.corner[ids.corner_at(i, j, k)];
                if a == NodeIds::NONE {
                    continue;
                }
                let idx = [i, j, k];
                for axis in 0..3 {
                    if idx[axis] == n[axis] {
                        continue;
                    }
                    let count = self.modules_at_edge(idx, axis);
                    if count == 0 {
                        continue;
                    }
                    let mut to = idx;
                    to[axis] += 1;
                    own.push(NewBar::new(
                        a,
                        ids.corner[ids.corner_at(to[0], to[1], to[2])],
                        Family::CornerNormal,
                        count as f64 / 4.0,
                    ));
                }
                if i < nx {
                    for dj in 0..2 {
                        for dk in 0..2 {
                            let m = [i as i64, j as i64 - dj, k as i64 - dk];
                            if self.has(m) {
                                let c = ids.centre[self.index(m.map(|v| v as usize))];
                                own.push(NewBar::new(a, c, Family::Diagonal, 1.0));
                            }
                        }
                    }
                }
                flush(&mut own);
            }
        }
        if i == nx {
            return;
        }
        for j in 0..ny {
            for k in 0..nz {
                let idx = [i, j, k];
                let c = ids.centre[self.index(idx)];
                if c == NodeIds::NONE {
                    continue;
                }
                for axis in 0..3 {
                    if idx[axis] + 1 < n[axis] {
                        let mut to = idx;
                        to[axis] += 1;
                        let d = ids.centre[self.index(to)];
                        if d != NodeIds::NONE {
                            own.push(NewBar::new(c, d, Family::CentreNormal, 1.0));
                        }
                    }
                }
                for dj in 0..2 {
                    for dk in 0..2 {
                        let corner = ids.corner[ids.corner_at(i + 1, j + dj, k + dk)];
                        own.push(NewBar::new(c, corner, Family::Diagonal, 1.0));
                    }
                }
                flush(&mut own);
            }
        }
    }
}

/// A body's nodes without its bars ([`Body::nodes`]).
pub struct BodyNodes {
    /// The nodes' positions and mass factors (no bars).
    pub lattice: Lattice,
    ids: NodeIds,
}

/// The numbers of a body's nodes (`Body::number_nodes`).
struct NodeIds {
    corner: Vec<u32>,
    centre: Vec<u32>,
    ny: usize,
    nz: usize,
    /// The first node of each slab (its plane of corners, then its centres), and one past the
    /// last node: `nx + 2` entries.
    slab_start: Vec<usize>,
}

impl NodeIds {
    /// The slab whose nodes include node `n`.
    fn slab_of(&self, n: usize) -> usize {
        self.slab_start
            .partition_point(|&s| s <= n)
            .saturating_sub(1)
    }
}

impl NodeIds {
    /// An absent node.
    const NONE: u32 = u32::MAX;

    fn corner_at(&self, i: usize, j: usize, k: usize) -> usize {
        (i * (self.ny + 1) + j) * (self.nz + 1) + k
    }
}

/// A bar as `Body::slab_bars` makes it: its ends in increasing order, family and boundary
/// factor.
#[derive(Clone, Copy)]
struct NewBar {
    ends: [u32; 2],
    family: Family,
    factor: f64,
}

impl NewBar {
    fn new(a: u32, b: u32, family: Family, factor: f64) -> NewBar {
        NewBar {
            ends: [a.min(b), a.max(b)],
            family,
            factor,
        }
    }
}

/// Shapes that keep modules of a box, by the position of their centres. Lengths in m, in the
/// box's frame (origin at a corner, x the long axis, z up).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// The whole box.
    Box,
    /// A circular cylinder along `axis` through the centre of the box's cross-section, of the
    /// given diameter, over the box's whole extent along the axis.
    Cylinder {
        /// Its axis.
        axis: Axis,
        /// Its diameter \[m\].
        diameter: f64,
    },
    /// A plate along x of thickness the box's y extent, whose width along z narrows from the
    /// box's z extent (the end width) to `neck_width` at mid-length along two circular flanks
    /// of radius `flank_radius`, symmetric about the mid-plane `z = W/2` (van Vliet and van
    /// Mier's dog-bones).
    DogBone {
        /// Width at mid-length \[m\].
        neck_width: f64,
        /// Radius of the flanks \[m\].
        flank_radius: f64,
    },
}

impl Shape {
    /// Whether a point of the box (a module centre) is inside the shape; `dims` is the box.
    pub fn contains(&self, dims: [f64; 3], p: [f64; 3]) -> bool {
        match *self {
            Shape::Box => true,
            Shape::Cylinder { axis, diameter } => {
                let a = axis.index();
                let (u, v) = ((a + 1) % 3, (a + 2) % 3);
                let du = p[u] - 0.5 * dims[u];
                let dv = p[v] - 0.5 * dims[v];
                du * du + dv * dv <= 0.25 * diameter * diameter
            }
            Shape::DogBone {
                neck_width,
                flank_radius,
            } => {
                let half = 0.5 * dog_bone_width(dims, neck_width, flank_radius, p[0]);
                (p[2] - 0.5 * dims[2]).abs() <= half
            }
        }
    }
}

/// Width of a dog-bone at `x`: `neck + 2 (R - sqrt(R^2 - (x - xc)^2))` on the flanks, the end
/// width where that exceeds it.
pub fn dog_bone_width(dims: [f64; 3], neck: f64, radius: f64, x: f64) -> f64 {
    let dx = x - 0.5 * dims[0];
    let end = dims[2];
    if dx.abs() >= radius {
        return end;
    }
    (neck + 2.0 * (radius - (radius * radius - dx * dx).sqrt())).min(end)
}

/// A thin planar slot cut into the body: the modules whose centres lie within `width / 2` of
/// the plane `x_normal = position`, within `depth` of the face it starts from, and within the
/// extent across the body are removed, so no bar joins the notch's two faces. With the default
/// width of one module and a plane through module centres it is one layer of modules.
#[derive(Clone, Debug, PartialEq)]
pub struct Notch {
    /// The notch plane's normal.
    pub normal: Axis,
    /// The plane's position along the normal \[m\].
    pub position: f64,
    /// The axis along which it runs in from a face.
    pub from_axis: Axis,
    /// Whether it starts from the face at the largest coordinate of `from_axis` (else the
    /// smallest).
    pub from_high: bool,
    /// How deep it runs in \[m\].
    pub depth: f64,
    /// The slot's width along the normal \[m\].
    pub width: f64,
    /// Its extent along the third axis \[m\], `(lo, hi)`; `None`: the whole body.
    pub extent: Option<(f64, f64)>,
}

impl Notch {
    /// Whether a module centre lies in the slot.
    pub fn contains(&self, dims: [f64; 3], l: f64, p: [f64; 3]) -> bool {
        let tol = 1e-9 * l;
        let n = self.normal.index();
        let f = self.from_axis.index();
        let third = 3 - n - f;
        let from_face = if self.from_high { dims[f] - p[f] } else { p[f] };
        (p[n] - self.position).abs() <= 0.5 * self.width + tol
            && from_face < self.depth + tol
            && self
                .extent
                .is_none_or(|(lo, hi)| p[third] >= lo - tol && p[third] <= hi + tol)
    }
}

/// A hole removed from the body: the modules whose centres lie inside.
#[derive(Clone, Debug, PartialEq)]
pub enum Hole {
    /// A ball.
    Sphere {
        /// Centre \[m\].
        centre: [f64; 3],
        /// Radius \[m\].
        radius: f64,
    },
    /// An infinite circular cylinder along `axis` through `centre`.
    Cylinder {
        /// Its axis.
        axis: Axis,
        /// A point of the axis \[m\].
        centre: [f64; 3],
        /// Radius \[m\].
        radius: f64,
    },
}

impl Hole {
    /// Whether a point is inside the hole.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        match *self {
            Hole::Sphere { centre, radius } => {
                let d = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= radius * radius
            }
            Hole::Cylinder {
                axis,
                centre,
                radius,
            } => {
                let a = axis.index();
                let (u, v) = ((a + 1) % 3, (a + 2) % 3);
                let (du, dv) = (p[u] - centre[u], p[v] - centre[v]);
                du * du + dv * dv <= radius * radius
            }
        }
    }
}

impl Body {
    /// The box with a shape, notches and holes applied.
    pub fn shaped(
        modules: [usize; 3],
        module_size: f64,
        shape: &Shape,
        notches: &[Notch],
        holes: &[Hole],
    ) -> Result<Body, BodyError> {
        let mut b = Body::full(modules, module_size)?;
        let dims = b.dimensions();
        b.keep_where(|c| shape.contains(dims, c));
        b.cut(notches, holes);
        Ok(b)
    }

    /// Removes the modules of the notches and holes.
    pub fn cut(&mut self, notches: &[Notch], holes: &[Hole]) {
        let dims = self.dimensions();
        let l = self.module_size;
        self.remove_where(|c| {
            notches.iter().any(|n| n.contains(dims, l, c)) || holes.iter().any(|h| h.contains(c))
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::BoxSpec;

    /// The lattice of the body by the plain route: bars in generation order, then sorted
    /// (the reference `Body::generate` is tested against).
    fn generate_plain(body: &Body) -> Lattice {
        let [nx, ny, nz] = body.modules;
        // The nodes as `generate` numbers them (one numbering for both routes; the box test
        // checks it against the box generator's).
        let mut lat = Lattice {
            module_size: body.module_size,
            ..Lattice::default()
        };
        let ids = body.number_nodes(&mut lat);
        let (corner_id, centre_id) = (&ids.corner, &ids.centre);
        let corner_at = |i: usize, j: usize, k: usize| ids.corner_at(i, j, k);
        const NONE: u32 = NodeIds::NONE;
        let push = |lat: &mut Lattice, a: u32, b: u32, f: Family, factor: f64| {
            lat.ends.push([a.min(b), a.max(b)]);
            lat.family.push(f);
            lat.boundary_factor.push(factor);
        };
        let n = [nx, ny, nz];
        for i in 0..=nx {
            for j in 0..=ny {
                for k in 0..=nz {
                    let idx = [i, j, k];
                    for axis in 0..3 {
                        if idx[axis] == n[axis] {
                            continue;
                        }
                        let count = body.modules_at_edge(idx, axis);
                        if count == 0 {
                            continue;
                        }
                        let mut to = idx;
                        to[axis] += 1;
                        push(
                            &mut lat,
                            corner_id[corner_at(i, j, k)],
                            corner_id[corner_at(to[0], to[1], to[2])],
                            Family::CornerNormal,
                            count as f64 / 4.0,
                        );
                    }
                }
            }
        }
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    let idx = [i, j, k];
                    let c = centre_id[body.index(idx)];
                    if c == NONE {
                        continue;
                    }
                    for axis in 0..3 {
                        if idx[axis] + 1 < n[axis] {
                            let mut to = idx;
                            to[axis] += 1;
                            let d = centre_id[body.index(to)];
                            if d != NONE {
                                push(&mut lat, c, d, Family::CentreNormal, 1.0);
                            }
                        }
                    }
                    for di in 0..2 {
                        for dj in 0..2 {
                            for dk in 0..2 {
                                push(
                                    &mut lat,
                                    c,
                                    corner_id[corner_at(i + di, j + dj, k + dk)],
                                    Family::Diagonal,
                                    1.0,
                                );
                            }
                        }
                    }
                }
            }
        }
        crate::lattice::sort_bars(&mut lat);
        lat
    }

    #[test]
    fn the_slab_by_slab_lattice_is_that_of_the_plain_route_on_any_body() {
        // Random masks (a module kept with probability 0.3 to 0.9, from a fixed hash), a
        // notched and a holed body, on 1 to 3 threads: the same nodes, masses, bars, families
        // and factors, bit for bit, in the same order.
        let hash = |seed: u64, i: u64| {
            let mut z =
                seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i.wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z ^= z >> 31;
            z = z.wrapping_mul(0x94D0_49BB_1331_11EB);
            (z >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut bodies = Vec::new();
        for (seed, modules, keep) in [
            (1, [4, 3, 5], 0.9),
            (2, [6, 2, 3], 0.6),
            (3, [3, 5, 4], 0.3),
            (4, [1, 4, 4], 0.7),
            (5, [9, 1, 1], 0.8),
        ] {
            let n = modules.iter().product::<usize>();
            let mask = (0..n).map(|m| hash(seed, m as u64) < keep).collect();
            bodies.push(Body::from_mask(modules, 0.1, mask).unwrap());
        }
        let mut notched = Body::full([12, 3, 4], 0.1).unwrap();
        notched.remove_where(|c| (c[0] - 0.6).abs() < 0.06 && c[2] < 0.2);
        bodies.push(notched);
        let mut holed = Body::full([6, 6, 3], 0.1).unwrap();
        holed.remove_where(|c| (c[0] - 0.3).powi(2) + (c[1] - 0.3).powi(2) < 0.02);
        bodies.push(holed);
        for body in &bodies {
            let want = generate_plain(body);
            assert!(want.bar_count() > 0);
            for threads in 1..=3 {
                let got = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| body.generate());
                let what = format!(
                    "{:?}, {} modules, {threads} threads",
                    body.modules(),
                    body.present_count()
                );
                assert_eq!(got.positions, want.positions, "{what}");
                assert_eq!(got.mass_factor, want.mass_factor, "{what}");
                assert_eq!(got.ends, want.ends, "{what}");
                assert_eq!(got.family, want.family, "{what}");
                assert_eq!(got.boundary_factor, want.boundary_factor, "{what}");
            }
        }
    }

    #[test]
    fn a_full_box_is_the_box_generator_s_lattice() {
        // Same nodes, masses, bars, families and factors, bit for bit, in the same order.
        for modules in [[1, 1, 1], [2, 1, 1], [3, 2, 4], [5, 1, 2], [7, 3, 3]] {
            let a = Body::full(modules, 0.3).unwrap().generate();
            let b = BoxSpec {
                modules,
                module_size: 0.3,
            }
            .generate();
            assert_eq!(a.positions, b.positions, "{modules:?}");
            assert_eq!(a.mass_factor, b.mass_factor, "{modules:?}");
            assert_eq!(a.ends, b.ends, "{modules:?}");
            assert_eq!(a.family, b.family, "{modules:?}");
            assert_eq!(a.boundary_factor, b.boundary_factor, "{modules:?}");
        }
    }

    /// Totals of a lattice: mass factors, and the factor sum per family.
    fn sums(lat: &Lattice) -> (f64, [f64; 3], usize) {
        let mut f = [0.0; 3];
        for b in 0..lat.bar_count() {
            f[lat.family[b] as usize] += lat.boundary_factor[b];
        }
        (lat.mass_factor.iter().sum(), f, lat.node_count())
    }

    #[test]
    fn a_box_with_one_module_removed() {
        // 3 x 3 x 3 with the central module removed: a closed cavity. Exact counts: the box
        // has 64 corner + 27 centre nodes; the cavity removes one centre node and no corner
        // node (each of its corners touches 7 other modules). Bars: the box's 3 * 3 * 16 = 144
        // corner normals stay (each cavity edge has 3 other modules), its 3 * 2 * 9 = 54
        // centre normals lose the 6 that end at the removed centre, its 216 diagonals lose 8.
        let mut body = Body::full([3, 3, 3], 1.0).unwrap();
        body.remove_where(|c| c == [1.5, 1.5, 1.5]);
        let lat = body.generate();
        let count = |f: Family| lat.family.iter().filter(|&&x| x == f).count();
        assert_eq!(lat.node_count(), 64 + 26);
        assert_eq!(count(Family::CornerNormal), 144);
        assert_eq!(count(Family::CentreNormal), 54 - 6);
        assert_eq!(count(Family::Diagonal), 216 - 8);
        let (mass, f, _) = sums(&lat);
        // Mass: one module of rho L^3 per present module (to round-off, 1e-12).
        assert!((mass - 26.0).abs() < 1e-12, "{mass}");
        // Corner-normal factors: each present module owns 1/4 of each of its 12 edges.
        assert!((f[0] - 26.0 * 3.0).abs() < 1e-12, "{}", f[0]);
        // The 12 edges of the cavity lose a quarter each: factor 3/4.
        let three_quarters = lat
            .boundary_factor
            .iter()
            .zip(&lat.family)
            .filter(|&(&x, &fam)| fam == Family::CornerNormal && x == 0.75)
            .count();
        assert_eq!(three_quarters, 12);
    }

    #[test]
    fn an_l_shape() {
        // 2 x 1 x 2 modules with module (1, 0, 1) removed: an L of 3 modules.
        let mut body = Body::full([2, 1, 2], 1.0).unwrap();
        body.remove_where(|c| c[0] > 1.0 && c[2] > 1.0);
        let lat = body.generate();
        // Corner nodes of the 3 modules: the 3 x 2 x 3 grid less the 2 nodes at x = 2, z = 2.
        assert_eq!(lat.node_count(), 18 - 2 + 3);
        let (mass, f, _) = sums(&lat);
        assert!((mass - 3.0).abs() < 1e-12, "{mass}");
        assert!((f[0] - 3.0 * 3.0).abs() < 1e-12, "{}", f[0]);
        // The re-entrant edge (x = 1, z = 1, along y) is shared by 3 of its 4 modules.
        let p = |i: u32| lat.positions[i as usize];
        let reentrant: Vec<f64> = (0..lat.bar_count())
            .filter(|&b| {
                let [i, j] = lat.ends[b];
                lat.family[b] == Family::CornerNormal
                    && p(i)[0] == 1.0
                    && p(j)[0] == 1.0
                    && p(i)[2] == 1.0
                    && p(j)[2] == 1.0
            })
            .map(|b| lat.boundary_factor[b])
            .collect();
        assert_eq!(reentrant, vec![0.75]);
        // Two centre normals: (0,0,0)-(1,0,0) and (0,0,0)-(0,0,1).
        assert_eq!(
            lat.family
                .iter()
                .filter(|&&x| x == Family::CentreNormal)
                .count(),
            2
        );
    }

    #[test]
    fn every_bar_s_factor_counts_its_modules() {
        // On a cylinder with a hole, recount each corner-normal bar's modules from the body
        // and compare with its factor; every bar's length is that of its family.
        let body = Body::shaped(
            [6, 9, 9],
            0.1,
            &Shape::Cylinder {
                axis: Axis::X,
                diameter: 0.8,
            },
            &[],
            &[Hole::Sphere {
                centre: [0.3, 0.45, 0.45],
                radius: 0.2,
            }],
        )
        .unwrap();
        let lat = body.generate();
        let l = 0.1;
        for b in 0..lat.bar_count() {
            let [i, j] = lat.ends[b];
            let (p, q) = (lat.positions[i as usize], lat.positions[j as usize]);
            let len = crate::lattice::distance(p, q);
            if lat.family[b] == Family::CornerNormal {
                let axis = (0..3).find(|&a| (p[a] - q[a]).abs() > 0.5 * l).unwrap();
                let c = p.map(|v| (v / l).round() as usize);
                let expected = body.modules_at_edge(c, axis) as f64 / 4.0;
                assert_eq!(lat.boundary_factor[b], expected, "bar {b}");
                assert!((len - l).abs() < 1e-12);
            } else if lat.family[b] == Family::Diagonal {
                assert!((len - 3f64.sqrt() / 2.0 * l).abs() < 1e-12);
            }
        }
        let (mass, f, _) = sums(&lat);
        let present = body.present_count() as f64;
        assert!(present > 0.0 && present < 6.0 * 81.0);
        assert!((mass - present).abs() < 1e-9, "{mass} vs {present}");
        assert!((f[0] - 3.0 * present).abs() < 1e-9);
        // Every node is used by some bar.
        let mut used = vec![false; lat.node_count()];
        for e in &lat.ends {
            used[e[0] as usize] = true;
            used[e[1] as usize] = true;
        }
        assert!(used.iter().all(|&u| u));
    }

    #[test]
    fn no_bar_crosses_a_notch() {
        // A beam of 9 x 2 x 6 modules with a notch at mid-span (a module centre plane) from
        // the bottom, 3 modules deep.
        let l = 0.01;
        let notch = Notch {
            normal: Axis::X,
            position: 4.5 * l,
            from_axis: Axis::Z,
            from_high: false,
            depth: 3.0 * l,
            width: l,
            extent: None,
        };
        let body = Body::shaped([9, 2, 6], l, &Shape::Box, &[notch], &[]).unwrap();
        assert_eq!(body.present_count(), 9 * 2 * 6 - 2 * 3);
        let lat = body.generate();
        let tol = 1e-12;
        for (b, &[i, j]) in lat.ends.iter().enumerate() {
            let (p, q) = (lat.positions[i as usize], lat.positions[j as usize]);
            // A bar joins the two faces x <= 4 L and x >= 5 L below the tip z = 3 L when its
            // ends lie on either side of the slot and it passes below the tip.
            let (lo, hi) = (p[0].min(q[0]), p[0].max(q[0]));
            let crosses = lo < 4.5 * l && hi > 4.5 * l;
            let below_tip = p[2].max(q[2]) < 3.0 * l - tol;
            assert!(!(crosses && below_tip), "bar {b}: {p:?} - {q:?}");
        }
        // Above the tip the body is whole: a bar crosses the plane at every corner-normal
        // position of z in 3 L..6 L.
        let crossing = lat
            .ends
            .iter()
            .zip(&lat.family)
            .filter(|&(&[i, j], &f)| {
                let (p, q) = (lat.positions[i as usize], lat.positions[j as usize]);
                f == Family::CornerNormal && p[0].min(q[0]) < 4.5 * l && p[0].max(q[0]) > 4.5 * l
            })
            .count();
        assert_eq!(crossing, 3 * 4);
    }

    #[test]
    fn cylinder_mass() {
        // A disc of diameter 20 modules, 4 modules thick (axis y). Mass = rho x (present
        // modules) x L^3, to 1e-12 relative.
        let body = Body::shaped(
            [20, 4, 20],
            0.005,
            &Shape::Cylinder {
                axis: Axis::Y,
                diameter: 0.1,
            },
            &[],
            &[],
        )
        .unwrap();
        let lat = body.generate();
        let mass: f64 = lat.mass_factor.iter().sum();
        let n = body.present_count() as f64;
        assert!(((mass - n) / n).abs() < 1e-12);
        // The voxel disc's area against pi D^2 / 4 = 100 pi modules per slice: within 3 %.
        let per_slice = n / 4.0;
        let disc = std::f64::consts::PI * 100.0;
        assert!(
            (per_slice / disc - 1.0).abs() < 0.03,
            "{per_slice} vs {disc}"
        );
    }
}
