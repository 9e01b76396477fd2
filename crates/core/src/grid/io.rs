//! Loading and saving map files: our georeferenced JSON format (documented
//! in `maps/README.md`) and NumPy `.npy` arrays.

use super::geotiff::{self, RiskModel};
use super::{
    check_risk, npy, GeoRef, Geofence, GridError, LatLon, RiskGrid, RiskMap, DEFAULT_FLIGHT_ALT_M, MAX_CELL_M, MAX_SIDE,
};
use crate::strict_json::ObjectError;
use serde_json::{json, Value};
use std::path::Path;

/// Keys a map file may have. Anything else is rejected, so that a typo such
/// as `geofense` cannot silently drop a fence.
const KNOWN_KEYS: &[&str] = &[
    "width",
    "height",
    "cell_size_m",
    "origin",
    "flight_alt_m",
    "risk",
    "geofence",
    "name",
    "description",
    "generator",
];

/// Overrides applied when loading.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Replaces the map's origin (the north-west corner of cell (0, 0)).
    pub origin: Option<LatLon>,
    /// Replaces the map's cell size, metres (for a GeoTIFF: the cell size it
    /// is resampled to).
    pub cell_size_m: Option<f64>,
    /// How a GeoTIFF's values become risks.
    pub risk_model: RiskModel,
}

/// Refuses a `--cell-size` outside (0, [`MAX_CELL_M`]] metres.
pub fn check_cell_size(cell_size_m: Option<f64>, file: &str) -> Result<(), GridError> {
    match cell_size_m {
        Some(c) if !(c > 0.0 && c <= MAX_CELL_M) => Err(GridError::Field {
            file: file.into(),
            field: "--cell-size".into(),
            reason: format!("is {c}; it must be a number of metres in (0, {MAX_CELL_M}]"),
        }),
        _ => Ok(()),
    }
}

/// Loads a `.json`, `.npy` or GeoTIFF map, validates it and applies its geofence.
pub fn load_map(path: &Path, opts: &LoadOptions) -> Result<RiskMap, GridError> {
    let file = path.display().to_string();
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let bytes = crate::bounded::read_bounded(path, crate::bounded::MAX_MAP_BYTES)
        .map_err(|cause| GridError::Io { path: path.into(), cause })?;
    check_cell_size(opts.cell_size_m, &file)?;
    let mut map = match ext.as_deref() {
        Some("npy") => {
            let a = npy::parse(&bytes, &file)?;
            drop(bytes); // before the grid's own arrays: a big map's peak is one copy less
            if a.rows == 0 || a.cols == 0 || a.rows > MAX_SIDE || a.cols > MAX_SIDE {
                return Err(GridError::BadSize { file, width: a.cols, height: a.rows });
            }
            let grid = RiskGrid::new(a.cols, a.rows, a.data, &file)?;
            let mut map = RiskMap::new(grid, GeoRef::default(), DEFAULT_FLIGHT_ALT_M, &file);
            map.georeferenced = false;
            map
        }
        Some("json") | Some("geojson") => parse_json(&bytes, &file, path)?,
        Some("tif") | Some("tiff") => {
            if opts.origin.is_some() {
                return Err(GridError::Field {
                    file,
                    field: "--origin".into(),
                    reason: "cannot move a GeoTIFF: it carries its own georeference".into(),
                });
            }
            let raster = geotiff::read(&bytes, &file)?;
            drop(bytes);
            geotiff::resample(&raster, &file, opts.cell_size_m, opts.risk_model)?
        }
        _ => return Err(GridError::UnknownFormat { file }),
    };
    if let Some(o) = opts.origin {
        map.georef.origin = o;
        map.georeferenced = true;
    }
    if let Some(c) = opts.cell_size_m {
        map.georef.cell_size_m = c;
    }
    // One policy for where a map may lie, whatever its format and overrides.
    if map.georeferenced {
        let (w, h) = (map.grid.width(), map.grid.height());
        map.georef.check_place(w, h).map_err(|reason| GridError::Field {
            file: file.clone(),
            field: if opts.origin.is_some() { "--origin" } else { "origin" }.into(),
            reason,
        })?;
    }
    if let Some(f) = map.geofence.take() {
        map.apply_geofence(f)?;
    }
    Ok(map)
}

/// The `risk` rows, read one row at a time into a flat row-major vector,
/// checked as they come (the first problem goes to `failed`).
struct RiskRows<'a> {
    width: usize,
    height: usize,
    file: &'a str,
    out: &'a mut Vec<f64>,
    failed: &'a mut Option<GridError>,
}

