//! GeoTIFF risk rasters: read a single-band GeoTIFF (the `tiff` crate) in
//! WGS84 longitude/latitude (EPSG:4326) or a WGS84 UTM zone (EPSG:326xx
//! north, 327xx south; projected with `proj4rs`, a port of PROJ), and
//! resample it onto riskplan's grid on the local tangent plane.
//!
//! The grid covers the raster's footprint: its origin is the north-west
//! corner of the footprint's bounding box on the tangent plane at the
//! raster's north-west corner, its cells `cell_size_m` square (the raster's
//! own pixel size by default, the larger side). Each grid cell takes the
//! maximum risk of every raster pixel its square overlaps (found from the
//! pixel bounding box of its four corners, so never less risky than the
//! source); a cell that overlaps nodata, NaN or the outside of the raster
//! is blocked.
//!
//! Values are risks in [0, 1] ([`RiskModel::Direct`]), or population
//! densities in people per km² turned into risks by
//! [`RiskModel::Density`].

use super::error::GridError;
use super::{GeoRef, LatLon, RiskGrid, RiskMap, MAX_SIDE};
use super::{DEFAULT_FLIGHT_ALT_M, MAX_CELL_M};
use std::io::Cursor;
use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

/// The keys of the density model, for messages.
pub const DENSITY_KEYS: &str = "area=M2 or aircraft=CLASS | width=M,mass=KG,speed=M/S[,angle=DEG]; \
    failure=P (per cell) or rate=PER_HOUR; shelter=S";

/// How a band's values become risks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum RiskModel {
    /// The values are risks in [0, 1] (1 blocked); anything else is refused.
    #[default]
    Direct,
    /// The values are population densities (people per km², >= 0). The risk
    /// of crossing a cell is the probability that the vehicle comes down in
    /// it (`failure`) times the probability that the impact hurts at least
    /// one person: `r = failure * (1 - exp(-rho * area * (1 - shelter)))`,
    /// with `rho` in people per m². This is the ground-casualty model of
    /// Dalamagkidis, Valavanis and Piegl (2008) that JARUS SORA's ground
    /// risk (Annex F) builds on, with the Poisson chance of at least one
    /// casualty in place of the expected number.
    Density {
        /// Lethal (critical) area of an impact, m² (given, or from the
        /// aircraft by [`super::ground_risk::Aircraft::critical_area_m2`]).
        area_m2: f64,
        /// Probability of an uncontrolled descent while crossing one cell.
        failure: f64,
        /// Share of people sheltered from the impact, [0, 1).
        shelter: f64,
        /// Uncontrolled descents per metre flown, when given as a rate per
        /// flight hour: `failure` is then this times the cell size
        /// ([`RiskModel::at_cell_size`]).
        failure_per_m: Option<f64>,
    },
}

impl RiskModel {
    /// The density model's defaults: an 8 m² lethal area (a vehicle of about
    /// 1 m span, SORA's smallest class), a 1e-3 chance of coming down per
    /// cell crossed, no shelter.
    pub const DENSITY_DEFAULTS: RiskModel =
        RiskModel::Density { area_m2: 8.0, failure: 1e-3, shelter: 0.0, failure_per_m: None };

