//! Case files: TOML, SI units. Every key, its unit and default is documented in the README
//! (section "Case file reference") and in the commented template of `ldem init`.

use crate::error::Error;
use crate::specimen::{HoleSpec, NotchSpec, ShapeChoice, TestSpec};
use ldem_core::lattice::BoxSpec;
use ldem_core::material::{FractureArea, Material, PeakStrain};
use ldem_core::tension::{Lateral, StopRule};
use serde::{Deserialize, Serialize};

/// The embedded default case: the paper's material 1 (its Table 4, first row) on a 2 m bar
/// with aspect ratio 5, at a module size of 0.02 m (the paper's is 0.01 m).
pub const DEFAULT_CASE: &str = include_str!("default-case.toml");

/// A whole case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Case {
    /// A name for the case, used in titles and as the default output folder.
    pub name: String,
    pub geometry: Geometry,
    pub material: MaterialSpec,
    pub loading: LoadingSpec,
    pub run: RunSpec,
    pub output: OutputSpec,
    pub random: RandomSpec,
    pub test: TestSpec,
    /// How the bar events of `events.csv` are read as acoustic emission.
    pub ae: AeSpec,
}

/// The energy of a rupture in acoustic-emission statistics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AeEnergy {
    /// The fracture energy the broken bar dissipated (`events.csv`'s `dissipated`).
    Dissipated,
    /// The elastic energy it held at its peak and released (`events.csv`'s `released`).
    Released,
}

/// Acoustic emission from the bar events (`docs/model.md` §11).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AeSpec {
    /// The longest time between two ruptures of one event \[s\]; absent: the time a
    /// longitudinal wave takes to cross `radius`, `radius / sqrt(E / rho)`.
    pub window: Option<f64>,
    /// The largest distance between a rupture and its nearest neighbour in an event \[m\];
    /// absent: two module sizes.
    pub radius: Option<f64>,
    /// Which energy of a rupture counts.
    pub energy: AeEnergy,
    /// `E_ref` of the magnitude `M = log10(E / E_ref)` \[J\].
    pub reference_energy: f64,
    /// Events above the completeness magnitude per window of the sliding b-value.
    pub b_window: u64,
    /// Events between the starts of two windows.
    pub b_step: u64,
}

impl Default for AeSpec {
    fn default() -> Self {
        AeSpec {
            window: None,
            radius: None,
            energy: AeEnergy::Dissipated,
            reference_energy: 1.0,
            b_window: 50,
            b_step: 10,
        }
    }
}

impl Case {
    /// The grouping radius \[m\] (`ae.radius`, or two module sizes).
    pub fn ae_radius(&self) -> f64 {
        self.ae.radius.unwrap_or(2.0 * self.geometry.module_size)
    }

    /// The grouping window \[s\] (`ae.window`, or the radius over the longitudinal wave
    /// speed `sqrt(E / rho)`).
    pub fn ae_window(&self) -> f64 {
        self.ae.window.unwrap_or_else(|| {
            self.ae_radius() / (self.material.young_modulus / self.material.density).sqrt()
        })
    }
}

/// One correlation length for every axis, or one per axis \[m\].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum CorrelationLength {
    One(f64),
    PerAxis([f64; 3]),
}

