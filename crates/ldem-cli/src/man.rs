//! `ldem completions SHELL` and `ldem man`: shell completion scripts and manual pages,
//! generated from the command line's own definition.
//!
//! The manual page of `ldem` has a CASE FILE section on every key of the case file. Its one
//! source is the case file reference of README.md (a table of key, unit, default and
//! meaning, which also lists the keys the default case leaves out: shapes, notches, holes,
//! tests and random fields), embedded at build time, followed by the commented default case
//! (`ldem init`) as it is. A test checks that every key of the default case, written out with
//! every default filled in and with its commented keys, is in that section.

use crate::error::{CliError, EXIT_CODES};
use std::io::Write;
use std::path::{Path, PathBuf};

/// README.md, whose "Case file reference" table the CASE FILE section is made of.
const README: &str = include_str!("../../../README.md");

#[derive(clap::Args, Debug)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    pub shell: clap_complete::Shell,
}

#[derive(clap::Args, Debug)]
pub struct ManArgs {
    /// Write ldem.1 and a page per subcommand (ldem-run.1, ...) into DIR instead of ldem.1 to
    /// standard output.
    #[arg(short, long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// `ldem completions SHELL`: the completion script to standard output.
pub fn completions(a: CompletionsArgs, mut cmd: clap::Command) -> Result<(), CliError> {
    let mut out = Vec::new();
    clap_complete::generate(a.shell, &mut cmd, "ldem", &mut out);
    std::io::stdout()
        .write_all(&out)
        .map_err(|e| CliError::io(Path::new("standard output"), e))
}

/// One row of the case file reference: key(s), unit, default, meaning (Markdown stripped of
/// its backticks).
#[derive(Debug, Clone, PartialEq)]
pub struct KeyRow {
    pub key: String,
    pub unit: String,
    pub default: String,
    pub meaning: String,
}

/// The rows of README.md's case file reference table.
pub fn case_keys() -> Vec<KeyRow> {
    let Some(start) = README.find("\n## Case file reference") else {
        return Vec::new();
    };
    let section = &README[start + 1..];
    let section = &section[..section[3..].find("\n## ").map_or(section.len(), |k| k + 3)];
    section
        .lines()
        .filter(|l| l.starts_with("| `") || l.starts_with("| [[") || l.starts_with("| `["))
        .filter_map(|l| {
            let cells: Vec<String> = l
                .trim()
                .trim_matches('|')
                .split('|')
                .map(|c| c.trim().replace('`', ""))
                .collect();
            match &cells[..] {
                [key, unit, default, meaning] => Some(KeyRow {
                    key: key.clone(),
                    unit: unit.clone(),
                    default: default.clone(),
                    meaning: meaning.clone(),
                }),
                _ => None,
            }
        })
        .collect()
}

/// Text escaped for roff: backslashes, and a leading dot or quote.
fn roff(text: &str) -> String {
    let t = text.replace('\\', "\\e").replace('-', "\\-");
    if t.starts_with('.') || t.starts_with('\'') {
        format!("\\&{t}")
    } else {
        t
    }
}

/// The CASE FILE, EXIT STATUS and FILES sections of `ldem.1`.
pub fn extra_sections() -> String {
    let mut s = String::from(".SH \"CASE FILE\"\n");
    s.push_str(&roff(
        "A case file is TOML in SI units; ldem init writes the default case with a comment on every key, and --set KEY=VALUE overrides a key on the command line. Unknown keys and values of the wrong type are refused with the key and the line; every value is checked against its admissible range. The keys, with unit and default:",
    ));
    s.push('\n');
    for r in case_keys() {
        s.push_str(".TP\n");
        let mut head = format!("\\fB{}\\fR", roff(&r.key));
        if !r.unit.is_empty() && r.unit.chars().any(|c| c.is_alphanumeric()) {
            head.push_str(&format!(" [{}]", roff(&r.unit)));
        }
        if !r.default.is_empty() {
            head.push_str(&format!(" (default: {})", roff(&r.default)));
        }
        s.push_str(&head);
        s.push('\n');
        s.push_str(&roff(&r.meaning));
        s.push('\n');
    }
    s.push_str(".SS \"The default case (ldem init)\"\n.nf\n");
    for line in ldem_case::DEFAULT_CASE.lines() {
        s.push_str(&roff(line));
        s.push('\n');
    }
    s.push_str(".fi\n.SH \"EXIT STATUS\"\n");
    s.push_str(&roff(EXIT_CODES));
    s.push('\n');
    s.push_str(".SH FILES\n");
    s.push_str(&roff(
        "A run directory (runs/NAME by default) holds case.toml, history.csv, summary.json, status.json, final.vtu (VTK XML, zlib-compressed), checkpoint.bin, the pictures, and with output.frames > 0 lattice.pvd and frames/. ldem export RUN_DIR --format lammps-data writes the final state as a LAMMPS data file.",
    ));
    s.push('\n');
    s
}

/// The page of `ldem` itself: what clap_mangen makes of the command line, with the case file,
/// the exit status and the files before its VERSION section.
pub fn main_page(cmd: clap::Command) -> Vec<u8> {
    // The exit codes get their own section instead of clap_mangen's EXTRA.
    let man = clap_mangen::Man::new(cmd.after_help(None::<&str>));
    let mut out = Vec::new();
    // Rendering into memory cannot fail.
    let _ = man.render(&mut out);
    let page = String::from_utf8_lossy(&out).into_owned();
    let at = page.find(".SH VERSION").unwrap_or(page.len());
    format!("{}{}{}", &page[..at], extra_sections(), &page[at..]).into_bytes()
}

/// `ldem man [--out DIR]`.
pub fn man(a: ManArgs, cmd: clap::Command) -> Result<(), CliError> {
    let mut cmd = cmd.disable_help_subcommand(true);
    cmd.build();
    match a.out {
        None => std::io::stdout()
            .write_all(&main_page(cmd))
            .map_err(|e| CliError::io(Path::new("standard output"), e)),
        Some(dir) => {
            std::fs::create_dir_all(&dir).map_err(|e| CliError::io(&dir, e))?;
            fn pages(c: &clap::Command, dir: &Path) -> Result<(), CliError> {
                for sub in c.get_subcommands().filter(|s| !s.is_hide_set()) {
                    pages(sub, dir)?;
                    let man = clap_mangen::Man::new(sub.clone());
                    let p = dir.join(man.get_filename());
                    let mut bytes = Vec::new();
                    let _ = man.render(&mut bytes);
                    std::fs::write(&p, bytes).map_err(|e| CliError::io(&p, e))?;
                }
                Ok(())
            }
            pages(&cmd, &dir)?;
            let p = dir.join("ldem.1");
            std::fs::write(&p, main_page(cmd)).map_err(|e| CliError::io(&p, e))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dotted keys of a TOML table.
    fn keys(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) => keys(&key, t, out),
                _ => out.push(key),
            }
        }
    }

