//! Tests on a lattice: node sets with prescribed motions, what is measured, and the run loop
//! (`docs/specimens.md`, "Tests").
//!
//! Every test is an [`Experiment`]: named node sets, each with a prescribed velocity or none
//! per axis (held when the velocity is zero), all following one time history `s(t)` (a
//! [`Ramp`]); the load, a linear combination of the reactions of the sets (the sums of the bar
//! forces on their nodes); the displacement `rate * s(t)` that drives it; gauges (the relative
//! displacement of two node groups along an axis); and the nominal strain and stress that the
//! history and the responses are written in:
//!
//! ```text
//! strain = displacement / gauge_length        stress = load / stress_divisor
//! ```
//!
//! The built-in tests ([`Experiment::tension`], [`Experiment::three_point_bending`],
//! [`Experiment::compression`], [`Experiment::brazilian`]) and user-defined ones
//! ([`Experiment::custom`]) are all made of these parts.

use crate::body::{Axis, Body};
use crate::lattice::Lattice;
use crate::solver::{BarEvent, BarSums, Constraint, Energies, Loading, Ramp, Solver, StepReport};
use NumericalError::{NonFinite, Runaway};

/// The kind of a test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TestKind {
    /// The paper's tension test: the end faces x = 0 and x = length pulled apart.
    Tension,
    /// Three-point bending of a beam on two supports, loaded at mid-span.
    ThreePointBending,
    /// Four-point bending: two load lines between the supports.
    FourPointBending,
    /// Compression between the end faces x = 0 and x = length.
    Compression,
    /// Brazilian splitting of a disc between two loading strips.
    Brazilian,
    /// User-defined node sets.
    Custom,
}

impl TestKind {
    /// The name used in case files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            TestKind::Tension => "tension",
            TestKind::ThreePointBending => "three-point-bending",
            TestKind::FourPointBending => "four-point-bending",
            TestKind::Compression => "compression",
            TestKind::Brazilian => "brazilian",
            TestKind::Custom => "custom",
        }
    }
}

/// A set of nodes with a prescribed motion.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeSet {
    /// A name for columns and reports.
    pub name: String,
    /// Node indices.
    pub nodes: Vec<u32>,
    /// Per axis: `Some(v)` prescribes the velocity `v` \[m/s\] (0: held), `None` leaves the axis
    /// free.
    pub velocity: [Option<f64>; 3],
    /// Whether its reactions are reported (a set that only removes a rigid-body mode is not).
    pub report: bool,
}

/// A relative displacement between two node groups along an axis: the mean displacement of
/// `b` minus that of `a` \[m\].
#[derive(Clone, Debug, PartialEq)]
pub struct Gauge {
    /// Column name.
    pub name: String,
    /// First group.
    pub a: Vec<u32>,
    /// Second group.
    pub b: Vec<u32>,
    /// The axis.
    pub axis: Axis,
}

/// Why a test cannot be set up on a body.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TestError {
    /// A value is out of range.
    #[error("{key} = {value}: {what}")]
    Value {
        /// The key (as in case files).
        key: String,
        /// The value.
        value: String,
        /// What is wrong and what would be right.
        what: String,
    },
    /// Two sets prescribe the same axis of a node differently.
    #[error(
        "node {node} is in node sets `{a}` and `{b}`, which prescribe its {axis} motion differently; a node's motion along an axis can be prescribed once"
    )]
    Conflict {
        /// Node index.
        node: u32,
        /// First set.
        a: String,
        /// Second set.
        b: String,
        /// Axis.
        axis: &'static str,
    },
}

fn value_error(key: &str, value: impl std::fmt::Display, what: impl Into<String>) -> TestError {
    TestError::Value {
        key: key.into(),
        value: value.to_string(),
        what: what.into(),
    }
}

/// A test: node sets, the time history, and what is measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Experiment {
    /// Its kind.
    pub kind: TestKind,
    /// The node sets.
    pub sets: Vec<NodeSet>,
    /// The solver's loading made from the sets.
    pub loading: Loading,
    /// Indices into `sets` of the reported sets, in the order of `loading.groups`.
    pub reported: Vec<usize>,
    /// `load = sum coefficient * reaction[group][axis]`: (group, axis, coefficient).
    pub load: Vec<(usize, usize, f64)>,
    /// Rate of the driving displacement \[m/s\]: `displacement = velocity * s(t)`.
    pub velocity: f64,
    /// Nominal strain = displacement / this \[m\].
    pub gauge_length: f64,
    /// Nominal stress = load / this \[m^2\].
    pub stress_divisor: f64,
    /// Gauges reported in the history.
    pub gauges: Vec<Gauge>,
    /// The characteristic size `D` of the specimen \[m\] (the size of size-effect studies).
    pub characteristic_size: f64,
    /// The axis of the loading (x in tension and compression, z in bending and splitting).
    pub axis: Axis,
    /// Whether the history gains the test's columns (load, displacement, gauges, reactions);
    /// the tension test keeps the paper's columns alone.
    pub extra_columns: bool,
    /// How the nominal stress is defined, for reports.
    pub stress_formula: &'static str,
}

/// Transverse motion of the end-face nodes of the tension and compression tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lateral {
    /// Free, with the three rigid-body modes the axial constraints leave (translation along y
    /// and z, rotation about x) removed by three transverse constraints on the `x = 0` face:
    /// the face node nearest the face centre is held in y and z, and the face node with the
    /// same z farthest from it in y is held in z. These are statically determinate: they carry
    /// no force in a symmetric test. The default.
    Free,
    /// Held: every end-face node is fixed in y and z (full friction of a platen).
    Fixed,
}

/// Node selections on the reference lattice, with a tolerance of `1e-9 L`.
struct Select<'a> {
    lattice: &'a Lattice,
    tol: f64,
}