impl<'de> serde::de::DeserializeSeed<'de> for RiskRows<'_> {
    type Value = ();

    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> serde::de::Visitor<'de> for RiskRows<'_> {
    type Value = ();

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("an array of rows")
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let file = self.file;
        let field = |reason: String| GridError::Field { file: file.into(), field: "risk".into(), reason };
        let mut fail = |e: GridError| {
            *self.failed = Some(e);
            <A::Error as serde::de::Error>::custom("see the map error")
        };
        let mut y = 0;
        // One row at a time: a row is a short-lived tree of `width` numbers.
        while let Some(row) = seq.next_element::<Value>()? {
            if y == self.height {
                let mut n = y + 1;
                while seq.next_element::<serde::de::IgnoredAny>()?.is_some() {
                    n += 1;
                }
                return Err(fail(field(format!("has {n} rows, expected {} (the map's height)", self.height))));
            }
            let Some(row) = row.as_array() else { return Err(fail(field(format!("row {y} is not an array")))) };
            if row.len() != self.width {
                return Err(fail(GridError::NotRectangular {
                    file: file.into(),
                    row: y,
                    expected: self.width,
                    found: row.len(),
                }));
            }
            for (x, r) in row.iter().enumerate() {
                let Some(r) = r.as_f64() else {
                    return Err(fail(GridError::BadRisk {
                        file: file.into(),
                        row: y,
                        column: x,
                        value: r.to_string(),
                        reason: "risk must be a number in [0, 1]",
                    }));
                };
                check_risk(r, file, y, x).map_err(&mut fail)?;
                self.out.push(r);
            }
            y += 1;
        }
        if y != self.height {
            return Err(fail(field(format!("has {y} rows, expected {} (the map's height)", self.height))));
        }
        Ok(())
    }
}

fn json_error(e: serde_json::Error, text: &str, file: &str) -> GridError {
    let mut message = e.to_string();
    if let Some(pos) = message.find(" at line ") {
        message.truncate(pos);
    }
    let line = text.lines().nth(e.line().saturating_sub(1)).unwrap_or("");
    let tail = line.get(e.column().saturating_sub(1)..).unwrap_or("");
    if ["NaN", "Infinity", "-Infinity", "nan", "inf"].iter().any(|t| tail.starts_with(t)) {
        message.push_str(" (JSON has no NaN or Infinity; a risk must be a number in [0, 1])");
    }
    GridError::Json { file: file.into(), line: e.line(), column: e.column(), message }
}

