//! The paper's checks: eq. 13, Table 3, Table 4, and the similarity machinery.

use ldem_scale::*;

fn r(n: i64, d: i64) -> Rational {
    Rational::new(n, d)
}

/// Material 1 of Table 4 at size d = 2 m, strain rate 1 1/s, module 0.01 m.
fn material1() -> LdemInputs {
    LdemInputs {
        young_modulus: 2e11,
        density: 1e3,
        fracture_energy: 1e2,
        failure_factor: 5.0,
        damping: 10.0,
        poisson_ratio: 0.25,
        size: 2.0,
        strain_rate: 1.0,
        module_size: 0.01,
        extra: vec![],
    }
}

/// Material 2 of Table 4 exactly as printed.
fn material2_printed() -> LdemInputs {
    LdemInputs {
        young_modulus: 17500.0,
        density: 6.4e4,
        fracture_energy: 1e6,
        failure_factor: 10.0,
        damping: 1000.0,
        poisson_ratio: 0.25,
        size: 0.5,
        strain_rate: 100.0,
        module_size: 2.5e-3,
        extra: vec![],
    }
}

fn rel(a: f64, b: f64) -> f64 {
    relative_difference(a, b)
}

#[test]
fn eq13_is_reproduced_exactly() {
    let a = material1();
    let b = LdemInputs {
        size: 3.0,
        strain_rate: 10.0,
        ..material1()
    };
    let groups = paper_groups(&a, &b).unwrap();
    let names = [
        "E", "rho", "Gf", "Rf", "Df", "d", "d_a", "epsdot", "epsdot_a",
    ];
    // eq. 13, exponents over E, rho, Gf, Rf, Df, d, d_a, epsdot, epsdot_a
    let z = r(0, 1);
    let o = r(1, 1);
    let expected: [[Rational; 9]; 6] = [
        [r(-1, 1), o, z, z, z, z, r(2, 1), z, r(2, 1)], // rho eps_a^2 d_a^2 / E
        [r(-1, 1), z, o, z, z, z, r(-1, 1), z, z],      // Gf / (E d_a)
        [z, z, z, o, z, z, r(1, 2), z, z],              // Rf d_a^1/2
        [z, z, z, z, o, z, z, z, r(-1, 1)],             // Df / eps_a
        [z, z, z, z, z, o, r(-1, 1), z, z],             // d / d_a
        [z, z, z, z, z, z, z, o, r(-1, 1)],             // eps / eps_a
    ];
    assert_eq!(groups.len(), 6);
    for (g, e) in groups.iter().zip(&expected) {
        assert_eq!(g.names(), names);
        assert_eq!(g.exponents(), e, "group {g}");
        assert!(g.is_dimensionless(), "{g}");
    }
    let vars = paper_variables(&a, &b).unwrap();
    assert_eq!(groups.len(), vars.len() - dimension_rank(&vars).unwrap());
    assert_eq!(exponent_rank(&groups).unwrap(), 6);
}

