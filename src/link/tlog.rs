//! Telemetry logs (`.tlog`), the format QGroundControl and MAVProxy write
//! and read: records of an 8-byte big-endian timestamp in microseconds
//! since the Unix epoch followed by one raw MAVLink frame (v1 or v2,
//! signature included when the frame is signed).

use std::io::{self, Read, Write};
use std::time::{SystemTime, UNIX_EPOCH};

/// Appends records to a tlog.
pub struct TlogWriter<W: Write> {
    out: W,
}

impl<W: Write> TlogWriter<W> {
    /// A writer on `out`.
    pub fn new(out: W) -> Self {
        TlogWriter { out }
    }

    /// Writes one frame stamped with the current time.
    pub fn write_frame(&mut self, frame: &[u8]) -> io::Result<()> {
        let us = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64);
        self.write_frame_at(us, frame)
    }

    /// Writes one frame with the given timestamp.
    pub fn write_frame_at(&mut self, micros: u64, frame: &[u8]) -> io::Result<()> {
        self.out.write_all(&micros.to_be_bytes())?;
        self.out.write_all(frame)
    }

    /// Flushes the underlying writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// One record read from a tlog.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogRecord {
    /// Microseconds since the Unix epoch.
    pub micros: u64,
    /// The raw frame, magic byte first.
    pub frame: Vec<u8>,
}

/// The length of the frame starting at `buf[0]`, if it is a MAVLink frame.
pub fn frame_len(buf: &[u8]) -> Option<usize> {
    match buf.first()? {
        0xFE => Some(6 + *buf.get(1)? as usize + 2),
        0xFD => {
            let payload = *buf.get(1)? as usize;
            let incompat = *buf.get(2)?;
            Some(10 + payload + 2 + if incompat & 0x01 != 0 { 13 } else { 0 })
        }
        _ => None,
    }
}

/// What a tlog held.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct TlogContents {
    /// The whole records, in order.
    pub records: Vec<TlogRecord>,
    /// Bytes after the last whole record: the recording was cut there (a
    /// crash, a full disk) and is read up to the cut.
    pub cut_bytes: usize,
}

/// Reads every record of a tlog. Bytes that do not start a frame after a
/// timestamp are skipped one at a time until the records line up again, so
/// a torn last record or stray bytes do not stop the read.
pub fn read_tlog(input: impl Read) -> io::Result<Vec<TlogRecord>> {
    read_tlog_contents(input).map(|c| c.records)
}

/// Like [`read_tlog`], also saying whether the recording was cut.
pub fn read_tlog_contents(mut input: impl Read) -> io::Result<TlogContents> {
    let mut buf = Vec::new();
    input.read_to_end(&mut buf)?;
    let mut out = Vec::new();
    let (mut i, mut end) = (0, 0);
    while i + 9 <= buf.len() {
        let micros = u64::from_be_bytes(buf[i..i + 8].try_into().expect("8 bytes"));
        match frame_len(&buf[i + 8..]) {
            Some(n) if i + 8 + n <= buf.len() => {
                out.push(TlogRecord { micros, frame: buf[i + 8..i + 8 + n].to_vec() });
                i += 8 + n;
                end = i;
            }
            _ => i += 1,
        }
    }
    Ok(TlogContents { records: out, cut_bytes: buf.len() - end })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_stray_bytes_are_skipped() {
        let v1 = [0xFE, 2, 0, 1, 1, 0, 7, 7, 0xAA, 0xBB];
        let v2_signed: Vec<u8> = [vec![0xFD, 1, 1, 0, 5, 1, 1, 0, 0, 0, 9, 0xCC, 0xDD], vec![0; 13]].concat();
        let mut bytes = Vec::new();
        {
            let mut w = TlogWriter::new(&mut bytes);
            w.write_frame_at(1, &v1).unwrap();
            w.write_frame_at(2, &v2_signed).unwrap();
        }
        bytes.extend_from_slice(&[0x00, 0x13]); // a torn tail
        assert_eq!(read_tlog_contents(&bytes[..]).unwrap().cut_bytes, 2);
        let r = read_tlog(&bytes[..]).unwrap();
        assert_eq!(r, vec![TlogRecord { micros: 1, frame: v1.to_vec() }, TlogRecord { micros: 2, frame: v2_signed }]);
    }
}