impl CorrelationLength {
    pub fn per_axis(&self) -> [f64; 3] {
        match *self {
            CorrelationLength::One(l) => [l; 3],
            CorrelationLength::PerAxis(a) => a,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GeneratorChoice {
    Poles,
    Spectral,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CorrelationChoice {
    Exponential,
    Gaussian,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum UnstablePolicy {
    #[default]
    Refuse,
    Clip,
}

/// A Weibull random field of one material property (its mean is the material value).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldChoice {
    /// Coefficient of variation \[-\].
    pub cv: f64,
    /// Correlation length(s) \[m\].
    pub correlation_length: CorrelationLength,
    #[serde(default = "default_generator")]
    pub generator: GeneratorChoice,
    #[serde(default = "default_correlation")]
    pub correlation: CorrelationChoice,
}

fn default_generator() -> GeneratorChoice {
    GeneratorChoice::Poles
}
fn default_correlation() -> CorrelationChoice {
    CorrelationChoice::Exponential
}

/// Heterogeneity: random fields and perturbed coordinates, all drawn from `seed`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RandomSpec {
    /// Seed of every draw; when not set and something is random, one is chosen from the clock
    /// and written into the run's case.toml.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fracture_energy: Option<FieldChoice>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub young_modulus: Option<FieldChoice>,
    /// Standard deviation of the node coordinates as a fraction of the module size \[-\].
    pub coordinate_cv: f64,
    /// What to do with a bar whose kr falls below 1: refuse the case, or clip kr to 1.
    pub unstable_bars: UnstablePolicy,
}

impl RandomSpec {
    /// Whether anything is drawn at random.
    pub fn is_random(&self) -> bool {
        self.fracture_energy.as_ref().is_some_and(|f| f.cv > 0.0)
            || self.young_modulus.as_ref().is_some_and(|f| f.cv > 0.0)
            || self.coordinate_cv > 0.0
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Geometry {
    /// The shape: box, cylinder, dog-bone or voxels.
    pub shape: ShapeChoice,
    /// Modules along x (the bar axis), y and z.
    pub modules: [u64; 3],
    /// Module side L \[m\].
    pub module_size: f64,
    /// The box's lengths \[m\], instead of `modules` (rounded to whole modules).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub size: Option<[f64; 3]>,
    /// Cylinder: its axis (default x).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axis: Option<crate::specimen::AxisChoice>,
    /// Cylinder: its diameter \[m\] (default: the box's smaller extent across the axis).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diameter: Option<f64>,
    /// Dog-bone: the width at mid-length \[m\] (default 0.6 x the end width).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub neck_width: Option<f64>,
    /// Dog-bone: the flanks' radius \[m\] (default 0.725 x the end width).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flank_radius: Option<f64>,
    /// Voxels: the `.npy` file (relative to the case file's folder).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub voxels: Option<String>,
    /// Notches.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub notch: Vec<NotchSpec>,
    /// Holes.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hole: Vec<HoleSpec>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PeakStrainChoice {
    Classic,
    PlaneStrain,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FractureAreaChoice {
    Balanced,
    Proportional,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LateralChoice {
    Free,
    Fixed,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeStepBound {
    /// Gershgorin's bound of `M^-1 K` (`docs/model.md` §5): rigorous, looser.
    Gershgorin,
    /// Gershgorin's bound of the bar-space form, scaled, its ratio to Gershgorin's rounded up
    /// to 1/4096 (`docs/model.md` §5, `timestep::bar_space_bound`): rigorous and tighter (a
    /// step about 1.22 times longer). The default.
    BarSpace,
    /// A power-iteration estimate times 1.05 (not a bound).
    Power,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialSpec {
    /// E \[Pa\].
    pub young_modulus: f64,
    /// rho \[kg/m^3\].
    pub density: f64,
    /// nu \[-\].
    pub poisson_ratio: f64,
    /// Gf \[N/m\].
    pub fracture_energy: f64,
    /// Rf \[m^-1/2\].
    pub failure_factor: f64,
    /// Df \[1/s\].
    pub damping: f64,
    pub peak_strain: PeakStrainChoice,
    pub fracture_area: FractureAreaChoice,
    /// c_A of the proportional rule \[-\].
    pub fracture_area_coefficient: f64,
    /// The bars' softening branch: linear (the paper's) or bilinear.
    pub softening: SofteningChoice,
    /// Bilinear: the force at the knee over the peak force \[-\].
    pub knee_force: f64,
    /// Bilinear: the knee's strain as a fraction of the softening range \[-\].
    pub knee_strain: f64,
    /// ft \[Pa\]: when set, the failure factor is calibrated so that the lattice's quasi-static
    /// uniaxial tensile strength at this module size is ft (`docs/calibration.md`), and
    /// `failure_factor` holds the result.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tensile_strength: Option<f64>,
    /// The calibration made at parse time when `tensile_strength` is set (not in the file:
    /// it is recomputed, deterministically, from the other values).
    #[serde(skip)]
    pub calibration: Option<ldem_core::calibrate::Calibration>,
    /// The failure factor the file gave that the calibration replaced, for a warning.
    #[serde(skip)]
    pub replaced_failure_factor: ParseNote,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SofteningChoice {
    #[default]
    Linear,
    Bilinear,
}

/// A value noted while parsing, for warnings; cases that differ only in it are equal (a case
/// re-parsed from its own `case.toml` has no such note).
#[derive(Clone, Copy, Debug, Default)]
pub struct ParseNote(pub Option<f64>);

impl PartialEq for ParseNote {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoadingSpec {
    /// Overall strain rate \[1/s\].
    pub strain_rate: f64,
    /// Linear velocity ramp \[s\].
    pub ramp_time: f64,
    pub lateral: LateralChoice,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSpec {
    /// End time \[s\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_time: Option<f64>,
    /// End strain \[-\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_strain: Option<f64>,
    /// End displacement of the test's driving motion \[m\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_displacement: Option<f64>,
    /// Stop once the specimen has failed.
    pub stop_at_failure: bool,
    /// Fraction of the peak stress below which the specimen has failed.
    pub failure_fraction: f64,
    /// Strain, as a multiple of the peak strain eps_p, at which a run that has neither failed
    /// nor reached an end stops anyway.
    pub strain_limit: f64,
    /// Safety factor on the stable time step.
    pub time_step_safety: f64,
    pub time_step_bound: TimeStepBound,
    /// A fixed time step \[s\] instead of the computed one (at your own risk).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_step: Option<f64>,
    /// Worker threads (0: one per core).
    pub threads: u64,
    /// Checkpoint interval: wall seconds (a number, or "60 s"), or steps ("500 steps"); 0: none.
    pub checkpoint_every: CheckpointEvery,
}

/// A checkpoint interval as written in the case file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum CheckpointEvery {
    Seconds(f64),
    Text(String),
}

/// A checkpoint interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Interval {
    Never,
    Seconds(f64),
    Steps(u64),
}

impl CheckpointEvery {
    /// The interval, or what is wrong with the value.
    pub fn interval(&self) -> Result<Interval, String> {
        let bad = |v: &str| {
            format!(
                "run.checkpoint_every = {v}: give wall seconds (a number, or \"60 s\") or steps (\"500 steps\"); 0 for none"
            )
        };
        match self {
            CheckpointEvery::Seconds(s) if *s == 0.0 => Ok(Interval::Never),
            CheckpointEvery::Seconds(s) if s.is_finite() && *s > 0.0 => Ok(Interval::Seconds(*s)),
            CheckpointEvery::Seconds(s) => Err(bad(&s.to_string())),
            CheckpointEvery::Text(t) => {
                let mut it = t.split_whitespace();
                let (num, unit) = (it.next(), it.next());
                if it.next().is_some() {
                    return Err(bad(t));
                }
                match (num.and_then(|n| n.parse::<f64>().ok()), unit) {
                    (Some(n), Some("steps" | "step"))
                        if n >= 1.0 && n.fract() == 0.0 && n < 1e18 =>
                    {
                        Ok(Interval::Steps(n as u64))
                    }
                    (Some(0.0), Some("s") | None) => Ok(Interval::Never),
                    (Some(n), Some("s") | None) if n.is_finite() && n > 0.0 => {
                        Ok(Interval::Seconds(n))
                    }
                    _ => Err(bad(t)),
                }
            }
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// History rows over the planned duration.
    pub samples: u64,
    /// Write the final state as VTK.
    pub vtk: bool,
    /// Write the final state as a parallel VTK file (`final.pvtu`, its pieces in `final/`,
    /// one per part of a run on MPI ranks, which each rank writes) instead of `final.vtu`.
    pub vtk_pieces: bool,
    /// Write the pictures (stress-strain, energies, final lattice) as SVG and PNG.
    pub plots: bool,
    /// Frames of the ParaView time series `lattice.pvd` (0: none).
    pub frames: u64,
    /// Record every bar that reaches its peak or breaks in `events.csv`.
    pub events: bool,
}

impl Default for Case {
    fn default() -> Self {
        Case {
            name: "material-1".into(),
            geometry: Geometry::default(),
            material: MaterialSpec::default(),
            loading: LoadingSpec::default(),
            run: RunSpec::default(),
            output: OutputSpec::default(),
            random: RandomSpec::default(),
            test: TestSpec::default(),
            ae: AeSpec::default(),
        }
    }
}

impl Default for Geometry {
    fn default() -> Self {
        Geometry {
            shape: ShapeChoice::Box,
            modules: [100, 20, 20],
            module_size: 0.02,
            size: None,
            axis: None,
            diameter: None,
            neck_width: None,
            flank_radius: None,
            voxels: None,
            notch: Vec::new(),
            hole: Vec::new(),
        }
    }
}

impl Default for MaterialSpec {
    fn default() -> Self {
        MaterialSpec {
            young_modulus: 2e11,
            density: 1e3,
            poisson_ratio: 0.25,
            fracture_energy: 1e2,
            failure_factor: 5.0,
            damping: 10.0,
            peak_strain: PeakStrainChoice::Classic,
            fracture_area: FractureAreaChoice::Balanced,
            fracture_area_coefficient: 3.0 / 22.0,
            softening: SofteningChoice::Linear,
            knee_force: 1.0 / 3.0,
            knee_strain: 0.15,
            tensile_strength: None,
            calibration: None,
            replaced_failure_factor: ParseNote(None),
        }
    }
}

impl Default for LoadingSpec {
    fn default() -> Self {
        LoadingSpec {
            strain_rate: 1.0,
            ramp_time: 0.0,
            lateral: LateralChoice::Free,
        }
    }
}

impl Default for RunSpec {
    fn default() -> Self {
        RunSpec {
            end_time: None,
            end_strain: None,
            end_displacement: None,
            stop_at_failure: true,
            failure_fraction: 0.01,
            strain_limit: 100.0,
            time_step_safety: 0.9,
            time_step_bound: TimeStepBound::BarSpace,
            time_step: None,
            threads: 0,
            checkpoint_every: CheckpointEvery::Seconds(300.0),
        }
    }
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            samples: 500,
            vtk: true,
            vtk_pieces: false,
            plots: true,
            frames: 0,
            events: false,
        }
    }
}

/// Sets `key` (dotted) in a TOML table to `value` (TOML syntax; a bare word is a string).
fn set_key(table: &mut toml::Table, key: &str, value: &str) -> Result<(), Error> {
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value.into())),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(Error::Usage(format!(
            "--set {key}={value}: the key must be dotted names like material.young_modulus"
        )));
    }
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(Error::Usage(format!(
                    "--set {key}={value}: `{p}` is not a table"
                )));
            }
        };
    }
    t.insert(parts[parts.len() - 1].to_string(), parsed);
    Ok(())
}

/// Largest case file accepted \[bytes\].
pub const MAX_CASE_BYTES: usize = 1 << 20;

impl Case {
    /// Parses a case from TOML text with `--set` overrides (`KEY=VALUE`, the value in TOML
    /// syntax); `origin` names the source in messages. Does not check that the lattice fits
    /// this machine's memory: see [`Case::memory_needed`].
    pub fn parse(text: &str, origin: &str, overrides: &[String]) -> Result<Case, Error> {
        if text.len() > MAX_CASE_BYTES {
            return Err(Error::Case(format!(
                "{origin}: the case file is {} bytes; a case file is at most {MAX_CASE_BYTES} bytes",
                text.len()
            )));
        }
        let invalid = |e: toml::de::Error| Error::Case(format!("{origin}: {e}"));
        // Parsing the text itself first gives messages with the line and column.
        let mut table: toml::Table = toml::from_str(text).map_err(invalid)?;
        let _: Case = toml::from_str(text).map_err(invalid)?;
        for o in overrides {
            let Some((k, v)) = o.split_once('=') else {
                return Err(Error::Usage(format!(
                    "--set {o}: expected KEY=VALUE, e.g. --set geometry.modules=[40,8,8]"
                )));
            };
            set_key(&mut table, k.trim(), v.trim())?;
        }
        let given = table
            .get("material")
            .and_then(|m| m.get("failure_factor"))
            .and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)));
        let mut case = Case::deserialize(toml::Value::Table(table))
            .map_err(|e| Error::Case(format!("{origin} with --set: {e}")))?;
        if let Some(size) = case.geometry.size
            && size.iter().all(|s| s.is_finite() && *s > 0.0)
            && case.geometry.module_size.is_finite()
            && case.geometry.module_size > 0.0
        {
            case.geometry.modules =
                crate::specimen::modules_for_size(size, case.geometry.module_size);
        }
        case.calibrate(given)?;
        case.validate()?;
        Ok(case)
    }

    /// With `material.tensile_strength` set, calibrates the failure factor to it
    /// (`ldem_core::calibrate`) and stores it in `material.failure_factor`, so that
    /// everything downstream uses it and `case.toml` re-parses to the same case. `given` is
    /// the failure factor the file or `--set` gave, if any: the calibration wins, and a
    /// warning says so when the two differ.
    pub fn calibrate(&mut self, given: Option<f64>) -> Result<(), Error> {
        let Some(ft) = self.material.tensile_strength else {
            self.material.calibration = None;
            return Ok(());
        };
        let c = ldem_core::calibrate::calibrate_peak_strain_with(
            &self.material(),
            self.geometry.module_size,
            ft,
            self.softening(),
        )
        .map_err(|e| Error::Case(e.to_string()))?;
        self.material.failure_factor = c.failure_factor;
        self.material.calibration = Some(c);
        self.material.replaced_failure_factor = ParseNote(
            given.filter(|g| (g - c.failure_factor).abs() > 1e-12 * c.failure_factor || g.is_nan()),
        );
        Ok(())
    }

    /// The case as TOML with every default filled in.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The default case with `--set` overrides.
    pub fn default_with(overrides: &[String]) -> Result<Case, Error> {
        Case::parse(DEFAULT_CASE, "default case", overrides)
    }

    /// Checks every value: the key, the value, what is wrong and what would be right.
    pub fn validate(&self) -> Result<(), Error> {
        let mut errs = Vec::new();
        let mut positive = |key: &str, v: f64, unit: &str| {
            if !(v.is_finite() && v > 0.0) {
                errs.push(format!(
                    "{key} = {v}: must be a positive finite number [{unit}]"
                ));
            }
        };
        let g = &self.geometry;
        let m = &self.material;
        positive("geometry.module_size", g.module_size, "m");
        positive("material.young_modulus", m.young_modulus, "Pa");
        positive("material.density", m.density, "kg/m^3");
        positive("material.fracture_energy", m.fracture_energy, "N/m");
        positive("material.failure_factor", m.failure_factor, "m^-1/2");
        positive("loading.strain_rate", self.loading.strain_rate, "1/s");
        positive("run.time_step_safety", self.run.time_step_safety, "-");
        positive("run.failure_fraction", self.run.failure_fraction, "-");
        positive(
            "run.strain_limit",
            self.run.strain_limit,
            "multiples of eps_p",
        );
        if m.fracture_area == FractureAreaChoice::Proportional {
            positive(
                "material.fracture_area_coefficient",
                m.fracture_area_coefficient,
                "-",
            );
        }
        if let Some(t) = self.run.end_time {
            positive("run.end_time", t, "s");
        }
        if let Some(e) = self.run.end_strain {
            positive("run.end_strain", e, "-");
        }
        if let Some(e) = self.run.end_displacement {
            positive("run.end_displacement", e, "m");
        }
        if let Some(dt) = self.run.time_step {
            positive("run.time_step", dt, "s");
        }
        if !(m.damping.is_finite() && m.damping >= 0.0) {
            errs.push(format!(
                "material.damping = {}: must be a finite number >= 0 [1/s]",
                m.damping
            ));
        }
        if !(self.loading.ramp_time.is_finite() && self.loading.ramp_time >= 0.0) {
            errs.push(format!(
                "loading.ramp_time = {}: must be a finite number >= 0 [s]",
                self.loading.ramp_time
            ));
        }
        if !(m.poisson_ratio > 0.0 && m.poisson_ratio < 0.5) {
            errs.push(format!(
                "material.poisson_ratio = {}: must lie in (0, 0.5); at 0 the lattice's diagonals vanish and it is a mechanism",
                m.poisson_ratio
            ));
        }
        if self.run.time_step_safety > 1.0 {
            errs.push(format!(
                "run.time_step_safety = {}: must be at most 1 (it multiplies the stability limit)",
                self.run.time_step_safety
            ));
        }
        if self.run.failure_fraction >= 1.0 {
            errs.push(format!(
                "run.failure_fraction = {}: must be below 1 (a fraction of the peak stress)",
                self.run.failure_fraction
            ));
        }
        if g.modules.contains(&0) {
            errs.push(format!(
                "geometry.modules = {:?}: every count must be at least 1",
                g.modules
            ));
        }
        for (key, f) in [
            ("random.fracture_energy", &self.random.fracture_energy),
            ("random.young_modulus", &self.random.young_modulus),
        ] {
            if let Some(f) = f {
                if !(f.cv.is_finite() && (f.cv == 0.0 || (1e-6..=3.0).contains(&f.cv))) {
                    errs.push(format!(
                        "{key}.cv = {}: the coefficient of variation must be 0 or lie in [1e-6, 3]",
                        f.cv
                    ));
                }
                for l in f.correlation_length.per_axis() {
                    if !(l.is_finite() && l > 0.0) {
                        errs.push(format!(
                            "{key}.correlation_length = {l}: must be a positive length [m] (one value, or one per axis)"
                        ));
                    }
                }
            }
        }
        let ccv = self.random.coordinate_cv;
        if !(ccv.is_finite() && (0.0..=0.25).contains(&ccv)) {
            errs.push(format!(
                "random.coordinate_cv = {ccv}: must lie in [0, 0.25] (a fraction of the module size; 0.01 to 0.025 is usual)"
            ));
        }
        if let Err(e) = self.run.checkpoint_every.interval() {
            errs.push(e);
        }
        if self.output.frames > 10_000 {
            errs.push(format!(
                "output.frames = {}: at most 10000 frames",
                self.output.frames
            ));
        }
        for (key, v) in [("ae.window", self.ae.window), ("ae.radius", self.ae.radius)] {
            if let Some(v) = v
                && !(v.is_finite() && v >= 0.0)
            {
                errs.push(format!(
                    "{key} = {v}: must be a finite number >= 0 [{}] (or leave it out for the default)",
                    if key == "ae.window" { "s" } else { "m" }
                ));
            }
        }
        let er = self.ae.reference_energy;
        if !(er.is_finite() && er > 0.0) {
            errs.push(format!(
                "ae.reference_energy = {er}: must be a positive energy [J] (1 J is usual)"
            ));
        }
        if self.ae.b_window < 10 {
            errs.push(format!(
                "ae.b_window = {}: at least 10 events per window (50 to 200 is usual)",
                self.ae.b_window
            ));
        }
        if self.ae.b_step == 0 {
            errs.push("ae.b_step = 0: must be at least 1 event".into());
        }
        if self.output.samples == 0 {
            errs.push("output.samples = 0: must be at least 1".into());
        }
        if self.run.threads > 1024 {
            errs.push(format!("run.threads = {}: at most 1024", self.run.threads));
        }
        crate::specimen::validate(self, &mut errs);
        for (key, v) in [
            ("material.knee_force", m.knee_force),
            ("material.knee_strain", m.knee_strain),
        ] {
            if !(v > 0.0 && v < 1.0) {
                errs.push(format!(
                    "{key} = {v}: must lie in (0, 1) (a fraction of the peak force, or of the softening range; Petersson's concrete law: 1/3 and 0.15)"
                ));
            }
        }
        if let Some(seed) = self.random.seed
            && seed > ldem_field::MAX_SEED
        {
            errs.push(format!(
                "random.seed = {seed}: must be at most 2^53 - 1 = {}, the largest integer every reader of case, CSV and JSON files keeps exactly",
                ldem_field::MAX_SEED
            ));
        }
        if !errs.is_empty() {
            return Err(Error::Case(errs.join("\n")));
        }
        // The lattice must fit in 32-bit indices.
        if self.lattice_counts().is_none() {
            return Err(Error::Case(format!(
                "geometry.modules = {:?}: the lattice has too many nodes or bars (at most 2^31 of each)",
                g.modules
            )));
        }
        // kr >= 1 for every bar family (docs/model.md §4).
        let mat = self.material();
        let largest = mat.largest_stable_module();
        if g.module_size > largest {
            let (kn, kd) = (mat.kr(false, g.module_size), mat.kr(true, g.module_size));
            return Err(Error::Case(format!(
                "geometry.module_size = {} m: the bars would have kr < 1 (normal bars kr = {kn:.4}, diagonals kr = {kd:.4}) and snap back on softening; the largest module size that works for this material is {largest:.6e} m (kr = 2 Gf A_f / (EA eps_p^2 l0) is inversely proportional to it)",
                g.module_size
            )));
        }
        Ok(())
    }

    /// Nodes and bars of the case's box of modules, if they fit in 32-bit indices.
    pub fn lattice_counts(&self) -> Option<(usize, usize)> {
        self.box_spec()
            .counts()
            .filter(|c| c.bars() < (1 << 31) && c.nodes() < (1 << 31))
            .map(|c| (c.nodes(), c.bars()))
    }

    /// Estimated peak bytes of a run of this case ([`crate::memory_estimate`] of its box,
    /// with an entry of bar constants per bar when the case is random).
    pub fn memory_needed(&self) -> u64 {
        self.lattice_counts()
            .map(|(n, b)| crate::memory_estimate(n, b, if self.random.is_random() { b } else { 0 }))
            .unwrap_or(u64::MAX)
    }

    /// Refuses a case whose run needs more than `available` bytes (the caller reads the
    /// machine's available memory; `None`: unknown, nothing is refused).
    pub fn check_memory(&self, available: Option<u64>) -> Result<(), Error> {
        let bytes = self.memory_needed();
        if let (Some(avail), Some((nodes, bars))) = (available, self.lattice_counts())
            && bytes > avail
        {
            return Err(Error::Case(format!(
                "geometry.modules = {:?}: the run needs about {:.1} GiB ({nodes} nodes, {bars} bars) but this machine has {:.1} GiB available; use fewer or larger modules",
                self.geometry.modules,
                bytes as f64 / (1u64 << 30) as f64,
                avail as f64 / (1u64 << 30) as f64
            )));
        }
        Ok(())
    }

    /// The memory one rank of a run on `ranks` MPI ranks needs (`docs/parallel.md`): its
    /// share of the lattice (a `1 / ranks` part of [`Case::memory_needed`]) and, while it
    /// prepares, the whole lattice's nodes (40 bytes each with their bar counts); the whole
    /// case's at a rank that holds the whole lattice (`whole`).
    pub fn memory_needed_in_parts(&self, ranks: usize, whole: bool) -> u64 {
        match self.lattice_counts() {
            _ if whole || ranks <= 1 => self.memory_needed(),
            Some((n, b)) => {
                let r = ranks;
                let entries = if self.random.is_random() { b } else { 0 };
                crate::memory_estimate(n.div_ceil(r), b.div_ceil(r), entries.div_ceil(r))
                    + 40 * n as u64
            }
            None => u64::MAX,
        }
    }

    /// [`Case::check_memory`] for one rank of a run on `ranks` MPI ranks
    /// ([`Case::memory_needed_in_parts`]): a lattice too large for one machine runs on
    /// enough ranks.
    pub fn check_memory_in_parts(
        &self,
        available: Option<u64>,
        ranks: usize,
        whole: bool,
    ) -> Result<(), Error> {
        if ranks <= 1 {
            return self.check_memory(available);
        }
        let bytes = self.memory_needed_in_parts(ranks, whole);
        if let (Some(avail), Some((nodes, bars))) = (available, self.lattice_counts())
            && bytes > avail
        {
            return Err(Error::Case(format!(
                "geometry.modules = {:?}: {} of the run on {ranks} ranks needs about {:.1} GiB ({nodes} nodes, {bars} bars) but this machine has {:.1} GiB available; {}",
                self.geometry.modules,
                if whole {
                    "rank 0, which holds the whole lattice,"
                } else {
                    "each rank"
                },
                bytes as f64 / (1u64 << 30) as f64,
                avail as f64 / (1u64 << 30) as f64,
                if whole {
                    "write the final state and frames in pieces (output.vtk_pieces = true) so that no rank holds the whole lattice, or use fewer or larger modules"
                } else {
                    "use more ranks (on more machines), or fewer or larger modules"
                }
            )));
        }
        Ok(())
    }

    /// Warnings that do not stop a run.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        let nu = self.material.poisson_ratio;
        if (nu - 0.25).abs() > 0.05 {
            w.push(format!(
                "material.poisson_ratio = {nu}: the cubic lattice is isotropic only at 0.25; it obeys the Cauchy relation C12 = C44, so its shear modulus is {:.0} % of the isotropic one",
                100.0 * shear_ratio(nu)
            ));
        }
        if let (Some(given), Some(c)) = (
            self.material.replaced_failure_factor.0,
            self.material.calibration,
        ) {
            w.push(format!(
                "material.failure_factor = {given} is not used: material.tensile_strength = {} Pa sets it to the calibrated {:.6} m^-1/2 (eps_p = {:.6e}); give one of the two",
                c.target, c.failure_factor, c.eps_p
            ));
        }
        w.extend(crate::specimen::warnings(self));
        w
    }