impl<'a> Select<'a> {
    fn new(lattice: &'a Lattice) -> Self {
        Select {
            lattice,
            tol: 1e-9 * lattice.module_size,
        }
    }
    fn p(&self, i: u32) -> [f64; 3] {
        self.lattice.positions[i as usize]
    }
    fn all(&self) -> impl Iterator<Item = u32> + '_ {
        0..self.lattice.node_count() as u32
    }
    /// Nodes on the plane `x_axis = value`.
    fn plane(&self, axis: usize, value: f64) -> Vec<u32> {
        self.all()
            .filter(|&i| (self.p(i)[axis] - value).abs() <= self.tol)
            .collect()
    }
    /// The corner-lattice plane coordinate nearest `value` along `axis` that holds nodes of
    /// `among`.
    fn nearest_plane(&self, among: &[u32], axis: usize, value: f64) -> Option<f64> {
        let l = self.lattice.module_size;
        among
            .iter()
            .map(|&i| self.p(i)[axis])
            .filter(|v| ((v / l) - (v / l).round()).abs() < 1e-6)
            .min_by(|a, b| (a - value).abs().total_cmp(&(b - value).abs()))
    }
    fn nearest_to(&self, among: &[u32], target: [f64; 3], axes: &[usize]) -> Option<u32> {
        among.iter().copied().min_by(|&x, &y| {
            let d = |i: u32| {
                axes.iter()
                    .map(|&a| (self.p(i)[a] - target[a]).powi(2))
                    .sum::<f64>()
            };
            d(x).total_cmp(&d(y)).then(x.cmp(&y))
        })
    }
}

/// The section of a body normal to x: the bounds' area times the fraction of the smallest
/// slab that is present (the neck of a dog-bone, the disc of a cylinder; exactly the bounds'
/// area for a prism).
fn section_area(lattice: &Lattice, body: Option<&Body>) -> f64 {
    let (lo, hi) = lattice.bounds();
    let full = (hi[1] - lo[1]) * (hi[2] - lo[2]);
    match body {
        Some(b) if !b.is_full() => {
            let smallest = (0..b.modules()[0])
                .map(|i| b.slab_count(i))
                .min()
                .unwrap_or(0);
            smallest as f64 * b.module_size() * b.module_size()
        }
        _ => full,
    }
}

impl Experiment {
    /// The paper's tension test (the default test).
    pub fn new(lattice: &Lattice, strain_rate: f64, ramp_time: f64, lateral: Lateral) -> Self {
        Self::tension(lattice, None, strain_rate, ramp_time, lateral)
            .expect("a tension test on a lattice with nodes")
    }

    /// Tension: the end faces (the nodes at the smallest and largest x) pulled apart along x
    /// at `-/+ velocity / 2`, `velocity = strain_rate * length`. Load: the mean over the two
    /// ends of the axial force the bars exert on that end's nodes (positive in tension);
    /// stress: load / section area (the smallest section of a shaped body).
    pub fn tension(
        lattice: &Lattice,
        body: Option<&Body>,
        strain_rate: f64,
        ramp_time: f64,
        lateral: Lateral,
    ) -> Result<Self, TestError> {
        let (lo, hi) = lattice.bounds();
        let length = hi[0] - lo[0];
        let velocity = strain_rate * length;
        let mut sets = end_faces(lattice, lateral, 0.5 * velocity, -1.0);
        sets[0].name = "near".into();
        sets[1].name = "far".into();
        let area = section_area(lattice, body);
        Self::assemble(
            TestKind::Tension,
            sets,
            Ramp { ramp_time },
            // Tension: the near face is pulled to -x, the bars pull it to +x.
            vec![(0, 0, 0.5), (1, 0, -0.5)],
            velocity,
            length,
            area,
            Vec::new(),
            length,
            false,
            "P / A (A the smallest section)",
        )
    }

