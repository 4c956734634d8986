//! `ldem plot`: the histories of several runs on one set of axes (the paper's Fig. 3).

use crate::error::CliError;
use ldem_plot::{LinePlot, Series, line_plot_svg, svg_to_png};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// Run directories (each with history.csv, case.toml and summary.json).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Output file, .png or .svg (both are written, the other beside it).
    #[arg(short, long, default_value = "plot.png")]
    pub out: PathBuf,
    /// The table of each run to plot from: history.csv, or one that `ldem events` writes
    /// (ae_events.csv, b_value.csv).
    #[arg(long, default_value = "history.csv", value_name = "FILE")]
    pub table: String,
    /// Column of the table on the x axis.
    #[arg(long, default_value = "strain")]
    pub x: String,
    /// Column of the table on the y axis.
    #[arg(long, default_value = "stress")]
    pub y: String,
    /// Logarithmic y axis.
    #[arg(long)]
    pub log_y: bool,
    /// Dimensionless axes: stress / (E eps_p) and strain / eps_p (other columns as they are).
    #[arg(long)]
    pub dimensionless: bool,
}

/// A history table: header and rows of numbers.
pub struct History {
    pub file: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl History {
    /// Reads the table `file` (a CSV of numbers; an empty field is a missing value, NaN) of
    /// a run directory.
    pub fn read(dir: &Path, file: &str) -> Result<History, CliError> {
        if !dir.is_dir() {
            return Err(CliError::io(
                dir,
                "is not a run directory (it does not exist or is not a directory)",
            ));
        }
        let p = dir.join(file);
        let text = std::fs::read_to_string(&p).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound && file != "history.csv" {
                CliError::io(
                    &p,
                    "no such file: `ldem events RUN_DIR` writes ae_events.csv and b_value.csv of a run with output.events = true",
                )
            } else {
                CliError::io(&p, e)
            }
        })?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| CliError::io(&p, "is empty"))?
            .split(',')
            .map(|s| s.trim().to_string())
            .collect();
        let mut rows = Vec::new();
        for (k, l) in lines.enumerate() {
            let row: Result<Vec<f64>, _> = l
                .split(',')
                .map(|v| match v.trim() {
                    "" => Ok(f64::NAN),
                    v => v.parse::<f64>(),
                })
                .collect();
            let row = row.map_err(|e| CliError::io(&p, format!("line {}: {e}", k + 2)))?;
            if row.len() != header.len() {
                return Err(CliError::io(
                    &p,
                    format!(
                        "line {}: {} values for {} columns",
                        k + 2,
                        row.len(),
                        header.len()
                    ),
                ));
            }
            rows.push(row);
        }
        Ok(History {
            file: file.to_string(),
            header,
            rows,
        })
    }

    /// The values of a column, or an error naming the columns there are.
    pub fn column(&self, name: &str, dir: &Path) -> Result<Vec<f64>, CliError> {
        let k = self.header.iter().position(|h| h == name).ok_or_else(|| {
            CliError::Usage(format!(
                "{}: {} has no column `{name}`; its columns are {}",
                dir.display(),
                self.file,
                self.header.join(", ")
            ))
        })?;
        Ok(self.rows.iter().map(|r| r[k]).collect())
    }
}

fn unit(col: &str) -> &'static str {
    match col {
        "time" => "[s]",
        "strain" => "[-]",
        "stress" => "[Pa]",
        "x" | "y" | "z" => "[m]",
        c if c.starts_with("energy")
            || c.starts_with("work")
            || c == "cumulative_energy"
            || c == "dissipated"
            || c == "released" =>
        {
            "[J]"
        }
        _ => "",
    }
}

/// E and eps_p of a run, from its case.toml and summary.json.
fn scales(dir: &Path) -> Result<(String, f64, f64), CliError> {
    let cp = dir.join("case.toml");
    let text = std::fs::read_to_string(&cp).map_err(|e| CliError::io(&cp, e))?;
    let case = ldem_case::case::Case::parse(&text, &cp.display().to_string(), &[])?;
    Ok((
        case.name.clone(),
        case.material.young_modulus,
        case.material().eps_p(),
    ))
}

/// `ldem plot`.
pub fn plot(a: PlotArgs) -> Result<(), CliError> {
    let mut series = Vec::new();
    for dir in &a.runs {
        let h = History::read(dir, &a.table)?;
        let (name, e, eps_p) = scales(dir)?;
        let mut x = h.column(&a.x, dir)?;
        let mut y = h.column(&a.y, dir)?;
        if a.dimensionless {
            for (v, col) in [(&mut x, &a.x), (&mut y, &a.y)] {
                let f = match col.as_str() {
                    "stress" => 1.0 / (e * eps_p),
                    "strain" => 1.0 / eps_p,
                    _ => 1.0,
                };
                v.iter_mut().for_each(|z| *z *= f);
            }
        }
        let label = if a.runs.len() > 1
            && a.runs
                .iter()
                .filter(|d| scales(d).map(|s| s.0 == name).unwrap_or(false))
                .count()
                > 1
        {
            dir.display().to_string()
        } else {
            name
        };
        series.push(Series::new(&label, x, y));
    }
    let label = |col: &str| {
        if a.dimensionless && col == "stress" {
            "stress / (E eps_p) [-]".to_string()
        } else if a.dimensionless && col == "strain" {
            "strain / eps_p [-]".to_string()
        } else {
            format!("{col} {}", unit(col))
        }
    };
    let mut plot = LinePlot::new(format!("{} against {}", a.y, a.x), label(&a.x), label(&a.y));
    plot.log_y = a.log_y;
    let svg =
        line_plot_svg(&plot, &series).map_err(|e| CliError::Usage(format!("cannot plot: {e}")))?;
    let (svg_path, png_path) = match a.out.extension().and_then(|e| e.to_str()) {
        Some("svg") => (a.out.clone(), a.out.with_extension("png")),
        Some("png") => (a.out.with_extension("svg"), a.out.clone()),
        _ => {
            return Err(CliError::Usage(format!(
                "--out {}: the file must end in .png or .svg",
                a.out.display()
            )));
        }
    };
    let png = svg_to_png(&svg).map_err(|e| CliError::Usage(format!("cannot render: {e}")))?;
    std::fs::write(&svg_path, &svg).map_err(|e| CliError::io(&svg_path, e))?;
    std::fs::write(&png_path, png).map_err(|e| CliError::io(&png_path, e))?;
    eprintln!(
        "ldem: wrote {} and {}",
        png_path.display(),
        svg_path.display()
    );
    Ok(())
}