#[test]
fn named_groups_map_to_eq13() {
    let a = material1();
    let b = LdemInputs {
        size: 3.0,
        strain_rate: 10.0,
        ..material1()
    };
    let defs = paper_named_group_definitions(&a, &b).unwrap();
    let shown: Vec<String> = defs.iter().map(|n| n.group.to_string()).collect();
    assert_eq!(
        shown,
        [
            "d d_a^-1",
            "Rf^-2 d_a^-1",
            "Gf E^-1 d_a^-1",
            "epsdot epsdot_a^-1",
            "E^1/2 rho^-1/2 Rf^2 epsdot_a^-1",
            "Df epsdot_a^-1",
        ]
    );
    let named: Vec<Group> = defs.iter().map(|n| n.group.clone()).collect();
    for g in &named {
        assert!(g.is_dimensionless(), "{g}");
    }
    assert!(same_span(&named, &paper_groups(&a, &b).unwrap()).unwrap());

    // Values: the mapping from eq. 13 (paper_named_groups) against Table 2's formulas.
    let p = paper_named_groups(&a, &b).unwrap();
    let vars = paper_variables(&a, &b).unwrap();
    let direct = |name: &str| {
        defs.iter()
            .find(|n| n.name == name)
            .unwrap()
            .group
            .value(&vars)
    };
    assert!(rel(p.lambda, 1.5) <= 1e-15);
    assert!(rel(p.theta, 10.0) <= 1e-15);
    assert!(rel(p.mu, (1.0 / 25.0) / 2.0) <= 1e-14); // d_c1 / d_a
    assert!(rel(p.eta, 5e-10 / 2.0) <= 1e-14); // d_c2 / d_a
    assert!(rel(p.gamma, 25.0 * (2e8f64).sqrt() / 1.0) <= 1e-14); // epsdot_c1 / epsdot_a
    assert!(rel(p.pi, 10.0) <= 1e-15); // Df / epsdot_a
    for (name, v) in [
        ("lambda", p.lambda),
        ("mu", p.mu),
        ("eta", p.eta),
        ("theta", p.theta),
        ("gamma", p.gamma),
        ("pi", p.pi),
    ] {
        assert!(
            rel(v, direct(name)) <= 1e-14,
            "{name}: {v} vs {}",
            direct(name)
        );
    }
}

#[test]
fn paper_groups_need_one_material() {
    let a = material1();
    let b = LdemInputs {
        young_modulus: 3e11,
        ..material1()
    };
    let err = paper_groups(&a, &b).unwrap_err();
    assert!(
        matches!(&err, ScaleError::DifferentMaterial { name, .. } if name == "E"),
        "{err}"
    );
    let b = LdemInputs {
        module_size: 0.02,
        ..material1()
    };
    assert!(matches!(
        paper_groups(&a, &b),
        Err(ScaleError::DifferentMaterial { name, .. }) if name == "L"
    ));
}

#[test]
fn table3_for_material1() {
    let c = characteristic(&material1()).unwrap();
    assert!(rel(c.d_c1, 0.04) <= 1e-15, "{}", c.d_c1);
    assert!(rel(c.d_c2, 5e-10) <= 1e-15, "{}", c.d_c2);
    assert!((c.epsdot_c1 - 353_553.39).abs() <= 0.01, "{}", c.epsdot_c1);
    assert!(rel(c.epsdot_c1, 25.0 * 2e8f64.sqrt()) <= 1e-15);
    assert_eq!(c.epsdot_c2, 10.0);
}

#[test]
fn case_groups_of_material1() {
    let m = material1();
    let groups = case_groups(&m).unwrap();
    let shown: Vec<String> = groups.iter().map(|g| g.to_string()).collect();
    assert_eq!(
        shown,
        [
            "rho E^-1 d^2 epsdot^2",
            "Gf E^-1 d^-1",
            "Rf d^1/2",
            "Df epsdot^-1",
            "nu",
            "L d^-1"
        ]
    );
    let vars = m.variables();
    assert_eq!(groups.len(), vars.len() - dimension_rank(&vars).unwrap());
    assert_eq!(exponent_rank(&groups).unwrap(), groups.len());
    for g in &groups {
        assert!(g.is_dimensionless(), "{g}");
    }
    let other = case_groups_with(&m, &["rho", "Gf", "Df"]).unwrap();
    assert!(same_span(&groups, &other).unwrap());
    assert!(matches!(
        case_groups_with(&m, &["E", "Gf", "d"]),
        Err(ScaleError::DependentEliminated { .. })
    ));
    let v: Vec<f64> = groups.iter().map(|g| g.value(&vars)).collect();
    assert!(rel(v[0], 2e-8) <= 1e-15);
    assert!(rel(v[1], 2.5e-10) <= 1e-15);
    assert!(rel(v[2], 5.0 * 2f64.sqrt()) <= 1e-15);
    assert_eq!(v[3], 10.0);
    assert_eq!(v[4], 0.25);
    assert!(rel(v[5], 0.005) <= 1e-15);
}