    /// Compression: the end faces pushed together along x at `+/- velocity / 2`, `velocity =
    /// strain_rate * length`; platens `Lateral::Free` (frictionless) or `Lateral::Fixed`
    /// (full friction). Load positive in compression; stress `P / A`; the gauge
    /// `lateral_expansion` is the change of the width along y at mid-length.
    pub fn compression(
        lattice: &Lattice,
        body: Option<&Body>,
        strain_rate: f64,
        ramp_time: f64,
        platen: Lateral,
    ) -> Result<Self, TestError> {
        let (lo, hi) = lattice.bounds();
        let length = hi[0] - lo[0];
        let velocity = strain_rate * length;
        let mut sets = end_faces(lattice, platen, 0.5 * velocity, 1.0);
        sets[0].name = "near".into();
        sets[1].name = "far".into();
        let area = section_area(lattice, body);
        let sel = Select::new(lattice);
        let all: Vec<u32> = sel.all().collect();
        let mid = sel
            .nearest_plane(&all, 0, 0.5 * (lo[0] + hi[0]))
            .unwrap_or(lo[0]);
        let slab = sel.plane(0, mid);
        let ys: Vec<f64> = slab.iter().map(|&i| sel.p(i)[1]).collect();
        let (ymin, ymax) = ys
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
                (a.min(y), b.max(y))
            });
        let side = |y: f64| -> Vec<u32> {
            slab.iter()
                .copied()
                .filter(|&i| (sel.p(i)[1] - y).abs() <= sel.tol)
                .collect()
        };
        let gauges = vec![Gauge {
            name: "lateral_expansion".into(),
            a: side(ymin),
            b: side(ymax),
            axis: Axis::Y,
        }];
        Self::assemble(
            TestKind::Compression,
            sets,
            Ramp { ramp_time },
            // The near face moves to +x and the bars push it back to -x.
            vec![(0, 0, -0.5), (1, 0, 0.5)],
            velocity,
            length,
            area,
            gauges,
            hi[1] - lo[1],
            true,
            "P / A (A the smallest section)",
        )
    }

    /// Three-point bending of a beam along x of depth `D` (z) and width `b` (y): supports on
    /// the bottom face at `x = (length -/+ span) / 2` (the corner-node lines across the width
    /// nearest those, placed symmetrically about mid-span, at a tie the outer ones; one pinned:
    /// held in x and z, one a roller: held in z; one node of the pinned line held in y), the
    /// top-face nodes within `load_width / 2` of mid-span (at least the nearest line, or the
    /// two nearest) moved down at `velocity`. `S` below is the distance between the supports
    /// chosen (the span asked for when both lie on corner planes). Load `P` the reaction of the loaded nodes;
    /// displacement their deflection (the supports do not move); nominal strain the elastic
    /// extreme-fibre strain `6 D delta / S^2`, so `velocity = strain_rate S^2 / (6 D)` unless
    /// `velocity` is given; stress `sigma_n = 3 P S / (2 b D^2)`; the gauge `cmod` is the
    /// x-displacement of the bottom line at `mid-span + gauge/2` minus that at
    /// `mid-span - gauge/2`.
    #[allow(clippy::too_many_arguments)]
    pub fn three_point_bending(
        lattice: &Lattice,
        span: f64,
        load_width: f64,
        cmod_gauge: f64,
        strain_rate: f64,
        velocity: Option<f64>,
        ramp_time: f64,
    ) -> Result<Self, TestError> {
        Self::bending(
            lattice,
            span,
            None,
            load_width,
            cmod_gauge,
            strain_rate,
            velocity,
            ramp_time,
        )
    }

    /// Four-point bending: as [`Experiment::three_point_bending`] with two load lines on the
    /// top face at `mid-span -/+ load_span / 2` (placed symmetrically like the supports, each
    /// with the top nodes within `load_width / 2` of it), moved down together; `P` the total
    /// of their reactions. With `a = (S - S_l) / 2` the distance of a load line from its
    /// support: `sigma_n = 3 P (S - S_l) / (2 b D^2)` (`P S / (b D^2)` for third-point
    /// loading) and the nominal strain the elastic extreme-fibre strain
    /// `3 D delta / (a (3 S - 4 a))` (beam theory: the deflection under a load
    /// `F a^2 (3 S - 4 a) / (6 E I)` with `F = P / 2`), which is three-point bending's for
    /// `S_l = 0`.
    #[allow(clippy::too_many_arguments)]
    pub fn four_point_bending(
        lattice: &Lattice,
        span: f64,
        load_span: f64,
        load_width: f64,
        cmod_gauge: f64,
        strain_rate: f64,
        velocity: Option<f64>,
        ramp_time: f64,
    ) -> Result<Self, TestError> {
        Self::bending(
            lattice,
            span,
            Some(load_span),
            load_width,
            cmod_gauge,
            strain_rate,
            velocity,
            ramp_time,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn bending(
        lattice: &Lattice,
        span: f64,
        load_span: Option<f64>,
        load_width: f64,
        cmod_gauge: f64,
        strain_rate: f64,
        velocity: Option<f64>,
        ramp_time: f64,
    ) -> Result<Self, TestError> {
        let (lo, hi) = lattice.bounds();
        let (length, width, depth) = (hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
        let l = lattice.module_size;
        if !(span > 0.0 && span <= length * (1.0 + 1e-9)) {
            return Err(value_error(
                "test.span",
                span,
                format!("must be positive and at most the beam's length {length} m"),
            ));
        }
        if span < 2.0 * l {
            return Err(value_error(
                "test.span",
                span,
                format!("must be at least two modules ({} m)", 2.0 * l),
            ));
        }
        if !(load_width > 0.0 && load_width < span) {
            return Err(value_error(
                "test.load_width",
                load_width,
                format!("must be positive and less than the span {span} m (default: one module)"),
            ));
        }
        if !(cmod_gauge > 0.0 && cmod_gauge < span) {
            return Err(value_error(
                "test.cmod_gauge",
                cmod_gauge,
                format!("must be positive and less than the span {span} m"),
            ));
        }
        let sel = Select::new(lattice);
        let xc = 0.5 * (lo[0] + hi[0]);
        let top = sel.plane(2, hi[2]);
        let bottom = sel.plane(2, lo[2]);
        // Lines of nodes in pairs at equal distances from mid-span: the corner plane nearest
        // `xc - half` (at a tie, the outer one) and its mirror image about mid-span. The body's
        // x-extent is whole modules, so the mirror of plane k is plane `(lo + hi) / L - k`.
        let nsum = ((lo[0] + hi[0]) / l).round() as i64;
        let pair = |among: &[u32], half: f64, key: &str| {
            let k = ((xc - half) / l + 0.5 - 1e-6).floor() as i64;
            let at = [k as f64 * l, (nsum - k) as f64 * l];
            let lines = at.map(|x| -> Vec<u32> {
                among
                    .iter()
                    .copied()
                    .filter(|&i| (sel.p(i)[0] - x).abs() <= sel.tol)
                    .collect()
            });
            if let Some(x) = (0..2).find(|&j| lines[j].is_empty()).map(|j| at[j]) {
                return Err(value_error(
                    key,
                    2.0 * half,
                    format!("the body has no node on that face at x = {x} m"),
                ));
            }
            let [a, b] = lines;
            Ok((a, b, at[1] - at[0]))
        };
        let (pinned, roller, span) = pair(&bottom, 0.5 * span, "test.span")?;
        // The load lines: the top nodes within load_width / 2 of mid-span (three-point) or of
        // the two load points (four-point), at least the nearest symmetric pair of lines.
        let (centres, load_span) = match load_span {
            None => (vec![xc], 0.0),
            Some(sl) => {
                if !(sl >= 2.0 * l - sel.tol && sl <= span - 2.0 * l + sel.tol) {
                    return Err(value_error(
                        "test.load_span",
                        sl,
                        format!(
                            "must lie between two modules ({} m) and the span less two modules ({} m)",
                            2.0 * l,
                            span - 2.0 * l
                        ),
                    ));
                }
                let (a, b, sl) = pair(&top, 0.5 * sl, "test.load_span")?;
                let x = |n: &[u32]| sel.p(n[0])[0];
                (vec![x(&a), x(&b)], sl)
            }
        };
        let mut load: Vec<u32> = top
            .iter()
            .copied()
            .filter(|&i| {
                centres
                    .iter()
                    .any(|c| (sel.p(i)[0] - c).abs() <= 0.5 * load_width + sel.tol)
            })
            .collect();
        if load.is_empty() {
            let (a, b, _) = pair(&top, 0.0, "test.load_width")?;
            load = a;
            load.extend(b);
            load.sort_unstable();
            load.dedup();
        }
        // The nominal strain: 3 D delta / (a (3 S - 4 a)), a = (S - S_l) / 2 (S^2 / (6 D) for
        // three-point bending).
        let gauge_length = if load_span > 0.0 {
            let a = 0.5 * (span - load_span);
            a * (3.0 * span - 4.0 * a) / (3.0 * depth)
        } else {
            span * span / (6.0 * depth)
        };
        let v = velocity.unwrap_or(strain_rate * gauge_length);
        let pin_y = sel
            .nearest_to(&pinned, [0.0, 0.5 * (lo[1] + hi[1]), 0.0], &[1])
            .into_iter()
            .collect();
        let (cmod_a, cmod_b, _) = pair(&bottom, 0.5 * cmod_gauge, "test.cmod_gauge")?;
        let gauges = vec![Gauge {
            name: "cmod".into(),
            a: cmod_a,
            b: cmod_b,
            axis: Axis::X,
        }];
        let sets = vec![
            NodeSet {
                name: "load".into(),
                nodes: load,
                velocity: [None, None, Some(-v)],
                report: true,
            },
            NodeSet {
                name: "support_pinned".into(),
                nodes: pinned,
                velocity: [Some(0.0), None, Some(0.0)],
                report: true,
            },
            NodeSet {
                name: "support_roller".into(),
                nodes: roller,
                velocity: [None, None, Some(0.0)],
                report: true,
            },
            NodeSet {
                name: "pin_y".into(),
                nodes: pin_y,
                velocity: [None, Some(0.0), None],
                report: false,
            },
        ];
        Self::assemble(
            if load_span > 0.0 {
                TestKind::FourPointBending
            } else {
                TestKind::ThreePointBending
            },
            sets,
            Ramp { ramp_time },
            vec![(0, 2, 1.0)],
            v,
            gauge_length,
            if load_span > 0.0 {
                2.0 * width * depth * depth / (3.0 * (span - load_span))
            } else {
                2.0 * width * depth * depth / (3.0 * span)
            },
            gauges,
            depth,
            true,
            if load_span > 0.0 {
                "3 P (S - S_l) / (2 b D^2)"
            } else {
                "3 P S / (2 b D^2)"
            },
        )
    }

    /// Brazilian splitting of a disc (axis y, diameter `D` along x and z, thickness `t`):
    /// the nodes of the top and of the bottom corner plane within `strip_width / 2` of the
    /// disc's vertical diameter are moved together along z at `-/+ velocity / 2`, `velocity =
    /// strain_rate D`; the middle node of each strip is held in x and one in y. Load the mean
    /// of the strips' reactions; stress the splitting tensile strength `2 P / (pi D t)`.
    pub fn brazilian(
        lattice: &Lattice,
        strip_width: f64,
        strain_rate: f64,
        ramp_time: f64,
    ) -> Result<Self, TestError> {
        let (lo, hi) = lattice.bounds();
        let (diameter, thickness) = (hi[0] - lo[0], hi[1] - lo[1]);
        if !(strip_width > 0.0 && strip_width < 0.5 * diameter) {
            return Err(value_error(
                "test.strip_width",
                strip_width,
                format!(
                    "must be positive and less than half the disc's diameter {diameter} m (D/12 is usual)"
                ),
            ));
        }
        let sel = Select::new(lattice);
        let xc = 0.5 * (lo[0] + hi[0]);
        let strip = |z: f64, sign: f64| -> Result<Vec<u32>, TestError> {
            // The disc's flat face on this plane (a voxel disc is flat over a few modules at
            // its top and bottom) must hold the whole strip.
            let face = sel.plane(2, z);
            let xs: Vec<f64> = face.iter().map(|&i| sel.p(i)[0]).collect();
            let (x0, x1) = xs
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                    (a.min(x), b.max(x))
                });
            if face.is_empty()
                || x0 > xc - 0.5 * strip_width + sel.tol
                || x1 < xc + 0.5 * strip_width - sel.tol
            {
                return Err(value_error(
                    "test.strip_width",
                    strip_width,
                    format!(
                        "the disc's flat {} face at this module size is {} m wide, narrower than the strip: use a strip of at most that width, or finer modules (geometry.module_size)",
                        if sign < 0.0 { "top" } else { "bottom" },
                        (x1 - x0).max(0.0)
                    ),
                ));
            }
            let nodes: Vec<u32> = face
                .into_iter()
                .filter(|&i| (sel.p(i)[0] - xc).abs() <= 0.5 * strip_width + sel.tol)
                .collect();
            if nodes.is_empty() {
                return Err(value_error(
                    "test.strip_width",
                    strip_width,
                    "no node of the disc's flat face lies under the strip: use a strip at least one module wide (geometry.module_size), or finer modules".to_string(),
                ));
            }
            Ok(nodes)
        };
        let top = strip(hi[2], -1.0)?;
        let bottom = strip(lo[2], 1.0)?;
        let v = strain_rate * diameter;
        let middle = |s: &[u32]| sel.nearest_to(s, [xc, 0.5 * (lo[1] + hi[1]), 0.0], &[0, 1]);
        let pins_x: Vec<u32> = [middle(&top), middle(&bottom)]
            .into_iter()
            .flatten()
            .collect();
        let sets = vec![
            NodeSet {
                name: "top".into(),
                nodes: top,
                velocity: [None, None, Some(-0.5 * v)],
                report: true,
            },
            NodeSet {
                name: "bottom".into(),
                nodes: bottom,
                velocity: [None, None, Some(0.5 * v)],
                report: true,
            },
            NodeSet {
                name: "pin_x".into(),
                nodes: pins_x.clone(),
                velocity: [Some(0.0), None, None],
                report: false,
            },
            NodeSet {
                name: "pin_y".into(),
                nodes: pins_x[..1].to_vec(),
                velocity: [None, Some(0.0), None],
                report: false,
            },
        ];
        Self::assemble(
            TestKind::Brazilian,
            sets,
            Ramp { ramp_time },
            vec![(0, 2, 0.5), (1, 2, -0.5)],
            v,
            diameter,
            std::f64::consts::PI * diameter * thickness / 2.0,
            Vec::new(),
            diameter,
            true,
            "2 P / (pi D t)",
        )
    }

    /// A test of user-defined node sets; the load is `-sign(v) * reaction` of set `load_set`
    /// along `load_axis` (positive against the prescribed motion), the displacement
    /// `|v| s(t)`, the nominal strain `displacement / characteristic_size` and the stress
    /// `load / area`.
    pub fn custom(
        sets: Vec<NodeSet>,
        load_set: usize,
        load_axis: Axis,
        area: f64,
        characteristic_size: f64,
        ramp_time: f64,
        gauges: Vec<Gauge>,
    ) -> Result<Self, TestError> {
        let Some(set) = sets.get(load_set) else {
            return Err(value_error(
                "test.load_set",
                load_set,
                "no such node set".to_string(),
            ));
        };
        let Some(v) = set.velocity[load_axis.index()].filter(|v| *v != 0.0) else {
            return Err(value_error(
                "test.load_axis",
                load_axis.name(),
                format!(
                    "node set `{}` has no non-zero velocity along {}: the load is measured on a moving set",
                    set.name,
                    load_axis.name()
                ),
            ));
        };
        let group = sets[..load_set].iter().filter(|s| s.report).count();
        if !set.report {
            return Err(value_error(
                "test.load_set",
                &set.name,
                "the load set must be reported".to_string(),
            ));
        }
        Self::assemble(
            TestKind::Custom,
            sets,
            Ramp { ramp_time },
            vec![(group, load_axis.index(), -v.signum())],
            v.abs(),
            characteristic_size,
            area,
            gauges,
            characteristic_size,
            true,
            "P / test.area",
        )
    }

    /// Merges node sets into the solver's constraints (in the order nodes first appear; a
    /// node's masks are joined), and makes the reaction groups of the reported sets.
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        kind: TestKind,
        sets: Vec<NodeSet>,
        ramp: Ramp,
        load: Vec<(usize, usize, f64)>,
        velocity: f64,
        gauge_length: f64,
        stress_divisor: f64,
        gauges: Vec<Gauge>,
        characteristic_size: f64,
        extra_columns: bool,
        stress_formula: &'static str,
    ) -> Result<Self, TestError> {
        let loading = loading_of(&sets, ramp)?;
        let reported: Vec<usize> = (0..sets.len()).filter(|&s| sets[s].report).collect();
        let mut loading = loading;
        loading.groups = reported.iter().map(|&s| sets[s].nodes.clone()).collect();
        let axis = match kind {
            TestKind::Tension | TestKind::Compression => Axis::X,
            TestKind::ThreePointBending | TestKind::FourPointBending | TestKind::Brazilian => {
                Axis::Z
            }
            TestKind::Custom => {
                Axis::from_index(load.first().map_or(0, |l| l.1)).unwrap_or(Axis::X)
            }
        };
        Ok(Experiment {
            kind,
            axis,
            sets,
            loading,
            reported,
            load,
            velocity,
            gauge_length,
            stress_divisor,
            gauges,
            characteristic_size,
            extra_columns,
            stress_formula,
        })
    }

    /// The driving displacement at time `t` \[m\].
    pub fn displacement(&self, t: f64) -> f64 {
        self.velocity * self.loading.ramp.s(t)
    }

    /// Nominal strain at time `t`: displacement / gauge length.
    pub fn strain(&self, t: f64) -> f64 {
        self.displacement(t) / self.gauge_length
    }

    /// The load \[N\] from a step's reactions.
    pub fn load(&self, report: &StepReport) -> f64 {
        // Summed from the first term (not from 0.0), so that the tension test's load is
        // bit for bit `0.5 (R_near - R_far)`, signed zeros included.
        let term = |&(g, a, c): &(usize, usize, f64)| c * report.reactions[g][a];
        let mut terms = self.load.iter().map(term);
        let first = terms.next().unwrap_or(0.0);
        terms.fold(first, |p, t| p + t)
    }

    /// Nominal stress from a step's reactions \[Pa\].
    pub fn stress(&self, report: &StepReport) -> f64 {
        self.load(report) / self.stress_divisor
    }

    /// The nodes the gauges read, sorted, each once (none without extra columns).
    pub fn gauge_nodes(&self) -> Vec<u32> {
        if !self.extra_columns {
            return Vec::new();
        }
        let mut n: Vec<u32> = self
            .gauges
            .iter()
            .flat_map(|g| g.a.iter().chain(&g.b).copied())
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    /// Names of the test's own history columns (empty for tension): `load`, `displacement`,
    /// the gauges, and `reaction_<set>_<axis>` for each prescribed axis of each reported set.
    pub fn columns(&self) -> Vec<String> {
        if !self.extra_columns {
            return Vec::new();
        }
        let mut c = vec!["load".to_string(), "displacement".to_string()];
        c.extend(self.gauges.iter().map(|g| g.name.clone()));
        for &s in &self.reported {
            let set = &self.sets[s];
            for a in 0..3 {
                if set.velocity[a].is_some() {
                    c.push(format!("reaction_{}_{}", set.name, ["x", "y", "z"][a]));
                }
            }
        }
        c
    }

    /// Values of [`Experiment::columns`] at a step: `x` the positions the step's forces were
    /// computed on and `x0` the reference positions.
    pub fn column_values(&self, report: &StepReport, x: &[[f64; 3]], x0: &[[f64; 3]]) -> Vec<f64> {
        self.column_values_with(report, |i| (x[i as usize], x0[i as usize]))
    }

    /// [`Experiment::column_values`] with node `i`'s positions `(x, x0)` from `position(i)`
    /// (every node of [`Experiment::gauge_nodes`] is asked for).
    pub fn column_values_with(
        &self,
        report: &StepReport,
        position: impl Fn(u32) -> ([f64; 3], [f64; 3]),
    ) -> Vec<f64> {
        if !self.extra_columns {
            return Vec::new();
        }
        let mut v = vec![self.load(report), self.displacement(report.time)];
        for g in &self.gauges {
            v.push(gauge_value_with(g, &position));
        }
        for (group, &s) in self.reported.iter().enumerate() {
            for a in 0..3 {
                if self.sets[s].velocity[a].is_some() {
                    v.push(report.reactions[group][a]);
                }
            }
        }
        v
    }
}

