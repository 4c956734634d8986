//! Lattices as lists of nodes and bars, and the generator of the Nayfeh-Hefzy cubic box
//! (`docs/model.md` §1 to §3).
//!
//! The solver never sees a box: it works on a [`Lattice`] (reference positions, lumped mass
//! factors, bar ends, bar family and boundary factor), which any generator may produce.

use rayon::prelude::*;

/// The three bar families of the cubic module.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Family {
    /// Normal bars of length `L` between neighbouring corner nodes.
    CornerNormal = 0,
    /// Normal bars of length `L` between the centre nodes of adjacent modules.
    CentreNormal = 1,
    /// Diagonal bars of length `sqrt(3) L / 2`, from a module's centre to its corners.
    Diagonal = 2,
}

impl Family {
    /// All families, in their numeric order.
    pub const ALL: [Family; 3] = [Family::CornerNormal, Family::CentreNormal, Family::Diagonal];

    /// A short name for tables and files.
    pub fn name(self) -> &'static str {
        match self {
            Family::CornerNormal => "corner-normal",
            Family::CentreNormal => "centre-normal",
            Family::Diagonal => "diagonal",
        }
    }

    /// Whether the family is the diagonal one.
    pub fn is_diagonal(self) -> bool {
        self == Family::Diagonal
    }
}

/// A lattice: nodes and bars with the geometric data the material needs.
#[derive(Clone, Debug, Default)]
pub struct Lattice {
    /// Reference position of every node \[m\].
    pub positions: Vec<[f64; 3]>,
    /// Lumped mass of every node as a multiple of `rho L^3` (`docs/model.md` §3).
    pub mass_factor: Vec<f64>,
    /// The two end nodes of every bar.
    pub ends: Vec<[u32; 2]>,
    /// The family of every bar.
    pub family: Vec<Family>,
    /// Boundary factor of every bar (1, 1/2 or 1/4), applied to its `EA` and its fracture area
    /// (`docs/model.md` §2).
    pub boundary_factor: Vec<f64>,
    /// The module size `L` \[m\].
    pub module_size: f64,
}

impl Lattice {
    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of bars.
    pub fn bar_count(&self) -> usize {
        self.ends.len()
    }

    /// Reference length of bar `b`.
    pub fn bar_length(&self, b: usize) -> f64 {
        let [i, j] = self.ends[b];
        distance(self.positions[i as usize], self.positions[j as usize])
    }

    /// Axis-aligned bounds of the reference positions.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.positions {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        (lo, hi)
    }
}

/// Euclidean distance.
pub fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// A box of `n\[0\] * n\[1\] * n\[2\]` cubic modules of side `module_size`, x the long axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxSpec {
    /// Modules along x, y, z.
    pub modules: [usize; 3],
    /// Module side `L` \[m\].
    pub module_size: f64,
}

/// Closed-form counts of a box lattice (`docs/model.md` §1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoxCounts {
    /// `(nx+1)(ny+1)(nz+1)`.
    pub corner_nodes: usize,
    /// `nx ny nz`.
    pub centre_nodes: usize,
    /// `nx(ny+1)(nz+1) + (nx+1)ny(nz+1) + (nx+1)(ny+1)nz`.
    pub corner_normal_bars: usize,
    /// `(nx-1)ny nz + nx(ny-1)nz + nx ny(nz-1)`.
    pub centre_normal_bars: usize,
    /// `8 nx ny nz`.
    pub diagonal_bars: usize,
}

impl BoxCounts {
    /// Total nodes.
    pub fn nodes(&self) -> usize {
        self.corner_nodes + self.centre_nodes
    }
    /// Total bars.
    pub fn bars(&self) -> usize {
        self.corner_normal_bars + self.centre_normal_bars + self.diagonal_bars
    }
}

