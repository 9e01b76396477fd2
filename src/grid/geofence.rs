//! Geofences: an inclusion polygon and exclusion polygons in lat/lon, and
//! their conservative rasterisation onto the grid.
//!
//! A cell is blocked when any part of it lies outside the inclusion polygon
//! or inside an exclusion polygon. In grid coordinates a cell is the closed
//! square [x, x+1] x [y, y+1]; it is blocked by a polygon's boundary when
//! any boundary segment touches that square (touching counts, so a fence
//! that runs along a cell edge blocks the cell), and otherwise by whether
//! its centre is inside (even-odd rule).

use super::{GeoRef, GridError, LatLon};
use serde_json::Value;

/// A geofence in geodetic coordinates.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Geofence {
    /// The region the vehicle must stay inside; `None` means the grid itself.
    pub inclusion: Option<Vec<LatLon>>,
    /// Regions the vehicle must stay out of.
    pub exclusions: Vec<Vec<LatLon>>,
}

impl Geofence {
    /// Parses the `geofence` field: either our form
    /// `{"inclusion": [{"lat", "lon"}, ...], "exclusions": [[...], ...]}` or a
    /// GeoJSON FeatureCollection whose Polygon features carry
    /// `"properties": {"fence": "inclusion" | "exclusion"}`.
    pub fn from_json(v: &Value, file: &str) -> Result<Self, GridError> {
        let bad = |reason: String| GridError::Geofence { file: file.into(), reason };
        let obj = v.as_object().ok_or_else(|| bad("must be an object".into()))?;
        if obj.get("type").and_then(Value::as_str) == Some("FeatureCollection") {
            return Self::from_geojson(v, file);
        }
        for key in obj.keys() {
            if key != "inclusion" && key != "exclusions" {
                return Err(bad(format!(
                    "has unknown key `{key}` (expected `inclusion` and `exclusions`, or a GeoJSON FeatureCollection)"
                )));
            }
        }
        let inclusion = match obj.get("inclusion") {
            None | Some(Value::Null) => None,
            Some(p) => Some(parse_latlon_ring(p, file, "inclusion")?),
        };
        let mut exclusions = Vec::new();
        if let Some(ex) = obj.get("exclusions") {
            let arr = ex.as_array().ok_or_else(|| bad("`exclusions` must be an array of polygons".into()))?;
            for (k, p) in arr.iter().enumerate() {
                exclusions.push(parse_latlon_ring(p, file, &format!("exclusions[{k}]"))?);
            }
        }
        Ok(Geofence { inclusion, exclusions })
    }

    fn from_geojson(v: &Value, file: &str) -> Result<Self, GridError> {
        let bad = |reason: String| GridError::Geofence { file: file.into(), reason };
        let feats = v["features"].as_array().ok_or_else(|| bad("FeatureCollection has no `features` array".into()))?;
        let mut fence = Geofence::default();
        for (k, f) in feats.iter().enumerate() {
            let role = f["properties"]["fence"].as_str().ok_or_else(|| {
                bad(format!("features[{k}] needs \"properties\": {{\"fence\": \"inclusion\"}} or \"exclusion\""))
            })?;
            let geom = &f["geometry"];
            let polys: Vec<&Value> = match geom["type"].as_str() {
                Some("Polygon") => vec![&geom["coordinates"]],
                Some("MultiPolygon") => geom["coordinates"].as_array().map(|a| a.iter().collect()).unwrap_or_default(),
                other => {
                    return Err(bad(format!(
                        "features[{k}].geometry must be a Polygon or MultiPolygon, found {other:?}"
                    )))
                }
            };
            for p in polys {
                // The outer ring only; holes are not supported in fences.
                let ring = p.get(0).ok_or_else(|| bad(format!("features[{k}] has an empty polygon")))?;
                let ring = parse_lonlat_ring(ring, file, k)?;
                match role {
                    "inclusion" if fence.inclusion.is_none() => fence.inclusion = Some(ring),
                    "inclusion" => return Err(bad(format!("features[{k}]: only one inclusion polygon is supported"))),
                    "exclusion" => fence.exclusions.push(ring),
                    other => {
                        return Err(bad(format!(
                            "features[{k}].properties.fence is \"{other}\", expected \"inclusion\" or \"exclusion\""
                        )))
                    }
                }
            }
        }
        Ok(fence)
    }

