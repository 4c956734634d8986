//! The acoustic-emission files of a run directory (`docs/model.md` §11), from its
//! `events.csv` and `history.csv`: `ae_events.csv` (one line per AE event, with the load
//! when it came and the cumulative count and energy), `b_value.csv` (the sliding b-value
//! beside the load), `ae_summary.json`, `events.vtu` (the events as a point cloud for
//! ParaView) and the picture `ae.svg`/`ae.png`.

use crate::output::write_atomic;
use crate::pictures::write_svg_png;
use ldem_case::{Case, Error};
use ldem_core::experiment::Sample;
use ldem_plot::{LinePlot, LineStyle, Series, line_plot_svg, stack_svgs};
use ldem_run::ae::{AeOptions, Analysis, Summary, load_at};
use ldem_run::catalogue::BarRecord;
use std::fmt::Write as _;
use std::path::Path;

/// What [`write()`] made.
pub struct AeOutput {
    pub options: AeOptions,
    pub analysis: Analysis,
    pub summary: Summary,
    /// The files written, in the directory.
    pub files: Vec<String>,
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:e}")).unwrap_or_default()
}

/// The strain and stress cells at time `t` (empty without a history).
fn load_cells(rows: &[Sample], t: f64) -> (String, String) {
    let l = load_at(rows, t);
    (opt(l.map(|l| l.0)), opt(l.map(|l| l.1)))
}

/// `ae_events.csv`.
pub fn ae_events_csv(a: &Analysis, rows: &[Sample]) -> String {
    let mut s = String::from(
        "time,strain,stress,x,y,z,bars,energy,magnitude,cumulative_events,cumulative_energy\n",
    );
    let mut total = 0.0;
    for (k, (e, m)) in a.events.iter().zip(&a.magnitudes).enumerate() {
        total += e.energy;
        let (strain, stress) = load_cells(rows, e.time);
        let _ = writeln!(
            s,
            "{:e},{},{},{:e},{:e},{:e},{},{:e},{},{},{:e}",
            e.time,
            strain,
            stress,
            e.centroid[0],
            e.centroid[1],
            e.centroid[2],
            e.bars,
            e.energy,
            opt(*m),
            k + 1,
            total
        );
    }
    s
}

/// `b_value.csv`: the end of each window, the load then, and the window's estimate (empty
/// fields where it has none).
pub fn b_value_csv(a: &Analysis, rows: &[Sample]) -> String {
    let mut s = String::from("time,strain,stress,b,se_aki,se_shi_bolt,mc,n\n");
    for w in &a.windows {
        let (strain, stress) = load_cells(rows, w.time);
        let _ = write!(s, "{:e},{},{},", w.time, strain, stress);
        match w.b {
            Some(b) => {
                let _ = writeln!(
                    s,
                    "{:e},{:e},{:e},{:e},{}",
                    b.b, b.se_aki, b.se_shi_bolt, b.mc, b.n
                );
            }
            None => s.push_str(",,,,\n"),
        }
    }
    s
}

/// `events.vtu`: one vertex per AE event at its centroid, with its time, energy, magnitude
/// (NaN for an event without energy) and bar count (ASCII: the numbers as written are read
/// back exactly).
pub fn events_vtu(a: &Analysis) -> String {
    let n = a.events.len();
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        s,
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"
    );
    let _ = writeln!(s, "<UnstructuredGrid>");
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">");
    let _ = writeln!(s, "<PointData Scalars=\"energy\">");
    let array = |s: &mut String, name: &str, ty: &str, values: &mut dyn Iterator<Item = String>| {
        let _ = writeln!(
            s,
            "<DataArray type=\"{ty}\" Name=\"{name}\" format=\"ascii\">"
        );
        for v in values {
            s.push_str(&v);
            s.push('\n');
        }
        let _ = writeln!(s, "</DataArray>");
    };
    array(
        &mut s,
        "time",
        "Float64",
        &mut a.events.iter().map(|e| format!("{:e}", e.time)),
    );
    array(
        &mut s,
        "energy",
        "Float64",
        &mut a.events.iter().map(|e| format!("{:e}", e.energy)),
    );
    array(
        &mut s,
        "magnitude",
        "Float64",
        &mut a
            .magnitudes
            .iter()
            .map(|m| format!("{:e}", m.unwrap_or(f64::NAN))),
    );
    array(
        &mut s,
        "bars",
        "Int64",
        &mut a.events.iter().map(|e| e.bars.to_string()),
    );
    let _ = writeln!(s, "</PointData>");
    let _ = writeln!(s, "<Points>");
    array(
        &mut s,
        "Points",
        "Float64\" NumberOfComponents=\"3",
        &mut a.events.iter().map(|e| {
            format!(
                "{:e} {:e} {:e}",
                e.centroid[0], e.centroid[1], e.centroid[2]
            )
        }),
    );
    let _ = writeln!(s, "</Points>");
    let _ = writeln!(s, "<Cells>");
    array(
        &mut s,
        "connectivity",
        "Int64",
        &mut (0..n).map(|k| k.to_string()),
    );
    array(
        &mut s,
        "offsets",
        "Int64",
        &mut (1..=n).map(|k| k.to_string()),
    );
    // VTK_VERTEX = 1.
    array(
        &mut s,
        "types",
        "UInt8",
        &mut (0..n).map(|_| "1".to_string()),
    );
    let _ = writeln!(s, "</Cells>");
    let _ = writeln!(s, "</Piece>\n</UnstructuredGrid>\n</VTKFile>");
    s
}

fn plot_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Numerical(format!("cannot draw {what}: {e}"))
}