/// A gauge's value: mean displacement of `b` minus that of `a` along its axis.
pub fn gauge_value(g: &Gauge, x: &[[f64; 3]], x0: &[[f64; 3]]) -> f64 {
    gauge_value_with(g, |i| (x[i as usize], x0[i as usize]))
}

/// [`gauge_value`] with node `i`'s positions `(x, x0)` from `position(i)`.
pub fn gauge_value_with(g: &Gauge, position: impl Fn(u32) -> ([f64; 3], [f64; 3])) -> f64 {
    let a = g.axis.index();
    let mean = |nodes: &[u32]| {
        let mut s = 0.0;
        for &i in nodes {
            let (x, x0) = position(i);
            s += x[a] - x0[a];
        }
        s / nodes.len().max(1) as f64
    };
    mean(&g.b) - mean(&g.a)
}

/// The end faces of a lattice as node sets `[near, far, pins...]`: velocities `sign * v` on
/// the near face and `-sign * v` on the far one along x (so `sign = -1` pulls them apart), the
/// faces held laterally (`Fixed`) or free with the rigid-body pins of [`Lateral::Free`].
fn end_faces(lattice: &Lattice, lateral: Lateral, v: f64, sign: f64) -> Vec<NodeSet> {
    let (lo, hi) = lattice.bounds();
    let sel = Select::new(lattice);
    let near = sel.plane(0, lo[0]);
    let far = sel.plane(0, hi[0]);
    let held = match lateral {
        Lateral::Free => None,
        Lateral::Fixed => Some(0.0),
    };
    let mut sets = vec![
        NodeSet {
            name: "near".into(),
            nodes: near.clone(),
            velocity: [Some(sign * v), held, held],
            report: true,
        },
        NodeSet {
            name: "far".into(),
            nodes: far,
            velocity: [Some(-sign * v), held, held],
            report: true,
        },
    ];
    if lateral == Lateral::Free && !near.is_empty() {
        let centre = [0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])];
        let p = |i: u32| lattice.positions[i as usize];
        let dist = |i: u32| (p(i)[1] - centre[0]).hypot(p(i)[2] - centre[1]);
        let a = near
            .iter()
            .copied()
            .min_by(|&x, &y| dist(x).total_cmp(&dist(y)).then(x.cmp(&y)))
            .expect("non-empty face");
        let b = near
            .iter()
            .copied()
            .filter(|&i| (p(i)[2] - p(a)[2]).abs() <= sel.tol && i != a)
            .max_by(|&x, &y| {
                (p(x)[1] - p(a)[1])
                    .abs()
                    .total_cmp(&(p(y)[1] - p(a)[1]).abs())
                    .then(y.cmp(&x))
            });
        sets.push(NodeSet {
            name: "pin_yz".into(),
            nodes: vec![a],
            velocity: [None, Some(0.0), Some(0.0)],
            report: false,
        });
        if let Some(b) = b {
            sets.push(NodeSet {
                name: "pin_z".into(),
                nodes: vec![b],
                velocity: [None, None, Some(0.0)],
                report: false,
            });
        }
    }
    sets
}

