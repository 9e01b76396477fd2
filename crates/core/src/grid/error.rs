//! Errors for maps and their validation. Each names the file, the field and
//! the place so a person can fix the input.

use super::Cell;
use std::path::PathBuf;

/// Why a map, or a cell on it, was rejected.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The file could not be read or written.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error (in the message, so not a `source`, which would say it twice).
        cause: std::io::Error,
    },
    /// The file is not valid JSON.
    #[error("{file}: invalid JSON at line {line}, column {column}: {message}")]
    Json {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What the parser said (with a hint where we have one).
        message: String,
    },
    /// A field is missing or has the wrong type or value.
    #[error("{file}: field `{field}` {reason}")]
    Field {
        /// The file.
        file: String,
        /// The field's path, e.g. `origin.lat`.
        field: String,
        /// Why it was rejected.
        reason: String,
    },
    /// The `risk` rows do not all have `width` values.
    #[error("{file}: field `risk` row {row} has {found} values, expected {expected} (the map's width); rows must be rectangular")]
    NotRectangular {
        /// The file.
        file: String,
        /// 0-based row.
        row: usize,
        /// Values expected.
        expected: usize,
        /// Values found.
        found: usize,
    },
    /// One risk value is not a number in [0, 1].
    #[error("{file}: field `risk` at row {row}, column {column} is {value}: {reason}")]
    BadRisk {
        /// The file.
        file: String,
        /// 0-based row (y).
        row: usize,
        /// 0-based column (x).
        column: usize,
        /// The offending value as written.
        value: String,
        /// Why.
        reason: &'static str,
    },
    /// Width or height is zero or larger than [`super::MAX_SIDE`].
    #[error(
        "{file}: map size {width} x {height} (`width` x `height`) is not allowed (each side must be 1 to {max} cells)", max = super::MAX_SIDE
    )]
    BadSize {
        /// The file.
        file: String,
        /// Width in cells.
        width: usize,
        /// Height in cells.
        height: usize,
    },
    /// The `.npy` file is not a 2-D float32 or float64 array.
    #[error("{file}: not a usable .npy risk map: {reason}")]
    Npy {
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
    /// The geofence is malformed.
    #[error("{file}: field `geofence` {reason}")]
    Geofence {
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
    /// A GeoTIFF that cannot be used, and why.
    #[error("{file}: {reason}")]
    Tiff {
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
    /// The file extension is none of `.json`, `.npy`, `.tif`.
    #[error("{file}: unknown map format (expected a .json, .npy or .tif GeoTIFF file)")]
    UnknownFormat {
        /// The file.
        file: String,
    },
    /// A start or goal lies outside the grid.
    #[error("{file}: {what} cell {cell} is outside the {width} x {height} grid (x must be < {width}, y < {height})")]
    CellOutside {
        /// The map file.
        file: String,
        /// "start" or "goal".
        what: &'static str,
        /// The cell given.
        cell: Cell,
        /// Grid width.
        width: usize,
        /// Grid height.
        height: usize,
    },
    /// A start or goal is on a blocked cell.
    #[error("{file}: {what} cell {cell} is blocked (risk 1 or outside the geofence)")]
    CellBlocked {
        /// The map file.
        file: String,
        /// "start" or "goal".
        what: &'static str,
        /// The cell given.
        cell: Cell,
    },
}

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Input: GridError);
