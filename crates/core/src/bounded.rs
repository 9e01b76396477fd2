//! Reading input files with a size limit: only regular files (a FIFO,
//! `/dev/zero` or a directory fails at once with a clear error), no larger
//! than the limit the caller names, and never more than that read even if
//! the file grows while it is read.

use std::io::{self, Read};
use std::path::Path;

/// Largest map file (a 16384 x 16384 `.npy` of f64 is 2 GiB; its JSON is larger).
pub const MAX_MAP_BYTES: u64 = 4 << 30;
/// Largest plan file (`.plan`, `.waypoints`): 65,535 items fit in far less.
pub const MAX_PLAN_BYTES: u64 = 64 << 20;

/// Opens `path` for reading if it is a regular file (for readers that
/// stream, such as the tlog reader, and need no size limit).
pub fn open_regular(path: &Path) -> io::Result<std::fs::File> {
    regular(path)?;
    std::fs::File::open(path)
}

/// The metadata of `path` if it is a regular file. Looks before opening:
/// opening a FIFO would wait for a writer.
fn regular(path: &Path) -> io::Result<std::fs::Metadata> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, "not a regular file (a device, FIFO or directory)"));
    }
    Ok(meta)
}

/// Reads `path` whole if it is a regular file of at most `limit` bytes.
pub fn read_bounded(path: &Path, limit: u64) -> io::Result<Vec<u8>> {
    let meta = regular(path)?;
    if meta.len() > limit {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("the file is {} bytes, more than the {limit} riskplan reads", meta.len()),
        ));
    }
    let file = std::fs::File::open(path)?;
    let mut out = Vec::with_capacity(meta.len() as usize);
    file.take(limit + 1).read_to_end(&mut out)?;
    if out.len() as u64 > limit {
        return Err(io::Error::new(io::ErrorKind::InvalidData, format!("the file grew past {limit} bytes while read")));
    }
    Ok(out)
}

/// Like [`read_bounded`], as UTF-8 text.
pub fn read_bounded_text(path: &Path, limit: u64) -> io::Result<String> {
    String::from_utf8(read_bounded(path, limit)?)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("not UTF-8 text: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_directories_and_big_files_fail_fast() {
        let d = tempfile::tempdir().unwrap();
        assert!(read_bounded(Path::new("/dev/zero"), 1 << 20).unwrap_err().to_string().contains("not a regular file"));
        assert!(read_bounded(d.path(), 1 << 20).unwrap_err().to_string().contains("not a regular file"));
        let f = d.path().join("f");
        std::fs::write(&f, vec![1u8; 100]).unwrap();
        assert_eq!(read_bounded(&f, 100).unwrap().len(), 100);
        assert!(read_bounded(&f, 99).unwrap_err().to_string().contains("more than the 99"));
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        assert!(read_bounded_text(&f, 10).unwrap_err().to_string().contains("not UTF-8"));
    }
}
