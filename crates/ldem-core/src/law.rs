//! The bilinear (Hillerborg-type) bar law with damage, `docs/model.md` §4.
//!
//! Per bar parameters: `ea` (axial stiffness EA \[N\]), `eps_p` (peak strain), `eps_r`
//! (`kr * eps_p`, the strain at which tension is lost). Per bar state: `secant` (the current
//! tension stiffness, starts at `ea`) and `eps_max` (the largest strain reached, starts at
//! `eps_p`). A bar is broken once `eps_max >= eps_r`.
//!
//! Branches (force `F` as a function of the engineering strain `eps`):
//! - `eps < 0`: `F = ea * eps`, the undamaged stiffness, broken bars too (crack closure);
//! - `0 <= eps < eps_max`: `F = secant * eps` (elastic loading below the peak, or unloading
//!   and reloading along the secant to the origin; zero for a broken bar);
//! - `eps_max <= eps < eps_r` (so `eps >= eps_p`): on the softening line
//!   `F = ea eps_p (eps_r - eps) / (eps_r - eps_p)`, which is `docs/model.md` §4's
//!   `ea (eps_p - (eps - eps_p) / (kr - 1))`; the state moves to `eps_max = eps`,
//!   `secant = F / eps`;
//! - `eps >= eps_r`: `F = 0`, broken for good (`eps_max = eps_r`, `secant = 0`).

/// The shape of the softening branch between the peak `(eps_p, EA eps_p)` and the strain
/// `eps_r` at which a bar stops carrying tension.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Softening {
    /// One straight line to zero at `eps_r` (the paper's law). The default.
    #[default]
    Linear,
    /// Two straight lines, as in the bilinear cohesive laws of concrete (Petersson 1981): a
    /// steep one from the peak to the knee `(eps_k, knee_force EA eps_p)`, with
    /// `eps_k = eps_p + knee_strain (eps_r - eps_p)`, then a long tail to zero at `eps_r`.
    /// [`Softening::ultimate_strain`] sets `eps_r` so that the bar still dissipates `Gf A_f`.
    Bilinear {
        /// Force at the knee over the peak force, in (0, 1) (Petersson: 1/3).
        knee_force: f64,
        /// Strain of the knee as a fraction of the softening range, in (0, 1) (Petersson's
        /// crack openings 0.533 and 3.6 Gf / ft: 0.15).
        knee_strain: f64,
    },
}

impl Softening {
    /// The strain at which tension is lost for a bar that must dissipate the same energy as
    /// the linear law ending at `eps_r_linear`: the area under the envelope beyond the peak is
    /// `EA eps_p (eps_r_linear - eps_p) / 2` for the linear law and
    /// `EA eps_p (eps_u - eps_p) (knee_strain + knee_force) / 2` for the bilinear one
    /// (a trapezoid `(1 + psi) alpha T / 2` and a triangle `psi (1 - alpha) T / 2` of the
    /// softening range `T`), so `eps_u = eps_p + (eps_r_linear - eps_p) / (alpha + psi)`.
    pub fn ultimate_strain(&self, eps_p: f64, eps_r_linear: f64) -> f64 {
        match *self {
            Softening::Linear => eps_r_linear,
            Softening::Bilinear {
                knee_force,
                knee_strain,
            } => eps_p + (eps_r_linear - eps_p) / (knee_strain + knee_force),
        }
    }
}

/// Bar parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarParams {
    /// Undamaged axial stiffness `EA` \[N\].
    pub ea: f64,
    /// Peak strain.
    pub eps_p: f64,
    /// Strain at which the bar stops carrying tension (`kr * eps_p` for the linear law).
    pub eps_r: f64,
    /// The softening branch.
    pub softening: Softening,
}

/// Bar state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarState {
    /// Current secant tension stiffness \[N\].
    pub secant: f64,
    /// Largest strain reached (starts at `eps_p`).
    pub eps_max: f64,
}

impl BarState {
    /// The undamaged state of a bar.
    pub fn new(p: &BarParams) -> Self {
        Self {
            secant: p.ea,
            eps_max: p.eps_p,
        }
    }

    /// Whether the bar has reached its peak strain (damage has started).
    pub fn is_damaged(&self, p: &BarParams) -> bool {
        self.eps_max > p.eps_p
    }

    /// Whether the bar is broken in tension for good.
    pub fn is_broken(&self, p: &BarParams) -> bool {
        self.eps_max >= p.eps_r
    }