/// The three panels of `ae.svg`: the stress and the cumulative AE energy against time; the
/// sliding b-value against time beside the stress; the magnitude-frequency distribution
/// (events of magnitude at least M, log scale) with the Gutenberg-Richter line of the whole
/// run's b above its completeness magnitude. `None` when there is nothing to draw.
pub fn ae_svg(title: &str, a: &Analysis, rows: &[Sample]) -> Result<Option<String>, Error> {
    if a.events.is_empty() || rows.len() < 2 {
        return Ok(None);
    }
    let t: Vec<f64> = rows.iter().map(|r| r.time).collect();
    let stress: Vec<f64> = rows.iter().map(|r| r.stress).collect();
    let mut panels = Vec::new();
    // 1. Load and cumulative energy.
    let mut cum = 0.0;
    let (et, ee): (Vec<f64>, Vec<f64>) = a
        .events
        .iter()
        .map(|e| {
            cum += e.energy;
            (e.time, cum)
        })
        .unzip();
    let mut plot = LinePlot::new(
        format!("{title}: stress and cumulative AE energy"),
        "time [s]",
        "nominal stress [Pa]",
    );
    plot.y2_label = Some("cumulative AE energy [J]".into());
    let s = [
        Series::new("stress", t.clone(), stress.clone()),
        Series::new("AE energy", et, ee).on_right(),
    ];
    panels.push(line_plot_svg(&plot, &s).map_err(|e| plot_err("ae", e))?);
    // 2. Sliding b-value.
    let (bt, bv): (Vec<f64>, Vec<f64>) = a
        .windows
        .iter()
        .filter_map(|w| w.b.map(|b| (w.time, b.b)))
        .unzip();
    if !bt.is_empty() {
        let mut plot = LinePlot::new(
            format!("{title}: b-value in sliding windows of events"),
            "time [s]",
            "b-value [-]",
        );
        plot.y2_label = Some("nominal stress [Pa]".into());
        // The stress over the windows' span (AE comes late in a test: the whole history
        // would squeeze the windows to the right).
        let (t0, t1) = (bt[0], bt[bt.len() - 1]);
        let margin = 0.05 * (t1 - t0);
        let (ts, ss): (Vec<f64>, Vec<f64>) = t
            .iter()
            .zip(&stress)
            .filter(|(x, _)| (t0 - margin..=t1 + margin).contains(*x))
            .map(|(x, y)| (*x, *y))
            .unzip();
        let s = [
            Series::new("b-value", bt, bv).with_style(LineStyle::Points),
            Series::new("stress", ts, ss)
                .with_style(LineStyle::Dashed)
                .on_right(),
        ];
        panels.push(line_plot_svg(&plot, &s).map_err(|e| plot_err("ae", e))?);
    }
    // 3. Magnitude-frequency.
    let mut m: Vec<f64> = a.magnitudes.iter().flatten().copied().collect();
    m.sort_by(|x, y| y.total_cmp(x));
    if m.len() >= 2 {
        let counts: Vec<f64> = (1..=m.len()).map(|k| k as f64).collect();
        let mut plot = LinePlot::new(
            format!("{title}: magnitude-frequency"),
            "magnitude M = log10(E / E_ref) [-]",
            "events of magnitude >= M [-]",
        );
        plot.log_y = true;
        let mut s = vec![Series::new("events", m.clone(), counts).with_style(LineStyle::Points)];
        if let Some(b) = a.b {
            // log10 N(>= M) = log10 n - b (M - Mc) above Mc.
            let top = m[0];
            let x = vec![b.mc, top];
            let y = vec![b.n as f64, b.n as f64 * 10f64.powf(-b.b * (top - b.mc))];
            s.push(
                Series::new(format!("b = {:.2} above Mc = {:.2}", b.b, b.mc), x, y)
                    .with_style(LineStyle::Dashed),
            );
        }
        panels.push(line_plot_svg(&plot, &s).map_err(|e| plot_err("ae", e))?);
    }
    stack_svgs(&panels).map(Some).map_err(|e| plot_err("ae", e))
}

/// Reads the catalogue and the history of a run directory, reads them as acoustic emission
/// with `case`'s `[ae]` keys, and writes the files of the module's documentation (the
/// picture with `pictures`).
pub fn write(dir: &Path, case: &Case, pictures: bool) -> Result<AeOutput, Error> {
    let records: Vec<BarRecord> = crate::events::read(dir)?;
    let hist = dir.join("history.csv");
    let rows = match std::fs::read_to_string(&hist) {
        Ok(text) => {
            crate::output::parse_history_csv(&text)
                .map_err(|e| Error::Case(format!("{}: {e}", hist.display())))?
                .0
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(Error::io(&hist, e)),
    };
    let options = AeOptions::of(case);
    let analysis = ldem_run::ae::analyse(&records, &options);
    let summary = analysis.summary(&options, &rows);
    let mut files = Vec::new();
    let mut put = |name: &str, bytes: &[u8]| -> Result<(), Error> {
        write_atomic(&dir.join(name), bytes)?;
        files.push(name.to_string());
        Ok(())
    };
    put("ae_events.csv", ae_events_csv(&analysis, &rows).as_bytes())?;
    put("b_value.csv", b_value_csv(&analysis, &rows).as_bytes())?;
    put("events.vtu", events_vtu(&analysis).as_bytes())?;
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n";
    put("ae_summary.json", json.as_bytes())?;
    if pictures && let Some(svg) = ae_svg(&case.name, &analysis, &rows)? {
        write_svg_png(dir, "ae", &svg)?;
        files.push("ae.svg".into());
        files.push("ae.png".into());
    }
    Ok(AeOutput {
        options,
        analysis,
        summary,
        files,
    })
}
