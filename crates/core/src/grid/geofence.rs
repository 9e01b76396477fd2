//! Geofences: an inclusion zone and exclusion zones in lat/lon, each a
//! polygon that may have holes, and their conservative rasterisation onto
//! the grid.
//!
//! A cell is blocked when any part of it lies outside the inclusion zone or
//! inside an exclusion zone. The hole of an inclusion zone is no-fly; the
//! hole of an exclusion zone is flyable. In grid coordinates a cell is the
//! closed square [x, x+1] x [y, y+1]; it is blocked by a ring when any ring
//! segment touches that square (touching counts, so a fence that runs along
//! a cell edge blocks the cell), and otherwise by whether its centre is
//! inside (even-odd rule).
//!
//! GeoJSON is read with the `geojson` crate and follows RFC 7946: positions
//! are `[lon, lat]` in WGS84 (a `crs` member naming anything else is
//! refused); every polygon is checked with `geo`'s validation (a ring that
//! crosses itself is refused with the two crossing edges).

use super::{GeoRef, GridError, LatLon};
use geo::{LineIntersection, Validation};
use serde_json::Value;
use std::path::Path;

/// A polygon: its outer ring and its holes (rings are unclosed: the last
/// vertex is not a copy of the first).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Zone {
    /// The outer ring.
    pub outer: Vec<LatLon>,
    /// Holes inside it.
    pub holes: Vec<Vec<LatLon>>,
}

impl Zone {
    /// A zone without holes.
    pub fn ring(outer: Vec<LatLon>) -> Self {
        Zone { outer, holes: Vec::new() }
    }

    fn rings(&self) -> impl Iterator<Item = &Vec<LatLon>> {
        std::iter::once(&self.outer).chain(&self.holes)
    }
}

/// A geofence in geodetic coordinates.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Geofence {
    /// The region the vehicle must stay inside; `None` means the grid itself.
    pub inclusion: Option<Zone>,
    /// Regions the vehicle must stay out of.
    pub exclusions: Vec<Zone>,
}

/// CRS names that mean WGS84 longitude/latitude (RFC 7946's only datum).
const WGS84: &[&str] = &[
    "urn:ogc:def:crs:OGC:1.3:CRS84",
    "urn:ogc:def:crs:OGC::CRS84",
    "CRS84",
    "EPSG:4326",
    "urn:ogc:def:crs:EPSG::4326",
];

