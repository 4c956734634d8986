//! The final state of a run in other programs' formats: a LAMMPS data file (`atom_style
//! bond`), which OVITO and LAMMPS read.
//!
//! The state is read from the run directory's `final.vtu` (positions of the last step, bars,
//! their family and whether they are broken: exactly the state of the last row of
//! `history.csv`), checked against `summary.json` (written at the end of a run, so present
//! only once it has finished), and the nodes' masses come from the case (`case.toml`,
//! prepared again, whose lattice must be that of `final.vtu`).
//! The checkpoint is not used: a run that ends by the failure of the specimen writes none at
//! its end, so it may hold an earlier state or be absent.

use crate::output::read_vtu;
use ldem_case::Error;
use ldem_core::lattice::Family;
use std::fmt::Write as _;
use std::path::Path;

/// The final state of a run: what an export writes.
#[derive(Debug, Clone, PartialEq)]
pub struct FinalState {
    /// The case's name.
    pub name: String,
    /// Steps of the run and the time reached \[s\] (from `summary.json`).
    pub steps: u64,
    pub time: f64,
    /// Node positions at the last step \[m\].
    pub positions: Vec<[f64; 3]>,
    /// Lumped node masses \[kg\].
    pub masses: Vec<f64>,
    /// Bar ends (node indices), family and broken flag, per bar.
    pub ends: Vec<[u32; 2]>,
    pub family: Vec<Family>,
    pub broken: Vec<bool>,
    /// The module side \[m\].
    pub module_size: f64,
}

fn family_of(v: i32) -> Option<Family> {
    Family::ALL.into_iter().find(|&f| f as i32 == v)
}

impl FinalState {
    /// Reads the final state of the run in `dir`. A directory without a finished run (no
    /// `summary.json`), a run without `final.vtu` (`output.vtk = false`) or files that do not
    /// agree are input/output errors naming the file and what is missing.
    pub fn read(dir: &Path) -> Result<FinalState, Error> {
        if !dir.is_dir() {
            return Err(Error::io(dir, "is not a run directory"));
        }
        let summary_path = dir.join("summary.json");
        if !summary_path.is_file() {
            let status = std::fs::read_to_string(dir.join("status.json")).ok();
            let why = match status {
                Some(s) => format!(
                    "is missing: the run has not finished (status.json: {})",
                    s.split_whitespace().collect::<Vec<_>>().join(" ")
                ),
                None => "is missing: this is not the directory of a finished ldem run".into(),
            };
            return Err(Error::io(&summary_path, why));
        }
        let summary: serde_json::Value = std::fs::read_to_string(&summary_path)
            .map_err(|e| Error::io(&summary_path, e))
            .and_then(|t| serde_json::from_str(&t).map_err(|e| Error::io(&summary_path, e)))?;
        let case_path = dir.join("case.toml");
        if !case_path.is_file() {
            return Err(Error::io(&case_path, "is missing"));
        }
        let text = std::fs::read_to_string(&case_path).map_err(|e| Error::io(&case_path, e))?;
        let case = ldem_case::Case::parse(&text, &case_path.display().to_string(), &[])?;
        let vtu_path = dir.join("final.vtu");
        if !vtu_path.is_file() {
            return Err(Error::io(
                &vtu_path,
                if !case.output.vtk {
                    "is missing: the case has output.vtk = false (run it again without that)"
                } else if case.output.vtk_pieces {
                    "is missing: the final state is in pieces (final.pvtu, output.vtk_pieces = true; run it again without that)"
                } else {
                    "is missing"
                },
            ));
        }
        let bytes = std::fs::read(&vtu_path).map_err(|e| Error::io(&vtu_path, e))?;
        let bad = |e: String| Error::io(&vtu_path, e);
        let vtu = read_vtu(&bytes).map_err(bad)?;
        let number = |k: &str| summary.get(k).and_then(serde_json::Value::as_u64);
        if number("nodes") != Some(vtu.points as u64) || number("bars") != Some(vtu.cells as u64) {
            return Err(Error::io(
                &vtu_path,
                format!(
                    "has {} nodes and {} bars, summary.json says {:?} and {:?}",
                    vtu.points,
                    vtu.cells,
                    number("nodes"),
                    number("bars")
                ),
            ));
        }
        let p = vtu.f64s("Points").map_err(bad)?;
        let conn = vtu.i64s("connectivity").map_err(bad)?;
        let fam = vtu.i32s("family").map_err(bad)?;
        let broken = vtu.i32s("broken").map_err(bad)?;
        let (nn, nb) = (vtu.points, vtu.cells);
        if p.len() != 3 * nn || conn.len() != 2 * nb || fam.len() != nb || broken.len() != nb {
            return Err(bad(
                "array lengths differ from the numbers of points and cells".into(),
            ));
        }
        let positions: Vec<[f64; 3]> = p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let ends: Vec<[u32; 2]> = conn
            .chunks_exact(2)
            .map(|c| {
                let ok = |v: i64| u32::try_from(v).ok().filter(|&i| (i as usize) < nn);
                Some([ok(c[0])?, ok(c[1])?])
            })
            .collect::<Option<_>>()
            .ok_or_else(|| bad("a cell names a point that does not exist".into()))?;
        let family: Vec<Family> = fam
            .iter()
            .map(|&f| family_of(f))
            .collect::<Option<_>>()
            .ok_or_else(|| bad("a bar family is not 0, 1 or 2".into()))?;
        let prepared = ldem_case::prepare(&case)?;
        let m = &prepared.model;
        if m.node_count() != nn || m.ends != ends {
            return Err(Error::io(
                &vtu_path,
                "its lattice is not that of case.toml (edited after the run?)",
            ));
        }
        Ok(FinalState {
            name: case.name.clone(),
            steps: number("steps").unwrap_or(0),
            time: summary
                .get("time_end")
                .and_then(serde_json::Value::as_f64)
                .unwrap_or(f64::NAN),
            positions,
            masses: m.mass.clone(),
            ends,
            family,
            broken: broken.iter().map(|&b| b != 0).collect(),
            module_size: case.geometry.module_size,
        })
    }
}

