//! `ldem events RUN_DIR`: the acoustic emission of a run recorded with `output.events =
//! true`: its summary printed, `ae_events.csv`, `b_value.csv`, `ae_summary.json`,
//! `events.vtu` and the picture `ae.png`/`ae.svg` written into the directory.

use crate::error::CliError;
use crate::report::{num, sci};
use ldem_case::Case;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct EventsArgs {
    /// The directory of a run recorded with output.events = true (it has events.csv).
    pub run_dir: PathBuf,
    /// Override an `[ae]` value of the run's case: a dotted key and a TOML value, e.g.
    /// ae.b_window=100 (the run is not changed, only how its events are read).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Do not draw the picture.
    #[arg(long)]
    pub no_plots: bool,
    /// Print nothing but errors.
    #[arg(short, long)]
    pub quiet: bool,
}

/// The summary as `ldem events` prints it.
fn summary_text(dir: &std::path::Path, o: &ldem_io::acoustic::AeOutput) -> String {
    let s = &o.summary;
    let mut t = format!(
        "{}: {} ruptures in {} AE events (window {} s, radius {} m, {} energy)\n",
        dir.display(),
        s.ruptures,
        s.events,
        sci(s.window, 3),
        sci(s.radius, 3),
        match s.energy {
            ldem_run::ae::AeEnergy::Dissipated => "dissipated",
            ldem_run::ae::AeEnergy::Released => "released",
        }
    );
    t += &format!(
        "  energy {} J; magnitudes M = log10(E / {} J) from {} to {}\n",
        sci(s.energy_total, 4),
        num(s.reference_energy),
        s.magnitude_min.map_or("-".into(), |m| format!("{m:.2}")),
        s.magnitude_max.map_or("-".into(), |m| format!("{m:.2}")),
    );
    let b = |b: &Option<ldem_run::ae::BValue>| match b {
        Some(b) => format!(
            "{:.3} ± {:.3} (Aki; Shi-Bolt ± {:.3}) above Mc = {:.2}, {} events",
            b.b, b.se_aki, b.se_shi_bolt, b.mc, b.n
        ),
        None => "- (too few events above the completeness magnitude)".into(),
    };
    t += &format!("  b-value of the whole run: {}\n", b(&s.b));
    t += &format!(
        "  sliding windows: {} ({} with a b-value)\n",
        s.windows, s.windows_with_b
    );
    if s.windows_with_b > 0 {
        t += &format!("  b before the peak load: {}\n", b(&s.b_before_peak));
        t += &format!(
            "  smallest b: {}{}\n",
            b(&s.b_min),
            s.time_at_b_min.map_or(String::new(), |t| format!(
                ", window ending at {} s",
                sci(t, 4)
            ))
        );
    }
    t += &format!("  wrote {}\n", o.files.join(", "));
    t
}

/// `ldem events`.
pub fn events(a: EventsArgs) -> Result<(), CliError> {
    let dir = &a.run_dir;
    let cp = dir.join("case.toml");
    let text = std::fs::read_to_string(&cp).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            CliError::io(dir, "not a run directory (it has no case.toml)")
        } else {
            CliError::io(&cp, e)
        }
    })?;
    if let Some(bad) = a.set.iter().find(|s| !s.trim_start().starts_with("ae.")) {
        return Err(CliError::Usage(format!(
            "--set {bad}: only `ae.` keys change how the events are read (the run itself is done)"
        )));
    }
    let case = Case::parse(&text, &cp.display().to_string(), &a.set)?;
    let out = ldem_io::acoustic::write(dir, &case, !a.no_plots)?;
    if !a.quiet {
        print!("{}", summary_text(dir, &out));
    }
    Ok(())
}
