//! The bilinear (Hillerborg-type) bar law with damage, model reference §4.
//!
//! Per bar parameters: `ea` (axial stiffness EA [N]), `eps_p` (peak strain), `eps_r`
//! (`kr * eps_p`, the strain at which tension is lost). Per bar state: `secant` (the current
//! tension stiffness, starts at `ea`) and `eps_max` (the largest strain reached, starts at
//! `eps_p`). A bar is broken once `eps_max >= eps_r`.
//!
//! Branches (force `F` as a function of the engineering strain `eps`):
//! - `eps < 0`: `F = ea * eps`, the undamaged stiffness, broken bars too (crack closure);
//! - `0 <= eps < eps_max`: `F = secant * eps` (elastic loading below the peak, or unloading
//!   and reloading along the secant to the origin; zero for a broken bar);
//! - `eps_max <= eps < eps_r` (so `eps >= eps_p`): on the softening line
//!   `F = ea eps_p (eps_r - eps) / (eps_r - eps_p)`, which is the reference's
//!   `ea (eps_p - (eps - eps_p) / (kr - 1))`; the state moves to `eps_max = eps`,
//!   `secant = F / eps`;
//! - `eps >= eps_r`: `F = 0`, broken for good (`eps_max = eps_r`, `secant = 0`).

/// Bar parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarParams {
    /// Undamaged axial stiffness `EA` [N].
    pub ea: f64,
    /// Peak strain.
    pub eps_p: f64,
    /// Strain at which the bar stops carrying tension, `kr * eps_p`.
    pub eps_r: f64,
}

/// Bar state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarState {
    /// Current secant tension stiffness [N].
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

/// Evaluates the law at strain `eps`, updating the state; returns the force [N].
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
        let f = p.ea * p.eps_p * (p.eps_r - eps) / (p.eps_r - p.eps_p);
        s.eps_max = eps;
        s.secant = f / eps;
        f
    }
}

/// Energy dissipated by a bar of reference length `l0` in its current state [J]:
/// `(l0 / 2) (EA eps_p^2 - s em^2 + (EA eps_p + s em)(em - eps_p))` (model reference §4),
/// the area under the envelope up to `em` less what unloading along the secant gives back.
/// A broken bar has dissipated `EA eps_p eps_r l0 / 2 = Gf A_f`.
#[inline]
pub fn dissipated(p: &BarParams, s: &BarState, l0: f64) -> f64 {
    let em = s.eps_max;
    let sec = s.secant;
    0.5 * l0
        * (p.ea * p.eps_p * p.eps_p - sec * em * em + (p.ea * p.eps_p + sec * em) * (em - p.eps_p))
}

/// Recoverable (elastic) energy of a bar at strain `eps` carrying force `f` [J]: `f eps l0 / 2`
/// (model reference §7; the force is linear in the strain on the current branch).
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
        // = 1000 * 1e-3 * 1e-3 / 2e-3 = 0.5 N; the reference's form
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
}