impl BoxSpec {
    /// The closed-form counts, computed in `u128` and refused (None) past `usize`.
    pub fn counts(&self) -> Option<BoxCounts> {
        let [nx, ny, nz] = self.modules.map(|n| n as u128);
        if nx == 0 || ny == 0 || nz == 0 {
            return None;
        }
        let c = |v: u128| usize::try_from(v).ok();
        Some(BoxCounts {
            corner_nodes: c((nx + 1) * (ny + 1) * (nz + 1))?,
            centre_nodes: c(nx * ny * nz)?,
            corner_normal_bars: c(nx * (ny + 1) * (nz + 1)
                + (nx + 1) * ny * (nz + 1)
                + (nx + 1) * (ny + 1) * nz)?,
            centre_normal_bars: c((nx - 1) * ny * nz + nx * (ny - 1) * nz + nx * ny * (nz - 1))?,
            diagonal_bars: c(8 * nx * ny * nz)?,
        })
    }

    /// Body dimensions `n L` along each axis \[m\].
    pub fn dimensions(&self) -> [f64; 3] {
        self.modules.map(|n| n as f64 * self.module_size)
    }

    /// Generates the lattice. Nodes are numbered slab by slab along x (the corner nodes of the
    /// plane `x = i L`, then the centre nodes of the slab `i L < x < (i+1) L`), so that the bars
    /// of a node are near it in memory; bars are sorted by their first node.
    ///
    /// Panics only if the counts overflow `u32` node indices; callers check
    /// [`BoxSpec::counts`] first.
    pub fn generate(&self) -> Lattice {
        let [nx, ny, nz] = self.modules;
        let l = self.module_size;
        let corner_plane = (ny + 1) * (nz + 1);
        let centre_plane = ny * nz;
        let slab = corner_plane + centre_plane;
        let corner = |i: usize, j: usize, k: usize| -> u32 { (i * slab + j * (nz + 1) + k) as u32 };
        let centre =
            |i: usize, j: usize, k: usize| -> u32 { (i * slab + corner_plane + j * nz + k) as u32 };
        let counts = self.counts().expect("box counts checked by the caller");
        let mut lat = Lattice {
            positions: Vec::with_capacity(counts.nodes()),
            mass_factor: Vec::with_capacity(counts.nodes()),
            ends: Vec::with_capacity(counts.bars()),
            family: Vec::with_capacity(counts.bars()),
            boundary_factor: Vec::with_capacity(counts.bars()),
            module_size: l,
        };
        let on_boundary = |idx: usize, n: usize| usize::from(idx == 0 || idx == n);
        for i in 0..=nx {
            for j in 0..=ny {
                for k in 0..=nz {
                    let b = on_boundary(i, nx) + on_boundary(j, ny) + on_boundary(k, nz);
                    lat.positions
                        .push([i as f64 * l, j as f64 * l, k as f64 * l]);
                    lat.mass_factor.push(0.5 * 0.5f64.powi(b as i32));
                }
            }
            if i < nx {
                for j in 0..ny {
                    for k in 0..nz {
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
        let push = |lat: &mut Lattice, a: u32, b: u32, f: Family, factor: f64| {
            lat.ends.push([a.min(b), a.max(b)]);
            lat.family.push(f);
            lat.boundary_factor.push(factor);
        };
        // Corner-lattice normal bars: the factor halves for each transverse coordinate that lies
        // on the body's boundary.
        let n = [nx, ny, nz];
        for i in 0..=nx {
            for j in 0..=ny {
                for k in 0..=nz {
                    let idx = [i, j, k];
                    for axis in 0..3 {
                        if idx[axis] == n[axis] {
                            continue;
                        }
                        let mut next = idx;
                        next[axis] += 1;
                        let transverse = (0..3)
                            .filter(|&a| a != axis)
                            .map(|a| on_boundary(idx[a], n[a]))
                            .sum::<usize>();
                        let factor = 0.5f64.powi(transverse as i32);
                        push(
                            &mut lat,
                            corner(i, j, k),
                            corner(next[0], next[1], next[2]),
                            Family::CornerNormal,
                            factor,
                        );
                    }
                }
            }
        }
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    let c = centre(i, j, k);
                    let idx = [i, j, k];
                    for axis in 0..3 {
                        if idx[axis] + 1 < n[axis] {
                            let mut next = idx;
                            next[axis] += 1;
                            push(
                                &mut lat,
                                c,
                                centre(next[0], next[1], next[2]),
                                Family::CentreNormal,
                                1.0,
                            );
                        }
                    }
                    for di in 0..2 {
                        for dj in 0..2 {
                            for dk in 0..2 {
                                push(
                                    &mut lat,
                                    c,
                                    corner(i + di, j + dj, k + dk),
                                    Family::Diagonal,
                                    1.0,
                                );
                            }
                        }
                    }
                }
            }
        }
        sort_bars(&mut lat);
        lat
    }
}

/// Sorts bars by (first node, second node), keeping the per-bar arrays aligned.
/// The permutation is held as 32-bit indices and each array replaced in turn, so that the
/// sort's extra memory stays at 4 bytes per bar plus the largest array (callers check that
/// the counts fit 32-bit indices).
pub(crate) fn sort_bars(lat: &mut Lattice) {
    let n = u32::try_from(lat.ends.len()).expect("bar count fits 32-bit indices");
    let mut order: Vec<u32> = (0..n).collect();
    // Bars have distinct ends, so the unstable sort gives the one order (on any number of
    // threads).
    order.par_sort_unstable_by_key(|&b| lat.ends[b as usize]);
    fn permute<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[u32]) {
        *v = order.par_iter().map(|&b| v[b as usize]).collect();
    }
    permute(&mut lat.ends, &order);
    permute(&mut lat.family, &order);
    permute(&mut lat.boundary_factor, &order);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(lat: &Lattice, f: Family) -> usize {
        lat.family.iter().filter(|&&x| x == f).count()
    }

