//! Material constants of the Nayfeh-Hefzy cubic lattice and the choices that published
//! versions of the model differ on (`docs/model.md` §2 and §4).

/// How the critical (peak) strain of a bar follows from the material (`docs/model.md` §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeakStrain {
    /// `eps_p = Rf * sqrt(Gf / E)`, as in the paper (its eq. 2). The default.
    Classic,
    /// `eps_p = Rf * sqrt(Gf / (E (1 - nu^2)))`, as in later codes.
    PlaneStrain,
}

/// How the fracture area `A_f` of a bar is chosen (`docs/model.md` §4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FractureArea {
    /// `A_f = 3/22 L^2` for normal bars and `4/22 L^2` for diagonals: a crack plane parallel to
    /// a face cuts, per `L^2`, 2 normal bars and 4 diagonals, and `2 * 3/22 + 4 * 4/22 = 1`, so a
    /// plane crack dissipates exactly `Gf` per unit area. The default.
    Balanced,
    /// One coefficient `c_A` for all bars with `A_f` proportional to `EA`: a normal bar gets
    /// `c_A L^2`, a diagonal `c_A (2 delta / sqrt 3) L^2`. With `c_A = 3/22` a plane crack
    /// dissipates `0.981 Gf` per unit area at `nu = 0.25`.
    Proportional { coefficient: f64 },
}

/// Fracture-area coefficient of the normal bars in the balanced rule.
pub const BALANCED_NORMAL: f64 = 3.0 / 22.0;
/// Fracture-area coefficient of the diagonal bars in the balanced rule.
pub const BALANCED_DIAGONAL: f64 = 4.0 / 22.0;

/// The homogeneous material of an LDEM body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Young's modulus `E` \[Pa\].
    pub young_modulus: f64,
    /// Density `rho` \[kg/m^3\].
    pub density: f64,
    /// Poisson ratio `nu` \[-\].
    pub poisson_ratio: f64,
    /// Specific fracture energy `Gf` \[N/m\].
    pub fracture_energy: f64,
    /// Failure factor `Rf` \[m^-1/2\].
    pub failure_factor: f64,
    /// Mass-proportional damping factor `Df` \[1/s\].
    pub damping: f64,
    /// Form of the peak strain.
    pub peak_strain: PeakStrain,
    /// Rule for the fracture area.
    pub fracture_area: FractureArea,
}

/// The stiffness constants of the lattice (Nayfeh and Hefzy; Iturrioz 1995, eq. 3.16).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatticeConstants {
    /// `delta = 9 nu / (4 - 8 nu)`.
    pub delta: f64,
    /// `phi = (9 + 8 delta) / (18 + 24 delta)`, equal to `1 / (2 (1 + nu))`.
    pub phi: f64,
}

impl LatticeConstants {
    /// The constants for a Poisson ratio `nu` in `(0, 0.5)`.
    pub fn new(nu: f64) -> Self {
        let delta = 9.0 * nu / (4.0 - 8.0 * nu);
        let phi = (9.0 + 8.0 * delta) / (18.0 + 24.0 * delta);
        Self { delta, phi }
    }

    /// `EA_n / (E L^2)` of a normal bar.
    pub fn normal_stiffness_factor(&self) -> f64 {
        self.phi
    }

    /// `EA_d / (E L^2)` of a diagonal bar: `(2 delta / sqrt 3) phi`.
    pub fn diagonal_stiffness_factor(&self) -> f64 {
        2.0 * self.delta / 3f64.sqrt() * self.phi
    }
}

impl Material {
    /// The lattice constants of this material's Poisson ratio.
    pub fn constants(&self) -> LatticeConstants {
        LatticeConstants::new(self.poisson_ratio)
    }

    /// The peak strain for a bar with modulus `e` and fracture energy `gf`.
    pub fn peak_strain_of(&self, e: f64, gf: f64) -> f64 {
        match self.peak_strain {
            PeakStrain::Classic => self.failure_factor * (gf / e).sqrt(),
            PeakStrain::PlaneStrain => {
                let nu = self.poisson_ratio;
                self.failure_factor * (gf / (e * (1.0 - nu * nu))).sqrt()
            }
        }
    }

    /// The peak strain of the homogeneous material.
    pub fn eps_p(&self) -> f64 {
        self.peak_strain_of(self.young_modulus, self.fracture_energy)
    }

    /// Fracture-area coefficient `A_f / L^2` of a bar of the given kind (before the boundary
    /// factor).
    pub fn fracture_area_coefficient(&self, diagonal: bool) -> f64 {
        match self.fracture_area {
            FractureArea::Balanced => {
                if diagonal {
                    BALANCED_DIAGONAL
                } else {
                    BALANCED_NORMAL
                }
            }
            FractureArea::Proportional { coefficient } => {
                if diagonal {
                    coefficient * 2.0 * self.constants().delta / 3f64.sqrt()
                } else {
                    coefficient
                }
            }
        }
    }