    /// The box of modules.
    pub fn box_spec(&self) -> BoxSpec {
        BoxSpec {
            modules: self.geometry.modules.map(|n| n as usize),
            module_size: self.geometry.module_size,
        }
    }

    /// The core's material.
    pub fn material(&self) -> Material {
        let m = &self.material;
        Material {
            young_modulus: m.young_modulus,
            density: m.density,
            poisson_ratio: m.poisson_ratio,
            fracture_energy: m.fracture_energy,
            failure_factor: m.failure_factor,
            damping: m.damping,
            peak_strain: match m.peak_strain {
                PeakStrainChoice::Classic => PeakStrain::Classic,
                PeakStrainChoice::PlaneStrain => PeakStrain::PlaneStrain,
            },
            fracture_area: match m.fracture_area {
                FractureAreaChoice::Balanced => FractureArea::Balanced,
                FractureAreaChoice::Proportional => FractureArea::Proportional {
                    coefficient: m.fracture_area_coefficient,
                },
            },
        }
    }

    /// The bars' softening branch for the core.
    pub fn softening(&self) -> ldem_core::law::Softening {
        let m = &self.material;
        match m.softening {
            SofteningChoice::Linear => ldem_core::law::Softening::Linear,
            SofteningChoice::Bilinear => ldem_core::law::Softening::Bilinear {
                knee_force: m.knee_force,
                knee_strain: m.knee_strain,
            },
        }
    }