/// The solver's constraints from node sets: one per node, in the order nodes first appear in
/// the sets, with the axes of every set the node is in.
pub fn loading_of(sets: &[NodeSet], ramp: Ramp) -> Result<Loading, TestError> {
    let mut constraints: Vec<Constraint> = Vec::new();
    let mut at: std::collections::HashMap<u32, (usize, [Option<usize>; 3])> =
        std::collections::HashMap::new();
    for (s, set) in sets.iter().enumerate() {
        for &node in &set.nodes {
            let (k, owners) = at.entry(node).or_insert_with(|| {
                constraints.push(Constraint {
                    node,
                    mask: 0,
                    amplitude: [0.0; 3],
                });
                (constraints.len() - 1, [None; 3])
            });
            for a in 0..3 {
                let Some(v) = set.velocity[a] else { continue };
                let c = &mut constraints[*k];
                if let Some(o) = owners[a] {
                    if c.amplitude[a] != v {
                        return Err(TestError::Conflict {
                            node,
                            a: sets[o].name.clone(),
                            b: set.name.clone(),
                            axis: ["x", "y", "z"][a],
                        });
                    }
                    continue;
                }
                owners[a] = Some(s);
                c.mask |= 1 << a;
                c.amplitude[a] = v;
            }
        }
    }
    constraints.retain(|c| c.mask != 0);
    Ok(Loading {
        constraints,
        ramp,
        groups: Vec::new(),
    })
}

