//! The specimen of a case: the shape of the body (`[geometry]`: box, cylinder, dog-bone, a
//! voxel file; notches and holes) and the test (`[test]`: tension, three-point bending,
//! compression, Brazilian splitting, custom node sets). Keys, units and defaults are in the
//! README's case-file reference.

use crate::case::Case;
use crate::error::Error;
use ldem_core::body::{Axis, Body, Hole, Notch, Shape};
use ldem_core::experiment::{Experiment, Gauge, Lateral, NodeSet};
use ldem_core::lattice::Lattice;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ShapeChoice {
    #[default]
    Box,
    Cylinder,
    DogBone,
    Voxels,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AxisChoice {
    X,
    Y,
    Z,
}

impl AxisChoice {
    pub fn axis(self) -> Axis {
        match self {
            AxisChoice::X => Axis::X,
            AxisChoice::Y => Axis::Y,
            AxisChoice::Z => Axis::Z,
        }
    }
}

/// A face of the bounding box.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FaceChoice {
    #[serde(rename = "-x")]
    MinusX,
    #[serde(rename = "+x")]
    PlusX,
    #[serde(rename = "-y")]
    MinusY,
    #[serde(rename = "+y")]
    PlusY,
    #[serde(rename = "-z")]
    MinusZ,
    #[serde(rename = "+z")]
    PlusZ,
}

impl FaceChoice {
    /// The axis normal to the face and whether it is the high one.
    pub fn axis_side(self) -> (Axis, bool) {
        match self {
            FaceChoice::MinusX => (Axis::X, false),
            FaceChoice::PlusX => (Axis::X, true),
            FaceChoice::MinusY => (Axis::Y, false),
            FaceChoice::PlusY => (Axis::Y, true),
            FaceChoice::MinusZ => (Axis::Z, false),
            FaceChoice::PlusZ => (Axis::Z, true),
        }
    }
}

fn default_normal() -> AxisChoice {
    AxisChoice::X
}
fn default_from() -> FaceChoice {
    FaceChoice::MinusZ
}

/// `[[geometry.notch]]`: a thin planar slot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NotchSpec {
    /// The axis normal to the notch plane (default x).
    #[serde(default = "default_normal")]
    pub normal: AxisChoice,
    /// The plane's position along the normal \[m\] (default: the module centre nearest the
    /// middle of the body).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub position: Option<f64>,
    /// The face it runs in from (default "-z", the bottom).
    #[serde(default = "default_from")]
    pub from: FaceChoice,
    /// Depth \[m\].
    pub depth: f64,
    /// Width along the normal \[m\] (default: one module).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub width: Option<f64>,
    /// Extent along the third axis `[lo, hi]` \[m\] (default: the whole body).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub extent: Option<[f64; 2]>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HoleShape {
    Sphere,
    Cylinder,
}

/// `[[geometry.hole]]`: a sphere or a cylinder removed from the body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoleSpec {
    pub shape: HoleShape,
    /// Centre (a point of the axis for a cylinder) \[m\].
    pub centre: [f64; 3],
    /// Radius \[m\].
    pub radius: f64,
    /// Axis of a cylinder (default y).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub axis: Option<AxisChoice>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TestKindChoice {
    #[default]
    Tension,
    ThreePointBending,
    FourPointBending,
    Compression,
    Brazilian,
    Custom,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PlatenChoice {
    #[default]
    Frictionless,
    Fixed,
}

/// Velocities per axis of a node set \[m/s\]; an axis not given is free, 0 holds it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AxisVelocities {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub x: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub y: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub z: Option<f64>,
}

fn yes() -> bool {
    true
}

/// `[[test.node_set]]`: the nodes in a box region or on a face of the bounding box, and their
/// prescribed velocities.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSetSpec {
    pub name: String,
    /// The nodes on this face of the body's bounding box.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub face: Option<FaceChoice>,
    /// Lower corner of a box region \[m\] (default: no bound).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub min: Option<[f64; 3]>,
    /// Upper corner of a box region \[m\] (default: no bound).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub max: Option<[f64; 3]>,
    /// Velocities \[m/s\]: `{ x = 0.0, z = -1e-3 }`; axes not given are free.
    #[serde(default)]
    pub velocity: AxisVelocities,
    /// Report its reactions in the history (default true).
    #[serde(default = "yes")]
    pub report: bool,
}