    /// Lateral choice for the core.
    pub fn lateral(&self) -> Lateral {
        match self.loading.lateral {
            LateralChoice::Free => Lateral::Free,
            LateralChoice::Fixed => Lateral::Fixed,
        }
    }

    /// The stop rule; the strain limit applies when neither end is set.
    pub fn stop_rule(&self) -> StopRule {
        let r = &self.run;
        let limit = self.run.strain_limit * self.material().eps_p();
        StopRule {
            end_time: r.end_time,
            end_strain: self.end_strain().or(r.end_time.is_none().then_some(limit)),
            at_failure: r.stop_at_failure,
            failure_fraction: r.failure_fraction,
        }
    }

    /// The nominal strain at which the run ends, if one is set: `run.end_strain`, or
    /// `run.end_displacement` over the test's gauge length, whichever comes first.
    pub fn end_strain(&self) -> Option<f64> {
        let by_displacement = self
            .run
            .end_displacement
            .map(|d| d / crate::specimen::gauge_length(self));
        match (self.run.end_strain, by_displacement) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// The planned duration \[s\]: the end time, the time to the end strain, or the time to the
    /// strain limit, whichever comes first.
    pub fn planned_duration(&self) -> f64 {
        let rate = crate::specimen::nominal_strain_rate(self);
        let stop = self.stop_rule();
        let by_strain =
            stop.end_strain.map_or(f64::INFINITY, |e| e / rate) + 0.5 * self.loading.ramp_time;
        let by_time = stop.end_time.unwrap_or(f64::INFINITY);
        by_strain.min(by_time)
    }
}

/// Shear modulus of the lattice (C44 = lambda) over the isotropic one (mu).
pub fn shear_ratio(nu: f64) -> f64 {
    2.0 * nu / (1.0 - 2.0 * nu)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_run_on_ranks_needs_a_share_of_the_memory_of_one_process() {
        let c = Case::parse(DEFAULT_CASE, "d", &["geometry.modules=[400,40,40]".into()]).unwrap();
        let (n, _) = c.lattice_counts().unwrap();
        let one = c.memory_needed();
        // On 8 ranks: an eighth of the estimate, plus the whole's nodes while preparing.
        let share = c.memory_needed_in_parts(8, false);
        assert!(
            share > one / 8 && share < one / 8 + 40 * n as u64 + 4096,
            "{share} of {one}"
        );
        assert_eq!(
            c.memory_needed_in_parts(8, true),
            one,
            "rank 0 holding the whole"
        );
        assert_eq!(c.memory_needed_in_parts(1, false), one);
        // A machine with a quarter of one process's memory: refused in one process and at a
        // rank 0 that holds the whole, accepted on 8 ranks.
        let avail = Some(one / 4);
        assert!(c.check_memory(avail).is_err());
        assert!(c.check_memory_in_parts(avail, 8, false).is_ok());
        let e = c
            .check_memory_in_parts(avail, 8, true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("output.vtk_pieces = true"), "{e}");
        let e = c
            .check_memory_in_parts(Some(share / 2), 8, false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("use more ranks"), "{e}");
    }

    #[test]
    fn the_default_case_file_is_the_default_case() {
        // The commented template of `ldem init` and `Case::default()` must not drift apart.
        let parsed = Case::parse(DEFAULT_CASE, "default", &[]).unwrap();
        assert_eq!(parsed, Case::default());
        // And the case as run (every default written out) parses back to itself.
        let again = Case::parse(&parsed.to_toml(), "again", &[]).unwrap();
        assert_eq!(again, parsed);
    }

    #[test]
    fn overrides_and_their_errors() {
        let c = Case::parse(DEFAULT_CASE, "d", &["geometry.modules=[4,2,2]".into()]).unwrap();
        assert_eq!(c.geometry.modules, [4, 2, 2]);
        let c = Case::parse(
            DEFAULT_CASE,
            "d",
            &["material.peak_strain=plane-strain".into()],
        )
        .unwrap();
        assert_eq!(c.material.peak_strain, PeakStrainChoice::PlaneStrain);
        let e = Case::parse(DEFAULT_CASE, "d", &["material.nope=1".into()]).unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
        let e = Case::parse(DEFAULT_CASE, "d", &["name.x=1".into()]).unwrap_err();
        assert!(matches!(e, Error::Usage(_)), "{e}");
        let e = Case::parse("", "empty", &[]).unwrap();
        assert_eq!(e, Case::default(), "an empty file is the default case");
        let deep = format!("{}1{}", "[".repeat(5000), "]".repeat(5000));
        let e = Case::parse(&format!("x = {deep}"), "deep", &[]).unwrap_err();
        assert!(matches!(e, Error::Case(_)), "{e}");
        let huge = "#".repeat(MAX_CASE_BYTES + 1);
        assert!(matches!(
            Case::parse(&huge, "huge", &[]),
            Err(Error::Case(_))
        ));
        for bad in ["nan", "inf", "-inf"] {
            let e =
                Case::parse(DEFAULT_CASE, "d", &[format!("material.density={bad}")]).unwrap_err();
            assert!(e.to_string().contains("material.density"), "{e}");
        }
    }

    #[test]
    fn a_calibrated_case_re_parses_to_itself() {
        // The default material (E 200 GPa, Gf 100 N/m, 20 mm modules) calibrated to ft =
        // 10 MPa: the failure factor is replaced, the case written out (as into a run's
        // case.toml) parses back to the same case and the same text, and the warning about the
        // replaced failure factor (the default file gives 5) is gone from the re-parsed one.
        let set = ["material.tensile_strength=1e7".to_string()];
        let a = Case::parse(DEFAULT_CASE, "d", &set).unwrap();
        let c = a.material.calibration.expect("calibrated");
        assert_eq!(a.material.failure_factor, c.failure_factor);
        assert!((c.strength / 1e7 - 1.0).abs() <= 1e-4, "{c:?}");
        assert!((a.material().eps_p() / c.eps_p - 1.0).abs() < 1e-12);
        assert!(
            a.warnings()
                .iter()
                .any(|w| w.contains("failure_factor = 5 is not used"))
        );
        let text = a.to_toml();
        assert!(text.contains("tensile_strength = 10000000.0"), "{text}");
        let b = Case::parse(&text, "again", &[]).unwrap();
        assert_eq!(b, a);
        assert_eq!(b.to_toml(), text);
        assert!(!b.warnings().iter().any(|w| w.contains("not used")));
        // Deterministic: a second parse gives the same bits.
        let again = Case::parse(DEFAULT_CASE, "d", &set).unwrap();
        assert_eq!(again.material.calibration, a.material.calibration);
        // Without the key nothing changes and nothing is written.
        let d = Case::parse(DEFAULT_CASE, "d", &[]).unwrap();
        assert_eq!(d.material.failure_factor, 5.0);
        assert!(!d.to_toml().contains("tensile_strength"));
    }

    fn mutate(text: &str, edits: &[(usize, u8, u8)]) -> String {
        let mut b = text.as_bytes().to_vec();
        for &(pos, op, byte) in edits {
            if b.is_empty() {
                break;
            }
            let p = pos % b.len();
            match op % 3 {
                0 => b[p] = byte,
                1 => {
                    b.remove(p);
                }
                _ => b.insert(p, byte),
            }
        }
        String::from_utf8_lossy(&b).into_owned()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]

        /// Mutated case files never panic: they parse or give a case error (exit 65) or a
        /// usage error (exit 2), with a message.
        #[test]
        fn mutated_case_files_never_panic(edits in prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..12)) {
            let text = mutate(DEFAULT_CASE, &edits);
            match Case::parse(&text, "fuzz", &[]) {
                Ok(c) => prop_assert!(c.validate().is_ok()),
                Err(e) => {
                    prop_assert!(matches!(e, Error::Usage(_) | Error::Case(_)));
                    prop_assert!(!e.to_string().is_empty());
                }
            }
        }