#[test]
fn extras_enter_the_case_groups() {
    let mut m = material1();
    m.extra = vec![
        Variable::new("CV", Dim::NONE, 0.2),
        Variable::new("l_corr", Dim::LENGTH, 0.05),
    ];
    let groups = case_groups(&m).unwrap();
    assert_eq!(groups.len(), 8);
    assert_eq!(groups[6].to_string(), "CV");
    assert_eq!(groups[7].to_string(), "l_corr d^-1");
    let s = m.scaled(0.25, 0.01, 1.0).unwrap();
    assert_eq!(s.extra[0].value, 0.2);
    assert!(rel(s.extra[1].value, 0.0125) <= 1e-15);
    assert!(compare(&m, &s).unwrap().is_similar());
    let mut missing = s.clone();
    missing.extra.pop();
    assert!(matches!(
        compare(&m, &missing),
        Err(ScaleError::MissingExtra { name, present_in: 'a', missing_from: 'b' }) if name == "l_corr"
    ));
    let mut clash = m.clone();
    clash.extra.push(Variable::new("E", Dim::NONE, 1.0));
    assert!(matches!(
        case_groups(&clash),
        Err(ScaleError::DuplicateVariable { name }) if name == "E"
    ));
}

#[test]
fn scaled_inputs_are_exactly_similar() {
    let m1 = material1();
    let m2 = m1.scaled(0.25, 0.01, 1.0).unwrap();
    // The scaled case is Table 4's material 2 with E = 8e15.
    assert!(rel(m2.young_modulus, 8e15) <= 1e-15);
    assert!(rel(m2.density, 6.4e4) <= 1e-15);
    assert!(rel(m2.fracture_energy, 1e6) <= 1e-15);
    assert!(rel(m2.failure_factor, 10.0) <= 1e-15);
    assert!(rel(m2.damping, 1000.0) <= 1e-15);
    assert!(rel(m2.size, 0.5) <= 1e-15);
    assert!(rel(m2.strain_rate, 100.0) <= 1e-15);
    assert!(rel(m2.module_size, 2.5e-3) <= 1e-15);
    assert_eq!(m2.poisson_ratio, 0.25);
    let (g, v1, v2) = (case_groups(&m1).unwrap(), m1.variables(), m2.variables());
    for grp in &g {
        let (a, b) = (grp.value(&v1), grp.value(&v2));
        assert!(rel(a, b) <= 1e-12, "{grp}: {a} vs {b}");
    }
    let c = compare(&m1, &m2).unwrap();
    assert!(c.is_similar(), "{c}");
    assert!(c.similar(1e-12), "{c}");
    assert!(c.single_input_fixes.is_empty());
    // An arbitrary mass factor keeps similarity too.
    assert!(
        compare(&m1, &m1.scaled(3.0, 7.0, 11.0).unwrap())
            .unwrap()
            .is_similar()
    );
    assert!(matches!(
        m1.scaled(0.0, 1.0, 1.0),
        Err(ScaleError::InvalidFactor { .. })
    ));
}

#[test]
fn one_changed_input_is_reported_and_restored() {
    let m1 = material1();
    let m2 = m1.scaled(0.25, 0.01, 1.0).unwrap();
    let broken = LdemInputs {
        fracture_energy: 3.0 * m2.fracture_energy,
        ..m2.clone()
    };
    let c = compare(&m1, &broken).unwrap();
    assert!(!c.is_similar());
    let diff = c.differing(DEFAULT_TOLERANCE);
    assert_eq!(diff.len(), 1, "{c}");
    assert_eq!(diff[0].group.to_string(), "Gf E^-1 d^-1");
    assert!(rel(diff[0].relative_difference, 2.0 / 3.0) <= 1e-12);
    let fix = diff[0].restore.as_ref().unwrap();
    assert_eq!(fix.variable, "Gf");
    assert!(rel(fix.restoring, 1e6) <= 1e-12, "{}", fix.restoring);
    // Only Gf explains it alone (E, d appear in groups that agree).
    let single: Vec<&str> = c
        .single_input_fixes
        .iter()
        .map(|r| r.variable.as_str())
        .collect();
    assert_eq!(single, ["Gf"]);
    let repaired = fix.apply(&broken).unwrap();
    assert!(compare(&m1, &repaired).unwrap().is_similar());

    // A changed Rf (exponent 1 on the subject, 1/2 on d): the restoring value is exact.
    let broken = LdemInputs {
        failure_factor: 12.0,
        ..m2.clone()
    };
    let c = compare(&m1, &broken).unwrap();
    let diff = c.differing(DEFAULT_TOLERANCE);
    assert_eq!(diff.len(), 1);
    assert_eq!(diff[0].group.to_string(), "Rf d^1/2");
    let fix = diff[0].restore.as_ref().unwrap();
    assert!(rel(fix.restoring, 10.0) <= 1e-12);
    assert!(
        compare(&m1, &fix.apply(&broken).unwrap())
            .unwrap()
            .is_similar()
    );
}