    #[test]
    fn the_case_file_section_has_every_key_of_the_default_case() {
        let rows = case_keys();
        assert!(rows.len() > 40, "{} rows read from README.md", rows.len());
        let listed: String = rows.iter().map(|r| format!("{}\n", r.key)).collect();
        // Every key of the default case with every default filled in ...
        let case = ldem_case::Case::default_with(&[]).unwrap();
        let table: toml::Table = toml::from_str(&case.to_toml()).unwrap();
        let mut all = Vec::new();
        keys("", &table, &mut all);
        assert!(all.len() > 30, "{all:?}");
        // ... and the keys the default case shows commented out.
        let mut section = String::new();
        for line in ldem_case::DEFAULT_CASE.lines() {
            let l = line.trim_start_matches('#').trim();
            if let Some(s) = l.strip_prefix("[[").or_else(|| l.strip_prefix('[')) {
                section = s.split(']').next().unwrap().to_string();
            } else if line.starts_with("# ")
                && let Some((k, _)) = l.split_once(" = ")
                && k.chars().all(|c| c.is_ascii_lowercase() || c == '_')
            {
                all.push(format!("{section}.{k}"));
            }
        }
        assert!(all.contains(&"run.end_time".to_string()), "{all:?}");
        assert!(all.contains(&"geometry.notch.depth".to_string()), "{all:?}");
        for key in &all {
            // A key of an array of tables is listed as `[[geometry.notch]] depth, ...`.
            let (table, last) = key.rsplit_once('.').unwrap_or(("", key));
            let found = listed.lines().any(|l| {
                l.split(", ").any(|k| k == key)
                    || (l.starts_with(&format!("[[{table}]]"))
                        && l.split([' ', ',']).any(|k| k == last))
            });
            assert!(found, "{key} is not in README.md's case file reference");
        }
        // Every row of the reference is in the page.
        let page = extra_sections();
        for r in &rows {
            assert!(
                page.contains(&roff(&r.key)),
                "{} not in the man page",
                r.key
            );
        }
        // The default case is there line by line.
        assert!(page.contains(&roff("knee_strain = 0.15")));
    }

    #[test]
    fn roff_escapes_what_roff_would_read_as_requests() {
        assert_eq!(roff(".TH x"), "\\&.TH x");
        assert_eq!(roff("a\\b-c"), "a\\eb\\-c");
    }
}