/// `[test]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TestSpec {
    pub kind: TestKindChoice,
    /// Three-point bending: distance between the supports \[m\] (default 2.5 depth).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub span: Option<f64>,
    /// Three-point bending: width of the loaded zone at mid-span \[m\] (default one module).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load_width: Option<f64>,
    /// Three-point bending: gauge length of the CMOD \[m\] (default 0.4 depth).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cmod_gauge: Option<f64>,
    /// Four-point bending: distance between the two load lines \[m\] (default span / 3).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load_span: Option<f64>,
    /// Compression: "frictionless" or "fixed" platens.
    pub platen: PlatenChoice,
    /// Brazilian: width of the loading strips \[m\] (default D / 12).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub strip_width: Option<f64>,
    /// Custom: the node sets.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub node_set: Vec<NodeSetSpec>,
    /// Custom: the node set whose reaction is the load.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load_set: Option<String>,
    /// Custom: the axis of the load (default: the load set's first moving axis).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load_axis: Option<AxisChoice>,
    /// Custom: the area of the nominal stress `load / area` \[m^2\] (default: the section of
    /// the bounding box normal to the load axis).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub area: Option<f64>,
    /// Custom: the characteristic size `D` \[m\] (default: the bounding box's extent along the
    /// load axis); the nominal strain is `displacement / D`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub characteristic_size: Option<f64>,
}

fn case_error(key: &str, value: impl std::fmt::Display, what: impl std::fmt::Display) -> String {
    format!("{key} = {value}: {what}")
}