    /// Parses `direct` or `density[:KEY=VALUE,...]` with the keys of
    /// [`DENSITY_KEYS`]: the lethal area given (`area`) or from an aircraft
    /// (`aircraft` = an Annex F class of 1, 3, 8, 20 or 40 m, or `width`,
    /// `mass`, `speed` and optionally `angle`); the chance of coming down
    /// per cell (`failure`) or per flight hour (`rate`, at `speed` or the
    /// class's cruise speed); `shelter`.
    pub fn parse(s: &str) -> Result<RiskModel, String> {
        let s = s.trim();
        if s == "direct" {
            return Ok(RiskModel::Direct);
        }
        let Some(rest) = s.strip_prefix("density") else {
            return Err(format!("`{s}` is not a risk model; use direct or density[:{DENSITY_KEYS}]"));
        };
        let RiskModel::Density { mut area_m2, mut failure, mut shelter, mut failure_per_m } = Self::DENSITY_DEFAULTS
        else {
            unreachable!("the defaults are a density model")
        };
        let mut given = std::collections::BTreeMap::new();
        let rest = rest.strip_prefix(':').unwrap_or(rest);
        for part in rest.split(',').filter(|p| !p.is_empty()) {
            let (k, v) = part.split_once('=').ok_or_else(|| format!("`{part}` is not KEY=VALUE"))?;
            let k = k.trim();
            let text = v.trim();
            let v: f64 = text
                .strip_suffix('m')
                .filter(|_| k == "aircraft")
                .unwrap_or(text)
                .parse()
                .map_err(|_| format!("{k}: `{text}` is not a number"))?;
            if given.insert(k.to_string(), v).is_some() {
                return Err(format!("{k} is given twice"));
            }
            match k {
                "area" if v > 0.0 && v.is_finite() => area_m2 = v,
                "failure" if v > 0.0 && v <= 1.0 => failure = v,
                "shelter" if (0.0..1.0).contains(&v) => shelter = v,
                "failure_per_m" if v > 0.0 && v.is_finite() => failure_per_m = Some(v),
                "rate" if v > 0.0 && v.is_finite() => {}
                "aircraft" | "width" | "mass" | "speed" | "angle" => {}
                "area" => return Err(format!("area is {v}; it must be a positive number of m²")),
                "failure" => return Err(format!("failure is {v}; it must be a probability in (0, 1]")),
                "shelter" => return Err(format!("shelter is {v}; it must be in [0, 1)")),
                "rate" | "failure_per_m" => return Err(format!("{k} is {v}; it must be a positive number")),
                other => return Err(format!("unknown density parameter `{other}` ({DENSITY_KEYS})")),
            }
        }
        let aircraft = Self::aircraft_of(&given)?;
        if given.contains_key("speed") && aircraft.is_none() && !given.contains_key("rate") {
            return Err("speed is the speed of an aircraft (with width and mass) or the one a rate is flown at".into());
        }
        if let Some(a) = &aircraft {
            if given.contains_key("area") {
                return Err(
                    "give the lethal area (area) or the aircraft (aircraft, width, mass, speed), not both".into()
                );
            }
            area_m2 = a.critical_area_m2();
        }
        if let Some(&rate) = given.get("rate") {
            if given.contains_key("failure") || given.contains_key("failure_per_m") {
                return Err(
                    "give the chance of coming down per cell (failure) or per flight hour (rate), not both".into()
                );
            }
            let speed = given.get("speed").copied().or(aircraft.map(|a| a.cruise_mps)).ok_or_else(|| {
                "rate (descents per flight hour) needs the speed over the ground: give speed=M/S or aircraft=CLASS"
                    .to_string()
            })?;
            failure_per_m = Some(rate / (speed * 3600.0));
        }
        Ok(RiskModel::Density { area_m2, failure, shelter, failure_per_m })
    }

    /// The aircraft the keys describe, if any: a class (`aircraft`), with
    /// any of `width`, `mass`, `speed`, `angle` replacing its values, or all
    /// of `width`, `mass` and `speed` without one.
    fn aircraft_of(
        given: &std::collections::BTreeMap<String, f64>,
    ) -> Result<Option<super::ground_risk::Aircraft>, String> {
        use super::ground_risk::{Aircraft, CLASSES, DEFAULT_IMPACT_ANGLE_DEG};
        let keys = ["aircraft", "width", "mass", "angle"];
        if !keys.iter().any(|k| given.contains_key(*k)) {
            return Ok(None);
        }
        let mut a = match given.get("aircraft") {
            Some(&w) => Aircraft::class(w).ok_or_else(|| {
                let classes: Vec<String> = CLASSES.iter().map(|c| format!("{}m", c.0)).collect();
                format!("aircraft={w}m is not an Annex F class ({}); or give width, mass and speed", classes.join(", "))
            })?,
            None => {
                let need =
                    |k: &str| given.get(k).copied().ok_or_else(|| format!("an aircraft without a class needs {k}"));
                Aircraft {
                    width_m: need("width")?,
                    mass_kg: need("mass")?,
                    cruise_mps: need("speed")?,
                    impact_angle_deg: DEFAULT_IMPACT_ANGLE_DEG,
                }
            }
        };
        for (k, slot) in [("width", &mut a.width_m), ("mass", &mut a.mass_kg), ("speed", &mut a.cruise_mps)] {
            if let Some(&v) = given.get(k) {
                *slot = v;
            }
        }
        if let Some(&v) = given.get("angle") {
            a.impact_angle_deg = v;
        }
        a.check()?;
        Ok(Some(a))
    }