/// When a run stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopRule {
    /// Stop at this time \[s\], if set.
    pub end_time: Option<f64>,
    /// Stop at this nominal strain, if set.
    pub end_strain: Option<f64>,
    /// Stop once the specimen has failed: after the peak, the load has fallen below
    /// `failure_fraction` of the peak (and some bar has reached its peak).
    pub at_failure: bool,
    /// Fraction of the peak load below which the specimen has failed (default 0.01).
    pub failure_fraction: f64,
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// The end time was reached.
    EndTime,
    /// The end strain was reached.
    EndStrain,
    /// The specimen failed: the load fell below the fraction of its peak.
    Failed,
    /// The caller asked to stop.
    Interrupted,
}

impl StopReason {
    /// A short name for files.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::EndTime => "end_time",
            StopReason::EndStrain => "end_strain",
            StopReason::Failed => "failed",
            StopReason::Interrupted => "interrupted",
        }
    }

    /// How a person says it.
    pub fn describe(self) -> &'static str {
        match self {
            StopReason::EndTime => "end time reached",
            StopReason::EndStrain => "end strain reached",
            StopReason::Failed => "specimen failed",
            StopReason::Interrupted => "interrupted",
        }
    }
}

/// One row of the history.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Step index.
    pub step: u64,
    /// Time \[s\].
    pub time: f64,
    /// Nominal strain.
    pub strain: f64,
    /// Nominal stress \[Pa\].
    pub stress: f64,
    /// Energies.
    pub energies: Energies,
    /// Bar counts.
    pub bars: BarSums,
    /// The test's own columns ([`Experiment::columns`]).
    pub extra: Vec<f64>,
}