/// Checks of the specimen keys that need no lattice (called by `Case::validate`).
pub fn validate(case: &Case, errs: &mut Vec<String>) {
    let g = &case.geometry;
    let l = g.module_size;
    let dims = g.modules.map(|n| n as f64 * l);
    let mut positive = |key: &str, v: Option<f64>| {
        if let Some(v) = v
            && !(v.is_finite() && v > 0.0)
        {
            errs.push(case_error(key, v, "must be a positive length [m]"));
        }
    };
    positive("geometry.diameter", g.diameter);
    positive("geometry.neck_width", g.neck_width);
    positive("geometry.flank_radius", g.flank_radius);
    positive("test.span", case.test.span);
    positive("test.load_width", case.test.load_width);
    positive("test.cmod_gauge", case.test.cmod_gauge);
    positive("test.load_span", case.test.load_span);
    positive("test.strip_width", case.test.strip_width);
    positive("test.area", case.test.area);
    positive("test.characteristic_size", case.test.characteristic_size);
    if let Some(s) = g.size {
        for (a, v) in s.iter().enumerate() {
            if !(v.is_finite() && *v > 0.0) {
                errs.push(case_error(
                    "geometry.size",
                    format!("{s:?}"),
                    format!(
                        "the {} length must be a positive length [m]",
                        ["x", "y", "z"][a]
                    ),
                ));
            }
        }
    }
    match g.shape {
        ShapeChoice::Cylinder => {
            let a = g.axis.unwrap_or(AxisChoice::X).axis().index();
            let across = dims[(a + 1) % 3].min(dims[(a + 2) % 3]);
            if let Some(d) = g.diameter
                && d > across * (1.0 + 1e-9)
            {
                errs.push(case_error(
                    "geometry.diameter",
                    d,
                    format!(
                        "larger than the box across the axis ({across} m): at most {across} m, or more modules"
                    ),
                ));
            }
        }
        ShapeChoice::DogBone => {
            let (neck, radius) = dog_bone_params(case);
            if neck >= dims[2] {
                errs.push(case_error(
                    "geometry.neck_width",
                    neck,
                    format!(
                        "must be less than the end width {} m (the z extent)",
                        dims[2]
                    ),
                ));
            }
            let half_flank = radius;
            if 2.0 * half_flank > dims[0] * (1.0 + 1e-9) && neck < dims[2] {
                // The flanks must fit: they reach the end width within |x - xc| <
                // sqrt(R^2 - (R - (W - neck)/2)^2) <= R.
                let reach =
                    (radius * radius - (radius - 0.5 * (dims[2] - neck)).max(0.0).powi(2)).sqrt();
                if 2.0 * reach > dims[0] {
                    errs.push(case_error(
                        "geometry.flank_radius",
                        radius,
                        format!(
                            "the flanks are {} m long, longer than the body ({} m): a smaller radius or a longer body",
                            2.0 * reach,
                            dims[0]
                        ),
                    ));
                }
            }
            if radius < 0.5 * (dims[2] - neck) {
                errs.push(case_error(
                    "geometry.flank_radius",
                    radius,
                    format!(
                        "must be at least half the narrowing (end width - neck width) / 2 = {} m",
                        0.5 * (dims[2] - neck)
                    ),
                ));
            }
        }
        ShapeChoice::Voxels if g.voxels.is_none() => {
            errs.push(
                "geometry.shape = \"voxels\": give geometry.voxels = \"FILE.npy\" (a 3-D array of u8 or bool, one value per module, non-zero = material)".into(),
            );
        }
        _ => {}
    }
    if g.voxels.is_some() && g.shape != ShapeChoice::Voxels {
        errs.push(
            "geometry.voxels is set but geometry.shape is not \"voxels\": set geometry.shape = \"voxels\", or remove geometry.voxels".into(),
        );
    }
    for (n, notch) in g.notch.iter().enumerate() {
        let key = format!("geometry.notch[{n}]");
        let (f, _) = notch.from.axis_side();
        if notch.normal.axis() == f {
            errs.push(format!(
                "{key}: normal = \"{}\" and from = \"{:?}\": the notch must run in from a face parallel to its normal (e.g. normal \"x\", from \"-z\")",
                notch.normal.axis().name(),
                notch.from
            ));
            continue;
        }
        if !(notch.depth.is_finite() && notch.depth > 0.0) {
            errs.push(case_error(
                &format!("{key}.depth"),
                notch.depth,
                "must be a positive length [m]",
            ));
        } else if notch.depth >= dims[f.index()] {
            errs.push(case_error(
                &format!("{key}.depth"),
                notch.depth,
                format!(
                    "deeper than the body ({} m along {}): it would cut the body in two; at most {} m",
                    dims[f.index()],
                    f.name(),
                    dims[f.index()] - l
                ),
            ));
        }
        let nrm = notch.normal.axis().index();
        if let Some(p) = notch.position
            && !(p.is_finite() && p > 0.0 && p < dims[nrm])
        {
            errs.push(case_error(
                &format!("{key}.position"),
                p,
                format!("must lie inside the body, in (0, {}) m", dims[nrm]),
            ));
        }
        if let Some(w) = notch.width
            && !(w.is_finite() && w > 0.0)
        {
            errs.push(case_error(
                &format!("{key}.width"),
                w,
                "must be a positive length [m] (default: one module)",
            ));
        }
    }
    for (n, h) in g.hole.iter().enumerate() {
        if !(h.radius.is_finite() && h.radius > 0.0) {
            errs.push(case_error(
                &format!("geometry.hole[{n}].radius"),
                h.radius,
                "must be a positive length [m]",
            ));
        }
        if h.centre.iter().any(|c| !c.is_finite()) {
            errs.push(case_error(
                &format!("geometry.hole[{n}].centre"),
                format!("{:?}", h.centre),
                "must be finite coordinates [m]",
            ));
        }
    }
    let t = &case.test;
    if t.kind == TestKindChoice::Custom {
        if t.node_set.is_empty() {
            errs.push(
                "test.kind = \"custom\": give at least one [[test.node_set]] with a velocity, and test.load_set".into(),
            );
        }
        for (n, s) in t.node_set.iter().enumerate() {
            for v in [s.velocity.x, s.velocity.y, s.velocity.z]
                .into_iter()
                .flatten()
            {
                if !v.is_finite() {
                    errs.push(case_error(
                        &format!("test.node_set[{n}].velocity"),
                        v,
                        "must be finite [m/s]",
                    ));
                }
            }
            if s.face.is_some() && (s.min.is_some() || s.max.is_some()) {
                errs.push(format!(
                    "test.node_set[{n}] ({}): give a face or a box (min, max), not both",
                    s.name
                ));
            }
        }
        match &t.load_set {
            None => errs.push(
                "test.load_set: a custom test needs the name of the node set whose reaction is the load".into(),
            ),
            Some(name) if !t.node_set.iter().any(|s| &s.name == name) => errs.push(format!(
                "test.load_set = \"{name}\": no [[test.node_set]] has that name (there are: {})",
                t.node_set
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
            _ => {}
        }
    } else if !t.node_set.is_empty() {
        errs.push(format!(
            "test.node_set is given but test.kind = \"{}\": node sets are for test.kind = \"custom\"",
            kind_name(t.kind)
        ));
    }
    if t.kind == TestKindChoice::Brazilian
        && !(g.shape == ShapeChoice::Cylinder && g.axis == Some(AxisChoice::Y))
    {
        errs.push(
            "test.kind = \"brazilian\": the body must be a disc with its axis along y (geometry.shape = \"cylinder\", geometry.axis = \"y\")".into(),
        );
    }
}

/// The name of a test kind as in case files.
pub fn kind_name(k: TestKindChoice) -> &'static str {
    match k {
        TestKindChoice::Tension => "tension",
        TestKindChoice::ThreePointBending => "three-point-bending",
        TestKindChoice::FourPointBending => "four-point-bending",
        TestKindChoice::Compression => "compression",
        TestKindChoice::Brazilian => "brazilian",
        TestKindChoice::Custom => "custom",
    }
}

/// Dog-bone neck width and flank radius, with the defaults of van Vliet and van Mier's series
/// (neck 0.6 W, radius 0.725 W, W the end width).
fn dog_bone_params(case: &Case) -> (f64, f64) {
    let w = case.geometry.modules[2] as f64 * case.geometry.module_size;
    (
        case.geometry.neck_width.unwrap_or(0.6 * w),
        case.geometry.flank_radius.unwrap_or(0.725 * w),
    )
}

/// The default position of a notch along its normal: the module centre nearest the middle of
/// the body (the middle itself for an odd module count; half a module past it for an even
/// one), so that a notch of one module's width is one layer of modules.
pub fn default_notch_position(modules: usize, l: f64) -> f64 {
    ((modules / 2) as f64 + 0.5) * l
}

/// Module counts for `geometry.size`: each length over the module size, rounded (at least 1).
pub fn modules_for_size(size: [f64; 3], module_size: f64) -> [u64; 3] {
    size.map(|s| (s / module_size).round().max(1.0) as u64)
}

/// Warnings of the specimen keys.
pub fn warnings(case: &Case) -> Vec<String> {
    let g = &case.geometry;
    let mut w = Vec::new();
    if let Some(s) = g.size {
        let got = g.modules.map(|n| n as f64 * g.module_size);
        if (0..3).any(|a| (got[a] - s[a]).abs() > 1e-9 * s[a]) {
            w.push(format!(
                "geometry.size = {s:?} m is not a whole number of modules of {} m: the body is {got:?} m ({:?} modules)",
                g.module_size, g.modules
            ));
        }
    }
    for (n, notch) in g.notch.iter().enumerate() {
        let Some(p) = notch.position else { continue };
        let frac = p / g.module_size;
        if (frac - frac.floor() - 0.5).abs() > 1e-6 && notch.width.is_none() {
            w.push(format!(
                "geometry.notch[{n}].position = {p} m lies on a module face, not a module centre: a notch of one module's width takes the two layers of modules beside the face (put it at a module centre along {}, (i + 1/2) x {} m)",
                notch.normal.axis().name(),
                g.module_size
            ));
        }
    }
    w
}

/// Reads a voxel file (`.npy`, a 3-D array of u8 or bool in C or Fortran order): its shape and
/// one flag per module in C order.
pub fn read_voxels(path: &Path) -> Result<([u64; 3], Vec<bool>), Error> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad =
        |what: String| Error::Case(format!("geometry.voxels = \"{}\": {what}", path.display()));
    let npy = crate::npy::parse(&bytes).map_err(|e| bad(e.to_string()))?;
    let [nx, ny, nz] = match npy.shape[..] {
        [x, y, z] => [x, y, z],
        _ => {
            return Err(bad(format!(
                "the array has shape {:?}: it must be 3-D, one value per module [nx, ny, nz]",
                npy.shape
            )));
        }
    };
    if nx == 0 || ny == 0 || nz == 0 {
        return Err(bad(format!(
            "the array has shape {:?}: no modules",
            npy.shape
        )));
    }
    let mut flags = vec![false; nx * ny * nz];
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let src = if npy.fortran_order {
                    (k * ny + j) * nx + i
                } else {
                    (i * ny + j) * nz + k
                };
                flags[(i * ny + j) * nz + k] = npy.data[src] != 0;
            }
        }
    }
    Ok(([nx as u64, ny as u64, nz as u64], flags))
}

