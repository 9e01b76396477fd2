//! Reading and writing NumPy `.npy` files holding a 2-D float array.
//!
//! Format: magic `\x93NUMPY`, a version byte pair, a little-endian header
//! length (u16 for version 1, u32 for 2 and 3), then a Python dict literal
//! with `descr`, `fortran_order` and `shape`, then the raw data. We accept
//! `<f4`, `<f8`, `>f4`, `>f8` (and `=`/`|` native markers) in C or Fortran
//! order, which covers what `numpy.save` writes.

use super::GridError;

/// A 2-D array read from `.npy`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Array2 {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Row-major values.
    pub data: Vec<f64>,
}

/// Parses `.npy` bytes; `file` names the source in errors.
pub fn parse(bytes: &[u8], file: &str) -> Result<Array2, GridError> {
    let bad = |reason: String| GridError::Npy { file: file.into(), reason };
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("missing the \\x93NUMPY magic (is this really a .npy file?)".into()));
    }
    let major = bytes[6];
    let (hlen, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad("truncated header".into()));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(bad(format!("unsupported .npy version {v}"))),
    };
    let header = bytes.get(start..start + hlen).ok_or_else(|| bad("truncated header".into()))?;
    let header = std::str::from_utf8(header).map_err(|_| bad("header is not text".into()))?;
    let descr = dict_value(header, "descr").ok_or_else(|| bad("header has no 'descr'".into()))?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    let fortran = dict_value(header, "fortran_order").ok_or_else(|| bad("header has no 'fortran_order'".into()))?;
    let fortran = match fortran {
        "True" => true,
        "False" => false,
        other => return Err(bad(format!("fortran_order is {other}"))),
    };
    let shape = dict_value(header, "shape").ok_or_else(|| bad("header has no 'shape'".into()))?;
    let dims: Vec<usize> = shape
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| bad(format!("bad shape {shape}"))))
        .collect::<Result<_, _>>()?;
    if dims.len() != 2 {
        return Err(bad(format!("array has shape {shape}; a risk map must be 2-D (rows, columns)")));
    }
    let (rows, cols) = (dims[0], dims[1]);
    let (size, big) = match descr {
        "<f8" | "=f8" | "f8" | "<d" => (8, false),
        ">f8" | ">d" => (8, true),
        "<f4" | "=f4" | "f4" | "<f" => (4, false),
        ">f4" | ">f" => (4, true),
        other => {
            return Err(bad(format!("dtype '{other}' is not float32 or float64 (convert with arr.astype('float64'))")))
        }
    };
    let body = &bytes[start + hlen..];
    let n = rows.checked_mul(cols).ok_or_else(|| bad("shape overflows".into()))?;
    if n.checked_mul(size).is_none_or(|need| body.len() < need) {
        return Err(bad(format!("data is truncated: {} bytes for {rows} x {cols} values of {size} bytes", body.len())));
    }
    let mut flat: Vec<f64> = body[..n * size]
        .chunks_exact(size)
        .map(|c| match (size, big) {
            (8, false) => f64::from_le_bytes(c.try_into().unwrap()),
            (8, true) => f64::from_be_bytes(c.try_into().unwrap()),
            (4, false) => f32::from_le_bytes(c.try_into().unwrap()) as f64,
            _ => f32::from_be_bytes(c.try_into().unwrap()) as f64,
        })
        .collect();
    if fortran {
        let mut c = vec![0.0; n];
        for r in 0..rows {
            for k in 0..cols {
                c[r * cols + k] = flat[k * rows + r];
            }
        }
        flat = c;
    }
    Ok(Array2 { rows, cols, data: flat })
}

/// The value text of `key` in a numpy header dict (up to the next top-level comma).
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let pos = header.find(&format!("'{key}'")).or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = &header[pos + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':')?.trim_start();
    let mut depth = 0;
    for (i, ch) in rest.char_indices() {
        match ch {
            '(' => depth += 1,
            ')' => {
                depth -= 1;
                if depth == 0 {
                    return Some(&rest[..=i]);
                }
            }
            ',' | '}' if depth == 0 => return Some(rest[..i].trim()),
            _ => {}
        }
    }
    None
}

/// Writes a row-major float64 array as version-1 `.npy` bytes.
pub fn write_f64(rows: usize, cols: usize, data: &[f64]) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // Pad so that magic + version + len + header + '\n' is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 8);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_our_own_files() {
        let bytes = write_f64(2, 3, &[0.0, 0.1, 1.0, 0.5, 0.25, 0.0]);
        assert_eq!(bytes.len() % 16, 0);
        let a = parse(&bytes, "x.npy").unwrap();
        assert_eq!((a.rows, a.cols), (2, 3));
        assert_eq!(a.data[1], 0.1);
    }

    fn replace(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
        let pos = bytes.windows(from.len()).position(|w| w == from.as_bytes()).unwrap();
        [&bytes[..pos], to.as_bytes(), &bytes[pos + from.len()..]].concat()
    }

    #[test]
    fn rejects_integer_and_3d_arrays() {
        let b = replace(&write_f64(2, 2, &[0.0; 4]), "<f8", "<i8");
        assert!(parse(&b, "x.npy").unwrap_err().to_string().contains("'<i8'"));
        let b = replace(&write_f64(2, 2, &[0.0; 4]), "(2, 2)", "(2,2,1)");
        assert!(parse(&b, "x.npy").unwrap_err().to_string().contains("2-D"));
    }
}