    /// This model for cells of `cell_m` metres: a chance of coming down per
    /// metre becomes one per cell crossed.
    pub fn at_cell_size(self, cell_m: f64) -> RiskModel {
        match self {
            RiskModel::Density { area_m2, shelter, failure_per_m: Some(q), .. } => {
                RiskModel::Density { area_m2, failure: (q * cell_m).min(1.0), shelter, failure_per_m: Some(q) }
            }
            m => m,
        }
    }

    /// Its description, as `parse` reads it.
    pub fn describe(&self) -> String {
        match self {
            RiskModel::Direct => "direct".into(),
            RiskModel::Density { area_m2, shelter, failure_per_m: Some(q), .. } => {
                format!("density:area={area_m2},failure_per_m={q},shelter={shelter}")
            }
            RiskModel::Density { area_m2, failure, shelter, failure_per_m: None } => {
                format!("density:area={area_m2},failure={failure},shelter={shelter}")
            }
        }
    }

    /// The risk of a valid value (see [`Self::check`]).
    pub fn risk(&self, v: f64) -> f64 {
        match *self {
            RiskModel::Direct => v,
            RiskModel::Density { area_m2, failure, shelter, .. } => {
                let rho = v / 1e6;
                (failure * -(-rho * area_m2 * (1.0 - shelter)).exp_m1()).min(0.999_999)
            }
        }
    }

    /// Why `v` is not a value of this model's band, if it is not.
    fn check(&self, v: f64) -> Option<String> {
        match self {
            RiskModel::Direct if !(0.0..=1.0).contains(&v) => Some(format!(
                "{v}, which is not a risk in [0, 1]; if the band is a population density (people per km²), \
                 read it with --risk-model density"
            )),
            RiskModel::Density { .. } if !(v >= 0.0 && v.is_finite()) => {
                Some(format!("{v}, which is not a population density (people per km², >= 0)"))
            }
            _ => None,
        }
    }
}

/// The raster's coordinate reference system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crs {
    /// EPSG:4326: x is longitude, y latitude, in degrees.
    Wgs84,
    /// EPSG:326zz (north) or 327zz (south): x easting, y northing, metres.
    Utm {
        /// Zone, 1..=60.
        zone: u8,
        /// Southern hemisphere.
        south: bool,
    },
}

impl Crs {
    /// Its EPSG code.
    pub fn epsg(&self) -> u32 {
        match *self {
            Crs::Wgs84 => 4326,
            Crs::Utm { zone, south } => (if south { 32700 } else { 32600 }) + u32::from(zone),
        }
    }
}

/// A decoded single-band GeoTIFF.
#[derive(Debug, Clone)]
pub struct Raster {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// Row-major values, row 0 north.
    pub values: Vec<f64>,
    /// The nodata value (GDAL_NODATA), if any.
    pub nodata: Option<f64>,
    /// Its CRS.
    pub crs: Crs,
    /// Model x of the north-west corner of pixel (0, 0).
    pub x0: f64,
    /// Model y of that corner.
    pub y0: f64,
    /// Pixel width in model units.
    pub sx: f64,
    /// Pixel height in model units (y decreases down the rows).
    pub sy: f64,
}