/// Reads a case's voxel file (if any), sets `geometry.modules` to its shape and makes its path
/// absolute (relative to `base`, the folder of the case file).
pub fn resolve_voxels(case: &mut Case, base: Option<&Path>) -> Result<(), Error> {
    let Some(v) = &case.geometry.voxels else {
        return Ok(());
    };
    let mut p = std::path::PathBuf::from(v);
    if p.is_relative()
        && let Some(b) = base
    {
        p = b.join(p);
    }
    let p = std::fs::canonicalize(&p).map_err(|e| {
        Error::Case(format!(
            "geometry.voxels = \"{v}\": {e} (a path relative to the case file's folder, or absolute)"
        ))
    })?;
    // The header alone gives the modules, so that a body too large for memory is refused by
    // the case's checks before its data are read.
    use std::io::Read;
    let mut head = Vec::new();
    std::fs::File::open(&p)
        .and_then(|f| f.take(1 << 16).read_to_end(&mut head))
        .map_err(|e| Error::io(&p, e))?;
    let (shape, _, _) = crate::npy::parse_header(&head)
        .map_err(|e| Error::Case(format!("geometry.voxels = \"{}\": {e}", p.display())))?;
    let [nx, ny, nz] = match shape[..] {
        [x, y, z] if x > 0 && y > 0 && z > 0 => [x, y, z],
        _ => {
            return Err(Error::Case(format!(
                "geometry.voxels = \"{}\": the array has shape {shape:?}: it must be 3-D with no zero extent, one value per module [nx, ny, nz]",
                p.display()
            )));
        }
    };
    case.geometry.voxels = Some(p.display().to_string());
    case.geometry.modules = [nx as u64, ny as u64, nz as u64];
    Ok(())
}

