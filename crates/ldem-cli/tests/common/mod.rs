//! What the command's tests share: the binary, its error output, the checkpoint's header.
#![allow(dead_code)]

use assert_cmd::Command;
use std::path::{Path, PathBuf};

/// The `ldem` binary of this build, as a command to run.
pub fn ldem() -> Command {
    Command::cargo_bin("ldem").unwrap()
}

/// Its path (for `std::process::Command`, to spawn and kill it).
pub fn ldem_path() -> PathBuf {
    assert_cmd::cargo::cargo_bin("ldem")
}

/// A process's standard error as text.
pub fn stderr_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).to_string()
}

/// The checkpoint's bytes from `LDEMCKP5` (or a run in parts' manifest, `LDEMCKM1`) to its
/// step, read from the file's layout (ldem-io's checkpoint.rs: the magic, the file's length
/// and its complement, the version, the commit and the case text, each a u64 length and
/// bytes, then the step, all little-endian; an 8-byte checksum ends the file): the offset just
/// past the step and the step.
pub fn checkpoint_header(b: &[u8]) -> Option<(usize, u64)> {
    let u64_at = |at: usize| -> Option<u64> {
        Some(u64::from_le_bytes(
            b.get(at..at.checked_add(8)?)?.try_into().ok()?,
        ))
    };
    if b.get(..8)? != b"LDEMCKP5" && b.get(..8)? != b"LDEMCKM1" {
        return None;
    }
    let mut at: usize = 24;
    for _ in 0..3 {
        at = at
            .checked_add(8)?
            .checked_add(usize::try_from(u64_at(at)?).ok()?)?;
    }
    Some((at + 8, u64_at(at)?))
}

/// The step of the checkpoint in a run directory, from its first 64 KiB; `None` if there is
/// none or it cannot be read (missing, or not complete).
pub fn checkpoint_step(dir: &Path) -> Option<u64> {
    use std::io::Read;
    let mut b = Vec::new();
    std::fs::File::open(dir.join("checkpoint.bin"))
        .ok()?
        .take(1 << 16)
        .read_to_end(&mut b)
        .ok()?;
    checkpoint_header(&b).map(|h| h.1)
}