#[test]
fn table4_as_printed_is_not_similar_and_e_is_the_culprit() {
    let m1 = material1();
    let m2 = material2_printed();
    let c = compare(&m1, &m2).unwrap();
    assert!(!c.is_similar(), "{c}");
    // Exactly the two groups containing E break.
    let diff: Vec<String> = c
        .differing(DEFAULT_TOLERANCE)
        .iter()
        .map(|g| g.group.to_string())
        .collect();
    assert_eq!(diff, ["rho E^-1 d^2 epsdot^2", "Gf E^-1 d^-1"], "{c}");
    let rho_g = c.group("rho E^-1 d^2 epsdot^2").unwrap();
    assert!(rel(rho_g.value_a, 2e-8) <= 1e-14);
    assert!(rel(rho_g.value_b, 6.4e4 * 0.25 * 1e4 / 17500.0) <= 1e-14); // 9142.857
    let gf_g = c.group("Gf E^-1 d^-1").unwrap();
    assert!(rel(gf_g.value_a, 2.5e-10) <= 1e-14);
    assert!(rel(gf_g.value_b, 1e6 / (17500.0 * 0.5)) <= 1e-14); // 114.29
    // Per group, the subject that would restore it alone:
    assert_eq!(rho_g.restore.as_ref().unwrap().variable, "rho");
    assert_eq!(gf_g.restore.as_ref().unwrap().variable, "Gf");
    // The single input that restores everything is E, at 8e15 Pa.
    assert_eq!(c.single_input_fixes.len(), 1, "{c}");
    let fix = &c.single_input_fixes[0];
    assert_eq!(fix.variable, "E");
    assert_eq!(fix.current, 17500.0);
    assert!(rel(fix.restoring, 8e15) <= 1e-12, "{}", fix.restoring);
    // The other groups already agree: Rf d^1/2, Df/epsdot, nu, L/d.
    for label in ["Rf d^1/2", "Df epsdot^-1", "nu", "L d^-1"] {
        assert!(c.group(label).unwrap().agrees(1e-12), "{label}");
    }

    // With E2 = 8e15 Pa (lengths x 0.25, times x 0.01, masses x 1) the cases are similar.
    let m2_fixed = LdemInputs {
        young_modulus: 8e15,
        ..m2.clone()
    };
    let c = compare(&m1, &m2_fixed).unwrap();
    assert!(c.is_similar(), "{c}");
    assert!(compare(&m1, &fix.apply(&m2).unwrap()).unwrap().is_similar());

    // The named groups of the pairs (1, 1a) and (2, 2a) of Table 4.
    let m1a = LdemInputs {
        size: 3.0,
        strain_rate: 10.0,
        ..m1.clone()
    };
    let m2a = LdemInputs {
        size: 0.75,
        strain_rate: 1000.0,
        ..m2.clone()
    };
    let p1 = paper_named_groups(&m1, &m1a).unwrap();
    let p2 = paper_named_groups(&m2, &m2a).unwrap();
    assert!(rel(p1.lambda, p2.lambda) <= 1e-15);
    assert!(rel(p1.theta, p2.theta) <= 1e-15);
    assert!(rel(p1.mu, p2.mu) <= 1e-14);
    assert!(rel(p1.pi, p2.pi) <= 1e-15);
    assert!(rel(p1.eta, p2.eta) > 0.5, "{} vs {}", p1.eta, p2.eta);
    assert!(
        rel(p1.gamma, p2.gamma) > 0.5,
        "{} vs {}",
        p1.gamma,
        p2.gamma
    );
    let m2a_fixed = LdemInputs {
        young_modulus: 8e15,
        ..m2a
    };
    let p2f = paper_named_groups(&m2_fixed, &m2a_fixed).unwrap();
    for (x, y) in [
        (p1.lambda, p2f.lambda),
        (p1.mu, p2f.mu),
        (p1.eta, p2f.eta),
        (p1.theta, p2f.theta),
        (p1.gamma, p2f.gamma),
        (p1.pi, p2f.pi),
    ] {
        assert!(rel(x, y) <= 1e-12, "{x} vs {y}");
    }
}