/// The body of a case.
pub fn body(case: &Case) -> Result<Body, Error> {
    let g = &case.geometry;
    let l = g.module_size;
    let modules = g.modules.map(|n| n as usize);
    let dims = modules.map(|n| n as f64 * l);
    let shape = match g.shape {
        ShapeChoice::Box | ShapeChoice::Voxels => Shape::Box,
        ShapeChoice::Cylinder => {
            let axis = g.axis.unwrap_or(AxisChoice::X).axis();
            let a = axis.index();
            Shape::Cylinder {
                axis,
                diameter: g
                    .diameter
                    .unwrap_or(dims[(a + 1) % 3].min(dims[(a + 2) % 3])),
            }
        }
        ShapeChoice::DogBone => {
            let (neck_width, flank_radius) = dog_bone_params(case);
            Shape::DogBone {
                neck_width,
                flank_radius,
            }
        }
    };
    let notches: Vec<Notch> = g
        .notch
        .iter()
        .map(|n| {
            let (from_axis, from_high) = n.from.axis_side();
            let normal = n.normal.axis();
            let third = 3 - normal.index() - from_axis.index();
            Notch {
                normal,
                position: n
                    .position
                    .unwrap_or(default_notch_position(modules[normal.index()], l)),
                from_axis,
                from_high,
                depth: n.depth,
                width: n.width.unwrap_or(l),
                extent: n.extent.map(|[a, b]| (a, b)).or(Some((0.0, dims[third]))),
            }
        })
        .collect();
    let holes: Vec<Hole> = g
        .hole
        .iter()
        .map(|h| match h.shape {
            HoleShape::Sphere => Hole::Sphere {
                centre: h.centre,
                radius: h.radius,
            },
            HoleShape::Cylinder => Hole::Cylinder {
                axis: h.axis.unwrap_or(AxisChoice::Y).axis(),
                centre: h.centre,
                radius: h.radius,
            },
        })
        .collect();
    let mut body = if g.shape == ShapeChoice::Voxels {
        let path = g.voxels.as_deref().unwrap_or_default();
        let (shape, flags) = read_voxels(Path::new(path))?;
        if shape != g.modules {
            return Err(Error::Case(format!(
                "geometry.voxels = \"{path}\": the array's shape {shape:?} is not geometry.modules = {:?}; leave geometry.modules out with a voxel file",
                g.modules
            )));
        }
        Body::from_mask(modules, l, flags).map_err(|e| Error::Case(format!("geometry: {e}")))?
    } else {
        Body::shaped(modules, l, &shape, &[], &[])
            .map_err(|e| Error::Case(format!("geometry: {e}")))?
    };
    body.cut(&notches, &holes);
    if body.present_count() == 0 {
        return Err(Error::Case(format!(
            "geometry: no module is left of the {:?} modules (shape \"{:?}\", {} notches, {} holes): check the sizes, or for a voxel file that it has non-zero values",
            g.modules,
            g.shape,
            g.notch.len(),
            g.hole.len()
        )));
    }
    Ok(body)
}

fn test_error(e: ldem_core::experiment::TestError) -> Error {
    Error::Case(e.to_string())
}