    /// The fence in our JSON form.
    pub fn to_json(&self) -> Value {
        let ring =
            |r: &Vec<LatLon>| Value::Array(r.iter().map(|p| serde_json::json!({"lat": p.lat, "lon": p.lon})).collect());
        let mut o = serde_json::Map::new();
        if let Some(inc) = &self.inclusion {
            o.insert("inclusion".into(), ring(inc));
        }
        o.insert("exclusions".into(), Value::Array(self.exclusions.iter().map(ring).collect()));
        Value::Object(o)
    }

    /// Blocked-cell mask (row-major, true = blocked by the fence).
    pub fn rasterize(&self, georef: &GeoRef, width: usize, height: usize) -> Vec<bool> {
        let project =
            |ring: &Vec<LatLon>| -> Vec<(f64, f64)> { ring.iter().map(|&p| georef.latlon_to_grid(p)).collect() };
        let mut blocked = vec![false; width * height];
        if let Some(inc) = &self.inclusion {
            let poly = project(inc);
            let inside = centres_inside(&poly, width, height);
            let touched = boundary_cells(&poly, width, height);
            for i in 0..blocked.len() {
                blocked[i] |= touched[i] || !inside[i];
            }
        }
        for ex in &self.exclusions {
            let poly = project(ex);
            let inside = centres_inside(&poly, width, height);
            let touched = boundary_cells(&poly, width, height);
            for i in 0..blocked.len() {
                blocked[i] |= touched[i] || inside[i];
            }
        }
        blocked
    }
}

fn parse_latlon_ring(v: &Value, file: &str, field: &str) -> Result<Vec<LatLon>, GridError> {
    let bad = |reason: String| GridError::Geofence { file: file.into(), reason };
    let arr = v.as_array().ok_or_else(|| bad(format!("`{field}` must be an array of {{\"lat\", \"lon\"}} points")))?;
    let mut ring = Vec::with_capacity(arr.len());
    for (i, p) in arr.iter().enumerate() {
        let lat = p["lat"].as_f64();
        let lon = p["lon"].as_f64();
        match (lat, lon) {
            (Some(lat), Some(lon)) => ring.push(check_point(lat, lon, file, &format!("{field}[{i}]"))?),
            _ => return Err(bad(format!("`{field}[{i}]` must be {{\"lat\": number, \"lon\": number}}"))),
        }
    }
    close_and_check(ring, file, field)
}

fn parse_lonlat_ring(v: &Value, file: &str, k: usize) -> Result<Vec<LatLon>, GridError> {
    let bad = |reason: String| GridError::Geofence { file: file.into(), reason };
    let arr = v.as_array().ok_or_else(|| bad(format!("features[{k}] ring must be an array of [lon, lat]")))?;
    let mut ring = Vec::with_capacity(arr.len());
    for (i, p) in arr.iter().enumerate() {
        match (p.get(0).and_then(Value::as_f64), p.get(1).and_then(Value::as_f64)) {
            (Some(lon), Some(lat)) => ring.push(check_point(lat, lon, file, &format!("features[{k}] vertex {i}"))?),
            _ => return Err(bad(format!("features[{k}] vertex {i} must be [lon, lat]"))),
        }
    }
    close_and_check(ring, file, &format!("features[{k}]"))
}

fn check_point(lat: f64, lon: f64, file: &str, field: &str) -> Result<LatLon, GridError> {
    if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
        return Err(GridError::Geofence {
            file: file.into(),
            reason: format!("`{field}` ({lat}, {lon}) is not a valid latitude/longitude"),
        });
    }
    Ok(LatLon { lat, lon })
}

fn close_and_check(mut ring: Vec<LatLon>, file: &str, field: &str) -> Result<Vec<LatLon>, GridError> {
    if ring.len() > 1 && ring.first() == ring.last() {
        ring.pop();
    }
    if ring.len() < 3 {
        return Err(GridError::Geofence {
            file: file.into(),
            reason: format!("`{field}` needs at least 3 distinct vertices"),
        });
    }
    Ok(ring)
}