    /// The P-wave-like bar speed `c = sqrt(E / rho)` \[m/s\].
    pub fn wave_speed(&self) -> f64 {
        (self.young_modulus / self.density).sqrt()
    }

    /// The ductility factor `kr = 2 Gf A_f / (EA eps_p^2 l0)` of a homogeneous bar of the given
    /// kind in a lattice of module size `module` (the boundary factor cancels).
    pub fn kr(&self, diagonal: bool, module: f64) -> f64 {
        let c = self.constants();
        let (ea_factor, l0) = if diagonal {
            (c.diagonal_stiffness_factor(), 3f64.sqrt() / 2.0 * module)
        } else {
            (c.normal_stiffness_factor(), module)
        };
        let ea = ea_factor * self.young_modulus * module * module;
        let af = self.fracture_area_coefficient(diagonal) * module * module;
        let eps_p = self.eps_p();
        2.0 * self.fracture_energy * af / (ea * eps_p * eps_p * l0)
    }

    /// The largest module size at which every bar family keeps `kr >= 1`. `kr` is inversely
    /// proportional to the module size, so this is `L * min(kr)` for any `L`.
    pub fn largest_stable_module(&self) -> f64 {
        let l = 1.0;
        self.kr(false, l).min(self.kr(true, l)) * l
    }
}

/// The paper's material 1 (its Table 4, first row) with nu = 0.25, the classic peak strain and
/// the balanced fracture areas: the material of the tests.
pub fn paper_material_1() -> Material {
    Material {
        young_modulus: 2e11,
        density: 1e3,
        poisson_ratio: 0.25,
        fracture_energy: 1e2,
        failure_factor: 5.0,
        damping: 10.0,
        peak_strain: PeakStrain::Classic,
        fracture_area: FractureArea::Balanced,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_at_quarter_poisson() {
        // docs/model.md §2: at nu = 0.25, delta = 1.125, EA_n = 0.4 E L^2,
        // EA_d = 0.3 sqrt(3) E L^2. Exact in binary up to a few ulps.
        let c = LatticeConstants::new(0.25);
        assert!((c.delta - 1.125).abs() < 1e-15);
        assert!((c.normal_stiffness_factor() - 0.4).abs() < 1e-15);
        assert!((c.diagonal_stiffness_factor() - 0.3 * 3f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn phi_is_one_over_two_one_plus_nu() {
        // docs/model.md §2: phi = 1 / (2 (1 + nu)) for every nu.
        for nu in [0.05, 0.1, 0.2, 0.25, 0.3, 0.4, 0.45] {
            let c = LatticeConstants::new(nu);
            assert!(
                (c.phi - 1.0 / (2.0 * (1.0 + nu))).abs() < 1e-14,
                "nu = {nu}"
            );
        }
    }

    #[test]
    fn balanced_plane_crack_dissipates_gf() {
        // 2 normal bars and 4 diagonals cross each L^2 of a plane crack.
        assert!((2.0 * BALANCED_NORMAL + 4.0 * BALANCED_DIAGONAL - 1.0).abs() < 1e-15);
        let mut m = paper_material_1();
        m.fracture_area = FractureArea::Proportional {
            coefficient: 3.0 / 22.0,
        };
        let per_area =
            2.0 * m.fracture_area_coefficient(false) + 4.0 * m.fracture_area_coefficient(true);
        // docs/model.md §4: 0.981 Gf with c_A = 3/22 (printed to 3 digits).
        assert!((per_area - 0.981).abs() < 5e-4, "{per_area}");
    }

    #[test]
    fn largest_stable_module_of_paper_material() {
        // docs/model.md §4: at nu = 0.25 with c_n = 3/22 the normal bars bind,
        // L <= 0.68 / Rf^2; kr_n = 2 c_n / (phi Rf^2 L) = (15/22) / (Rf^2 L).
        let m = paper_material_1();
        let expected = 15.0 / 22.0 / 25.0;
        assert!((m.largest_stable_module() - expected).abs() < 1e-15);
        assert!(m.kr(true, 0.01) > m.kr(false, 0.01));
        assert!((m.kr(false, 0.01) - 15.0 / 22.0 / 0.25).abs() < 1e-12);
    }

    #[test]
    fn plane_strain_peak_is_larger() {
        let mut m = paper_material_1();
        let classic = m.eps_p();
        m.peak_strain = PeakStrain::PlaneStrain;
        let ratio = m.eps_p() / classic;
        assert!((ratio - 1.0 / (1.0f64 - 0.0625).sqrt()).abs() < 1e-14);
        assert!((classic - 5.0 * (1e2f64 / 2e11).sqrt()).abs() < 1e-18);
    }
}