        /// Arbitrary values for every numeric key are accepted or refused with the key named.
        #[test]
        fn arbitrary_values_are_validated(key in prop::sample::select(vec![
            "geometry.module_size", "material.young_modulus", "material.density",
            "material.poisson_ratio", "material.fracture_energy", "material.failure_factor",
            "material.knee_force", "material.knee_strain",
            "material.damping", "material.tensile_strength", "loading.strain_rate", "loading.ramp_time",
            "run.time_step_safety", "run.end_time", "run.end_strain", "output.samples",
            "random.coordinate_cv", "geometry.diameter", "geometry.neck_width",
            "geometry.flank_radius", "test.span", "test.load_width", "test.cmod_gauge", "test.load_span",
            "test.strip_width", "test.area", "test.characteristic_size",
        ]), v in prop::num::f64::ANY) {
            let value = if v.is_nan() { "nan".to_string() } else if v.is_infinite() { if v > 0.0 { "inf".into() } else { "-inf".into() } } else { format!("{v:e}") };
            match Case::parse(DEFAULT_CASE, "fuzz", &[format!("{key}={value}")]) {
                Ok(c) => prop_assert!(c.validate().is_ok()),
                Err(e) => {
                    // The key is named, or (a material value that makes the bars unstable)
                    // the kr limit and the module size that would work.
                    let last = key.rsplit('.').next().unwrap();
                    let m = e.to_string();
                    prop_assert!(m.contains(last) || (m.contains("kr") && m.contains("module size")), "{key}={value}: {e}");
                }
            }
        }

