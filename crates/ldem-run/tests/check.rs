//! The derived figures of a case against closed forms.

use ldem_run::{Case, check};

#[test]
fn check_figures_of_a_box_match_closed_forms() {
    let case = Case::default_with(&["geometry.modules=[12,3,2]".into()]).unwrap();
    let k = check(&case).unwrap();
    // docs/model.md §1: (nx+1)(ny+1)(nz+1) corner nodes and nx ny nz centre nodes.
    assert_eq!(k.nodes, 13 * 4 * 3 + 12 * 3 * 2);
    let per_family: usize = k.families.iter().map(|f| f.bars).sum();
    assert_eq!(per_family, k.bars, "every bar is in one family");
    // 8 diagonals per module.
    let diagonals = k.families.iter().find(|f| f.family == "diagonal").unwrap();
    assert_eq!(diagonals.bars, 8 * 12 * 3 * 2);
    // The mass of a full box is rho times its volume (relative 1e-12: a sum of 1e2 terms).
    assert!((k.total_mass / k.nominal_mass - 1.0).abs() < 1e-12);
    // The time step is below the stability limit of the bar-space bound, which is tighter
    // than Gershgorin's; the estimate from below is under both (round-off: 1e-12).
    assert!(k.dt > 0.0 && k.dt < 2.0 / k.omega_bar_space);
    assert!(k.omega_bar_space < k.omega_gershgorin);
    assert!(k.omega_estimate <= k.omega_bar_space * (1.0 + 1e-12));
    // The Lanczos estimate stopped on its residual rule, within its step budget.
    assert!(k.estimate_residual <= ldem_core::timestep::LANCZOS_TOLERANCE);
    assert!(k.estimate_steps < ldem_core::timestep::LANCZOS_STEPS);
    // The tension test pulls one end and holds the other.
    assert_eq!(k.test.kind, "tension");
    assert!(k.shape.is_none() && k.seed.is_none());
    // docs/model.md §4: kr is inversely proportional to the module size, so at the largest
    // stable module the smallest kr is 1 (relative 1e-9).
    let kr_min = k
        .families
        .iter()
        .map(|f| f.kr)
        .fold(f64::INFINITY, f64::min);
    let scaled = kr_min * case.geometry.module_size / k.largest_stable_module;
    assert!((scaled - 1.0).abs() < 1e-9, "{scaled}");
}