fn parse_json(bytes: &[u8], file: &str, path: &Path) -> Result<RiskMap, GridError> {
    let text = std::str::from_utf8(bytes).map_err(|e| GridError::Field {
        file: file.into(),
        field: "(file)".into(),
        reason: format!("is not UTF-8 text: {e}"),
    })?;
    let field = |name: &str, reason: String| GridError::Field { file: file.into(), field: name.into(), reason };
    // The risk rows stay raw text here and are streamed row by row into one
    // flat vector below: a 4096 x 4096 map never becomes a tree of 16 M values.
    // A key given twice is refused everywhere but in the rows, which their reader checks.
    let raw = match crate::strict_json::object_entries(text, &["risk"]) {
        Ok(m) => m,
        Err(ObjectError::Json(e)) if e.is_data() => return Err(field("(top level)", "must be a JSON object".into())),
        Err(ObjectError::Json(e)) => return Err(json_error(e, text, file)),
        Err(ObjectError::Duplicate(e)) => {
            return Err(GridError::Json { file: file.into(), line: e.line, column: e.column, message: e.to_string() })
        }
    };
    let mut obj = serde_json::Map::new();
    let mut risk_rows = None;
    for (k, v) in raw {
        if k == "risk" {
            risk_rows = Some(v);
        } else {
            obj.insert(k, serde_json::from_str(v.get()).map_err(|e| json_error(e, text, file))?);
        }
    }
    let obj = &obj;
    for k in obj.keys() {
        if !KNOWN_KEYS.contains(&k.as_str()) {
            return Err(field(k, format!("is not a map field (known fields: {})", KNOWN_KEYS.join(", "))));
        }
    }
    let size = |name: &str| -> Result<usize, GridError> {
        let x = obj.get(name).ok_or_else(|| field(name, "is missing".into()))?;
        x.as_u64().map(|n| n as usize).ok_or_else(|| field(name, format!("must be a positive integer, found {x}")))
    };
    let (width, height) = (size("width")?, size("height")?);
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(GridError::BadSize { file: file.into(), width, height });
    }
    let num = |name: &str, v: Option<&Value>| -> Result<f64, GridError> {
        let x = v.ok_or_else(|| field(name, "is missing".into()))?;
        x.as_f64().filter(|f| f.is_finite()).ok_or_else(|| field(name, format!("must be a number, found {x}")))
    };
    let cell_size_m = num("cell_size_m", obj.get("cell_size_m"))?;
    if !(cell_size_m > 0.0 && cell_size_m <= MAX_CELL_M) {
        return Err(field(
            "cell_size_m",
            format!("is {cell_size_m}; it must be a number of metres in (0, {MAX_CELL_M}]"),
        ));
    }
    let origin =
        obj.get("origin").ok_or_else(|| field("origin", "is missing (give {\"lat\": .., \"lon\": ..})".into()))?;
    let lat = num("origin.lat", origin.get("lat"))?;
    let lon = num("origin.lon", origin.get("lon"))?;
    let flight_alt_m = num("flight_alt_m", obj.get("flight_alt_m"))?;
    if !(flight_alt_m > 0.0 && flight_alt_m <= 10_000.0) {
        return Err(field(
            "flight_alt_m",
            format!("is {flight_alt_m}; it must be a height above home in (0, 10000] m"),
        ));
    }
    let rows = risk_rows.ok_or_else(|| field("risk", "is missing".into()))?;
    // Each value takes at least two bytes of JSON: never reserve more than the file can hold.
    let mut risk = Vec::with_capacity((width * height).min(bytes.len() / 2));
    let mut failed = None;
    let seed = RiskRows { width, height, file, out: &mut risk, failed: &mut failed };
    let streamed = serde::de::DeserializeSeed::deserialize(seed, &mut serde_json::Deserializer::from_str(rows.get()));
    if let Some(e) = failed {
        return Err(e);
    }
    streamed.map_err(|_| field("risk", "must be an array of rows".into()))?;
    let kind = obj.get("generator").and_then(|g| g.get("kind")).and_then(Value::as_str);
    let grid = RiskGrid::new(width, height, risk, file)?.with_kind(kind);
    let georef = GeoRef { origin: LatLon { lat, lon }, cell_size_m };
    let mut map = RiskMap::new(grid, georef, flight_alt_m, file);
    map.geofence = match obj.get("geofence") {
        None | Some(Value::Null) => None,
        Some(Value::String(rel)) => Some(Geofence::read(&path.parent().unwrap_or(Path::new(".")).join(rel))?),
        Some(g) => Some(Geofence::from_json(g, file)?),
    };
    Ok(map)
}

/// Writes a map as our JSON format, one risk row per line. `generator`
/// records how the map was made (kept as metadata).
pub fn save_map_json(map: &RiskMap, path: &Path, name: &str, generator: Option<Value>) -> Result<(), GridError> {
    let g = &map.grid;
    let mut s = String::new();
    s.push_str("{\n");
    s.push_str(&format!("  \"name\": {},\n", json!(name)));
    if let Some(gen) = generator {
        s.push_str(&format!("  \"generator\": {gen},\n"));
    }
    s.push_str(&format!("  \"width\": {},\n  \"height\": {},\n", g.width(), g.height()));
    s.push_str(&format!("  \"cell_size_m\": {},\n", json!(map.georef.cell_size_m)));
    s.push_str(&format!(
        "  \"origin\": {{\"lat\": {}, \"lon\": {}}},\n",
        json!(map.georef.origin.lat),
        json!(map.georef.origin.lon)
    ));
    s.push_str(&format!("  \"flight_alt_m\": {},\n", json!(map.flight_alt_m)));
    if let Some(f) = &map.geofence {
        s.push_str(&format!("  \"geofence\": {},\n", f.to_json()));
    }
    s.push_str("  \"risk\": [\n");
    for y in 0..g.height() {
        let row: Vec<String> = (0..g.width()).map(|x| fmt_risk(map.unfenced_risk(y * g.width() + x))).collect();
        s.push_str(&format!("    [{}]{}\n", row.join(", "), if y + 1 < g.height() { "," } else { "" }));
    }
    s.push_str("  ]\n}\n");
    std::fs::write(path, s).map_err(|cause| GridError::Io { path: path.into(), cause })
}

fn fmt_risk(r: f64) -> String {
    if r == 0.0 {
        "0".into()
    } else if r == 1.0 {
        "1".into()
    } else {
        json!(r).to_string()
    }
}