/// The test of a case on its lattice (selected on the reference positions).
pub fn experiment(case: &Case, lattice: &Lattice, body: &Body) -> Result<Experiment, Error> {
    let t = &case.test;
    let rate = case.loading.strain_rate;
    let ramp = case.loading.ramp_time;
    let (lo, hi) = lattice.bounds();
    let dims = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let l = case.geometry.module_size;
    match t.kind {
        TestKindChoice::Tension => {
            Experiment::tension(lattice, Some(body), rate, ramp, case.lateral()).map_err(test_error)
        }
        TestKindChoice::Compression => Experiment::compression(
            lattice,
            Some(body),
            rate,
            ramp,
            match t.platen {
                PlatenChoice::Frictionless => Lateral::Free,
                PlatenChoice::Fixed => Lateral::Fixed,
            },
        )
        .map_err(test_error),
        TestKindChoice::ThreePointBending => {
            let depth = dims[2];
            let span = t.span.unwrap_or(2.5 * depth);
            Experiment::three_point_bending(
                lattice,
                span,
                t.load_width.unwrap_or(l),
                t.cmod_gauge.unwrap_or(0.4 * depth),
                rate,
                None,
                ramp,
            )
            .map_err(test_error)
        }
        TestKindChoice::FourPointBending => {
            let depth = dims[2];
            let span = t.span.unwrap_or(3.0 * depth);
            Experiment::four_point_bending(
                lattice,
                span,
                t.load_span.unwrap_or(span / 3.0),
                t.load_width.unwrap_or(l),
                t.cmod_gauge.unwrap_or(0.4 * depth),
                rate,
                None,
                ramp,
            )
            .map_err(test_error)
        }
        TestKindChoice::Brazilian => {
            Experiment::brazilian(lattice, t.strip_width.unwrap_or(dims[0] / 12.0), rate, ramp)
                .map_err(test_error)
        }
        TestKindChoice::Custom => custom(case, lattice, dims),
    }
}

fn custom(case: &Case, lattice: &Lattice, dims: [f64; 3]) -> Result<Experiment, Error> {
    let t = &case.test;
    let (lo, hi) = lattice.bounds();
    let tol = 1e-9 * lattice.module_size;
    let mut sets = Vec::new();
    for (n, s) in t.node_set.iter().enumerate() {
        let inside = |p: [f64; 3]| -> bool {
            if let Some(face) = s.face {
                let (a, high) = face.axis_side();
                let a = a.index();
                let v = if high { hi[a] } else { lo[a] };
                return (p[a] - v).abs() <= tol;
            }
            let min = s.min.unwrap_or([f64::NEG_INFINITY; 3]);
            let max = s.max.unwrap_or([f64::INFINITY; 3]);
            (0..3).all(|a| p[a] >= min[a] - tol && p[a] <= max[a] + tol)
        };
        let nodes: Vec<u32> = (0..lattice.node_count() as u32)
            .filter(|&i| inside(lattice.positions[i as usize]))
            .collect();
        if nodes.is_empty() {
            return Err(Error::Case(format!(
                "test.node_set[{n}] ({}): no node of the body lies in it (the body spans {lo:?} to {hi:?} m)",
                s.name
            )));
        }
        let v = &s.velocity;
        sets.push(NodeSet {
            name: s.name.clone(),
            nodes,
            velocity: [v.x, v.y, v.z],
            report: s.report,
        });
    }
    let name = t.load_set.clone().unwrap_or_default();
    let load_set = sets.iter().position(|s| s.name == name).ok_or_else(|| {
        Error::Case(format!(
            "test.load_set = \"{name}\": no node set has that name"
        ))
    })?;
    let axis = match t.load_axis {
        Some(a) => a.axis(),
        None => {
            let v = sets[load_set].velocity;
            let a = (0..3).find(|&a| v[a].is_some_and(|v| v != 0.0)).ok_or_else(|| {
                Error::Case(format!(
                    "test.load_set = \"{name}\": the set does not move (no non-zero velocity): the load is measured on a moving set"
                ))
            })?;
            Axis::from_index(a).unwrap_or(Axis::X)
        }
    };
    let a = axis.index();
    let area = t.area.unwrap_or(dims[(a + 1) % 3] * dims[(a + 2) % 3]);
    let d = t.characteristic_size.unwrap_or(dims[a]);
    Experiment::custom(
        sets,
        load_set,
        axis,
        area,
        d,
        case.loading.ramp_time,
        Vec::<Gauge>::new(),
    )
    .map_err(test_error)
}

