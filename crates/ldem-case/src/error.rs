//! The one error type of the `ldem` libraries: what went wrong, in words a user can act on
//! (the key, the value, what is wrong, what would be right). The command maps each kind to
//! an exit code; the Python package to an exception.

/// An error of a library call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A bad argument of the call itself (a `--set` without `=`, a scale factor of zero).
    #[error("{0}")]
    Usage(String),
    /// An invalid case; the message starts with the key where there is one (see [`Error::key`]).
    #[error("invalid case: {0}")]
    Case(String),
    /// Reading or writing a file failed.
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    /// The run failed numerically (a NaN, or an energy residual that runs away).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// The run was stopped through its stop flag (`signal`: the signal that raised it, 0 if
    /// none).
    #[error("interrupted by signal {signal}: {message}")]
    Interrupted { signal: i32, message: String },
}

impl Error {
    /// An I/O error on a path.
    pub fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Error {
        Error::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }

    /// The case key an invalid case is about (`geometry.modules`), when its message starts
    /// with one (`geometry.modules = \[0, 4, 4\]: ...` or `random.fracture_energy: ...`).
    pub fn key(&self) -> Option<&str> {
        let Error::Case(m) = self else { return None };
        key_of(m)
    }

    /// The message without the kind's prefix.
    pub fn message(&self) -> String {
        match self {
            Error::Usage(m) | Error::Case(m) | Error::Numerical(m) => m.clone(),
            Error::Interrupted { message, .. } => message.clone(),
            Error::Io { .. } => self.to_string(),
        }
    }
}

/// The dotted key a message starts with, if any: the text before the first ` =`, `:` or
/// space, when it is a table of the case and one or more names joined by dots (indices in
/// brackets allowed).
pub fn key_of(message: &str) -> Option<&str> {
    let line = message.lines().next()?;
    let end = line.find([' ', ':', '=']).unwrap_or(line.len());
    let k = &line[..end];
    let parts: Vec<&str> = k.split('.').collect();
    let name = |p: &&str| {
        let base = p.split('[').next().unwrap_or("");
        !base.is_empty()
            && base
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
    };
    const TABLES: [&str; 7] = [
        "geometry", "material", "loading", "run", "output", "random", "test",
    ];
    (parts.len() >= 2 && TABLES.contains(&parts[0]) && parts.iter().all(name)).then_some(k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_read_from_messages() {
        let e = Error::Case("geometry.modules = [0, 4, 4]: every count must be >= 1".into());
        assert_eq!(e.key(), Some("geometry.modules"));
        let e = Error::Case("random.fracture_energy: cv must be >= 0".into());
        assert_eq!(e.key(), Some("random.fracture_energy"));
        let e = Error::Case("test.node_set[1].face = \"up\": unknown".into());
        assert_eq!(e.key(), Some("test.node_set[1].face"));
        let e = Error::Case("case.toml: TOML parse error at line 3".into());
        assert_eq!(e.key(), None, "a file name is not a key");
        assert_eq!(Error::Usage("geometry.modules: x".into()).key(), None);
    }
}
