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

/// Reads the rows of a `history.csv` written by [`history_csv`] back, exactly (the numbers
/// are in the shortest form that round-trips, so every f64 comes back with its bits), with
/// the names of the test's own columns. The bar sums that `history.csv` does not hold
/// (`bars.elastic`, `bars.fracture`) are the elastic and fracture energies of the row.
pub fn parse_history_csv(text: &str) -> Result<(Vec<Sample>, Vec<String>), String> {
    use ldem_core::solver::{BarSums, Energies};
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty")?.split(',').collect();
    if header.len() < HISTORY_COLUMNS.len() || header[..HISTORY_COLUMNS.len()] != HISTORY_COLUMNS {
        return Err("not a history.csv of ldem (its columns differ)".into());
    }
    let extra: Vec<String> = header[HISTORY_COLUMNS.len()..]
        .iter()
        .map(|s| s.to_string())
        .collect();
    if !text.ends_with('\n') {
        return Err("its last line is not complete".into());
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let bad = |what: &str| format!("line {}: {what}", i + 2);
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != header.len() {
            return Err(bad("a row of another width than the header"));
        }
        let f = |k: usize| cells[k].parse::<f64>().map_err(|_| bad(cells[k]));
        let u = |k: usize| cells[k].parse::<u64>().map_err(|_| bad(cells[k]));
        let energies = Energies {
            kinetic: f(3)?,
            elastic: f(4)?,
            fracture: f(5)?,
            damping: f(6)?,
            work: f(7)?,
        };
        rows.push(Sample {
            step: u(11)?,
            time: f(0)?,
            strain: f(1)?,
            stress: f(2)?,
            bars: BarSums {
                elastic: energies.elastic,
                fracture: energies.fracture,
                damaged: u(9)? as usize,
                broken: u(10)? as usize,
            },
            energies,
            extra: (HISTORY_COLUMNS.len()..cells.len())
                .map(f)
                .collect::<Result<_, _>>()?,
        });
    }
    Ok((rows, extra))
}

/// Writes a file atomically: the bytes go to a temporary file of a name no other writer uses
/// (`.NAME.PID.COUNTER.tmp`) in the target's folder, which is flushed to the disk (fsync),
/// renamed onto the target, and the folder flushed so that the rename is durable. A kill at
/// any moment leaves either the old file or the new one, never a mix; when any step fails
/// the temporary file is removed and the target is untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = dir.join(format!(
        ".{name}.{}.{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let written = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| Error::io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
        f.sync_all().map_err(|e| Error::io(&tmp, e))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return written;
    }
    sync_dir(dir)
}

/// Removes the temporary files [`write_atomic`] leaves in `dir` when its process is killed
/// in the middle of a write (`.NAME.PID.COUNTER.tmp`). Only for a directory whose lock the
/// caller holds: no other process writes there, so every such file is stale.
pub fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let Some(inner) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) else {
            continue;
        };
        // NAME.PID.COUNTER: the last two parts are numbers.
        let mut parts = inner.rsplitn(3, '.');
        let (counter, pid, base) = (parts.next(), parts.next(), parts.next());
        let numeric = |p: Option<&str>| {
            p.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
        };
        if numeric(counter) && numeric(pid) && base.is_some_and(|b| !b.is_empty()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Flushes a folder's entries to the disk (a rename or a new file in it becomes durable).
pub fn sync_dir(dir: &Path) -> Result<(), Error> {
    #[cfg(unix)]
    {
        let d = std::fs::File::open(dir).map_err(|e| Error::io(dir, e))?;
        d.sync_all().map_err(|e| Error::io(dir, e))?;
    }
    Ok(())
}

/// Appends a line to a file (created if missing) and flushes it to the disk: a journal.
/// The line is written with one `write` of a file opened for appending, so that lines of
/// several writers do not interleave.
pub fn append_line(path: &Path, line: &str) -> Result<(), Error> {
    use std::io::Write;
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    let mut text = line.trim_end_matches('\n').to_string();
    text.push('\n');
    f.write_all(text.as_bytes())
        .map_err(|e| Error::io(path, e))?;
    f.sync_all().map_err(|e| Error::io(path, e))?;
    if new && let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        sync_dir(dir)?;
    }
    Ok(())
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
    fn history_csv_reads_back_bit_for_bit() {
        use ldem_core::solver::{BarSums, Energies};
        // Awkward values: shortest forms of every length, subnormal, negative zero, huge.
        let vals = [
            0.1,
            -0.0,
            1.0 / 3.0,
            5e-324,
            1.7976931348623157e308,
            -2.5e-7,
            123_456_789.123_456_78,
            std::f64::consts::PI,
        ];
        let rows: Vec<_> = (0..8)
            .map(|i| {
                let v = |j: usize| vals[(i + j) % vals.len()];
                ldem_core::tension::Sample {
                    step: 10 * i as u64,
                    time: v(0),
                    strain: v(1),
                    stress: v(2),
                    energies: Energies {
                        kinetic: v(3),
                        elastic: v(4),
                        fracture: v(5),
                        damping: v(6),
                        work: v(7),
                    },
                    bars: BarSums {
                        elastic: v(4),
                        fracture: v(5),
                        damaged: i,
                        broken: i / 2,
                    },
                    extra: vec![v(1), v(6)],
                }
            })
            .collect();
        let extra = vec!["a".to_string(), "b".to_string()];
        let text = super::history_csv(&rows, &extra);
        let (back, names) = super::parse_history_csv(&text).unwrap();
        assert_eq!(names, extra);
        assert_eq!(back.len(), rows.len());
        for (a, b) in rows.iter().zip(&back) {
            assert_eq!(a.strain.to_bits(), b.strain.to_bits());
            assert_eq!(a.stress.to_bits(), b.stress.to_bits());
            assert_eq!(a.time.to_bits(), b.time.to_bits());
            assert_eq!(a.extra[0].to_bits(), b.extra[0].to_bits());
        }
        assert_eq!(back, rows);
        assert!(super::parse_history_csv(&text[..text.len() - 3]).is_err());
    }

    #[test]
    fn write_atomic_leaves_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.txt");
        super::write_atomic(&p, b"one").unwrap();
        super::write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        // A target that is a directory: the rename fails, the temporary is removed.
        std::fs::create_dir(d.path().join("sub")).unwrap();
        std::fs::write(d.path().join("sub").join("f"), b"").unwrap();
        assert!(super::write_atomic(&d.path().join("sub"), b"three").is_err());
        let names: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        let mut names = names;
        names.sort();
        assert_eq!(names, ["sub", "x.txt"]);
        // Temporaries of a killed writer are removed; other dot files are not.
        for n in [
            ".x.txt.123.4.tmp",
            ".a.b.9.0.tmp",
            ".keep.tmp",
            ".x.txt.12a.4.tmp",
        ] {
            std::fs::write(d.path().join(n), b"").unwrap();
        }
        super::remove_stale_temporaries(d.path());
        let mut names: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        names.sort();
        assert_eq!(names, [".keep.tmp", ".x.txt.12a.4.tmp", "sub", "x.txt"]);
    }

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