const KEY_MODEL_TYPE: u16 = 1024;
const KEY_RASTER_TYPE: u16 = 1025;
const KEY_GEOGRAPHIC_TYPE: u16 = 2048;
const KEY_PROJECTED_TYPE: u16 = 3072;
const RASTER_PIXEL_IS_POINT: u16 = 2;

fn bad(file: &str, reason: impl Into<String>) -> GridError {
    GridError::Tiff { file: file.into(), reason: reason.into() }
}

/// Decodes `bytes` (a GeoTIFF file) into a [`Raster`].
pub fn read(bytes: &[u8], file: &str) -> Result<Raster, GridError> {
    let tiff_err = |e: tiff::TiffError| bad(file, format!("not a readable TIFF: {e}"));
    let mut limits = Limits::default();
    limits.decoding_buffer_size = 1 << 30;
    let mut d = Decoder::new(Cursor::new(bytes)).map_err(tiff_err)?.with_limits(limits);
    let (w, h) = d.dimensions().map_err(tiff_err)?;
    let (width, height) = (w as usize, h as usize);
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(bad(file, format!("the raster is {width} x {height} pixels; each side must be in 1..={MAX_SIDE}")));
    }
    let samples = d.find_tag_unsigned::<u16>(Tag::SamplesPerPixel).map_err(tiff_err)?.unwrap_or(1);
    if samples != 1 {
        return Err(bad(
            file,
            format!("it has {samples} bands; riskplan reads a single-band raster (gdal_translate -b N)"),
        ));
    }
    let keys = d
        .find_tag_unsigned_vec::<u16>(Tag::GeoKeyDirectoryTag)
        .map_err(tiff_err)?
        .ok_or_else(|| bad(file, "it has no GeoKeyDirectory: a plain TIFF, not a GeoTIFF"))?;
    let key =
        |id: u16| -> Option<u16> { keys.get(4..)?.chunks_exact(4).find(|k| k[0] == id && k[1] == 0).map(|k| k[3]) };
    let crs = match (key(KEY_MODEL_TYPE), key(KEY_GEOGRAPHIC_TYPE), key(KEY_PROJECTED_TYPE)) {
        (Some(1), _, Some(code)) if (32601..=32660).contains(&code) => {
            Crs::Utm { zone: (code - 32600) as u8, south: false }
        }
        (Some(1), _, Some(code)) if (32701..=32760).contains(&code) => {
            Crs::Utm { zone: (code - 32700) as u8, south: true }
        }
        (Some(2), Some(4326), _) => Crs::Wgs84,
        (model, geo, proj) => {
            let what = match (model, geo, proj) {
                (Some(1), _, Some(c)) => format!("projected EPSG:{c}"),
                (Some(1), _, None) => "a user-defined projection".into(),
                (Some(2), Some(c), _) => format!("geographic EPSG:{c}"),
                _ => "no usable CRS keys".into(),
            };
            return Err(bad(
                file,
                format!(
                    "its CRS is {what}; riskplan reads EPSG:4326 or a WGS84 UTM zone (EPSG:326xx, 327xx): \
                     reproject it, e.g. gdalwarp -t_srs EPSG:4326"
                ),
            ));
        }
    };
    if d.find_tag(Tag::ModelTransformationTag).map_err(tiff_err)?.is_some() {
        return Err(bad(
            file,
            "it is placed by a ModelTransformation (rotated or sheared); warp it north-up with gdalwarp",
        ));
    }
    let mut doubles = |tag: Tag, name: &str| -> Result<Vec<f64>, GridError> {
        let v = d.find_tag(tag).map_err(tiff_err)?.ok_or_else(|| bad(file, format!("it has no {name} tag")))?;
        v.into_f64_vec().map_err(tiff_err)
    };
    let scale = doubles(Tag::ModelPixelScaleTag, "ModelPixelScale")?;
    let tie = doubles(Tag::ModelTiepointTag, "ModelTiepoint")?;
    let (sx, sy) = (scale.first().copied().unwrap_or(0.0), scale.get(1).copied().unwrap_or(0.0));
    if !(sx > 0.0 && sy > 0.0 && sx.is_finite() && sy.is_finite()) || tie.len() < 6 {
        return Err(bad(file, format!("its pixel scale {scale:?} or tie point {tie:?} is not usable")));
    }
    let (mut x0, mut y0) = (tie[3] - tie[0] * sx, tie[4] + tie[1] * sy);
    if key(KEY_RASTER_TYPE) == Some(RASTER_PIXEL_IS_POINT) {
        // The tie point is the centre of its pixel.
        x0 -= sx / 2.0;
        y0 += sy / 2.0;
    }
    let nodata = match d.find_tag(Tag::GdalNodata).map_err(tiff_err)? {
        None => None,
        Some(v) => {
            let s = v.into_string().map_err(tiff_err)?;
            let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
            Some(s.parse::<f64>().map_err(|_| bad(file, format!("its GDAL_NODATA `{s}` is not a number")))?)
        }
    };
    // GDAL compares nodata in the band's own type: a float32 band's 1e30 is the f32 nearest 1e30.
    let in_band = |lo: f64, hi: f64| nodata.filter(|v| v.fract() == 0.0 && *v >= lo && *v <= hi);
    let (values, nodata): (Vec<f64>, Option<f64>) = match d.read_image().map_err(tiff_err)? {
        DecodingResult::U8(v) => (v.into_iter().map(f64::from).collect(), in_band(0.0, u8::MAX as f64)),
        DecodingResult::U16(v) => (v.into_iter().map(f64::from).collect(), in_band(0.0, u16::MAX as f64)),
        DecodingResult::U32(v) => (v.into_iter().map(f64::from).collect(), in_band(0.0, u32::MAX as f64)),
        DecodingResult::I8(v) => (v.into_iter().map(f64::from).collect(), in_band(i8::MIN as f64, i8::MAX as f64)),
        DecodingResult::I16(v) => (v.into_iter().map(f64::from).collect(), in_band(i16::MIN as f64, i16::MAX as f64)),
        DecodingResult::I32(v) => (v.into_iter().map(f64::from).collect(), in_band(i32::MIN as f64, i32::MAX as f64)),
        DecodingResult::F32(v) => (v.into_iter().map(f64::from).collect(), nodata.map(|n| n as f32 as f64)),
        DecodingResult::F64(v) => (v, nodata),
        _ => return Err(bad(file, "its sample type is not supported (use 8/16/32-bit integers or 32/64-bit floats)")),
    };
    if values.len() != width * height {
        return Err(bad(file, format!("it decoded to {} values for {width} x {height} pixels", values.len())));
    }
    Ok(Raster { width, height, values, nodata, crs, x0, y0, sx, sy })
}

