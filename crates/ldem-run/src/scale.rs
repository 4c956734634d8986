//! The scale law of Iturrioz, Morquio, Bittencourt and d'Avila (*Performance of the discrete
//! element method to represent the scale effect*, sections 3 to 6) on cases and runs: the
//! dimensionless groups of a case ([`groups`]), the comparison of two cases ([`compare`]), the
//! exactly similar case in other units ([`make_similar`]), the paper's verification of its
//! section 5 and Table 5 ([`verify`]) and its eq. 18 ([`predict`]).
//!
//! The inputs of a case that enter the groups ([`inputs`]): `E, rho, Gf, Rf, Df, nu`, the bar
//! length `d = modules\[0\] * module_size`, the strain rate `epsdot`, the module size `L` (as
//! `L/d`), the aspect ratios `Wy/d = modules\[1\]/modules\[0\]` and `Wz/d = modules\[2\]/modules\[0\]`,
//! the velocity ramp `t_ramp` and, when set, the end time `t_end` and the fixed time step
//! `dt_fixed`. The choices and the dimensionless numerical settings of a case (peak-strain and
//! fracture-area rules, lateral condition, stop rule, time-step safety and bound, history
//! samples) are not groups, but the discrete model is exactly similar only if they agree too
//! ([`settings`]).

use crate::response::Response;
use crate::run::{Observer, RunOptions, RunResult, StopReason, run_prepared};
use ldem_case::case::{Case, CorrelationLength, FractureAreaChoice};
use ldem_case::{Error, prepare};
use ldem_core::experiment::{Responses, Sample};
use ldem_scale::{
    Comparison, Dim, LdemInputs, ScaleError, Variable, characteristic, compare_with_tolerance,
    paper_named_groups, relative_difference,
};

/// Name of the extra input `modules\[1\] / modules\[0\]`.
pub const V_WY: &str = "Wy/d";
/// Name of the extra input `modules\[2\] / modules\[0\]`.
pub const V_WZ: &str = "Wz/d";
/// Name of the extra input `loading.ramp_time`.
pub const V_RAMP: &str = "t_ramp";
/// Name of the extra input `run.end_time`.
pub const V_END: &str = "t_end";
/// Name of the extra input `run.time_step`.
pub const V_DT: &str = "dt_fixed";

/// Bar length `d = modules\[0\] * module_size` \[m\].
pub fn bar_length(case: &Case) -> f64 {
    case.geometry.modules[0] as f64 * case.geometry.module_size
}

/// Specimen volume \[m^3\].
pub fn volume(case: &Case) -> f64 {
    let [x, y, z] = case.geometry.modules.map(|n| n as f64);
    x * y * z * case.geometry.module_size.powi(3)
}

/// Which optional inputs enter the groups: the end time, the fixed time step and the random
/// fields of `Gf` and `E` (coefficient of variation and correlation lengths). Two cases are
/// compared on the optional inputs both have; a difference in what is set is a setting that
/// differs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Optional {
    pub end_time: bool,
    pub time_step: bool,
    pub field_gf: bool,
    pub field_e: bool,
}

impl Optional {
    /// What `case` sets.
    pub fn of(case: &Case) -> Optional {
        Optional {
            end_time: case.run.end_time.is_some(),
            time_step: case.run.time_step.is_some(),
            field_gf: case.random.fracture_energy.is_some(),
            field_e: case.random.young_modulus.is_some(),
        }
    }

    /// What both set.
    pub fn both(a: &Case, b: &Case) -> Optional {
        let (x, y) = (Optional::of(a), Optional::of(b));
        Optional {
            end_time: x.end_time && y.end_time,
            time_step: x.time_step && y.time_step,
            field_gf: x.field_gf && y.field_gf,
            field_e: x.field_e && y.field_e,
        }
    }
}

/// The case's inputs for the dimensional analysis, with the optional ones asked for.
pub fn inputs_with(case: &Case, opt: Optional) -> LdemInputs {
    let m = &case.material;
    let g = &case.geometry;
    let nx = g.modules[0] as f64;
    let mut extra = vec![
        Variable::new(V_WY, Dim::NONE, g.modules[1] as f64 / nx),
        Variable::new(V_WZ, Dim::NONE, g.modules[2] as f64 / nx),
        Variable::new(V_RAMP, Dim::TIME, case.loading.ramp_time),
    ];
    // The specimen's own lengths as ratios to d, and the velocities of custom node sets.
    let d = bar_length(case);
    for (name, value) in ldem_case::specimen::length_ratios(case, d) {
        extra.push(Variable::new(name, Dim::NONE, value));
    }
    for (name, value) in ldem_case::specimen::velocities(case) {
        extra.push(Variable::new(name, Dim::ints(0, 1, -1), value));
    }
    if let (true, Some(t)) = (opt.end_time, case.run.end_time) {
        extra.push(Variable::new(V_END, Dim::TIME, t));
    }
    if let (true, Some(dt)) = (opt.time_step, case.run.time_step) {
        extra.push(Variable::new(V_DT, Dim::TIME, dt));
    }
    for (on, field, tag) in [
        (opt.field_gf, &case.random.fracture_energy, "Gf"),
        (opt.field_e, &case.random.young_modulus, "E"),
    ] {
        if let (true, Some(f)) = (on, field) {
            extra.push(Variable::new(format!("cv_{tag}"), Dim::NONE, f.cv));
            for (axis, l) in ["x", "y", "z"].iter().zip(f.correlation_length.per_axis()) {
                extra.push(Variable::new(format!("lcorr_{tag}_{axis}"), Dim::LENGTH, l));
            }
        }
    }
    LdemInputs {
        young_modulus: m.young_modulus,
        density: m.density,
        fracture_energy: m.fracture_energy,
        failure_factor: m.failure_factor,
        damping: m.damping,
        poisson_ratio: m.poisson_ratio,
        size: bar_length(case),
        strain_rate: case.loading.strain_rate,
        module_size: g.module_size,
        extra,
    }
}

/// Every input of the case.
pub fn inputs(case: &Case) -> LdemInputs {
    inputs_with(case, Optional::of(case))
}