#[test]
fn invalid_inputs_are_errors() {
    let m = material1();
    for (name, bad) in [
        ("E", m.with_value("E", -1.0).unwrap()),
        ("rho", m.with_value("rho", f64::NAN).unwrap()),
        ("Df", m.with_value("Df", -0.1).unwrap()),
        ("nu", m.with_value("nu", 0.5).unwrap()),
        ("epsdot", m.with_value("epsdot", 0.0).unwrap()),
        ("L", m.with_value("L", 0.0).unwrap()),
    ] {
        let err = compare(&m, &bad).unwrap_err();
        assert!(
            matches!(&err, ScaleError::InvalidInput { name: n, .. } if n == name),
            "{name}: {err}"
        );
    }
    // Zero damping is allowed: Df/epsdot = 0 in both cases, and it agrees.
    let undamped = m.with_value("Df", 0.0).unwrap();
    assert!(compare(&undamped, &undamped).unwrap().is_similar());
    // A group that is 0 in case b and not in a cannot be restored by scaling.
    let c = compare(&m, &undamped).unwrap();
    let g = c.group("Df epsdot^-1").unwrap();
    assert!(!g.agrees(1e-9));
    assert!(g.restore.is_none());
    assert!(matches!(
        m.with_value("nope", 1.0),
        Err(ScaleError::UnknownVariable { .. })
    ));
    assert!(matches!(
        compare_with_tolerance(&m, &m, -1.0),
        Err(ScaleError::InvalidTolerance { .. })
    ));
}

#[test]
fn dependent_paper_set_error_message() {
    let a = material1();
    let vars = paper_variables(&a, &a).unwrap();
    let err = pi_groups(&vars, &["E", "d", "d_a"]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "E, d and d_a cannot be eliminated together: their dimensions are dependent \
         (d d_a^-1 is dimensionless); replace one of them by a variable that brings a new dimension"
    );
    let err = pi_groups(&vars, &["E", "d_a"]).unwrap_err();
    assert!(
        err.to_string().starts_with(
            "the eliminated set [E, d_a] does not span M and T separately: rho [M L^-3] cannot be made dimensionless with it; eliminate 3"
        ),
        "{err}"
    );
    let err = pi_groups(&vars, &["rho", "d_a"]).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("the eliminated set [rho, d_a] does not span T: E [M L^-1 T^-2]"),
        "{err}"
    );
}

#[test]
fn eq18_prediction() {
    // Responses of material 1 at sizes a, b, c and of material 2 at a.
    let y2 = predict(&[4.0, 4.15 * 4.0, 8.0], 3.0).unwrap();
    assert!((y2[1] - 4.15 * 3.0).abs() <= 1e-12);
    assert!((y2[2] - 6.0).abs() <= 1e-12);
    assert_eq!(y2[0], 3.0);
}

#[test]
fn comparison_display_names_the_culprit() {
    let c = compare(&material1(), &material2_printed()).unwrap();
    let text = c.to_string();
    println!("{text}");
    assert!(text.contains("restored by rho"), "{text}");
    assert!(
        text.contains("case b's E = 1.75e4 alone explains it"),
        "{text}"
    );
}
