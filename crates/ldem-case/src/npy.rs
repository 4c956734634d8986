//! A reader of NumPy's `.npy` files of one byte per value (`u1`, `i1`, `b1`), the format of
//! voxel bodies (NumPy's format description, "NEP 1": the magic `\x93NUMPY`, a version, a
//! little-endian header length, a Python-literal dict with `descr`, `fortran_order` and `shape`,
//! then the data).

/// A parsed array.
#[derive(Debug, PartialEq)]
pub struct Npy {
    /// The shape.
    pub shape: Vec<usize>,
    /// Whether the data are in Fortran (column-major) order.
    pub fortran_order: bool,
    /// One byte per value.
    pub data: Vec<u8>,
}

/// What is wrong with a file.
#[derive(Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct NpyError(String);

fn err<T>(s: impl Into<String>) -> Result<T, NpyError> {
    Err(NpyError(s.into()))
}

/// The value of `key` in the header dict (the text after `'key':` up to the next top-level
/// comma or the closing brace).
fn field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header.find(&format!("'{key}'"))?;
    let rest = header[at + key.len() + 2..]
        .trim_start()
        .strip_prefix(':')?;
    let mut depth = 0i32;
    for (i, ch) in rest.char_indices() {
        match ch {
            '(' | '[' => depth += 1,
            ')' | ']' => depth -= 1,
            ',' | '}' if depth == 0 => return Some(rest[..i].trim()),
            _ => {}
        }
    }
    None
}

/// The header of an `.npy` file of one-byte values: the shape, the order, and where the data
/// start.
pub fn parse_header(bytes: &[u8]) -> Result<(Vec<usize>, bool, usize), NpyError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return err("not a NumPy .npy file (save the array with numpy.save)");
    }
    let (major, start) = (bytes[6], 8usize);
    let (len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, start + 2),
        2 | 3 => {
            if bytes.len() < 12 {
                return err("the .npy header is truncated");
            }
            (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                start + 4,
            )
        }
        v => return err(format!(".npy format version {v} is not known (1, 2 or 3)")),
    };
    let end = start
        .checked_add(len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| NpyError("the .npy header is truncated".into()))?;
    let header = std::str::from_utf8(&bytes[start..end])
        .map_err(|_| NpyError("the .npy header is not text".into()))?;
    let descr =
        field(header, "descr").ok_or_else(|| NpyError("no 'descr' in the header".into()))?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    if !matches!(
        descr,
        "|u1" | "u1" | "<u1" | ">u1" | "|b1" | "b1" | "|i1" | "i1"
    ) {
        return err(format!(
            "the array's dtype is '{descr}': it must be uint8 or bool (one byte per module), e.g. numpy.save(path, mask.astype(numpy.uint8))"
        ));
    }
    let fortran = field(header, "fortran_order")
        .ok_or_else(|| NpyError("no 'fortran_order' in the header".into()))?;
    let fortran_order = match fortran {
        "True" => true,
        "False" => false,
        v => return err(format!("fortran_order is '{v}', not True or False")),
    };
    let shape_text =
        field(header, "shape").ok_or_else(|| NpyError("no 'shape' in the header".into()))?;
    let inner = shape_text
        .trim()
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or_else(|| NpyError(format!("the shape '{shape_text}' is not a tuple")))?;
    let mut shape = Vec::new();
    for part in inner.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let n: usize = part
            .parse()
            .map_err(|_| NpyError(format!("the shape '{shape_text}' is not a tuple of counts")))?;
        shape.push(n);
    }
    let count = shape
        .iter()
        .try_fold(1usize, |a, &n| a.checked_mul(n))
        .filter(|&n| n < (1 << 31))
        .ok_or_else(|| {
            NpyError(format!(
                "the shape {shape:?} has more values than a lattice can index (at most 2^31 modules)"
            ))
        })?;
    let _ = count;
    Ok((shape, fortran_order, end))
}

/// Parses an `.npy` file of one-byte values.
pub fn parse(bytes: &[u8]) -> Result<Npy, NpyError> {
    let (shape, fortran_order, end) = parse_header(bytes)?;
    let count: usize = shape.iter().product();
    let data = &bytes[end..];
    if data.len() != count {
        return err(format!(
            "the file holds {} bytes of data; the shape {shape:?} needs {count}",
            data.len()
        ));
    }
    Ok(Npy {
        shape,
        fortran_order,
        data: data.to_vec(),
    })
}

/// Writes an `.npy` file of `u1` values in C order.
#[cfg(test)]
pub fn write_u8(shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
    let shape_text = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '|u1', 'fortran_order': False, 'shape': {shape_text}, }}");
    // Pad so that the data start at a multiple of 64 bytes, ending the header with '\n'.
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_numpy_writes() {
        // The bytes numpy 1.26 writes for numpy.save(f, numpy.arange(6, dtype=numpy.uint8)
        // .reshape(1, 2, 3)): a version-1 header padded to 128 bytes.
        let mut header =
            "{'descr': '|u1', 'fortran_order': False, 'shape': (1, 2, 3), }".to_string();
        while !(10 + header.len() + 1).is_multiple_of(64) {
            header.push(' ');
        }
        header.push('\n');
        let mut f = b"\x93NUMPY\x01\x00".to_vec();
        f.extend_from_slice(&(header.len() as u16).to_le_bytes());
        f.extend_from_slice(header.as_bytes());
        f.extend_from_slice(&[0, 1, 2, 3, 4, 5]);
        assert_eq!(f.len(), 128 + 6);
        let a = parse(&f).unwrap();
        assert_eq!(a.shape, vec![1, 2, 3]);
        assert!(!a.fortran_order);
        assert_eq!(a.data, vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(write_u8(&[1, 2, 3], &[0, 1, 2, 3, 4, 5]), f);
    }

    #[test]
    fn refuses_what_is_not_a_byte_array() {
        // Byte-level replacement in a file (the magic is not UTF-8).
        fn replace(b: &[u8], from: &str, to: &str) -> Vec<u8> {
            let at = b
                .windows(from.len())
                .position(|w| w == from.as_bytes())
                .unwrap();
            [&b[..at], to.as_bytes(), &b[at + from.len()..]].concat()
        }
        let good = write_u8(&[2, 2, 2], &[1; 8]);
        assert_eq!(parse(&good).unwrap().data, vec![1; 8]);
        let e = parse(&replace(&good, "|u1", "<f8")).unwrap_err();
        assert!(e.0.contains("uint8 or bool"), "{e}");
        assert!(parse(b"hello").unwrap_err().0.contains("not a NumPy"));
        let short = &good[..good.len() - 1];
        assert!(parse(short).unwrap_err().0.contains("needs 8"), "short");
        let huge = replace(&good, "(2, 2, 2)", "(99999, 99999, 9)");
        assert!(parse(&huge).unwrap_err().0.contains("2^31"));
    }
}