    /// Damage `1 - secant / ea` in `[0, 1]`.
    pub fn damage(&self, p: &BarParams) -> f64 {
        if p.ea > 0.0 {
            (1.0 - self.secant / p.ea).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

/// Evaluates the law at strain `eps`, updating the state; returns the force \[N\].
///
/// This is the plain reference form; the solver's kernel inlines the same operations in the
/// same order (its fast path is `eps < eps_max`), and a test checks they agree bit for bit.
#[inline]
pub fn force(p: &BarParams, s: &mut BarState, eps: f64) -> f64 {
    if eps < s.eps_max {
        let k = if eps < 0.0 { p.ea } else { s.secant };
        k * eps
    } else {
        soften(p, s, eps)
    }
}

/// The slow branch of the law: `eps >= eps_max >= eps_p`.
#[inline(never)]
pub fn soften(p: &BarParams, s: &mut BarState, eps: f64) -> f64 {
    if eps >= p.eps_r {
        s.eps_max = p.eps_r;
        s.secant = 0.0;
        0.0
    } else {
        let f = match p.softening {
            Softening::Linear => p.ea * p.eps_p * (p.eps_r - eps) / (p.eps_r - p.eps_p),
            Softening::Bilinear {
                knee_force,
                knee_strain,
            } => bilinear_envelope(p, knee_force, knee_strain, eps),
        };
        s.eps_max = eps;
        s.secant = f / eps;
        f
    }
}

/// The bilinear softening envelope at `eps_p <= eps < eps_r` \[N\].
#[inline(never)]
fn bilinear_envelope(p: &BarParams, knee_force: f64, knee_strain: f64, eps: f64) -> f64 {
    let fp = p.ea * p.eps_p;
    let (ek, fk) = knee(p, knee_force, knee_strain);
    if eps < ek {
        fp - (fp - fk) * (eps - p.eps_p) / (ek - p.eps_p)
    } else {
        fk * (p.eps_r - eps) / (p.eps_r - ek)
    }
}

/// The knee of a bilinear envelope: its strain and force.
#[inline]
fn knee(p: &BarParams, knee_force: f64, knee_strain: f64) -> (f64, f64) {
    (
        p.eps_p + knee_strain * (p.eps_r - p.eps_p),
        knee_force * p.ea * p.eps_p,
    )
}

/// Energy dissipated by a bar of reference length `l0` in its current state \[J\]:
/// `(l0 / 2) (EA eps_p^2 - s em^2 + (EA eps_p + s em)(em - eps_p))` (`docs/model.md` §4),
/// the area under the envelope up to `em` less what unloading along the secant gives back.
/// A broken bar has dissipated `EA eps_p eps_r l0 / 2 = Gf A_f`.
///
/// For the bilinear law past its knee `(eps_k, F_k)` the area under the envelope is
/// `EA eps_p^2 / 2 + (EA eps_p + F_k)(eps_k - eps_p) / 2 + (F_k + s em)(em - eps_k) / 2`.
#[inline]
pub fn dissipated(p: &BarParams, s: &BarState, l0: f64) -> f64 {
    if !s.is_damaged(p) {
        // Nothing is dissipated before the peak (the formulas below give 0 there too, up to
        // the rounding of their terms).
        return 0.0;
    }
    let em = s.eps_max;
    let sec = s.secant;
    match p.softening {
        Softening::Bilinear {
            knee_force,
            knee_strain,
        } if em > p.eps_p + knee_strain * (p.eps_r - p.eps_p) => {
            let (ek, fk) = knee(p, knee_force, knee_strain);
            let fp = p.ea * p.eps_p;
            0.5 * l0
                * (fp * p.eps_p - sec * em * em
                    + (fp + fk) * (ek - p.eps_p)
                    + (fk + sec * em) * (em - ek))
        }
        _ => dissipated_linear(p.ea, p.eps_p, sec, em, l0),
    }
}

/// [`dissipated`] of the linear law (and of the bilinear one before its knee), from the bar's
/// `EA`, `eps_p`, secant and largest strain.
#[inline(always)]
pub fn dissipated_linear(ea: f64, eps_p: f64, sec: f64, em: f64, l0: f64) -> f64 {
    0.5 * l0 * (ea * eps_p * eps_p - sec * em * em + (ea * eps_p + sec * em) * (em - eps_p))
}

/// Recoverable (elastic) energy of a bar at strain `eps` carrying force `f` \[J\]: `f eps l0 / 2`
/// (`docs/model.md` §7; the force is linear in the strain on the current branch).
#[inline]
pub fn elastic(f: f64, eps: f64, l0: f64) -> f64 {
    0.5 * f * eps * l0
}

#[cfg(test)]
mod tests {
    use super::*;

    // A bar with EA = 1000 N, eps_p = 1e-3, kr = 3 (eps_r = 3e-3), l0 = 2 m.
    const P: BarParams = BarParams {
        ea: 1000.0,
        eps_p: 1e-3,
        eps_r: 3e-3,
        softening: Softening::Linear,
    };

    #[test]
    fn elastic_branch_and_compression() {
        let mut s = BarState::new(&P);
        assert_eq!(force(&P, &mut s, 5e-4), 0.5); // EA eps = 1000 * 5e-4
        assert_eq!(force(&P, &mut s, -2e-3), -2.0); // compression, undamaged stiffness
        assert!(!s.is_damaged(&P));
        // At exactly the peak strain: P_cr = EA eps_p = 1 N.
        assert!((force(&P, &mut s, 1e-3) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn softening_unloading_reloading() {
        let mut s = BarState::new(&P);
        // On the softening line at eps = 2e-3: F = EA eps_p (eps_r - eps)/(eps_r - eps_p)
        // = 1000 * 1e-3 * 1e-3 / 2e-3 = 0.5 N; docs/model.md §4's form
        // EA (eps_p - (eps - eps_p)/(kr - 1)) = 1000 (1e-3 - 1e-3/2) = 0.5 N.
        let f = force(&P, &mut s, 2e-3);
        assert!((f - 0.5).abs() < 1e-15, "{f}");
        assert!((s.secant - 250.0).abs() < 1e-12); // 0.5 N / 2e-3
        assert!(s.is_damaged(&P) && !s.is_broken(&P));
        assert!((s.damage(&P) - 0.75).abs() < 1e-15);
        // Unloading along the secant: at eps = 1e-3, F = 250 * 1e-3 = 0.25 N.
        let f = force(&P, &mut s, 1e-3);
        assert!((f - 0.25).abs() < 1e-15, "{f}");
        // Compression after damage: undamaged stiffness.
        assert_eq!(force(&P, &mut s, -1e-3), -1.0);
        // Reloading back up the secant to eps_max, then softening again.
        let f = force(&P, &mut s, 1.999e-3);
        assert!((f - 250.0 * 1.999e-3).abs() < 1e-15);
        let f = force(&P, &mut s, 2.5e-3);
        assert!((f - 0.25).abs() < 1e-15, "{f}"); // 1 * 0.5e-3 / 2e-3
    }

    #[test]
    fn broken_for_good() {
        let mut s = BarState::new(&P);
        assert_eq!(force(&P, &mut s, 3.5e-3), 0.0);
        assert!(s.is_broken(&P));
        assert_eq!(force(&P, &mut s, 1e-3), 0.0);
        assert_eq!(force(&P, &mut s, 1e-2), 0.0);
        assert_eq!(force(&P, &mut s, -1e-3), -1.0); // crack closure in compression
        assert_eq!(s.damage(&P), 1.0);
    }

    #[test]
    fn dissipated_energy_of_a_broken_bar_is_gf_af() {
        // Gf A_f = EA eps_p eps_r l0 / 2 = 1000 * 1e-3 * 3e-3 * 2 / 2 = 3e-3 J.
        let l0 = 2.0;
        let mut s = BarState::new(&P);
        assert_eq!(dissipated(&P, &s, l0), 0.0);
        // Walk the softening line in small steps; the dissipation grows monotonically.
        let mut last = 0.0;
        for k in 0..=400 {
            let eps = 1e-3 + 2.1e-3 * k as f64 / 400.0;
            force(&P, &mut s, eps);
            let d = dissipated(&P, &s, l0);
            assert!(d >= last - 1e-18, "{d} < {last}");
            last = d;
        }
        assert!(s.is_broken(&P));
        assert!((last - 3e-3).abs() < 1e-15, "{last}");
    }

    #[test]
    fn work_equals_elastic_plus_dissipated() {
        // Integrate F l0 deps along a loading-unloading-reloading path with the trapezoid
        // rule (piecewise linear F, so exact but for the kinks, which fine steps resolve).
        let l0 = 2.0;
        let mut s = BarState::new(&P);
        let path: Vec<f64> = (0..=2000)
            .map(|k| 2.2e-3 * k as f64 / 2000.0)
            .chain((0..=1000).map(|k| 2.2e-3 * (1.0 - k as f64 / 1000.0)))
            .chain((0..=1500).map(|k| 1.5e-3 * k as f64 / 1500.0))
            .collect();
        let mut work = 0.0;
        let mut prev = (0.0, 0.0);
        for &eps in &path {
            let f = force(&P, &mut s, eps);
            work += 0.5 * (f + prev.1) * (eps - prev.0) * l0;
            prev = (eps, f);
        }
        let total = elastic(prev.1, prev.0, l0) + dissipated(&P, &s, l0);
        // Kinks at eps_p and on reversal cost at most one step's trapezoid error,
        // ~ EA * (deps)^2 * l0 ~ 1000 * (1.1e-6)^2 * 2 ~ 2.4e-9 J.
        assert!((work - total).abs() < 5e-9, "{work} vs {total}");
    }

    // The same bar with Petersson's bilinear softening (knee at 1/3 of the peak force, 15 %
    // of the softening range): eps_u = eps_p + (3e-3 - 1e-3) / (0.15 + 1/3) = 5.137931e-3,
    // the knee at eps_k = 1e-3 + 0.15 * 4.137931e-3 = 1.6206897e-3, F_k = 1/3 N.
    fn bilinear() -> BarParams {
        let softening = Softening::Bilinear {
            knee_force: 1.0 / 3.0,
            knee_strain: 0.15,
        };
        BarParams {
            eps_r: softening.ultimate_strain(P.eps_p, P.eps_r),
            softening,
            ..P
        }
    }

    #[test]
    fn bilinear_branches_by_hand() {
        let p = bilinear();
        let eu = 1e-3 + 2e-3 / (0.15 + 1.0 / 3.0);
        assert!((p.eps_r - eu).abs() < 1e-18, "{}", p.eps_r);
        let ek = 1e-3 + 0.15 * (eu - 1e-3);
        // Peak, knee and the middle of each branch, by hand: F_p = 1 N.
        let mut s = BarState::new(&p);
        assert!((force(&p, &mut s, 1e-3) - 1.0).abs() < 1e-15);
        let mid1 = 0.5 * (1e-3 + ek);
        let f = force(&p, &mut s, mid1);
        assert!((f - (1.0 + 1.0 / 3.0) / 2.0).abs() < 1e-14, "{f}");
        let f = force(&p, &mut s, ek);
        assert!((f - 1.0 / 3.0).abs() < 1e-14, "{f}");
        let mid2 = 0.5 * (ek + eu);
        let f = force(&p, &mut s, mid2);
        assert!((f - 1.0 / 6.0).abs() < 1e-14, "{f}");
        assert!(s.is_damaged(&p) && !s.is_broken(&p));
        // Unloading along the secant from mid2, then broken past eps_u.
        let f = force(&p, &mut s, 0.5 * mid2);
        assert!((f - 1.0 / 12.0).abs() < 1e-14, "{f}");
        assert_eq!(force(&p, &mut s, eu * 1.0001), 0.0);
        assert!(s.is_broken(&p));
        // The first branch is steeper than the linear law's, the tail longer.
        assert!((1.0 - 1.0 / 3.0) / (ek - 1e-3) > 1.0 / 2e-3);
        assert!(eu > 3e-3);
    }

    #[test]
    fn bilinear_dissipates_gf_af_and_balances_work() {
        // A broken bar has dissipated the linear law's Gf A_f = EA eps_p eps_r l0 / 2 =
        // 3e-3 J (l0 = 2 m), to round-off (1e-15 J): the area under the envelope, computed
        // here by hand as a triangle, a trapezoid and a triangle.
        let p = bilinear();
        let l0 = 2.0;
        let ek = 1e-3 + 0.15 * (p.eps_r - 1e-3);
        let by_hand = l0
            * (0.5 * 1.0 * 1e-3
                + 0.5 * (1.0 + 1.0 / 3.0) * (ek - 1e-3)
                + 0.5 * (1.0 / 3.0) * (p.eps_r - ek));
        assert!((by_hand - 3e-3).abs() < 1e-15, "{by_hand}");
        let mut s = BarState::new(&p);
        force(&p, &mut s, 1.0);
        assert!((dissipated(&p, &s, l0) - 3e-3).abs() < 1e-15);
        // Along a path with unloading and reloading on both branches, the work of the force
        // (trapezoidal sums of F de, 20,000 steps per leg) equals the elastic energy plus the
        // dissipated one at every turning point, to 1e-9 J.
        let mut s = BarState::new(&p);
        let (mut work, mut eps) = (0.0, 0.0);
        let mut f_prev = 0.0;
        for target in [1.4e-3, 0.3e-3, 2.5e-3, 1.0e-3, 4.0e-3, -0.5e-3, 4.5e-3] {
            let n = 20_000;
            let de = (target - eps) / n as f64;
            for _ in 0..n {
                eps += de;
                let f = force(&p, &mut s, eps);
                work += 0.5 * (f_prev + f) * de * l0;
                f_prev = f;
            }
            let stored = elastic(f_prev, eps, l0);
            let lost = dissipated(&p, &s, l0);
            assert!(
                (work - stored - lost).abs() < 1e-9,
                "at {target}: work {work}, elastic {stored}, dissipated {lost}"
            );
        }
    }
}