/// The load set of a custom test (if the case names one that exists) and the axis of its
/// load: `test.load_axis`, else the set's first moving axis, else x.
fn custom_load(case: &Case) -> (Option<&NodeSetSpec>, usize) {
    let t = &case.test;
    let set = t
        .node_set
        .iter()
        .find(|s| Some(&s.name) == t.load_set.as_ref());
    let moving = set.and_then(|s| {
        let v = [s.velocity.x, s.velocity.y, s.velocity.z];
        (0..3).find(|&a| v[a].is_some_and(|v| v != 0.0))
    });
    let axis = t
        .load_axis
        .map(|a| a.axis().index())
        .or(moving)
        .unwrap_or(0);
    (set, axis)
}

/// The nominal strain rate of a case's test \[1/s\]: `loading.strain_rate`, or for a custom
/// test the load set's speed over the characteristic size.
pub fn nominal_strain_rate(case: &Case) -> f64 {
    if case.test.kind != TestKindChoice::Custom {
        return case.loading.strain_rate;
    }
    let (Some(set), a) = custom_load(case) else {
        return case.loading.strain_rate;
    };
    let v = [set.velocity.x, set.velocity.y, set.velocity.z][a];
    v.map_or(case.loading.strain_rate, |v| {
        v.abs() / characteristic_size(case)
    })
}

/// The characteristic size `D` of a case's specimen \[m\], the size of size-effect studies:
/// the length of a tension bar (the end width of a dog-bone), the depth of a beam, the width
/// (y) of a compression specimen, the diameter of a disc, or `test.characteristic_size` (by
/// default the extent along the load axis) of a custom test.
pub fn characteristic_size(case: &Case) -> f64 {
    let g = &case.geometry;
    let dims = g.modules.map(|n| n as f64 * g.module_size);
    match case.test.kind {
        TestKindChoice::Tension if g.shape == ShapeChoice::DogBone => dims[2],
        TestKindChoice::Tension => dims[0],
        TestKindChoice::ThreePointBending | TestKindChoice::FourPointBending => dims[2],
        TestKindChoice::Compression => dims[1],
        TestKindChoice::Brazilian => dims[0],
        TestKindChoice::Custom => {
            let (_, a) = custom_load(case);
            case.test.characteristic_size.unwrap_or(dims[a])
        }
    }
}

/// The gauge length of a case's test \[m\]: its nominal strain is the driving displacement over
/// this (the length in tension and compression, `S^2 / (6 D)` in bending with the span asked
/// for, the diameter in splitting, the characteristic size of a custom test).
pub fn gauge_length(case: &Case) -> f64 {
    let g = &case.geometry;
    let dims = g.modules.map(|n| n as f64 * g.module_size);
    match case.test.kind {
        TestKindChoice::Tension | TestKindChoice::Compression => dims[0],
        TestKindChoice::ThreePointBending => {
            let s = case.test.span.unwrap_or(2.5 * dims[2]);
            s * s / (6.0 * dims[2])
        }
        TestKindChoice::FourPointBending => {
            let s = case.test.span.unwrap_or(3.0 * dims[2]);
            let a = 0.5 * (s - case.test.load_span.unwrap_or(s / 3.0));
            a * (3.0 * s - 4.0 * a) / (3.0 * dims[2])
        }
        TestKindChoice::Brazilian => dims[0],
        TestKindChoice::Custom => characteristic_size(case),
    }
}