/// The paper's response measures (its Table 5), the test's, and run statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Responses {
    /// Nominal stress when the first bar reached its peak strain \[Pa\] (the paper's sigma_f).
    pub stress_first_damage: f64,
    /// Peak nominal stress \[Pa\]: `sigma_n` of the test (the paper's sigma_r).
    pub peak_stress: f64,
    /// The specimen's nominal strain at the peak stress (the paper's eps_r; not the bars'
    /// rupture strain).
    pub strain_at_peak: f64,
    /// The specimen's nominal strain at failure, or at the end of the run (the paper's
    /// eps_max).
    pub strain_at_end: f64,
    /// Largest elastic energy over the samples \[J\].
    pub energy_elastic_max: f64,
    /// Largest kinetic energy over the steps \[J\].
    pub energy_kinetic_max: f64,
    /// Largest fracture energy over the samples \[J\].
    pub energy_fracture_max: f64,
    /// Fracture energy at the end \[J\].
    pub energy_fracture_final: f64,
    /// Largest |residual| over the samples / largest energy term over the run.
    pub energy_residual_max: f64,
    /// Steps taken.
    pub steps: u64,
    /// Bars damaged at the end.
    pub damaged_bars: usize,
    /// Bars broken at the end.
    pub broken_bars: usize,
    /// Peak load \[N\].
    pub peak_load: f64,
    /// Driving displacement at the peak load \[m\].
    pub displacement_at_peak: f64,
    /// Kinetic energy over the external work at the peak load: small in a quasi-static test.
    pub kinetic_ratio_at_peak: f64,
}

impl Responses {
    /// The real-valued responses in a fixed order (that of the fields), for codecs.
    pub fn floats(&self) -> [f64; 12] {
        [
            self.stress_first_damage,
            self.peak_stress,
            self.strain_at_peak,
            self.strain_at_end,
            self.energy_elastic_max,
            self.energy_kinetic_max,
            self.energy_fracture_max,
            self.energy_fracture_final,
            self.energy_residual_max,
            self.peak_load,
            self.displacement_at_peak,
            self.kinetic_ratio_at_peak,
        ]
    }
}

/// Events a run reports to its observer.
pub enum Event<'a> {
    /// A history row.
    Sample(&'a Sample),
    /// The history reached its row budget: the sampling interval doubles to this many steps,
    /// and rows whose step is not a multiple of it are to be dropped.
    Decimate(u64),
}

/// How often the history is sampled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampling {
    /// Steps between rows at the start.
    pub every: u64,
    /// When the history holds this many rows, the interval doubles and every other row is
    /// dropped (so a run of unknown length keeps between half and all of this many rows).
    pub max_rows: u64,
}

/// A numerical failure of a run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NumericalError {
    /// A non-finite value appeared.
    #[error("a non-finite {what} appeared at step {step} (t = {time:e} s)")]
    NonFinite {
        /// What quantity.
        what: &'static str,
        /// Step.
        step: u64,
        /// Time.
        time: f64,
    },
    /// The energy residual ran away.
    #[error(
        "the energy balance residual reached {ratio:.3} of the largest energy term at step {step} (t = {time:e} s): the integration is unstable"
    )]
    Runaway {
        /// Ratio.
        ratio: f64,
        /// Step.
        step: u64,
        /// Time.
        time: f64,
    },
}

/// The bookkeeping of a run between steps (what a checkpoint holds besides the solver).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunState {
    /// The responses so far.
    pub r: Responses,
    /// Largest energy term so far.
    pub largest: f64,
    /// Largest |residual| so far.
    pub residual_max: f64,
    /// Whether a bar has reached its peak.
    pub first_damage: bool,
    /// Whether the failure criterion was met at the last step.
    pub failed: bool,
    /// Steps between history rows now.
    pub sample_every: u64,
    /// History rows kept so far.
    pub rows: u64,
}

impl RunState {
    /// The state at the start of a run.
    pub fn new(sampling: Sampling) -> Self {
        RunState {
            r: Responses::default(),
            largest: 0.0,
            residual_max: 0.0,
            first_damage: false,
            failed: false,
            sample_every: sampling.every.max(1),
            rows: 0,
        }
    }
}

