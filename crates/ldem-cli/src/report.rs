//! The command's one table and number formatter: Markdown and plain-text tables, CSV lines,
//! numbers for people (significant digits, `—` for a value that does not exist) and for files
//! (shortest round-trip form, counts as integers).

use std::fmt::Write as _;

/// A number for people with `digits` significant digits after the first (`{:.digits$e}`);
/// `—` for NaN (a value that does not exist), `∞` for infinities, `0` for zero.
pub fn sci(x: f64, digits: usize) -> String {
    if x.is_nan() {
        "—".into()
    } else if x.is_infinite() {
        if x > 0.0 { "∞".into() } else { "-∞".into() }
    } else if x == 0.0 {
        "0".into()
    } else {
        format!("{x:.digits$e}")
    }
}

/// A number for files: Rust's shortest round-trip form; `nan`, `inf`, `-inf` as such.
pub fn num(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{x:e}")
    }
}

/// A count for files: an integer (`nan` if it is not a finite non-negative number).
pub fn count(x: f64) -> String {
    if x.is_finite() && x >= 0.0 {
        format!("{}", x.round() as u64)
    } else {
        num(x)
    }
}

/// A Markdown table: the first column left-aligned, the others right-aligned.
pub fn markdown_table<S: AsRef<str>>(header: &[S], rows: &[Vec<String>]) -> String {
    let h: Vec<&str> = header.iter().map(|c| c.as_ref()).collect();
    let mut s = format!("| {} |\n|", h.join(" | "));
    for i in 0..h.len() {
        s.push_str(if i == 0 { "---|" } else { "---:|" });
    }
    s.push('\n');
    for r in rows {
        let _ = writeln!(s, "| {} |", r.join(" | "));
    }
    s
}

/// A plain text table: the first column left-aligned, the others right-aligned.
pub fn text_table<S: AsRef<str>>(header: &[S], rows: &[Vec<String>]) -> String {
    let header: Vec<String> = header.iter().map(|c| c.as_ref().to_string()).collect();
    let n = header.len();
    let mut w = vec![0usize; n];
    for r in std::iter::once(&header).chain(rows.iter()) {
        for (i, c) in r.iter().enumerate().take(n) {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let mut s = String::new();
    for r in std::iter::once(&header).chain(rows.iter()) {
        let mut line = String::new();
        for (i, c) in r.iter().enumerate().take(n) {
            let pad = w[i] - c.chars().count();
            if i == 0 {
                let _ = write!(line, "{c}{}", " ".repeat(pad));
            } else {
                let _ = write!(line, "  {}{c}", " ".repeat(pad));
            }
        }
        s.push_str(line.trim_end());
        s.push('\n');
    }
    s
}

/// A CSV line (cells with a comma, a quote or a newline quoted), ending in a newline.
pub fn csv_line<S: AsRef<str>>(cells: &[S]) -> String {
    let quoted: Vec<String> = cells
        .iter()
        .map(|c| {
            let c = c.as_ref();
            if c.contains([',', '"', '\n']) {
                format!("\"{}\"", c.replace('"', "\"\""))
            } else {
                c.to_string()
            }
        })
        .collect();
    quoted.join(",") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_tables() {
        assert_eq!(sci(1234.5678, 3), "1.235e3");
        assert_eq!(sci(f64::NAN, 3), "—");
        assert_eq!(num(0.1), "1e-1");
        assert_eq!(count(225.0), "225");
        assert_eq!(csv_line(&["a,b", "c"]), "\"a,b\",c\n");
        let t = markdown_table(&["x", "y"], &[vec!["1".into(), "2".into()]]);
        assert_eq!(t, "| x | y |\n|---|---:|\n| 1 | 2 |\n");
        let t = text_table(&["name", "v"], &[vec!["a".into(), "10".into()]]);
        assert_eq!(t, "name   v\na     10\n");
    }
}