/// The case with every length of its specimen multiplied by `lambda` at the same module size
/// (`modules` are set by the caller): the box's `size`, a cylinder's diameter, a dog-bone's
/// neck and flanks, notches, holes, the test's span, load width, CMOD gauge, strip width, the end
/// displacement, area (by `lambda^2`), characteristic size and node-set regions; the velocities of custom
/// node sets are multiplied by `velocity` (`lambda` keeps the nominal strain rate). Defaults
/// given relative to the specimen (a span of 2.5 D, ...) scale by themselves; a default of
/// one module does not.
pub fn scale_specimen(case: &Case, lambda: f64, velocity: f64) -> Result<Case, Error> {
    if case.geometry.shape == ShapeChoice::Voxels {
        return Err(Error::Usage(
            "a voxel body (geometry.shape = \"voxels\") cannot be scaled: make one voxel file per size and run each".into(),
        ));
    }
    let mut c = case.clone();
    let s = |v: &mut Option<f64>| {
        if let Some(x) = v {
            *x *= lambda;
        }
    };
    let g = &mut c.geometry;
    if let Some(size) = &mut g.size {
        *size = size.map(|v| v * lambda);
    }
    s(&mut g.diameter);
    s(&mut g.neck_width);
    s(&mut g.flank_radius);
    for n in &mut g.notch {
        n.depth *= lambda;
        s(&mut n.position);
        s(&mut n.width);
        if let Some(e) = &mut n.extent {
            *e = e.map(|v| v * lambda);
        }
    }
    for h in &mut g.hole {
        h.centre = h.centre.map(|v| v * lambda);
        h.radius *= lambda;
    }
    s(&mut c.run.end_displacement);
    let t = &mut c.test;
    s(&mut t.span);
    s(&mut t.load_width);
    s(&mut t.cmod_gauge);
    s(&mut t.load_span);
    s(&mut t.strip_width);
    s(&mut t.characteristic_size);
    if let Some(a) = &mut t.area {
        *a *= lambda * lambda;
    }
    for n in &mut t.node_set {
        if let Some(m) = &mut n.min {
            *m = m.map(|v| v * lambda);
        }
        if let Some(m) = &mut n.max {
            *m = m.map(|v| v * lambda);
        }
        for v in [&mut n.velocity.x, &mut n.velocity.y, &mut n.velocity.z]
            .into_iter()
            .flatten()
        {
            *v *= velocity;
        }
    }
    Ok(c)
}

/// The specimen's lengths given in the case, each over `d`, named for the dimensional
/// analysis (`span/d`, `notch1_depth/d`, ...; an area over `d^2`).
pub fn length_ratios(case: &Case, d: f64) -> Vec<(String, f64)> {
    let g = &case.geometry;
    let t = &case.test;
    let mut v = Vec::new();
    let mut one = |name: String, x: Option<f64>| {
        if let Some(x) = x {
            v.push((name, x / d));
        }
    };
    if let Some(s) = g.size {
        for (a, x) in s.iter().enumerate() {
            one(format!("size_{}/d", ["x", "y", "z"][a]), Some(*x));
        }
    }
    one("diameter/d".into(), g.diameter);
    one("neck_width/d".into(), g.neck_width);
    one("flank_radius/d".into(), g.flank_radius);
    for (i, n) in g.notch.iter().enumerate() {
        let k = i + 1;
        one(format!("notch{k}_depth/d"), Some(n.depth));
        one(format!("notch{k}_position/d"), n.position);
        one(format!("notch{k}_width/d"), n.width);
        if let Some([a, b]) = n.extent {
            one(format!("notch{k}_extent_lo/d"), Some(a));
            one(format!("notch{k}_extent_hi/d"), Some(b));
        }
    }
    for (i, h) in g.hole.iter().enumerate() {
        let k = i + 1;
        one(format!("hole{k}_radius/d"), Some(h.radius));
        for (a, c) in h.centre.iter().enumerate() {
            one(format!("hole{k}_centre_{}/d", ["x", "y", "z"][a]), Some(*c));
        }
    }
    one("end_displacement/d".into(), case.run.end_displacement);
    one("span/d".into(), t.span);
    one("load_width/d".into(), t.load_width);
    one("cmod_gauge/d".into(), t.cmod_gauge);
    one("load_span/d".into(), t.load_span);
    one("strip_width/d".into(), t.strip_width);
    one("characteristic_size/d".into(), t.characteristic_size);
    for s in &t.node_set {
        for (corner, c) in [("min", s.min), ("max", s.max)] {
            if let Some(c) = c {
                for (a, x) in c.iter().enumerate() {
                    if x.is_finite() {
                        one(
                            format!("set_{}_{corner}_{}/d", s.name, ["x", "y", "z"][a]),
                            Some(*x),
                        );
                    }
                }
            }
        }
    }
    if let Some(a) = t.area {
        v.push(("area/d^2".into(), a / (d * d)));
    }
    v
}

/// The velocities of custom node sets \[m/s\], named `v_<set>_<axis>`.
pub fn velocities(case: &Case) -> Vec<(String, f64)> {
    let mut v = Vec::new();
    for s in &case.test.node_set {
        for (a, x) in [s.velocity.x, s.velocity.y, s.velocity.z]
            .iter()
            .enumerate()
        {
            if let Some(x) = x {
                v.push((format!("v_{}_{}", s.name, ["x", "y", "z"][a]), *x));
            }
        }
    }
    v
}