/// The case key behind an input name.
pub fn case_key(var: &str) -> &'static str {
    match var {
        "E" => "material.young_modulus",
        "rho" => "material.density",
        "Gf" => "material.fracture_energy",
        "Rf" => "material.failure_factor",
        "Df" => "material.damping",
        "nu" => "material.poisson_ratio",
        "d" => "bar length, geometry.modules[0] * geometry.module_size",
        "epsdot" => "loading.strain_rate",
        "L" => "geometry.module_size",
        V_WY => "geometry.modules[1] / geometry.modules[0]",
        V_WZ => "geometry.modules[2] / geometry.modules[0]",
        V_RAMP => "loading.ramp_time",
        V_END => "run.end_time",
        V_DT => "run.time_step",
        "cv_Gf" => "random.fracture_energy.cv",
        "cv_E" => "random.young_modulus.cv",
        v if v.starts_with("lcorr_Gf") => "random.fracture_energy.correlation_length",
        v if v.starts_with("lcorr_E") => "random.young_modulus.correlation_length",
        v if v.ends_with("/d") || v.ends_with("/d^2") => {
            "a length of the specimen ([geometry], [test]) over d"
        }
        v if v.starts_with("v_") => "test.node_set velocity",
        _ => "?",
    }
}

pub(crate) fn json_name<T: serde::Serialize>(x: &T) -> String {
    match serde_json::to_value(x) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(v) => v.to_string(),
        Err(_) => "?".into(),
    }
}

/// The choices and dimensionless numerical settings that must agree (besides the groups)
/// for two cases to be exactly similar as discrete models.
pub fn settings(case: &Case) -> Vec<(&'static str, String)> {
    let m = &case.material;
    let r = &case.run;
    let set = |o: Option<f64>| match o {
        Some(_) => "set".to_string(),
        None => "not set".to_string(),
    };
    vec![
        ("material.peak_strain", json_name(&m.peak_strain)),
        ("material.fracture_area", json_name(&m.fracture_area)),
        (
            "material.fracture_area_coefficient",
            match m.fracture_area {
                FractureAreaChoice::Proportional => format!("{:e}", m.fracture_area_coefficient),
                FractureAreaChoice::Balanced => "unused".into(),
            },
        ),
        ("loading.lateral", json_name(&case.loading.lateral)),
        ("run.end_time", set(r.end_time)),
        (
            "run.end_strain",
            r.end_strain.map_or("not set".into(), |e| format!("{e:e}")),
        ),
        ("run.stop_at_failure", r.stop_at_failure.to_string()),
        ("run.failure_fraction", format!("{:e}", r.failure_fraction)),
        ("run.strain_limit", format!("{:e}", r.strain_limit)),
        ("run.time_step", set(r.time_step)),
        ("run.time_step_safety", format!("{:e}", r.time_step_safety)),
        ("run.time_step_bound", json_name(&r.time_step_bound)),
        ("output.samples", case.output.samples.to_string()),
        (
            "random.seed",
            case.random.seed.map_or("not set".into(), |x| x.to_string()),
        ),
        (
            "random.fracture_energy",
            field_setting(&case.random.fracture_energy),
        ),
        (
            "random.young_modulus",
            field_setting(&case.random.young_modulus),
        ),
        (
            "random.coordinate_cv",
            format!("{:e}", case.random.coordinate_cv),
        ),
        (
            "random.unstable_bars",
            json_name(&case.random.unstable_bars),
        ),
    ]
}

/// A random field's choices (its cv and correlation lengths are groups).
fn field_setting(f: &Option<ldem_case::case::FieldChoice>) -> String {
    match f {
        None => "not set".into(),
        Some(f) => format!(
            "generator {}, correlation {}",
            json_name(&f.generator),
            json_name(&f.correlation)
        ),
    }
}

/// The settings that differ: key, value in a, value in b.
pub fn setting_differences(a: &Case, b: &Case) -> Vec<(&'static str, String, String)> {
    settings(a)
        .into_iter()
        .zip(settings(b))
        .filter(|((_, x), (_, y))| x != y)
        .map(|((k, x), (_, y))| (k, x, y))
        .collect()
}

/// Two cases compared: the groups (with `t_end`, `dt_fixed` where both set them) and the
/// settings.
#[derive(Clone, Debug)]
pub struct CaseComparison {
    pub groups: Comparison,
    pub settings: Vec<(&'static str, String, String)>,
}

impl CaseComparison {
    /// Every group agrees and every setting is equal.
    pub fn is_similar(&self) -> bool {
        self.groups.is_similar() && self.settings.is_empty()
    }
}

/// Compares two cases: every group (with the optional inputs both set) within `tol`, and the
/// settings.
pub fn compare(a: &Case, b: &Case, tol: f64) -> Result<CaseComparison, Error> {
    let opt = Optional::both(a, b);
    let groups = compare_with_tolerance(&inputs_with(a, opt), &inputs_with(b, opt), tol)
        .map_err(scale_err)?;
    Ok(CaseComparison {
        groups,
        settings: setting_differences(a, b),
    })
}

/// The base-dimension factors that map case `a` to case `b` if they are similar: lengths by
/// the bar lengths, times by the strain rates, masses by `E` (`E` is `M L^-1 T^-2`).
pub fn factors_between(a: &Case, b: &Case) -> (f64, f64, f64) {
    let lf = bar_length(b) / bar_length(a);
    let tf = a.loading.strain_rate / b.loading.strain_rate;
    let mf = b.material.young_modulus / a.material.young_modulus * lf * tf * tf;
    (lf, tf, mf)
}

/// The case exactly similar to `case` with lengths x `lf`, times x `tf`, masses x `mf`: every
/// dimensional input scaled by its own dimension, the module counts and every dimensionless
/// setting unchanged. The name is left as it is.
pub fn make_similar(case: &Case, lf: f64, tf: f64, mf: f64) -> Result<Case, Error> {
    let s = inputs(case).scaled(lf, tf, mf).map_err(scale_err)?;
    let mut c = case.clone();
    c.material.young_modulus = s.young_modulus;
    c.material.density = s.density;
    c.material.fracture_energy = s.fracture_energy;
    c.material.failure_factor = s.failure_factor;
    // A tensile strength to calibrate to is a stress, like E (the calibration is then made
    // again for the similar case, to its tolerance of 1e-4).
    if let Some(ft) = &mut c.material.tensile_strength {
        *ft *= mf / (lf * tf * tf);
    }
    c.material.damping = s.damping;
    c.geometry.module_size = s.module_size;
    c.loading.strain_rate = s.strain_rate;
    let extra = |name: &str| s.extra.iter().find(|v| v.name == name).map(|v| v.value);
    c.loading.ramp_time = extra(V_RAMP).unwrap_or(0.0);
    c.run.end_time = extra(V_END);
    c.run.time_step = extra(V_DT);
    for f in [&mut c.random.fracture_energy, &mut c.random.young_modulus]
        .into_iter()
        .flatten()
    {
        f.correlation_length = match f.correlation_length {
            CorrelationLength::One(l) => CorrelationLength::One(l * lf),
            CorrelationLength::PerAxis(a) => CorrelationLength::PerAxis(a.map(|l| l * lf)),
        };
    }
    // The specimen's lengths scale with the lengths, the custom node sets' velocities with
    // lengths over times.
    let mut c = ldem_case::specimen::scale_specimen(&c, lf, lf / tf)?;
    c.geometry.module_size = s.module_size;
    // Every value must still be admissible (kr is dimensionless, so it is).
    c.validate().map_err(|e| {
        Error::Case(format!(
            "the similar case (lengths x {lf:e}, times x {tf:e}, masses x {mf:e}) is not valid: {e}"
        ))
    })?;
    Ok(c)
}

fn scale_err(e: ScaleError) -> Error {
    Error::Case(e.to_string())
}

/// A dimensionless group (or a characteristic value) of a case.
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    /// Its name: the Buckingham group's own expression (`L d^-1`), or the paper's symbol
    /// (`mu`, `d_c1`).
    pub name: String,
    /// Its value.
    pub value: f64,
    /// How it is made of the inputs: the product of powers for a Buckingham group, the
    /// paper's formula (`(1/Rf^2) / d`) for a named one.
    pub expression: String,
}

