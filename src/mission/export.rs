//! Files for people and other tools, without a vehicle: a mission the gate
//! passed as a QGroundControl `.plan` or WPL `.waypoints` (to open in QGC or
//! Mission Planner and fly later), and a planned route as GeoJSON (RFC
//! 7946) or KML, to look at on a map. The format is the file's extension.

use super::gate::CheckedLists;
use super::plan_file::write_plan_file;
use super::{MissionError, PlanFile};
use crate::grid::{Cell, RiskMap};
use serde_json::{json, Value};
use std::path::Path;

/// What a file written by [`write_route_file`] is, by its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RouteFormat {
    /// A mission file (`.plan`, `.waypoints`): needs the gate's lists.
    Mission,
    /// GeoJSON (`.geojson`).
    GeoJson,
    /// KML (`.kml`).
    Kml,
}

impl RouteFormat {
    /// The format of `path`, or why it has none riskplan writes.
    pub fn of(path: &Path) -> Result<RouteFormat, MissionError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("plan") | Some("waypoints") => Ok(RouteFormat::Mission),
            Some("geojson") => Ok(RouteFormat::GeoJson),
            Some("kml") => Ok(RouteFormat::Kml),
            _ => Err(MissionError::Format {
                file: path.display().to_string(),
                reason: "unknown output format: use .plan or .waypoints (a mission), .geojson or .kml (the route)"
                    .into(),
            }),
        }
    }
}

/// Writes the lists the gate passed to `path` (`.plan` or `.waypoints`) as
/// QGC and Mission Planner read them; ArduPilot's home item becomes the
/// plan's home.
pub fn write_mission_file(lists: &CheckedLists, path: &Path) -> Result<(), MissionError> {
    let mut plan = PlanFile::from_wire(lists.mission(), lists.flavour());
    plan.fence = lists.fence().map(<[_]>::to_vec).unwrap_or_default();
    plan.rally = lists.rally().map(<[_]>::to_vec).unwrap_or_default();
    write_plan_file(&plan, path, lists.flavour())
}

/// A planned route, for [`write_route_file`].
#[derive(Debug, Clone, Copy)]
pub struct RouteShape<'a> {
    /// The grid route's cells, start first.
    pub cells: &'a [Cell],
    /// The points the vehicle flies through (the legs' ends).
    pub points: &'a [Cell],
    /// Safety of the flown legs and of the grid route.
    pub flown_safety: f64,
    /// The grid route's safety.
    pub grid_safety: f64,
    /// The threshold they meet.
    pub threshold: f64,
    /// Flight altitude above home, m.
    pub altitude_m: f64,
}

/// `[lon, lat]` of each cell's centre.
fn coordinates(map: &RiskMap, cells: &[Cell]) -> Vec<[f64; 2]> {
    cells
        .iter()
        .map(|&c| {
            let p = map.georef.cell_center(c);
            [p.lon, p.lat]
        })
        .collect()
}

/// The route as a GeoJSON FeatureCollection: the flown legs and the grid
/// route as LineStrings, start and goal as Points, each with its numbers.
pub fn route_geojson(map: &RiskMap, r: &RouteShape) -> Value {
    let cell_m = map.georef.cell_size_m;
    let flown_m = super::legs::flown_length(r.points) * cell_m;
    let grid_m = r.cells.len().saturating_sub(1) as f64 * cell_m;
    let line = |name: &str, coords: Vec<[f64; 2]>, props: Value| {
        let mut p = json!({"name": name});
        p.as_object_mut().expect("an object").extend(props.as_object().cloned().unwrap_or_default());
        json!({"type": "Feature", "properties": p, "geometry": {"type": "LineString", "coordinates": coords}})
    };
    let point = |name: &str, cell: Cell| {
        let [lon, lat] = coordinates(map, &[cell])[0];
        json!({"type": "Feature", "properties": {"name": name, "cell": [cell.x, cell.y]},
               "geometry": {"type": "Point", "coordinates": [lon, lat]}})
    };
    let (start, goal) = (r.cells[0], r.cells[r.cells.len() - 1]);
    json!({
        "type": "FeatureCollection",
        "features": [
            line("flown legs", coordinates(map, r.points), json!({
                "length_m": flown_m, "safety": r.flown_safety, "threshold": r.threshold,
                "altitude_m": r.altitude_m, "waypoints": r.points.len(),
            })),
            line("grid route", coordinates(map, r.cells), json!({
                "length_m": grid_m, "moves": r.cells.len() - 1, "safety": r.grid_safety,
            })),
            point("start", start),
            point("goal", goal),
        ]
    })
}

/// The route as KML: the flown legs at their altitude above the ground, the
/// grid route on the ground, start and goal.
pub fn route_kml(map: &RiskMap, r: &RouteShape) -> String {
    let coords = |cells: &[Cell], alt: f64| {
        coordinates(map, cells)
            .iter()
            .map(|[lon, lat]| format!("{lon:.8},{lat:.8},{alt:.1}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let cell_m = map.georef.cell_size_m;
    let flown_m = super::legs::flown_length(r.points) * cell_m;
    let (start, goal) = (r.cells[0], r.cells[r.cells.len() - 1]);
    let placemark = |name: &str, c: Cell| {
        format!(
            "    <Placemark><name>{name} {},{}</name><Point><coordinates>{}</coordinates></Point></Placemark>\n",
            c.x,
            c.y,
            coords(&[c], 0.0)
        )
    };
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n  <Document>\n    <name>riskplan route</name>\n\
         <Style id=\"flown\"><LineStyle><color>ffb40078</color><width>4</width></LineStyle></Style>\n\
         <Style id=\"grid\"><LineStyle><color>80800080</color><width>2</width></LineStyle></Style>\n\
             <Placemark><name>flown legs</name><description>{flown_m:.0} m, safety {:.6} (threshold {}), {} waypoints at {} m above home</description><styleUrl>#flown</styleUrl>\
         <LineString><altitudeMode>relativeToGround</altitudeMode><coordinates>{}</coordinates></LineString></Placemark>\n\
             <Placemark><name>grid route</name><description>{} moves, safety {:.6}</description><styleUrl>#grid</styleUrl>\
         <LineString><altitudeMode>clampToGround</altitudeMode><coordinates>{}</coordinates></LineString></Placemark>\n{}{}  </Document>\n</kml>\n",
        r.flown_safety,
        r.threshold,
        r.points.len(),
        r.altitude_m,
        coords(r.points, r.altitude_m),
        r.cells.len() - 1,
        r.grid_safety,
        coords(r.cells, 0.0),
        placemark("start", start),
        placemark("goal", goal),
    )
}

/// Writes the route to `path` as GeoJSON or KML (by its extension).
pub fn write_route_file(map: &RiskMap, route: &RouteShape, path: &Path) -> Result<(), MissionError> {
    let file = path.display().to_string();
    let text = match RouteFormat::of(path)? {
        RouteFormat::GeoJson => format!("{:#}\n", route_geojson(map, route)),
        RouteFormat::Kml => route_kml(map, route),
        RouteFormat::Mission => {
            return Err(MissionError::Format { file, reason: "a mission file is written from the gate's lists".into() })
        }
    };
    std::fs::write(path, text).map_err(|cause| MissionError::Io { file, cause })
}