/// Whether each cell centre is inside the polygon (even-odd rule), by scanlines.
fn centres_inside(poly: &[(f64, f64)], width: usize, height: usize) -> Vec<bool> {
    let mut inside = vec![false; width * height];
    let mut xs = Vec::new();
    for y in 0..height {
        let yc = y as f64 + 0.5;
        xs.clear();
        for k in 0..poly.len() {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            if (a.1 <= yc) != (b.1 <= yc) {
                xs.push(a.0 + (yc - a.1) / (b.1 - a.1) * (b.0 - a.0));
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks(2) {
            if let [x0, x1] = *pair {
                for x in 0..width {
                    let xc = x as f64 + 0.5;
                    if xc > x0 && xc < x1 {
                        inside[y * width + x] = true;
                    }
                }
            }
        }
    }
    inside
}

/// Cells whose closed square any polygon edge touches.
fn boundary_cells(poly: &[(f64, f64)], width: usize, height: usize) -> Vec<bool> {
    let mut touched = vec![false; width * height];
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        let clamp = |v: f64, n: usize| v.floor().clamp(0.0, n as f64 - 1.0) as usize;
        // Cells whose squares can touch the segment's bounding box (squares are closed,
        // so a box edge on an integer line touches the cells on both sides).
        let (x0, x1) = (a.0.min(b.0), a.0.max(b.0));
        let (y0, y1) = (a.1.min(b.1), a.1.max(b.1));
        if x1 < 0.0 || y1 < 0.0 || x0 > width as f64 || y0 > height as f64 {
            continue;
        }
        let (cx0, cx1) = (clamp(x0 - 1.0, width), clamp(x1, width));
        let (cy0, cy1) = (clamp(y0 - 1.0, height), clamp(y1, height));
        for cy in cy0..=cy1 {
            for cx in cx0..=cx1 {
                if segment_touches_box(a, b, (cx as f64, cy as f64), (cx as f64 + 1.0, cy as f64 + 1.0)) {
                    touched[cy * width + cx] = true;
                }
            }
        }
    }
    touched
}

/// Liang-Barsky: does segment a-b touch the closed box [lo, hi]?
fn segment_touches_box(a: (f64, f64), b: (f64, f64), lo: (f64, f64), hi: (f64, f64)) -> bool {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0 - lo.0), (dx, hi.0 - a.0), (-dy, a.1 - lo.1), (dy, hi.1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_fence(g: &GeoRef, x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<LatLon> {
        vec![g.grid_to_latlon(x0, y0), g.grid_to_latlon(x1, y0), g.grid_to_latlon(x1, y1), g.grid_to_latlon(x0, y1)]
    }

    #[test]
    fn inclusion_blocks_every_cell_partly_outside() {
        let g = GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 };
        // Inclusion from 0.5 to 3.5 in both axes: only cells (1..=2, 1..=2) lie wholly inside.
        let fence = Geofence { inclusion: Some(square_fence(&g, 0.5, 0.5, 3.5, 3.5)), exclusions: vec![] };
        let m = fence.rasterize(&g, 5, 5);
        for y in 0..5 {
            for x in 0..5 {
                let free = (1..=2).contains(&x) && (1..=2).contains(&y);
                assert_eq!(m[y * 5 + x], !free, "cell {x},{y}");
            }
        }
    }

    #[test]
    fn exclusion_blocks_every_cell_it_touches() {
        let g = GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 };
        // A small exclusion strictly inside cell (2, 2), and one spanning 0.2..1.2 in x.
        let fence = Geofence {
            inclusion: None,
            exclusions: vec![square_fence(&g, 2.4, 2.4, 2.6, 2.6), square_fence(&g, 0.2, 4.2, 1.2, 4.8)],
        };
        let m = fence.rasterize(&g, 5, 5);
        let blocked: Vec<usize> = (0..25).filter(|&i| m[i]).collect();
        assert_eq!(blocked, vec![12, 20, 21]);
    }

    #[test]
    fn parses_geojson_with_lon_lat_order() {
        let v: Value = serde_json::from_str(
            r#"{"type":"FeatureCollection","features":[
              {"type":"Feature","properties":{"fence":"inclusion"},
               "geometry":{"type":"Polygon","coordinates":[[[8.0,47.0],[8.1,47.0],[8.1,46.9],[8.0,47.0]]]}}]}"#,
        )
        .unwrap();
        let f = Geofence::from_json(&v, "f.json").unwrap();
        let inc = f.inclusion.unwrap();
        assert_eq!(inc.len(), 3);
        assert_eq!(inc[1], LatLon { lat: 47.0, lon: 8.1 });
    }
}