/// Converts between WGS84 latitude/longitude and the raster's model coordinates.
struct Projection {
    utm: Option<(proj4rs::Proj, proj4rs::Proj)>,
}

impl Projection {
    fn new(crs: Crs, file: &str) -> Result<Self, GridError> {
        let utm = match crs {
            Crs::Wgs84 => None,
            Crs::Utm { zone, south } => {
                let s = format!(
                    "+proj=utm +zone={zone}{} +datum=WGS84 +units=m +no_defs",
                    if south { " +south" } else { "" }
                );
                let p = proj4rs::Proj::from_proj_string(&s).map_err(|e| bad(file, format!("UTM zone {zone}: {e}")))?;
                let ll = proj4rs::Proj::from_proj_string("+proj=longlat +datum=WGS84 +no_defs")
                    .map_err(|e| bad(file, format!("WGS84: {e}")))?;
                Some((p, ll))
            }
        };
        Ok(Projection { utm })
    }

    fn to_model(&self, p: LatLon) -> Option<(f64, f64)> {
        match &self.utm {
            None => Some((p.lon, p.lat)),
            Some((utm, ll)) => {
                let mut pt = (p.lon.to_radians(), p.lat.to_radians(), 0.0);
                proj4rs::transform::transform(ll, utm, &mut pt).ok()?;
                Some((pt.0, pt.1))
            }
        }
    }