    #[test]
    fn counts_match_closed_forms() {
        for modules in [[1, 1, 1], [2, 1, 1], [3, 2, 4], [5, 1, 2], [20, 20, 40]] {
            let spec = BoxSpec {
                modules,
                module_size: 0.1,
            };
            let lat = spec.generate();
            let c = spec.counts().unwrap();
            assert_eq!(lat.node_count(), c.nodes(), "{modules:?}");
            assert_eq!(lat.bar_count(), c.bars(), "{modules:?}");
            assert_eq!(count(&lat, Family::CornerNormal), c.corner_normal_bars);
            assert_eq!(count(&lat, Family::CentreNormal), c.centre_normal_bars);
            assert_eq!(count(&lat, Family::Diagonal), c.diagonal_bars);
        }
        // The peer benchmark's lattice (shared bench README): 34,081 nodes, 226,080 bars.
        let c = BoxSpec {
            modules: [20, 20, 40],
            module_size: 0.01,
        }
        .counts()
        .unwrap();
        assert_eq!((c.nodes(), c.bars()), (34_081, 226_080));
    }

    #[test]
    fn bar_lengths_and_mass() {
        let spec = BoxSpec {
            modules: [3, 2, 4],
            module_size: 0.5,
        };
        let lat = spec.generate();
        for b in 0..lat.bar_count() {
            let expected = if lat.family[b].is_diagonal() {
                3f64.sqrt() / 2.0 * 0.5
            } else {
                0.5
            };
            assert!((lat.bar_length(b) - expected).abs() < 1e-15, "bar {b}");
        }
        // docs/model.md §3: total mass = rho * volume = 24 modules of rho L^3.
        let total: f64 = lat.mass_factor.iter().sum();
        assert!((total - 24.0).abs() < 1e-12, "{total}");
        // No duplicate bars: sorted first, so that `dedup` (which only drops consecutive
        // repeats) sees every repeat, whatever order the generator leaves the bars in.
        let mut ends = lat.ends.clone();
        ends.sort_unstable();
        ends.dedup();
        assert_eq!(ends.len(), lat.bar_count());
    }

    #[test]
    fn boundary_factors_sum_to_module_shares() {
        // Each corner-lattice normal bar along an axis is shared by 4 modules in the interior:
        // the factors along one axis add up to (modules along that axis) * (transverse
        // modules) * 4 / 4, i.e. one full bar per module per axis.
        let spec = BoxSpec {
            modules: [3, 2, 4],
            module_size: 1.0,
        };
        let lat = spec.generate();
        let sum: f64 = (0..lat.bar_count())
            .filter(|&b| lat.family[b] == Family::CornerNormal)
            .map(|b| lat.boundary_factor[b])
            .sum();
        // 3 axes * 24 modules * (1/4 of each of its 4 edges along the axis) = 72 / ... :
        // every module has 4 edges per axis, each edge's share is 1/4 per module it touches.
        assert!((sum - 3.0 * 24.0).abs() < 1e-12, "{sum}");
    }
}