impl Geofence {
    /// Reads a geofence file (GeoJSON or our form), within the map size limit.
    pub fn read(path: &Path) -> Result<Self, GridError> {
        let text = crate::bounded::read_bounded_text(path, crate::bounded::MAX_MAP_BYTES)
            .map_err(|cause| GridError::Io { path: path.into(), cause })?;
        let name = path.display().to_string();
        crate::strict_json::check_unique_keys(&text).map_err(|e| GridError::Json {
            file: name.clone(),
            line: e.line,
            column: e.column,
            message: e.to_string(),
        })?;
        let v: Value = serde_json::from_str(&text).map_err(|e| GridError::Json {
            file: name.clone(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        Self::from_json(&v, &name)
    }

    /// Parses the `geofence` field: either our form
    /// `{"inclusion": RING | {"outer": RING, "holes": [RING, ..]}, "exclusions": [..]}`
    /// with `RING = [{"lat", "lon"}, ...]`, or a GeoJSON FeatureCollection
    /// whose Polygon and MultiPolygon features carry
    /// `"properties": {"fence": "inclusion" | "exclusion"}`.
    pub fn from_json(v: &Value, file: &str) -> Result<Self, GridError> {
        let bad = |reason: String| GridError::Geofence { file: file.into(), reason };
        let obj = v.as_object().ok_or_else(|| bad("must be an object".into()))?;
        if obj.contains_key("type") {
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
            Some(p) => Some(parse_zone(p, file, "inclusion")?),
        };
        let mut exclusions = Vec::new();
        if let Some(ex) = obj.get("exclusions") {
            let arr = ex.as_array().ok_or_else(|| bad("`exclusions` must be an array of polygons".into()))?;
            for (k, p) in arr.iter().enumerate() {
                exclusions.push(parse_zone(p, file, &format!("exclusions[{k}]"))?);
            }
        }
        Ok(Geofence { inclusion, exclusions })
    }

    fn from_geojson(v: &Value, file: &str) -> Result<Self, GridError> {
        let bad = |reason: String| GridError::Geofence { file: file.into(), reason };
        let gj = serde_json::from_value::<geojson::GeoJson>(v.clone())
            .map_err(|e| bad(format!("is not valid GeoJSON: {e}")))?;
        let geojson::GeoJson::FeatureCollection(fc) = gj else {
            return Err(bad("must be a GeoJSON FeatureCollection of Polygon features".into()));
        };
        check_crs(fc.foreign_members.as_ref(), file, "the FeatureCollection")?;
        let mut fence = Geofence::default();
        for (k, f) in fc.features.iter().enumerate() {
            check_crs(f.foreign_members.as_ref(), file, &format!("features[{k}]"))?;
            let role = f.property("fence").and_then(Value::as_str).ok_or_else(|| {
                bad(format!("features[{k}] needs \"properties\": {{\"fence\": \"inclusion\"}} or \"exclusion\""))
            })?;
            use geojson::GeometryValue as G;
            let polys: Vec<&geojson::PolygonType> = match f.geometry.as_ref().map(|g| &g.value) {
                Some(G::Polygon { coordinates }) => vec![coordinates],
                Some(G::MultiPolygon { coordinates }) => coordinates.iter().collect(),
                other => {
                    let found = other.map_or("no geometry".to_string(), |g| g.type_name().to_string());
                    return Err(bad(format!(
                        "features[{k}].geometry must be a Polygon or MultiPolygon, found {found}"
                    )));
                }
            };
            for (j, p) in polys.into_iter().enumerate() {
                let field = if j == 0 { format!("features[{k}]") } else { format!("features[{k}] polygon {j}") };
                let mut rings = Vec::with_capacity(p.len());
                for (r, ring) in p.iter().enumerate() {
                    let what = if r == 0 { format!("{field} outer ring") } else { format!("{field} hole {}", r - 1) };
                    let pts = ring
                        .iter()
                        .enumerate()
                        .map(|(i, pos)| match pos.as_slice() {
                            [lon, lat, ..] => check_point(*lat, *lon, file, &format!("{what} vertex {i}")),
                            _ => Err(bad(format!("{what} vertex {i} must be [lon, lat]"))),
                        })
                        .collect::<Result<Vec<_>, _>>()?;
                    rings.push(close_and_check(pts, file, &what)?);
                }
                if rings.is_empty() {
                    return Err(bad(format!("{field} has an empty polygon")));
                }
                let outer = rings.remove(0);
                let zone = validated(Zone { outer, holes: rings }, file, &field)?;
                match role {
                    "inclusion" if fence.inclusion.is_none() => fence.inclusion = Some(zone),
                    "inclusion" => return Err(bad(format!("{field}: only one inclusion polygon is supported"))),
                    "exclusion" => fence.exclusions.push(zone),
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

    /// The fence in our JSON form (zones with holes as `{"outer", "holes"}`).
    pub fn to_json(&self) -> Value {
        let ring = |r: &Vec<LatLon>| -> Value {
            Value::Array(r.iter().map(|p| serde_json::json!({"lat": p.lat, "lon": p.lon})).collect())
        };
        let zone = |z: &Zone| -> Value {
            if z.holes.is_empty() {
                ring(&z.outer)
            } else {
                serde_json::json!({"outer": ring(&z.outer), "holes": z.holes.iter().map(ring).collect::<Vec<_>>()})
            }
        };
        let mut o = serde_json::Map::new();
        if let Some(inc) = &self.inclusion {
            o.insert("inclusion".into(), zone(inc));
        }
        o.insert("exclusions".into(), Value::Array(self.exclusions.iter().map(zone).collect()));
        Value::Object(o)
    }

    /// Refuses a fence with a vertex more than one cell outside the map
    /// (a typo in a coordinate, or a fence drawn for another map).
    pub fn check_within(&self, georef: &GeoRef, width: usize, height: usize, file: &str) -> Result<(), GridError> {
        let zones = self.inclusion.iter().map(|z| ("inclusion".to_string(), z));
        let zones = zones.chain(self.exclusions.iter().enumerate().map(|(k, z)| (format!("exclusion {k}"), z)));
        for (name, z) in zones {
            for (r, ring) in z.rings().enumerate() {
                for (i, p) in ring.iter().enumerate() {
                    let (x, y) = georef.latlon_to_grid(*p);
                    if x < -1.0 || y < -1.0 || x > width as f64 + 1.0 || y > height as f64 + 1.0 {
                        let which = if r == 0 { "outer ring".to_string() } else { format!("hole {}", r - 1) };
                        return Err(GridError::Geofence {
                            file: file.into(),
                            reason: format!(
                                "{name} {which} vertex {i} ({}, {}) lies outside the map ({width} x {height} cells of {} m \
                                 from ({}, {})), more than one cell beyond its edge",
                                p.lat, p.lon, georef.cell_size_m, georef.origin.lat, georef.origin.lon
                            ),
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// The polygons an autopilot can hold (one inclusion ring, exclusion
    /// rings, no holes): the inclusion's outer ring, its holes as
    /// exclusions, and the exclusions that have no holes. An exclusion with
    /// holes cannot be sent as a polygon; its cells are left to the caller.
    pub fn autopilot_polygons(&self) -> (Option<Vec<LatLon>>, Vec<Vec<LatLon>>) {
        let inc = self.inclusion.as_ref();
        let mut ex: Vec<Vec<LatLon>> = inc.map(|z| z.holes.clone()).unwrap_or_default();
        ex.extend(self.exclusions.iter().filter(|z| z.holes.is_empty()).map(|z| z.outer.clone()));
        (inc.map(|z| z.outer.clone()), ex)
    }

    /// Blocked-cell mask (row-major, true = blocked by the fence).
    pub fn rasterize(&self, georef: &GeoRef, width: usize, height: usize) -> Vec<bool> {
        let project =
            |ring: &Vec<LatLon>| -> Vec<(f64, f64)> { ring.iter().map(|&p| georef.latlon_to_grid(p)).collect() };
        let mut blocked = vec![false; width * height];
        let touch = |ring: &Vec<LatLon>, blocked: &mut Vec<bool>| {
            for (b, t) in blocked.iter_mut().zip(boundary_cells(&project(ring), width, height)) {
                *b |= t;
            }
        };
        if let Some(inc) = &self.inclusion {
            let inside = centres_inside(&project(&inc.outer), width, height);
            for (b, i) in blocked.iter_mut().zip(inside) {
                *b |= !i;
            }
            for hole in inc.rings() {
                touch(hole, &mut blocked);
            }
            for hole in &inc.holes {
                for (b, i) in blocked.iter_mut().zip(centres_inside(&project(hole), width, height)) {
                    *b |= i;
                }
            }
        }
        for ex in &self.exclusions {
            let mut inside = centres_inside(&project(&ex.outer), width, height);
            for hole in &ex.holes {
                for (v, h) in inside.iter_mut().zip(centres_inside(&project(hole), width, height)) {
                    *v &= !h;
                }
            }
            for (b, i) in blocked.iter_mut().zip(inside) {
                *b |= i;
            }
            for ring in ex.rings() {
                touch(ring, &mut blocked);
            }
        }
        blocked
    }
}

/// Refuses a `crs` member that names anything but WGS84 longitude/latitude.
fn check_crs(members: Option<&serde_json::Map<String, Value>>, file: &str, what: &str) -> Result<(), GridError> {
    let Some(crs) = members.and_then(|m| m.get("crs")) else { return Ok(()) };
    let name = crs.pointer("/properties/name").and_then(Value::as_str);
    match name {
        Some(n) if WGS84.iter().any(|w| w.eq_ignore_ascii_case(n)) => Ok(()),
        _ => Err(GridError::Geofence {
            file: file.into(),
            reason: format!(
                "{what} has a `crs` of {crs}; riskplan reads GeoJSON as RFC 7946 does, in WGS84 longitude/latitude \
                 only: reproject the file to WGS84 (EPSG:4326) and drop the `crs` member"
            ),
        }),
    }
}

/// Checks a zone with `geo`'s polygon validation; a self-intersection is
/// reported with the two edges that cross.
fn validated(zone: Zone, file: &str, field: &str) -> Result<Zone, GridError> {
    let to_geo = |r: &Vec<LatLon>| geo::LineString::from(r.iter().map(|p| (p.lon, p.lat)).collect::<Vec<_>>());
    let poly = geo::Polygon::new(to_geo(&zone.outer), zone.holes.iter().map(to_geo).collect());
    if let Err(e) = poly.check_validation() {
        let place = zone.rings().enumerate().find_map(|(r, ring)| crossing(ring).map(|c| (r, c)));
        let place = match place {
            Some((r, (a, b))) => {
                let which = if r == 0 { "the outer ring".to_string() } else { format!("hole {}", r - 1) };
                format!(": in {which}, edge {a} (vertex {a} to {}) crosses edge {b}", a + 1)
            }
            None => String::new(),
        };
        return Err(GridError::Geofence {
            file: file.into(),
            reason: format!("{field} is not a valid polygon ({e}){place}"),
        });
    }
    Ok(zone)
}

/// An edge of a ring, with its index, for the sweep.
#[derive(Debug, Clone, Copy)]
struct Edge(usize, geo::Line<f64>);

impl geo::algorithm::sweep::Cross for Edge {
    type Scalar = f64;
    fn line(&self) -> geo::Line<f64> {
        self.1
    }
}

/// Two non-adjacent edges of `ring` that intersect (the pair with the
/// lowest indices), found by a Bentley-Ottmann sweep: O((n + k) log n) for
/// n edges and k intersections, so a 32k-vertex ring is answered at once.
fn crossing(ring: &[LatLon]) -> Option<(usize, usize)> {
    let n = ring.len();
    let edges = (0..n).map(|k| {
        let (a, b) = (ring[k], ring[(k + 1) % n]);
        Edge(k, geo::Line::new((a.lon, a.lat), (b.lon, b.lat)))
    });
    geo::algorithm::sweep::Intersections::from_iter(edges)
        .filter_map(|(a, b, x)| {
            let (a, b) = (a.0.min(b.0), a.0.max(b.0));
            // Neighbours meet at their shared vertex, and only there.
            let neighbours = b == a + 1 || (a == 0 && b == n - 1);
            let at_shared_vertex = matches!(x, LineIntersection::SinglePoint { is_proper: false, .. });
            (!(neighbours && at_shared_vertex)).then_some((a, b))
        })
        .min()
}

fn parse_zone(v: &Value, file: &str, field: &str) -> Result<Zone, GridError> {
    let zone = match v {
        Value::Object(o) => {
            if let Some(k) = o.keys().find(|k| *k != "outer" && *k != "holes") {
                return Err(GridError::Geofence {
                    file: file.into(),
                    reason: format!("`{field}` has unknown key `{k}` (expected `outer` and `holes`)"),
                });
            }
            let outer = parse_latlon_ring(o.get("outer").unwrap_or(&Value::Null), file, &format!("{field}.outer"))?;
            let holes = match o.get("holes") {
                None => Vec::new(),
                Some(Value::Array(hs)) => hs
                    .iter()
                    .enumerate()
                    .map(|(h, r)| parse_latlon_ring(r, file, &format!("{field}.holes[{h}]")))
                    .collect::<Result<_, _>>()?,
                Some(_) => {
                    return Err(GridError::Geofence {
                        file: file.into(),
                        reason: format!("`{field}.holes` must be an array of rings"),
                    })
                }
            };
            Zone { outer, holes }
        }
        _ => Zone::ring(parse_latlon_ring(v, file, field)?),
    };
    validated(zone, file, field)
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

fn check_point(lat: f64, lon: f64, file: &str, field: &str) -> Result<LatLon, GridError> {
    LatLon::new(lat, lon)
        .map_err(|reason| GridError::Geofence { file: file.into(), reason: format!("`{field}` {reason}") })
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
pub(crate) fn segment_touches_box(a: (f64, f64), b: (f64, f64), lo: (f64, f64), hi: (f64, f64)) -> bool {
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
        let fence = Geofence { inclusion: Some(Zone::ring(square_fence(&g, 0.5, 0.5, 3.5, 3.5))), exclusions: vec![] };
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
            exclusions: vec![
                Zone::ring(square_fence(&g, 2.4, 2.4, 2.6, 2.6)),
                Zone::ring(square_fence(&g, 0.2, 4.2, 1.2, 4.8)),
            ],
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
        assert_eq!(inc.outer.len(), 3);
        assert_eq!(inc.outer[1], LatLon { lat: 47.0, lon: 8.1 });
    }

    /// GeoJSON of one zone on a 10 x 10 map of 10 m cells at 47N 8E, in grid
    /// coordinates: an outer square and a hole square.
    fn geojson_zone(g: &GeoRef, role: &str, outer: [f64; 4], hole: Option<[f64; 4]>, extra: &str) -> Value {
        let ring = |[x0, y0, x1, y1]: [f64; 4]| {
            let pts = square_fence(g, x0, y0, x1, y1);
            let mut v: Vec<[f64; 2]> = pts.iter().map(|p| [p.lon, p.lat]).collect();
            v.push(v[0]);
            v
        };
        let mut rings = vec![ring(outer)];
        rings.extend(hole.map(ring));
        let text = format!(
            r#"{{"type":"FeatureCollection",{extra}"features":[{{"type":"Feature","properties":{{"fence":"{role}"}},
              "geometry":{{"type":"Polygon","coordinates":{}}}}}]}}"#,
            serde_json::to_string(&rings).unwrap()
        );
        serde_json::from_str(&text).unwrap()
    }

    #[test]
    fn holes_are_honoured_an_inclusion_hole_is_no_fly_an_exclusion_hole_is_flyable() {
        let g = GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 };
        let inc = Geofence::from_json(
            &geojson_zone(&g, "inclusion", [0.0, 0.0, 10.0, 10.0], Some([3.5, 3.5, 6.5, 6.5]), ""),
            "f",
        )
        .unwrap();
        let m = inc.rasterize(&g, 10, 10);
        // Cells 3..=6 touch or lie in the hole: blocked; cell 1,1 is free.
        assert!((3..=6).all(|x| (3..=6).all(|y| m[y * 10 + x])));
        assert!(!m[11] && !m[2 * 10 + 2] && !m[7 * 10 + 7]);
        let ex = Geofence::from_json(
            &geojson_zone(&g, "exclusion", [1.5, 1.5, 8.5, 8.5], Some([3.5, 3.5, 6.5, 6.5]), ""),
            "f",
        )
        .unwrap();
        let m = ex.rasterize(&g, 10, 10);
        // Cells wholly inside the hole (4..=5) are flyable; the ring of cells in between is not.
        assert!((4..=5).all(|x| (4..=5).all(|y| !m[y * 10 + x])));
        assert!(m[2 * 10 + 2] && m[3 * 10 + 4] && m[8 * 10 + 8] && m[11]);
        assert!(!m[0] && !m[9 * 10 + 9]);
        // The autopilot cannot hold an exclusion with a hole: it is not sent as a polygon.
        assert!(ex.autopilot_polygons().1.is_empty());
        assert_eq!(inc.autopilot_polygons().1.len(), 1, "the inclusion's hole goes as an exclusion");
        // Our form round-trips holes.
        assert_eq!(Geofence::from_json(&ex.to_json(), "f").unwrap(), ex);
    }

    #[test]
    fn foreign_crs_self_intersections_and_fences_off_the_map_are_refused_with_their_place() {
        let g = GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 };
        let crs = r#""crs":{"type":"name","properties":{"name":"urn:ogc:def:crs:EPSG::3857"}},"#;
        let e = Geofence::from_json(&geojson_zone(&g, "inclusion", [0.0, 0.0, 5.0, 5.0], None, crs), "f").unwrap_err();
        assert!(e.to_string().contains("WGS84") && e.to_string().contains("3857"), "{e}");
        let ok_crs = r#""crs":{"type":"name","properties":{"name":"urn:ogc:def:crs:OGC:1.3:CRS84"}},"#;
        assert!(Geofence::from_json(&geojson_zone(&g, "inclusion", [0.0, 0.0, 5.0, 5.0], None, ok_crs), "f").is_ok());
        // A bow tie: edges 0 and 2 cross.
        let p = |x: f64, y: f64| g.grid_to_latlon(x, y);
        let bow = serde_json::json!({"inclusion": [p(0.0, 0.0), p(5.0, 5.0), p(5.0, 0.0), p(0.0, 5.0)]});
        let e = Geofence::from_json(&bow, "f").unwrap_err().to_string();
        assert!(e.contains("self-intersection") && e.contains("edge 0") && e.contains("crosses edge 2"), "{e}");
        // 32k vertices on a circle, two of them swapped: edges k and k + 2 cross (found by the sweep).
        let (n, k) = (32_768usize, 20_000usize);
        let mut ring: Vec<LatLon> = (0..n)
            .map(|i| {
                let t = i as f64 / n as f64 * std::f64::consts::TAU;
                LatLon { lat: 47.0 + 0.01 * t.sin(), lon: 8.0 + 0.01 * t.cos() }
            })
            .collect();
        ring.swap(k + 1, k + 2);
        let e = Geofence::from_json(&serde_json::json!({ "inclusion": ring }), "f").unwrap_err().to_string();
        assert!(e.contains(&format!("edge {k} ")) && e.contains(&format!("crosses edge {}", k + 2)), "{e}");
        // A hole outside its outer ring.
        let v = geojson_zone(&g, "exclusion", [0.0, 0.0, 2.0, 2.0], Some([5.0, 5.0, 6.0, 6.0]), "");
        assert!(Geofence::from_json(&v, "f").unwrap_err().to_string().contains("not a valid polygon"));
        // Off the map: a vertex 5 cells beyond a 10 x 10 map.
        let far = Geofence::from_json(&geojson_zone(&g, "exclusion", [2.0, 2.0, 15.0, 4.0], None, ""), "f").unwrap();
        let e = far.check_within(&g, 10, 10, "f").unwrap_err().to_string();
        assert!(e.contains("exclusion 0 outer ring vertex 1") && e.contains("outside the map"), "{e}");
        let near =
            Geofence::from_json(&geojson_zone(&g, "inclusion", [-0.5, -0.5, 10.5, 10.5], None, ""), "f").unwrap();
        assert!(near.check_within(&g, 10, 10, "f").is_ok());
    }
}