/// The groups of a case.
#[derive(Clone, Debug, PartialEq)]
pub struct Groups {
    /// The Buckingham pi groups, with `E`, `d` and `epsdot` eliminated (the optional inputs the
    /// case sets included).
    pub pi: Vec<Group>,
    /// The paper's Table 2 groups `mu, eta, gamma, pi` with `d_a = d`, `epsdot_a = epsdot`
    /// (`lambda = theta = 1`).
    pub paper: Vec<Group>,
    /// `L / d`.
    pub module_over_length: f64,
    /// The material's peak strain `eps_p` (derived from the inputs).
    pub eps_p: f64,
    /// The characteristic lengths \[m\] and strain rates \[1/s\] of the paper's Table 3: `d_c1`,
    /// `d_c2`, `epsdot_c1`, `epsdot_c2`.
    pub characteristic: Vec<Group>,
}

impl Groups {
    /// The Buckingham group with this name.
    pub fn pi_group(&self, name: &str) -> Option<&Group> {
        self.pi.iter().find(|g| g.name == name)
    }
}

/// The dimensionless groups of a case, the paper's named ones and its characteristic values.
///
/// ```
/// use ldem_run::Case;
/// use ldem_run::scale::{groups, make_similar};
/// let case = Case::default_with(&["geometry.modules=[10,2,2]".into()]).unwrap();
/// // The same case in millimetres, microseconds and grams: every group unchanged.
/// let similar = make_similar(&case, 1e3, 1e6, 1e3).unwrap();
/// let (a, b) = (groups(&case).unwrap(), groups(&similar).unwrap());
/// for (x, y) in a.pi.iter().zip(&b.pi) {
///     assert_eq!(x.name, y.name);
///     assert!((x.value - y.value).abs() <= 1e-12 * x.value.abs(), "{}", x.name);
/// }
/// assert!(a.pi_group("Wy/d").is_some_and(|g| g.value == 0.2));
/// ```
pub fn groups(case: &Case) -> Result<Groups, Error> {
    let inp = inputs(case);
    let vars = inp.variables();
    let pi = ldem_scale::case_groups(&inp)
        .map_err(scale_err)?
        .into_iter()
        .map(|g| {
            let name = g.to_string();
            Ok(Group {
                value: g.try_value(&vars).map_err(scale_err)?,
                expression: name.clone(),
                name,
            })
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let named = paper_named_groups(&inp, &inp).map_err(scale_err)?;
    let group = |name: &str, expression: &str, value: f64| Group {
        name: name.into(),
        value,
        expression: expression.into(),
    };
    let paper = vec![
        group("mu", "(1/Rf^2) / d", named.mu),
        group("eta", "(Gf/E) / d", named.eta),
        group("gamma", "Rf^2 sqrt(E/rho) / epsdot", named.gamma),
        group("pi", "Df / epsdot", named.pi),
    ];
    let ch = characteristic(&inp).map_err(scale_err)?;
    let characteristic = vec![
        group("d_c1", "1/Rf^2", ch.d_c1),
        group("d_c2", "Gf/E", ch.d_c2),
        group("epsdot_c1", "Rf^2 sqrt(E/rho)", ch.epsdot_c1),
        group("epsdot_c2", "Df", ch.epsdot_c2),
    ];
    Ok(Groups {
        pi,
        paper,
        module_over_length: case.geometry.module_size / bar_length(case),
        eps_p: case.material().eps_p(),
        characteristic,
    })
}

// ---------------------------------------------------------------------------------------
// Responses and dimensionless histories

/// The paper's Table 5 responses, in its order.
pub const TABLE5: [Response; 7] = [
    Response::SigmaF,
    Response::SigmaR,
    Response::EpsMax,
    Response::EpsR,
    Response::EnergyElasticMax,
    Response::EnergyKineticMax,
    Response::EnergyFractureMax,
];

/// The name of a Table 5 response in the tables of the scale law (the paper's: `E_elastic`
/// for the largest elastic energy); other responses by their [`Response::key`].
pub fn table5_name(r: Response) -> &'static str {
    match r {
        Response::EnergyElasticMax => "E_elastic",
        Response::EnergyKineticMax => "E_kinetic",
        Response::EnergyFractureMax => "E_fracture",
        r => r.key(),
    }
}

/// The paper's Table 5, Y1/Y1a, in [`TABLE5`] order.
pub const PAPER_Y1: [f64; 7] = [4.15, 4.26, 5.81e-2, 3.97e-2, 0.60, 1.52, 0.32];
/// The paper's Table 5, Y2/Y2a, in [`TABLE5`] order.
pub const PAPER_Y2: [f64; 7] = [4.18, 4.25, 5.89e-2, 4.19e-2, 0.61, 1.52, 0.33];

/// The Table 5 responses of a run, in [`TABLE5`] order.
pub fn table5_values(r: &Responses) -> [f64; 7] {
    TABLE5.map(|x| x.of(r))
}

/// Quantities of a dimensionless history.
pub const HISTORY_QUANTITIES: [&str; 6] = [
    "stress",
    "energy_kinetic",
    "energy_elastic",
    "energy_fracture",
    "energy_damping",
    "work_external",
];

/// A history in dimensionless form: `tau = time * strain_rate`, stress / (E eps_p), energies
/// / (E eps_p^2 volume).
#[derive(Clone, Debug, PartialEq)]
pub struct DimensionlessHistory {
    pub tau: Vec<f64>,
    pub values: [Vec<f64>; 6],
}

/// The dimensionless history of a run of `case`.
pub fn dimensionless(case: &Case, rows: &[Sample]) -> DimensionlessHistory {
    let e = case.material.young_modulus;
    let eps_p = case.material().eps_p();
    let s_ref = e * eps_p;
    let w_ref = e * eps_p * eps_p * volume(case);
    let rate = case.loading.strain_rate;
    let mut values: [Vec<f64>; 6] = Default::default();
    for r in rows {
        let en = &r.energies;
        let q = [
            r.stress / s_ref,
            en.kinetic / w_ref,
            en.elastic / w_ref,
            en.fracture / w_ref,
            en.damping / w_ref,
            en.work / w_ref,
        ];
        for (v, x) in values.iter_mut().zip(q) {
            v.push(x);
        }
    }
    DimensionlessHistory {
        tau: rows.iter().map(|r| r.time * rate).collect(),
        values,
    }
}

/// How far two dimensionless histories are apart, before and after the collapse.
#[derive(Clone, Debug, PartialEq)]
pub struct HistoryDifference {
    /// Largest difference, over the quantities, up to the peak stress of history a (the
    /// collapse): `max |qa - qb| / max |q|`.
    pub before: f64,
    /// The same after the peak.
    pub after: f64,
    /// The quantity with the largest difference before and after.
    pub worst_before: &'static str,
    pub worst_after: &'static str,
    /// Rows of a compared before and after (within the time span of b).
    pub rows_before: usize,
    pub rows_after: usize,
    /// `tau` of the peak stress of a.
    pub tau_peak: f64,
}

pub fn interpolate(tau: &[f64], v: &[f64], t: f64) -> Option<f64> {
    let n = tau.len();
    if n == 0 {
        return None;
    }
    let slack = 1e-9 * tau[n - 1].abs().max(f64::MIN_POSITIVE);
    if t < tau[0] - slack || t > tau[n - 1] + slack {
        return None;
    }
    let j = tau.partition_point(|&x| x <= t);
    if j == 0 {
        return Some(v[0]);
    }
    if j >= n {
        return Some(v[n - 1]);
    }
    let (t0, t1) = (tau[j - 1], tau[j]);
    if t1 == t0 {
        return Some(v[j]);
    }
    let w = (t - t0) / (t1 - t0);
    Some(v[j - 1] + w * (v[j] - v[j - 1]))
}

/// Compares history `b` with history `a` at the times of `a` (linear interpolation in `tau`;
/// exact when the samples coincide, as they do for similar cases).
pub fn history_difference(a: &DimensionlessHistory, b: &DimensionlessHistory) -> HistoryDifference {
    let stress = &a.values[0];
    let peak = (0..stress.len())
        .max_by(|&i, &j| stress[i].total_cmp(&stress[j]).then(j.cmp(&i)))
        .unwrap_or(0);
    let mut d = HistoryDifference {
        before: 0.0,
        after: 0.0,
        worst_before: HISTORY_QUANTITIES[0],
        worst_after: HISTORY_QUANTITIES[0],
        rows_before: 0,
        rows_after: 0,
        tau_peak: a.tau.get(peak).copied().unwrap_or(0.0),
    };
    let scales: Vec<f64> = (0..6)
        .map(|q| {
            a.values[q]
                .iter()
                .chain(&b.values[q])
                .fold(0.0f64, |m, x| m.max(x.abs()))
        })
        .collect();
    for (i, &t) in a.tau.iter().enumerate() {
        let mut compared = false;
        for q in 0..6 {
            let Some(y) = interpolate(&b.tau, &b.values[q], t) else {
                continue;
            };
            compared = true;
            let diff = if scales[q] > 0.0 {
                (a.values[q][i] - y).abs() / scales[q]
            } else {
                0.0
            };
            let diff = if diff.is_nan() { f64::INFINITY } else { diff };
            let (slot, worst) = if i <= peak {
                (&mut d.before, &mut d.worst_before)
            } else {
                (&mut d.after, &mut d.worst_after)
            };
            if diff > *slot {
                *slot = diff;
                *worst = HISTORY_QUANTITIES[q];
            }
        }
        if compared {
            if i <= peak {
                d.rows_before += 1;
            } else {
                d.rows_after += 1;
            }
        }
    }
    d
}

// ---------------------------------------------------------------------------------------
// The conditions of the paper's section 5

/// A condition of the paper's section 5 and whether the cases meet it.
#[derive(Clone, Debug, PartialEq)]
pub struct Condition {
    /// The condition, numbered as in the paper: `(1) the same material ...`.
    pub text: &'static str,
    pub ok: bool,
    /// The numbers behind the verdict, or what differs.
    pub detail: String,
}

/// The material keys of a case (condition 1 of section 5).
fn material_of(c: &Case) -> Vec<(&'static str, String)> {
    let m = &c.material;
    let mut v = vec![
        ("material.young_modulus", m.young_modulus),
        ("material.density", m.density),
        ("material.fracture_energy", m.fracture_energy),
        ("material.failure_factor", m.failure_factor),
        ("material.damping", m.damping),
        ("material.poisson_ratio", m.poisson_ratio),
    ]
    .into_iter()
    .map(|(k, x)| (k, format!("{x:e}")))
    .collect::<Vec<_>>();
    v.push(("material.peak_strain", json_name(&m.peak_strain)));
    v.push(("material.fracture_area", json_name(&m.fracture_area)));
    if m.fracture_area == FractureAreaChoice::Proportional {
        v.push((
            "material.fracture_area_coefficient",
            format!("{:e}", m.fracture_area_coefficient),
        ));
    }
    // The random fields are the material's too (their correlation lengths are lengths of
    // the material).
    v.push((
        "random",
        serde_json::to_string(&c.random).unwrap_or_default(),
    ));
    v
}

/// The material keys (and random fields) that differ between two cases, as `key a vs b`.
pub fn material_differences(a: &Case, b: &Case) -> Vec<String> {
    let close = |x: &str, y: &str| match (x.parse::<f64>(), y.parse::<f64>()) {
        (Ok(x), Ok(y)) => relative_difference(x, y) <= 1e-12,
        _ => x == y,
    };
    material_of(a)
        .into_iter()
        .zip(material_of(b))
        .filter(|((_, x), (_, y))| !close(x, y))
        .map(|((k, x), (_, y))| format!("{k} {x} vs {y}"))
        .collect()
}

/// What breaks the similarity of two cases, in one line: the differing groups with the input
/// that restores each, the single inputs that restore all, the differing settings.
pub fn broken_summary(c: &CaseComparison) -> String {
    let g = &c.groups;
    let mut parts: Vec<String> = g
        .differing(g.tolerance)
        .iter()
        .map(|r| match &r.restore {
            Some(x) => format!(
                "{} ({:.3e} vs {:.3e}; restored by {} = {:.6e})",
                r.group, r.value_a, r.value_b, x.variable, x.restoring
            ),
            None => format!("{} ({:.3e} vs {:.3e})", r.group, r.value_a, r.value_b),
        })
        .collect();
    for x in &g.single_input_fixes {
        parts.push(format!(
            "{} [{}] = {:.6e} alone restores every group",
            x.variable,
            case_key(&x.variable),
            x.restoring
        ));
    }
    for (k, x, y) in &c.settings {
        parts.push(format!("{k} {x} vs {y}"));
    }
    parts.join("; ")
}

/// The four conditions of the paper's section 5 for the cases 1, 1a, 2, 2a.
pub fn conditions(c: &[Case; 4], tol: f64) -> Result<Vec<Condition>, Error> {
    let [c1, c1a, c2, c2a] = c;
    let mut out = Vec::new();
    let mut diffs: Vec<String> = material_differences(c1, c1a)
        .into_iter()
        .map(|d| format!("(1, 1a) {d}"))
        .collect();
    diffs.extend(
        material_differences(c2, c2a)
            .into_iter()
            .map(|d| format!("(2, 2a) {d}")),
    );
    out.push(Condition {
        text: "(1) the same material within the pairs (1, 1a) and (2, 2a)",
        ok: diffs.is_empty(),
        detail: diffs.join("; "),
    });
    let r1 = bar_length(c1) / bar_length(c1a);
    let r2 = bar_length(c2) / bar_length(c2a);
    let rd = relative_difference(r1, r2);
    out.push(Condition {
        text: "(2) d1/d1a = d2/d2a",
        ok: rd <= tol,
        detail: format!("{r1:.9e} vs {r2:.9e}, rel. diff {rd:.3e}"),
    });
    let e1 = c1.loading.strain_rate / c1a.loading.strain_rate;
    let e2 = c2.loading.strain_rate / c2a.loading.strain_rate;
    let re = relative_difference(e1, e2);
    out.push(Condition {
        text: "(3) epsdot1/epsdot1a = epsdot2/epsdot2a",
        ok: re <= tol,
        detail: format!("{e1:.9e} vs {e2:.9e}, rel. diff {re:.3e}"),
    });
    let k12 = compare(c1, c2, tol)?;
    let k1a2a = compare(c1a, c2a, tol)?;
    let mut detail = Vec::new();
    if !k12.is_similar() {
        detail.push(format!("1 vs 2: {}", broken_summary(&k12)));
    }
    if !k1a2a.is_similar() {
        detail.push(format!("1a vs 2a: {}", broken_summary(&k1a2a)));
    }
    out.push(Condition {
        text: "(4) every dimensionless group (nu, L/d and the aspect ratios included) and setting equal between 1 and 2 and between 1a and 2a",
        ok: detail.is_empty(),
        detail: if detail.is_empty() {
            format!(
                "largest group difference {:.3e} (1, 2), {:.3e} (1a, 2a)",
                largest_group_difference(&k12),
                largest_group_difference(&k1a2a)
            )
        } else {
            detail.join("; ")
        },
    });
    Ok(out)
}

/// The largest relative difference of a group of two cases.
pub fn largest_group_difference(c: &CaseComparison) -> f64 {
    c.groups
        .groups
        .iter()
        .map(|g| g.relative_difference)
        .fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------------
// The verification of the paper's section 5

/// What sees each run of a verification: an observer during the run and a call at its end
/// (to write the run's directory, report it). `()` sees nothing.
pub trait RunHook {
    /// The observer of one run.
    type Observer: Observer + Send;
    /// Before the run `name` (`1`, `1a`, `2`, `2a`, `1-perturbed`) of `case`.
    fn start(&mut self, name: &str, case: &Case) -> Result<Self::Observer, Error>;
    /// After it: its result, or the error that ended it (the preparation's, the solver's). An
    /// error returned here ends the verification.
    fn finish(
        &mut self,
        name: &str,
        observer: Self::Observer,
        result: Result<&RunResult, &Error>,
    ) -> Result<(), Error>;
    /// The run `name` of `case` if it finished before (an earlier verification into the same
    /// place, interrupted after it): taken as it is, not run again (no `start`, no `finish`).
    /// `None`, the default: it is run.
    fn done(&mut self, _name: &str, _case: &Case) -> Option<VerifyRun> {
        None
    }
}

/// No hook.
impl RunHook for () {
    type Observer = ();
    fn start(&mut self, _name: &str, _case: &Case) -> Result<(), Error> {
        Ok(())
    }
    fn finish(&mut self, _: &str, _: (), _: Result<&RunResult, &Error>) -> Result<(), Error> {
        Ok(())
    }
}

/// Runs `case` as the run `name` of a study through `hook`. A run that ends in a numerical
/// failure or is interrupted is an error (after the hook has seen it).
pub fn run_with_hook<H: RunHook>(
    name: &str,
    case: &Case,
    options: &RunOptions,
    hook: &mut H,
) -> Result<RunResult, Error> {
    let mut observer = hook.start(name, case)?;
    let result = prepare(case).and_then(|p| run_prepared(case, p, options, None, &mut observer));
    hook.finish(name, observer, result.as_ref())?;
    let result = result?;
    match result.error() {
        Some(e) => Err(e),
        None => Ok(result),
    }
}

/// The names of the verification's runs: the paper's four cases and case 1 with a perturbed
/// `E`.
pub const VERIFY_RUNS: [&str; 5] = ["1", "1a", "2", "2a", "1-perturbed"];

/// One run of the verification.
#[derive(Clone, Debug)]
pub struct VerifyRun {
    /// `1`, `1a`, `2`, `2a` or `1-perturbed`.
    pub name: &'static str,
    /// The case run.
    pub case: Case,
    /// Its responses.
    pub responses: Responses,
    /// How it ended.
    pub stop_reason: StopReason,
    /// Its dimensionless history.
    pub history: DimensionlessHistory,
    /// The time step in dimensionless time, `dt * epsdot`.
    pub dt_tau: f64,
    /// The steps of the history rows.
    pub steps: Vec<u64>,
}

impl VerifyRun {
    /// The run of `case` as the verification keeps it.
    pub fn new(name: &'static str, case: &Case, result: &RunResult) -> VerifyRun {
        VerifyRun {
            name,
            case: case.clone(),
            responses: result.responses,
            stop_reason: result.stop_reason,
            history: dimensionless(case, &result.rows),
            dt_tau: result.dt * case.loading.strain_rate,
            steps: result.rows.iter().map(|r| r.step).collect(),
        }
    }

    /// Its Table 5 responses, in [`TABLE5`] order.
    pub fn table5(&self) -> [f64; 7] {
        table5_values(&self.responses)
    }
}

/// One response of the paper's Table 5 for the four runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Table5Row {
    pub response: Response,
    /// `Y1, Y1a, Y2, Y2a`.
    pub y1: f64,
    pub y1a: f64,
    pub y2: f64,
    pub y2a: f64,
    /// `Y1/Y1a` and `Y2/Y2a`.
    pub ratio1: f64,
    pub ratio2: f64,
    /// Their relative difference (eq. 17 asks for zero).
    pub difference: f64,
    /// The paper's two ratios and their relative difference.
    pub paper1: f64,
    pub paper2: f64,
    pub paper_difference: f64,
}

/// How exactly two runs of the verification agree.
#[derive(Clone, Debug, PartialEq)]
pub struct Exactness {
    /// The runs compared.
    pub a: &'static str,
    pub b: &'static str,
    /// What the pair is (a similar pair, the sensitivity).
    pub what: &'static str,
    /// Their dimensionless histories' difference.
    pub diff: HistoryDifference,
    /// The relative difference of their dimensionless time steps.
    pub dt_difference: f64,
    /// Their history rows are at the same steps.
    pub same_steps: bool,
}

/// Compares two runs of the verification.
pub fn exactness(a: &VerifyRun, b: &VerifyRun, what: &'static str) -> Exactness {
    let n = a.steps.len().min(b.steps.len());
    Exactness {
        a: a.name,
        b: b.name,
        what,
        diff: history_difference(&a.history, &b.history),
        dt_difference: relative_difference(a.dt_tau, b.dt_tau),
        same_steps: n > 0 && a.steps[..n] == b.steps[..n],
    }
}

/// The paper's verification of its section 5 for four cases: the conditions, the runs, its
/// Table 5 and how exactly the similar pairs agree.
#[derive(Clone, Debug)]
pub struct Verification {
    /// The four conditions of section 5.
    pub conditions: Vec<Condition>,
    /// The runs, in [`VERIFY_RUNS`] order.
    pub runs: Vec<VerifyRun>,
    /// Table 5, in [`TABLE5`] order.
    pub table5: Vec<Table5Row>,
    /// The pairs (1, 2) and (1a, 2a), and the sensitivity (1, 1-perturbed).
    pub exactness: Vec<Exactness>,
    /// The relative perturbation of case 1's `E` for the sensitivity run.
    pub perturbation: f64,
}

impl Verification {
    /// The run with this name.
    pub fn run(&self, name: &str) -> Option<&VerifyRun> {
        self.runs.iter().find(|r| r.name == name)
    }
}

/// How to verify.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VerifyOptions {
    /// Relative difference under which two group values agree.
    pub tolerance: f64,
    /// Relative perturbation of case 1's `E` for the sensitivity run.
    pub perturbation: f64,
    /// Run even if a similarity condition fails.
    pub run_anyway: bool,
}

