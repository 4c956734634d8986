//! A model: a lattice with per-bar and per-node parameters, ready for the solver.

use crate::lattice::{Family, Lattice};
use crate::material::Material;

/// Nodes and bars with everything the solver needs, one array per field.
///
/// Bytes: per node 8 (mass) + 24 (reference position); per bar 8 (ends) + 4 * 8 (l0, ea,
/// eps_p, eps_r) + 8 (fracture area) + 1 (family).
#[derive(Clone, Debug)]
pub struct Model {
    /// Reference positions \[m\].
    pub positions: Vec<[f64; 3]>,
    /// Lumped masses \[kg\].
    pub mass: Vec<f64>,
    /// Bar end nodes.
    pub ends: Vec<[u32; 2]>,
    /// Bar families.
    pub family: Vec<Family>,
    /// Reference bar lengths \[m\].
    pub l0: Vec<f64>,
    /// Undamaged axial stiffness `EA` \[N\].
    pub ea: Vec<f64>,
    /// Peak strains.
    pub eps_p: Vec<f64>,
    /// Strains at which tension is lost, `kr eps_p`.
    pub eps_r: Vec<f64>,
    /// Fracture areas `A_f` \[m^2\].
    pub fracture_area: Vec<f64>,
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

impl Model {
    /// Applies a material (and optional per-bar fields) to a lattice (`docs/model.md` §2 to §4).
    ///
    /// `EA = factor * (phi or 2 delta/sqrt3 phi) * E L^2`, `A_f = factor * c * L^2`,
    /// `eps_p` from the material's peak-strain form with the bar's own `E` and `Gf`,
    /// `kr = 2 Gf A_f / (EA eps_p^2 l0)`, `eps_r = kr eps_p`.
    pub fn new(lattice: &Lattice, material: &Material, fields: &BarFields) -> Model {
        let c = material.constants();
        let l = lattice.module_size;
        let nb = lattice.bar_count();
        let mut m = Model {
            positions: lattice.positions.clone(),
            mass: lattice
                .mass_factor
                .iter()
                .map(|f| f * material.density * l * l * l)
                .collect(),
            ends: lattice.ends.clone(),
            family: lattice.family.clone(),
            l0: Vec::with_capacity(nb),
            ea: Vec::with_capacity(nb),
            eps_p: Vec::with_capacity(nb),
            eps_r: Vec::with_capacity(nb),
            fracture_area: Vec::with_capacity(nb),
            damping: material.damping,
            softening: crate::law::Softening::Linear,
        };
        for b in 0..nb {
            let diag = lattice.family[b].is_diagonal();
            let e = fields
                .young_modulus
                .as_ref()
                .map_or(material.young_modulus, |v| v[b]);
            let gf = fields
                .fracture_energy
                .as_ref()
                .map_or(material.fracture_energy, |v| v[b]);
            let factor = lattice.boundary_factor[b];
            let ea_factor = if diag {
                c.diagonal_stiffness_factor()
            } else {
                c.normal_stiffness_factor()
            };
            let l0 = lattice.bar_length(b);
            let ea = factor * ea_factor * e * l * l;
            let af = factor * material.fracture_area_coefficient(diag) * l * l;
            let eps_p = material.peak_strain_of(e, gf);
            let kr = 2.0 * gf * af / (ea * eps_p * eps_p * l0);
            m.l0.push(l0);
            m.ea.push(ea);
            m.eps_p.push(eps_p);
            m.eps_r.push(kr * eps_p);
            m.fracture_area.push(af);
        }
        m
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
        permute(&mut self.family, &order);
        permute(&mut self.l0, &order);
        permute(&mut self.ea, &order);
        permute(&mut self.eps_p, &order);
        permute(&mut self.eps_r, &order);
        permute(&mut self.fracture_area, &order);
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

    /// `kr` of bar `b`: `eps_r / eps_p` of the linear law that dissipates the same energy.
    pub fn kr(&self, b: usize) -> f64 {
        match self.softening {
            crate::law::Softening::Linear => self.eps_r[b] / self.eps_p[b],
            crate::law::Softening::Bilinear {
                knee_force,
                knee_strain,
            } => 1.0 + (self.eps_r[b] / self.eps_p[b] - 1.0) * (knee_force + knee_strain),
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
                0.5 * self.ea[b] * self.eps_p[b] * self.eps_r[b] * self.l0[b]
            }
            _ => {
                let p = self.params(b);
                let broken = crate::law::BarState {
                    secant: 0.0,
                    eps_max: p.eps_r,
                };
                crate::law::dissipated(&p, &broken, self.l0[b])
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
        for b in 0..self.bar_count() {
            self.eps_r[b] = softening.ultimate_strain(self.eps_p[b], self.eps_r[b]);
        }
        self.softening = softening;
    }

    /// The law parameters of bar `b`.
    pub fn params(&self, b: usize) -> crate::law::BarParams {
        crate::law::BarParams {
            ea: self.ea[b],
            eps_p: self.eps_p[b],
            eps_r: self.eps_r[b],
            softening: self.softening,
        }
    }
}
