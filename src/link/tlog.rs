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

pub use super::frame::frame_len;

/// What a tlog held (tests only, `--features test-hooks`).
#[cfg(any(test, feature = "test-hooks"))]
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct TlogContents {
    /// The whole records, in order.
    pub records: Vec<TlogRecord>,
    /// Bytes after the last whole record: the recording was cut there (a
    /// crash, a full disk) and is read up to the cut.
    pub cut_bytes: usize,
}

/// The longest MAVLink frame: a v2 header, 255 payload bytes, CRC and signature.
const MAX_FRAME: usize = 10 + 255 + 2 + 13;

/// Reads a tlog record by record, holding only a small window of the file:
/// a multi-gigabyte recording replays in constant memory. Bytes that do not
/// start a frame after a timestamp are skipped one at a time until the
/// records line up again, so a torn last record or stray bytes do not stop
/// the read; [`TlogReader::cut_bytes`] says how many trailing bytes were
/// not a whole record.
pub struct TlogReader<R> {
    input: R,
    buf: Vec<u8>,
    start: usize,
    eof: bool,
    skipped: usize,
    cut_bytes: usize,
}

impl<R: Read> TlogReader<R> {
    /// Reads from `input`.
    pub fn new(input: R) -> Self {
        TlogReader { input, buf: Vec::with_capacity(1 << 16), start: 0, eof: false, skipped: 0, cut_bytes: 0 }
    }

    /// After the last record: bytes at the end that were not a whole record.
    pub fn cut_bytes(&self) -> usize {
        self.cut_bytes
    }

    /// Makes at least one whole record's worth of bytes available, unless the input ends.
    fn fill(&mut self) -> io::Result<()> {
        while !self.eof && self.buf.len() - self.start < 8 + MAX_FRAME {
            if self.start > 0 {
                self.buf.drain(..self.start);
                self.start = 0;
            }
            let mut chunk = [0u8; 1 << 16];
            match self.input.read(&mut chunk) {
                Ok(0) => self.eof = true,
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
}

impl<R: Read> Iterator for TlogReader<R> {
    type Item = io::Result<TlogRecord>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Err(e) = self.fill() {
                return Some(Err(e));
            }
            let avail = &self.buf[self.start..];
            if avail.len() < 9 {
                self.cut_bytes = self.skipped + avail.len();
                return None;
            }
            let micros = u64::from_be_bytes(avail[..8].try_into().expect("8 bytes"));
            match frame_len(&avail[8..]) {
                Some(n) if 8 + n <= avail.len() => {
                    let frame = avail[8..8 + n].to_vec();
                    self.start += 8 + n;
                    self.skipped = 0;
                    return Some(Ok(TlogRecord { micros, frame }));
                }
                _ => {
                    self.start += 1;
                    self.skipped += 1;
                }
            }
        }
    }
}

/// Reads every record of a tlog, and whether it was cut (see
/// [`TlogReader`] to stream them, as replay does). For tests only
/// (`--features test-hooks`).
#[cfg(any(test, feature = "test-hooks"))]
pub fn read_tlog_contents(input: impl Read) -> io::Result<TlogContents> {
    let mut reader = TlogReader::new(input);
    let records = reader.by_ref().collect::<io::Result<Vec<_>>>()?;
    Ok(TlogContents { records, cut_bytes: reader.cut_bytes() })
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
        let c = read_tlog_contents(&bytes[..]).unwrap();
        assert_eq!(c.cut_bytes, 2);
        let r = c.records;
        assert_eq!(r, vec![TlogRecord { micros: 1, frame: v1.to_vec() }, TlogRecord { micros: 2, frame: v2_signed }]);
    }

    #[test]
    fn the_streaming_reader_reads_records_across_its_window_in_constant_memory() {
        // 20,000 records (about 600 KB) read one byte at a time from a reader
        // that never returns more than 7 bytes: the same records, and the
        // window never holds more than one chunk plus a record.
        struct Trickle<'a>(&'a [u8]);
        impl Read for Trickle<'_> {
            fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
                let n = self.0.len().min(out.len()).min(7);
                out[..n].copy_from_slice(&self.0[..n]);
                self.0 = &self.0[n..];
                Ok(n)
            }
        }
        let mut bytes = Vec::new();
        {
            let mut w = TlogWriter::new(&mut bytes);
            for k in 0..20_000u64 {
                let frame = [0xFE, 3, k as u8, 1, 1, 0, 1, 2, 3, 0xAA, 0xBB];
                w.write_frame_at(k, &frame).unwrap();
                if k % 1000 == 0 {
                    w.write_frame_at(k, &[0x55, 0x66]).unwrap(); // stray bytes between records
                }
            }
        }
        let mut reader = TlogReader::new(Trickle(&bytes));
        let mut n = 0u64;
        for r in reader.by_ref() {
            let r = r.unwrap();
            if r.frame[0] == 0xFE {
                assert_eq!(r.micros, n);
                n += 1;
            }
        }
        assert_eq!(n, 20_000);
        assert_eq!(reader.cut_bytes(), 0);
        assert!(reader.buf.capacity() <= 1 << 17, "window {}", reader.buf.capacity());
    }
}