impl Default for VerifyOptions {
    fn default() -> Self {
        VerifyOptions {
            tolerance: ldem_scale::DEFAULT_TOLERANCE,
            perturbation: 1e-12,
            run_anyway: false,
        }
    }
}

/// Table 5 of four runs' responses (`1, 1a, 2, 2a`).
pub fn table5(y1: &[f64; 7], y1a: &[f64; 7], y2: &[f64; 7], y2a: &[f64; 7]) -> Vec<Table5Row> {
    TABLE5
        .iter()
        .enumerate()
        .map(|(k, &response)| {
            let q1 = y1[k] / y1a[k];
            let q2 = y2[k] / y2a[k];
            Table5Row {
                response,
                y1: y1[k],
                y1a: y1a[k],
                y2: y2[k],
                y2a: y2a[k],
                ratio1: q1,
                ratio2: q2,
                difference: relative_difference(q1, q2),
                paper1: PAPER_Y1[k],
                paper2: PAPER_Y2[k],
                paper_difference: relative_difference(PAPER_Y1[k], PAPER_Y2[k]),
            }
        })
        .collect()
}

/// The paper's section 5 on the cases `[1, 1a, 2, 2a]` (1 and 1a of material 1, 2 and 2a of
/// material 2): checks the four conditions (an error naming the failing ones unless
/// `run_anyway`), runs the four cases and case 1 with `E x (1 + perturbation)` through
/// [`run_prepared`] (each seen by `hook`), and returns Table 5 and the exactness of the
/// similar pairs.
pub fn verify<H: RunHook>(
    cases: &[Case; 4],
    options: &VerifyOptions,
    run_options: &RunOptions,
    hook: &mut H,
) -> Result<Verification, Error> {
    let conds = conditions(cases, options.tolerance)?;
    let failed: Vec<&str> = conds
        .iter()
        .filter(|c| !c.ok)
        .map(|c| c.text.split(' ').next().unwrap_or(""))
        .collect();
    if !failed.is_empty() && !options.run_anyway {
        return Err(Error::Case(format!(
            "the cases are not similar as the paper's section 5 requires: {}",
            failed.join(", ")
        )));
    }
    let mut perturbed = cases[0].clone();
    perturbed.material.young_modulus *= 1.0 + options.perturbation;
    perturbed.name = format!("{}-perturbed", cases[0].name);
    let mut runs = Vec::new();
    for (name, c) in VERIFY_RUNS.iter().zip(cases.iter().chain([&perturbed])) {
        if let Some(mut r) = hook.done(name, c) {
            r.name = name;
            runs.push(r);
            continue;
        }
        let result = run_with_hook(name, c, run_options, hook)?;
        runs.push(VerifyRun::new(name, c, &result));
    }
    let table5 = table5(
        &runs[0].table5(),
        &runs[1].table5(),
        &runs[2].table5(),
        &runs[3].table5(),
    );
    let exactness = vec![
        exactness(&runs[0], &runs[2], "similar pair"),
        exactness(&runs[1], &runs[3], "similar pair"),
        exactness(&runs[0], &runs[4], "sensitivity: E x (1 + perturbation)"),
    ];
    Ok(Verification {
        conditions: conds,
        runs,
        table5,
        exactness,
        perturbation: options.perturbation,
    })
}