    fn to_latlon(&self, x: f64, y: f64) -> Option<LatLon> {
        match &self.utm {
            None => Some(LatLon { lat: y, lon: (x + 180.0).rem_euclid(360.0) - 180.0 }),
            Some((utm, ll)) => {
                let mut pt = (x, y, 0.0);
                proj4rs::transform::transform(utm, ll, &mut pt).ok()?;
                Some(LatLon { lat: pt.1.to_degrees(), lon: pt.0.to_degrees() })
            }
        }
    }
}

/// Resamples `raster` onto a grid of `cell_size_m` cells (the raster's own
/// pixel size by default), turning values into risks by `model`.
pub fn resample(raster: &Raster, file: &str, cell_size_m: Option<f64>, model: RiskModel) -> Result<RiskMap, GridError> {
    for (k, &v) in raster.values.iter().enumerate() {
        if raster.nodata == Some(v) || v.is_nan() {
            continue;
        }
        if let Some(why) = model.check(v) {
            return Err(bad(
                file,
                format!("pixel (column {}, row {}) holds {why}", k % raster.width, k / raster.width),
            ));
        }
    }
    let proj = Projection::new(raster.crs, file)?;
    let model_at = |i: f64, j: f64| (raster.x0 + i * raster.sx, raster.y0 - j * raster.sy);
    let latlon_at = |i: f64, j: f64| {
        let (x, y) = model_at(i, j);
        proj.to_latlon(x, y).ok_or_else(|| bad(file, format!("pixel corner ({i}, {j}) cannot be projected to WGS84")))
    };
    let nw = latlon_at(0.0, 0.0)?;
    if !(nw.lat.abs() < super::georef::MAX_ABS_LAT && nw.lon.abs() <= 180.0) {
        return Err(bad(
            file,
            format!("its north-west corner {:.6}, {:.6} is not a place riskplan can fly", nw.lat, nw.lon),
        ));
    }
    let plane = GeoRef { origin: nw, cell_size_m: 1.0 };
    // The footprint on the tangent plane, from points along the raster's edges.
    let (w, h) = (raster.width as f64, raster.height as f64);
    let (mut e0, mut e1, mut n0, mut n1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    const STEPS: usize = 32;
    for k in 0..=STEPS {
        let t = k as f64 / STEPS as f64;
        for (i, j) in [(t * w, 0.0), (t * w, h), (0.0, t * h), (w, t * h)] {
            let (e, n) = plane.latlon_to_enu(latlon_at(i, j)?);
            (e0, e1, n0, n1) = (e0.min(e), e1.max(e), n0.min(n), n1.max(n));
        }
    }
    let cell = match cell_size_m {
        Some(c) => c,
        None => {
            // The raster's own pixel size at its centre, the larger side.
            let c = latlon_at(w / 2.0, h / 2.0)?;
            let (ce, cn) = plane.latlon_to_enu(c);
            let (ae, an) = plane.latlon_to_enu(latlon_at(w / 2.0 + 1.0, h / 2.0)?);
            let (be, bn) = plane.latlon_to_enu(latlon_at(w / 2.0, h / 2.0 + 1.0)?);
            (ae - ce).hypot(an - cn).max((be - ce).hypot(bn - cn))
        }
    };
    if !(cell > 0.0 && cell <= MAX_CELL_M) {
        return Err(bad(file, format!("the cell size would be {cell} m; give --cell-size in (0, {}]", MAX_CELL_M)));
    }
    let gw = ((e1 - e0) / cell - 1e-6).ceil().max(1.0) as usize;
    let gh = ((n1 - n0) / cell - 1e-6).ceil().max(1.0) as usize;
    if gw > MAX_SIDE || gh > MAX_SIDE {
        return Err(bad(file, format!("at {cell} m cells the grid would be {gw} x {gh}; use a larger --cell-size")));
    }
    let georef = GeoRef { origin: plane.enu_to_latlon(e0, n1), cell_size_m: cell };
    let model = model.at_cell_size(cell);
    // Every grid corner in pixel coordinates.
    let mut corners = Vec::with_capacity((gw + 1) * (gh + 1));
    for y in 0..=gh {
        for x in 0..=gw {
            let p = georef.grid_to_latlon(x as f64, y as f64);
            let (mut mx, my) = proj.to_model(p).unwrap_or((f64::NAN, f64::NAN));
            if proj.utm.is_none() {
                // Longitudes within half a turn of the raster's west edge: a
                // raster past 180°E (x up to 540) is read there, not blocked.
                mx = raster.x0 + (mx - raster.x0 + 180.0).rem_euclid(360.0) - 180.0;
            }
            corners.push(((mx - raster.x0) / raster.sx, (raster.y0 - my) / raster.sy));
        }
    }
    const EDGE: f64 = 1e-7;
    let mut risk = vec![1.0; gw * gh];
    for y in 0..gh {
        for x in 0..gw {
            let c = [
                corners[y * (gw + 1) + x],
                corners[y * (gw + 1) + x + 1],
                corners[(y + 1) * (gw + 1) + x],
                corners[(y + 1) * (gw + 1) + x + 1],
            ];
            if c.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
                continue;
            }
            let (pi0, pi1) = c.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
            let (pj0, pj1) = c.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
            let (i0, i1) = ((pi0 + EDGE).floor(), (pi1 - EDGE).ceil());
            let (j0, j1) = ((pj0 + EDGE).floor(), (pj1 - EDGE).ceil());
            if i0 < 0.0 || j0 < 0.0 || i1 > w || j1 > h {
                continue; // overlaps the outside of the raster: blocked
            }
            let mut r = 0.0f64;
            'pixels: for j in j0 as usize..(j1 as usize).max(j0 as usize + 1) {
                for i in i0 as usize..(i1 as usize).max(i0 as usize + 1) {
                    let v = raster.values[j * raster.width + i];
                    if raster.nodata == Some(v) || v.is_nan() {
                        r = 1.0;
                        break 'pixels;
                    }
                    r = r.max(model.risk(v));
                }
            }
            risk[y * gw + x] = r;
        }
    }
    let grid = RiskGrid::new(gw, gh, risk, file)?;
    Ok(RiskMap::new(grid, georef, DEFAULT_FLIGHT_ALT_M, file))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn risk_models_parse_and_convert() {
        assert_eq!(RiskModel::parse("direct"), Ok(RiskModel::Direct));
        assert_eq!(RiskModel::parse("density"), Ok(RiskModel::DENSITY_DEFAULTS));
        let m = RiskModel::parse("density:area=20,failure=0.01,shelter=0.5").unwrap();
        assert_eq!(m, RiskModel::Density { area_m2: 20.0, failure: 0.01, shelter: 0.5, failure_per_m: None });
        // 10,000 people per km² = 0.01 per m²: 1 - exp(-0.01 * 20 * 0.5) = 0.0952.
        assert!((m.risk(10_000.0) - 0.01 * (1.0 - (-0.1f64).exp())).abs() < 1e-15);
        assert_eq!(m.risk(0.0), 0.0);
        for bad in [
            "densty",
            "density:area=0",
            "density:failure=2",
            "density:shelter=1",
            "density:speed=3",
            "density:area",
            "density:colour=3",
            "density:aircraft=5",
            "density:area=8,aircraft=3",
            "density:rate=1e-4",
        ] {
            assert!(RiskModel::parse(bad).is_err(), "{bad}");
        }
        assert!(RiskModel::Direct.check(1.5).is_some() && RiskModel::Direct.check(0.5).is_none());
    }
}