/// The atom types of [`lammps_data`]: one per distinct nodal mass, in increasing mass (masses
/// within a relative 1e-12 of each other are one type). Returns each node's type (1-based)
/// and each type's mass.
pub fn mass_types(masses: &[f64]) -> (Vec<usize>, Vec<f64>) {
    let mut sorted: Vec<f64> = masses.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mut types: Vec<f64> = Vec::new();
    for m in sorted {
        if types
            .last()
            .is_none_or(|&t| (m - t).abs() > 1e-12 * t.abs())
        {
            types.push(m);
        }
    }
    let of = masses
        .iter()
        .map(|&m| {
            1 + types
                .iter()
                .position(|&t| (m - t).abs() <= 1e-12 * t.abs())
                .unwrap_or(0)
        })
        .collect();
    (of, types)
}

/// Fragments: the connected parts of the lattice through its unbroken bars, numbered from 1
/// in the order of their lowest node.
pub fn fragments(nodes: usize, ends: &[[u32; 2]], broken: &[bool]) -> Vec<usize> {
    let mut parent: Vec<usize> = (0..nodes).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for (e, &b) in ends.iter().zip(broken) {
        if !b {
            let (a, c) = (
                root(&mut parent, e[0] as usize),
                root(&mut parent, e[1] as usize),
            );
            parent[a.max(c)] = a.min(c);
        }
    }
    let mut id = vec![0usize; nodes];
    let mut next = 0;
    for i in 0..nodes {
        let r = root(&mut parent, i);
        if r == i {
            next += 1;
            id[i] = next;
        } else {
            id[i] = id[r];
        }
    }
    id
}

/// The final state as a LAMMPS data file, `atom_style bond`:
/// - one atom per node, `id mol type x y z`: `id` the node index + 1; `mol` the fragment
///   (the connected part of the lattice through unbroken bars, see [`fragments`]), so that
///   coloring by molecule shows the pieces the specimen broke into; `type` one per distinct
///   nodal mass ([`mass_types`]), each type's mass in the `Masses` section \[kg\]; positions
///   those of the last step \[m\], in Rust's shortest round-trip form (read back exactly);
/// - one bond per unbroken bar (broken bars carry no force and are left out), `id type atom1
///   atom2`, its type the bar family: 1 corner-lattice normal, 2 centre-lattice normal,
///   3 diagonal;
/// - the box: the nodes' bounding box, widened by half a module on each side.
pub fn lammps_data(s: &FinalState) -> String {
    let nn = s.positions.len();
    let (types, masses) = mass_types(&s.masses);
    let mol = fragments(nn, &s.ends, &s.broken);
    let bonds: Vec<usize> = (0..s.ends.len()).filter(|&b| !s.broken[b]).collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "LAMMPS data file: ldem final state of {}, step {} (t = {:e} s); SI units; bond types 1 corner-normal, 2 centre-normal, 3 diagonal; broken bars left out",
        s.name.replace(['\n', '\r'], " "),
        s.steps.saturating_sub(1),
        s.time
    );
    let _ = writeln!(out, "\n{nn} atoms\n{} bonds\n", bonds.len());
    let _ = writeln!(out, "{} atom types\n3 bond types\n", masses.len());
    let pad = 0.5 * s.module_size;
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let lo = s
            .positions
            .iter()
            .map(|p| p[k])
            .fold(f64::INFINITY, f64::min);
        let hi = s
            .positions
            .iter()
            .map(|p| p[k])
            .fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if nn == 0 { (0.0, 0.0) } else { (lo, hi) };
        let _ = writeln!(out, "{:e} {:e} {axis}lo {axis}hi", lo - pad, hi + pad);
    }
    out.push_str("\nMasses\n\n");
    for (t, m) in masses.iter().enumerate() {
        let _ = writeln!(out, "{} {m:e}", t + 1);
    }
    out.push_str("\nAtoms # bond\n\n");
    for (i, p) in s.positions.iter().enumerate() {
        let _ = writeln!(
            out,
            "{} {} {} {:e} {:e} {:e}",
            i + 1,
            mol[i],
            types[i],
            p[0],
            p[1],
            p[2]
        );
    }
    if !bonds.is_empty() {
        out.push_str("\nBonds\n\n");
        for (k, &b) in bonds.iter().enumerate() {
            let [i, j] = s.ends[b];
            let _ = writeln!(
                out,
                "{} {} {} {}",
                k + 1,
                s.family[b] as usize + 1,
                i + 1,
                j + 1
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fragments_follow_unbroken_bars() {
        // 0-1-2 and 3-4, bar 1-2 broken: three pieces.
        let ends = [[0, 1], [1, 2], [3, 4]];
        assert_eq!(
            fragments(5, &ends, &[false, true, false]),
            vec![1, 1, 2, 3, 3]
        );
        assert_eq!(
            fragments(5, &ends, &[false, false, false]),
            vec![1, 1, 1, 2, 2]
        );
    }

    #[test]
    fn mass_types_group_equal_masses() {
        let (of, m) = mass_types(&[2.0, 1.0, 2.0 * (1.0 + 1e-15), 0.5]);
        assert_eq!(of, vec![3, 2, 3, 1]);
        assert_eq!(m, vec![0.5, 1.0, 2.0]);
    }
}