        /// Any test kind on any shape with arbitrary sizes: the case is refused with a message
        /// (exit 65 or 2) or prepared, never a panic.
        #[test]
        fn arbitrary_specimens_never_panic(
            kind in prop::sample::select(vec!["tension", "compression", "three-point-bending", "four-point-bending", "brazilian"]),
            shape in prop::sample::select(vec!["box", "cylinder", "dog-bone"]),
            axis in prop::sample::select(vec!["x", "y", "z"]),
            modules in prop::array::uniform3(1u64..9),
            sizes in prop::collection::vec(prop::sample::select(vec![-1.0, 0.0, 0.002, 0.01, 0.03, 0.05, 0.2, f64::NAN]), 6),
            notch in any::<bool>(),
        ) {
            let mut set = vec![
                format!("test.kind={kind}"),
                format!("geometry.shape={shape}"),
                format!("geometry.axis={axis}"),
                format!("geometry.modules=[{},{},{}]", modules[0], modules[1], modules[2]),
                "geometry.module_size=0.01".to_string(),
            ];
            let v = |x: f64| if x.is_nan() { "nan".to_string() } else { format!("{x:e}") };
            for (key, x) in ["test.span", "test.load_width", "test.strip_width", "geometry.diameter", "geometry.neck_width"].iter().zip(&sizes) {
                set.push(format!("{key}={}", v(*x)));
            }
            if notch {
                set.push(format!("geometry.notch=[{{depth = {}}}]", v(sizes[5])));
            }
            match Case::parse(DEFAULT_CASE, "fuzz", &set) {
                Ok(case) => match crate::preparation::prepare(&case) {
                    Ok(p) => prop_assert!(p.model.bar_count() > 0),
                    Err(e) => prop_assert!(matches!(e, Error::Usage(_) | Error::Case(_)), "{e}"),
                },
                Err(e) => prop_assert!(matches!(e, Error::Usage(_) | Error::Case(_)), "{e}"),
            }
        }

        /// Arbitrary text: no panic.
        #[test]
        fn arbitrary_text_never_panics(text in ".{0,400}") {
            let _ = Case::parse(&text, "fuzz", &[]);
        }
    }
}