// ---------------------------------------------------------------------------------------
// The paper's eq. 18

/// A finished run as eq. 18 takes it: its case and its Table 5 responses.
#[derive(Clone, Debug, PartialEq)]
pub struct FinishedRun {
    /// How messages name it (a run directory, the case's name).
    pub label: String,
    pub case: Case,
    /// In [`TABLE5`] order.
    pub responses: [f64; 7],
}

impl FinishedRun {
    /// A run's case and result.
    pub fn of(case: &Case, result: &RunResult) -> FinishedRun {
        FinishedRun {
            label: case.name.clone(),
            case: case.clone(),
            responses: table5_values(&result.responses),
        }
    }
}

/// One size of material 2 predicted by eq. 18.
#[derive(Clone, Debug, PartialEq)]
pub struct PredictedSize {
    /// The index of the size among material 1's runs (1 for b, 2 for c, ...).
    pub index: usize,
    /// The case of material 2 at this size: material 1's case made similar with the factors
    /// that map material 1 at a to material 2 at a; named `NAME-material2`.
    pub case: Case,
    /// The predicted responses, in [`TABLE5`] order.
    pub responses: [f64; 7],
}

/// The paper's eq. 18, `Y2i = (Y1i / Y1a) Y2a`, for sizes b, c, ... of material 2.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// The factors on lengths, times and masses from material 1 at a to material 2 at a.
    pub factors: (f64, f64, f64),
    /// Sizes b, c, ...
    pub sizes: Vec<PredictedSize>,
}