/// Runs a test from the start, sampled as `sampling` says (the first row is at `t = 0`, and
/// the last step is always sampled); `keep_going` is polled before every step and may stop
/// the run (interrupted).
pub fn run(
    solver: &mut Solver,
    test: &Experiment,
    stop: &StopRule,
    sampling: Sampling,
    mut keep_going: impl FnMut(&Solver) -> bool,
    observe: impl FnMut(Event<'_>),
) -> Result<(Responses, StopReason), Box<(NumericalError, Responses)>> {
    let mut state = RunState::new(sampling);
    run_from(
        solver,
        test,
        stop,
        sampling,
        &mut state,
        |s, _| keep_going(s),
        observe,
    )
}

/// What a run loop steps: a [`Solver`] of a whole lattice, or one part of a lattice whose
/// reports are the whole's ([`crate::part::Distributed`]).
pub trait Stepping {
    /// Takes one step; with `sample` the report carries the bar sums at `t_n`.
    fn step(&mut self, sample: bool) -> StepReport;
    /// Steps taken.
    fn steps(&self) -> u64;
    /// `t_n` \[s\].
    fn time(&self) -> f64;
    /// The test's extra history columns ([`Experiment::column_values`]) of the last step,
    /// whose report is `report` (the positions its forces were computed on).
    fn column_values(&mut self, test: &Experiment, report: &StepReport) -> Vec<f64>;
}

impl Stepping for Solver {
    fn step(&mut self, sample: bool) -> StepReport {
        Solver::step(self, sample)
    }
    fn steps(&self) -> u64 {
        Solver::steps(self)
    }
    fn time(&self) -> f64 {
        Solver::time(self)
    }
    fn column_values(&mut self, test: &Experiment, report: &StepReport) -> Vec<f64> {
        test.column_values(report, self.previous_positions(), &self.model().positions)
    }
}

/// What a run loop reports to: polled before every step, told of every history row.
pub trait Monitor<S: ?Sized = Solver> {
    /// Polled before every step with the solver and the run state (a checkpoint taken here
    /// resumes exactly); `false` stops the run (interrupted).
    fn keep_going(&mut self, solver: &mut S, state: &RunState) -> bool;
    /// A history row, or a thinning of the rows.
    fn event(&mut self, event: Event<'_>);
    /// The bars that reached their peak or broke in the step from `t_n` (step `step`, time
    /// `time`), in bar order; `solver` is after the step (the bars' new states).
    fn bar_events(&mut self, _step: u64, _time: f64, _events: &[BarEvent], _solver: &S) {}
}

struct Closures<K, O>(K, O);

impl<K: FnMut(&Solver, &RunState) -> bool, O: FnMut(Event<'_>)> Monitor for Closures<K, O> {
    fn keep_going(&mut self, solver: &mut Solver, state: &RunState) -> bool {
        (self.0)(solver, state)
    }
    fn event(&mut self, event: Event<'_>) {
        (self.1)(event)
    }
}

/// Runs (or continues) a test from `state`; `keep_going` sees the solver and the run state
/// before every step: a checkpoint taken there resumes exactly.
pub fn run_from(
    solver: &mut Solver,
    test: &Experiment,
    stop: &StopRule,
    sampling: Sampling,
    state: &mut RunState,
    keep_going: impl FnMut(&Solver, &RunState) -> bool,
    observe: impl FnMut(Event<'_>),
) -> Result<(Responses, StopReason), Box<(NumericalError, Responses)>> {
    run_monitored(
        solver,
        test,
        stop,
        sampling,
        state,
        &mut Closures(keep_going, observe),
    )
}

/// Runs (or continues) a test from `state`, reporting to `monitor`; `state` holds the run's
/// bookkeeping after its last step when it returns.
pub fn run_monitored<S: Stepping>(
    solver: &mut S,
    test: &Experiment,
    stop: &StopRule,
    sampling: Sampling,
    state: &mut RunState,
    monitor: &mut impl Monitor<S>,
) -> Result<(Responses, StopReason), Box<(NumericalError, Responses)>> {
    let max_rows = sampling.max_rows.max(2);
    let RunState {
        mut r,
        mut largest,
        mut residual_max,
        mut first_damage,
        mut failed,
        mut sample_every,
        mut rows,
    } = *state;
    loop {
        let n = solver.steps();
        let t = solver.time();
        let strain = test.strain(t);
        *state = RunState {
            r,
            largest,
            residual_max,
            first_damage,
            failed,
            sample_every,
            rows,
        };
        let reason = if failed {
            Some(StopReason::Failed)
        } else if !monitor.keep_going(solver, state) {
            Some(StopReason::Interrupted)
        } else if stop.end_time.is_some_and(|e| t >= e * (1.0 - 1e-12)) {
            Some(StopReason::EndTime)
        } else if stop.end_strain.is_some_and(|e| strain >= e * (1.0 - 1e-12)) {
            Some(StopReason::EndStrain)
        } else {
            None
        };
        let sample = n.is_multiple_of(sample_every) || reason.is_some();
        let report = solver.step(sample);
        if !report.events.is_empty() {
            monitor.bar_events(n, t, &report.events, solver);
        }
        let load = test.load(&report);
        let stress = load / test.stress_divisor;
        r.steps = solver.steps();
        if !stress.is_finite() || !report.kinetic.is_finite() {
            let what = if stress.is_finite() {
                "kinetic energy"
            } else {
                "stress"
            };
            *state = RunState {
                r,
                largest,
                residual_max,
                first_damage,
                failed,
                sample_every,
                rows,
            };
            return Err(Box::new((
                NonFinite {
                    what,
                    step: n,
                    time: t,
                },
                r,
            )));
        }
        if !first_damage && report.newly_damaged > 0 {
            first_damage = true;
            r.stress_first_damage = stress;
        }
        if stress > r.peak_stress {
            r.peak_stress = stress;
            r.strain_at_peak = strain;
            r.peak_load = load;
            r.displacement_at_peak = test.displacement(t);
            r.kinetic_ratio_at_peak = if report.work > 0.0 {
                report.kinetic / report.work
            } else {
                0.0
            };
        }
        r.energy_kinetic_max = r.energy_kinetic_max.max(report.kinetic);
        if let Some(bars) = report.bars {
            let e = Solver::energies(&report, &bars);
            largest = largest.max(e.largest());
            residual_max = residual_max.max(e.residual().abs());
            r.energy_residual_max = if largest > 0.0 {
                residual_max / largest
            } else {
                0.0
            };
            r.energy_elastic_max = r.energy_elastic_max.max(e.elastic);
            r.energy_fracture_max = r.energy_fracture_max.max(e.fracture);
            r.energy_fracture_final = e.fracture;
            r.damaged_bars = bars.damaged;
            r.broken_bars = bars.broken;
            r.strain_at_end = strain;
            let extra = if test.extra_columns {
                solver.column_values(test, &report)
            } else {
                Vec::new()
            };
            let s = Sample {
                step: n,
                time: t,
                strain,
                stress,
                energies: e,
                bars,
                extra,
            };
            monitor.event(Event::Sample(&s));
            rows += 1;
            if rows >= max_rows && reason.is_none() {
                sample_every *= 2;
                rows = rows.div_ceil(2);
                monitor.event(Event::Decimate(sample_every));
            }
            // A residual above half the largest energy term, once energies are meaningful,
            // means the integration has blown up.
            if n >= 2 && r.energy_residual_max > 0.5 {
                let ratio = r.energy_residual_max;
                *state = RunState {
                    r,
                    largest,
                    residual_max,
                    first_damage,
                    failed,
                    sample_every,
                    rows,
                };
                return Err(Box::new((
                    Runaway {
                        ratio,
                        step: n,
                        time: t,
                    },
                    r,
                )));
            }
        }
        if let Some(reason) = reason {
            *state = RunState {
                r,
                largest,
                residual_max,
                first_damage,
                failed,
                sample_every,
                rows,
            };
            return Ok((r, reason));
        }
        // Failed: some bar has reached its peak and the load has fallen below the fraction
        // of the peak; the next step is sampled and ends the run.
        failed = stop.at_failure && first_damage && stress < stop.failure_fraction * r.peak_stress;
    }
}
