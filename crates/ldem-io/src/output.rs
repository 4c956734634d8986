//! Files of a run directory: `case.toml`, `history.csv`, `summary.json`, `final.vtu`.

use ldem_case::Error;
use ldem_core::solver::Solver;
use ldem_core::tension::Sample;
use std::fmt::Write as _;
use std::path::Path;

/// Columns of `history.csv`, in order.
pub const HISTORY_COLUMNS: [&str; 12] = [
    "time",
    "strain",
    "stress",
    "energy_kinetic",
    "energy_elastic",
    "energy_fracture",
    "energy_damping",
    "work_external",
    "energy_residual",
    "damaged_bars",
    "broken_bars",
    "step",
];

/// The history as CSV text (numbers in Rust's shortest round-trip form): the columns of
/// [`HISTORY_COLUMNS`], then the test's own (`extra`, the names of each row's `extra` values).
pub fn history_csv(rows: &[Sample], extra: &[String]) -> String {
    let mut s = HISTORY_COLUMNS.join(",");
    for name in extra {
        s.push(',');
        s.push_str(name);
    }
    s.push('\n');
    for r in rows {
        let e = &r.energies;
        let _ = write!(
            s,
            "{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{}",
            r.time,
            r.strain,
            r.stress,
            e.kinetic,
            e.elastic,
            e.fracture,
            e.damping,
            e.work,
            e.residual(),
            r.bars.damaged,
            r.bars.broken,
            r.step
        );
        for v in &r.extra {
            let _ = write!(s, ",{v:e}");
        }
        s.push('\n');
    }
    s
}

/// Writes a file atomically: a temporary file in the same folder, flushed, then renamed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    use std::io::Write;
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp"));
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
    f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= c.len() {
                out.push(T[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Numbers that VTK arrays hold, written little-endian.
pub trait LeBytes: Copy {
    /// Appends the value's little-endian bytes.
    fn put(self, out: &mut Vec<u8>);
}
macro_rules! le_bytes {
    ($($t:ty),*) => {$(impl LeBytes for $t {
        fn put(self, out: &mut Vec<u8>) {
            out.extend_from_slice(&self.to_le_bytes());
        }
    })*};
}
le_bytes!(f64, i32, i64, u8);

/// A VTK XML `DataArray` in binary (base64) encoding with a 64-bit header.
fn data_array<T: LeBytes>(name: &str, ty: &str, components: usize, values: &[T]) -> String {
    let n = std::mem::size_of_val(values);
    let mut bytes = Vec::with_capacity(8 + n);
    bytes.extend_from_slice(&(n as u64).to_le_bytes());
    for &v in values {
        v.put(&mut bytes);
    }
    format!(
        "<DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"binary\">{}</DataArray>\n",
        base64(&bytes)
    )
}

/// Size in bytes of a VTU file written by [`vtu`] (base64 of 72 bytes per node and 81 per
/// bar, plus the XML around it).
pub fn vtu_bytes(nodes: usize, bars: usize) -> u64 {
    (nodes as u64 * 72 + bars as u64 * 81).div_ceil(3) * 4 + 2048
}

/// The state of a solver as a VTK XML unstructured grid: points at the current positions,
/// one line cell per bar; per bar `damage`, `strain`, `force`, `broken`, `family` and the
/// bar's parameters `stiffness_ea`, `peak_strain`, `fracture_energy_gf_af` (which carry the
/// random fields); per node
/// `displacement` and `velocity`.
///
/// The state is that of the solver's last step: its positions `x_n` (the positions that step's
/// forces were computed from), the bar states after that step, and the velocities
/// `v_{n+1/2}`: exactly the state of the history row of that step.
pub fn vtu(solver: &Solver) -> String {
    let m = solver.model();
    let nn = m.node_count();
    let nb = m.bar_count();
    let x = solver.previous_positions();
    let strain: Vec<f64> = (0..nb)
        .map(|b| {
            let [i, j] = m.ends[b];
            let l = ldem_core::lattice::distance(x[i as usize], x[j as usize]);
            (l - m.l0[b]) / m.l0[b]
        })
        .collect();
    let force: Vec<f64> = (0..nb)
        .map(|b| {
            let mut st = solver.bar_state(b);
            ldem_core::law::force(&m.params(b), &mut st, strain[b])
        })
        .collect();
    let points: Vec<f64> = x.iter().flatten().copied().collect();
    let disp: Vec<f64> = x
        .iter()
        .zip(&m.positions)
        .flat_map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]])
        .collect();
    let vel: Vec<f64> = solver.velocities().iter().flatten().copied().collect();
    let conn: Vec<i64> = m
        .ends
        .iter()
        .flat_map(|e| [e[0] as i64, e[1] as i64])
        .collect();
    let offsets: Vec<i64> = (1..=nb as i64).map(|k| 2 * k).collect();
    let types: Vec<u8> = vec![3u8; nb];
    let damage = solver.damage();
    let broken: Vec<i32> = solver.broken().iter().map(|&b| i32::from(b)).collect();
    let family: Vec<i32> = m.family.iter().map(|&f| f as i32).collect();
    let fracture: Vec<f64> = (0..nb).map(|b| m.fracture_energy_of(b)).collect();
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<UnstructuredGrid>\n");
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{nn}\" NumberOfCells=\"{nb}\">");
    s.push_str("<PointData Vectors=\"displacement\">\n");
    s.push_str(&data_array("displacement", "Float64", 3, &disp));
    s.push_str(&data_array("velocity", "Float64", 3, &vel));
    s.push_str("</PointData>\n<CellData Scalars=\"damage\">\n");
    s.push_str(&data_array("damage", "Float64", 1, &damage));
    s.push_str(&data_array("strain", "Float64", 1, &strain));
    s.push_str(&data_array("force", "Float64", 1, &force));
    s.push_str(&data_array("broken", "Int32", 1, &broken));
    s.push_str(&data_array("family", "Int32", 1, &family));
    s.push_str(&data_array("stiffness_ea", "Float64", 1, &m.ea));
    s.push_str(&data_array("peak_strain", "Float64", 1, &m.eps_p));
    s.push_str(&data_array(
        "fracture_energy_gf_af",
        "Float64",
        1,
        &fracture,
    ));
    s.push_str("</CellData>\n<Points>\n");
    s.push_str(&data_array("Points", "Float64", 3, &points));
    s.push_str("</Points>\n<Cells>\n");
    s.push_str(&data_array("connectivity", "Int64", 1, &conn));
    s.push_str(&data_array("offsets", "Int64", 1, &offsets));
    s.push_str(&data_array("types", "UInt8", 1, &types));
    s.push_str("</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_known_values() {
        // RFC 4648 test vectors.
        assert_eq!(super::base64(b""), "");
        assert_eq!(super::base64(b"f"), "Zg==");
        assert_eq!(super::base64(b"fo"), "Zm8=");
        assert_eq!(super::base64(b"foo"), "Zm9v");
        assert_eq!(super::base64(b"foobar"), "Zm9vYmFy");
    }
}