/// Eq. 18: the responses of material 2 at the sizes of `material1\[1..\]` from the runs of
/// material 1 (the first at the reference size a) and one run of material 2 at size a.
/// Errors: the runs of material 1 are not of one material, material 2 at a is not similar to
/// material 1 at a (eq. 19), or a response of material 1 at a is zero.
pub fn predict(
    material1: &[FinishedRun],
    material2: &FinishedRun,
    tol: f64,
) -> Result<Prediction, Error> {
    let Some(r1a) = material1.first() else {
        return Err(Error::Usage(
            "eq. 18 needs material 1 at the reference size a".into(),
        ));
    };
    for r in &material1[1..] {
        let d = material_differences(&r1a.case, &r.case);
        if !d.is_empty() {
            return Err(Error::Case(format!(
                "{} and {} are not one material (eq. 18 takes sizes of one material 1): {}",
                r1a.label,
                r.label,
                d.join("; ")
            )));
        }
    }
    let c = compare(&r1a.case, &material2.case, tol)?;
    if !c.is_similar() {
        return Err(Error::Case(format!(
            "material 2 at size a ({}) is not similar to material 1 at size a ({}), as eq. 19 requires: {}",
            material2.label,
            r1a.label,
            broken_summary(&c)
        )));
    }
    let (lf, tf, mf) = factors_between(&r1a.case, &material2.case);
    let mut predicted = vec![[0.0; 7]; material1.len()];
    for (k, response) in TABLE5.iter().enumerate() {
        let y1: Vec<f64> = material1.iter().map(|r| r.responses[k]).collect();
        let y = ldem_scale::predict(&y1, material2.responses[k]).map_err(|e| {
            Error::Case(format!("{} of {}: {e}", table5_name(*response), r1a.label))
        })?;
        for (i, x) in y.into_iter().enumerate() {
            predicted[i][k] = x;
        }
    }
    let sizes = material1
        .iter()
        .zip(predicted)
        .enumerate()
        .skip(1)
        .map(|(index, (r1, responses))| {
            let mut case = make_similar(&r1.case, lf, tf, mf)?;
            case.name = format!("{}-material2", r1.case.name);
            Ok(PredictedSize {
                index,
                case,
                responses,
            })
        })
        .collect::<Result<_, Error>>()?;
    Ok(Prediction {
        factors: (lf, tf, mf),
        sizes,
    })
}

/// The relative errors of measured responses against predicted ones, per response.
pub fn prediction_errors(measured: &[f64; 7], predicted: &[f64; 7]) -> [f64; 7] {
    std::array::from_fn(|k| relative_difference(measured[k], predicted[k]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small case of the paper's material 1: 20 x 4 x 4 modules of 0.025 m.
    fn small() -> Case {
        let mut c = Case {
            name: "small".into(),
            ..Case::default()
        };
        c.geometry.modules = [20, 4, 4];
        c.geometry.module_size = 0.025;
        c.output.samples = 100;
        c.output.vtk = false;
        c
    }

    #[test]
    fn inputs_follow_the_case() {
        let mut c = small();
        c.geometry.modules = [20, 4, 5];
        let i = inputs(&c);
        assert_eq!(i.size, 0.5);
        assert_eq!(i.value_of(V_WY), Some(0.2));
        assert_eq!(i.value_of(V_WZ), Some(0.25));
        assert_eq!(i.value_of(V_END), None);
        c.run.end_time = Some(1e-3);
        assert_eq!(inputs(&c).value_of(V_END), Some(1e-3));
        let labels: Vec<String> = ldem_scale::case_groups(&inputs(&c))
            .unwrap()
            .iter()
            .map(|g| g.to_string())
            .collect();
        for l in ["L d^-1", "Wy/d", "Wz/d", "t_ramp epsdot", "t_end epsdot"] {
            assert!(labels.iter().any(|x| x == l), "{l} missing from {labels:?}");
        }
    }

    #[test]
    fn make_scales_every_dimensional_input() {
        let mut c = small();
        c.loading.ramp_time = 1e-5;
        c.run.end_time = Some(1e-3);
        c.run.time_step = Some(1e-7);
        let s = make_similar(&c, 0.25, 0.01, 1.0).unwrap();
        let close = |a: f64, b: f64| relative_difference(a, b) < 1e-14;
        assert!(close(s.geometry.module_size, 0.025 * 0.25));
        assert!(close(s.material.young_modulus, 2e11 * 4.0 * 1e4));
        assert!(close(s.material.density, 1e3 * 64.0));
        assert!(close(s.material.fracture_energy, 1e2 * 1e4));
        assert!(close(s.material.failure_factor, 10.0));
        assert!(close(s.material.damping, 1000.0));
        assert!(close(s.loading.strain_rate, 100.0));
        assert!(close(s.loading.ramp_time, 1e-7));
        assert!(close(s.run.end_time.unwrap(), 1e-5));
        assert!(close(s.run.time_step.unwrap(), 1e-9));
        assert_eq!(s.geometry.modules, c.geometry.modules);
        assert_eq!(s.material.poisson_ratio, c.material.poisson_ratio);
        assert!(compare(&c, &s, 1e-12).unwrap().is_similar());
        let (lf, tf, mf) = factors_between(&c, &s);
        assert!(close(lf, 0.25) && close(tf, 0.01) && close(mf, 1.0));
    }

    #[test]
    fn settings_and_groups_break_similarity() {
        let c = small();
        let mut d = c.clone();
        d.output.samples = 99;
        let k = compare(&c, &d, 1e-9).unwrap();
        assert!(k.groups.is_similar() && !k.is_similar());
        assert_eq!(k.settings[0].0, "output.samples");
        let mut e = c.clone();
        e.geometry.modules = [20, 4, 5];
        let k = compare(&c, &e, 1e-9).unwrap();
        assert!(!k.is_similar());
        assert!(k.groups.group(V_WZ).is_some_and(|g| !g.agrees(1e-9)));
        // end_time in one case only is a setting difference, not an error
        let mut f = c.clone();
        f.run.end_time = Some(1.0);
        assert!(!compare(&c, &f, 1e-9).unwrap().is_similar());
    }

    #[test]
    fn random_fields_enter_the_groups_and_scale() {
        use ldem_case::case::{CorrelationChoice, FieldChoice, GeneratorChoice};
        let mut c = small();
        c.random.seed = Some(7);
        c.random.fracture_energy = Some(FieldChoice {
            cv: 0.2,
            correlation_length: CorrelationLength::One(0.1),
            generator: GeneratorChoice::Poles,
            correlation: CorrelationChoice::Exponential,
        });
        let labels: Vec<String> = ldem_scale::case_groups(&inputs(&c))
            .unwrap()
            .iter()
            .map(|g| g.to_string())
            .collect();
        assert!(labels.iter().any(|l| l == "cv_Gf"), "{labels:?}");
        assert!(labels.iter().any(|l| l == "lcorr_Gf_x d^-1"), "{labels:?}");
        let s = make_similar(&c, 0.25, 0.01, 1.0).unwrap();
        let f = s.random.fracture_energy.as_ref().unwrap();
        assert!(relative_difference(f.correlation_length.per_axis()[1], 0.025) < 1e-15);
        assert!(compare(&c, &s, 1e-12).unwrap().is_similar());
        // a field in one case only, or another correlation length, breaks similarity
        assert!(!compare(&small(), &c, 1e-9).unwrap().is_similar());
        let mut d = c.clone();
        d.random
            .fracture_energy
            .as_mut()
            .unwrap()
            .correlation_length = CorrelationLength::One(0.2);
        let k = compare(&c, &d, 1e-9).unwrap();
        assert!(k.settings.is_empty() && !k.groups.is_similar());
        assert!(!material_differences(&c, &d).is_empty());
    }

    #[test]
    fn history_difference_windows() {
        let tau: Vec<f64> = (0..11).map(|i| i as f64 * 0.1).collect();
        let stress: Vec<f64> = tau
            .iter()
            .map(|t| if *t <= 0.5 { *t } else { 1.0 - t })
            .collect();
        let h = |s: Vec<f64>| DimensionlessHistory {
            tau: tau.clone(),
            values: [
                s,
                vec![0.0; 11],
                vec![0.0; 11],
                vec![0.0; 11],
                vec![0.0; 11],
                vec![0.0; 11],
            ],
        };
        let a = h(stress.clone());
        let mut s2 = stress.clone();
        s2[8] += 0.05;
        let b = h(s2);
        let d = history_difference(&a, &b);
        assert_eq!(d.before, 0.0);
        assert!((d.after - 0.1).abs() < 1e-12, "{}", d.after);
        assert_eq!((d.rows_before, d.rows_after), (6, 5));
        assert_eq!(d.tau_peak, 0.5);
        // interpolation at shifted times
        let mut c = a.clone();
        c.tau = tau.iter().map(|t| t + 0.05).collect();
        assert!(interpolate(&c.tau, &c.values[0], 0.0).is_none());
        assert!((interpolate(&a.tau, &a.values[0], 0.25).unwrap() - 0.25).abs() < 1e-15);
    }

    /// The discrete model is exactly similar: a case and its image in other units agree to
    /// round-off before the collapse; a case with one group broken (Df x 1.1) differs by far
    /// more.
    #[test]
    fn similar_runs_agree_and_broken_ones_do_not() {
        let a = small();
        let b = make_similar(&a, 0.25, 0.01, 1.0).unwrap();
        let mut broken = a.clone();
        broken.material.damping *= 1.1;
        let options = RunOptions {
            threads: Some(1),
            ..Default::default()
        };
        let run = |c: &Case| {
            let r = crate::run::run(c, &options, &mut ()).unwrap();
            dimensionless(c, &r.rows)
        };
        let (ha, hb, hc) = (run(&a), run(&b), run(&broken));
        let similar = history_difference(&ha, &hb);
        let dissimilar = history_difference(&ha, &hc);
        assert!(similar.rows_before > 10, "{similar:?}");
        assert!(similar.before < 1e-9, "{similar:?}");
        assert!(dissimilar.before > 1e-4, "{dissimilar:?}");
    }
}
