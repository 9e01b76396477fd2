//! Which grid cells a mission flies over, for checking a mission (from a
//! plan file, or read back from an autopilot or a recording) against a map.
//!
//! The flight comes from [`super::footprint`]: legs in flight order, each
//! with how far off its line the vehicle may be (an acceptance radius, a
//! loiter circle), and the fan from where the vehicle is. Each leg is
//! walked as a band in grid coordinates ([`crate::grid::line::band_cells`]):
//! every cell within the leg's radius (at least the cross-track margin the
//! planner keeps, [`crate::mission::legs::margin_cells`]) is listed, so the
//! check is conservative. The safety is the product of `(1 - r)` over every
//! cell each leg touches besides the one it starts from, as for planned
//! routes; the fan's cells count once together.

use super::footprint::{flown_path, FlightParams, FlownPath, Leg};
use super::legs::margin_cells;
use super::{Flavour, MissionItem};
use crate::grid::line::band_cells;
use crate::grid::{Cell, LatLon, RiskMap};

/// A cell's column and row, possibly off the map.
type GridXY = (i64, i64);

/// What flying a mission over a map would do.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionTrace {
    /// Cells flown over, in order, without consecutive repeats.
    pub cells: Vec<Cell>,
    /// The cells of the first and the last point flown to, when on the map.
    pub ends: Option<(Cell, Cell)>,
    /// Product of (1 - r) over the cells entered after the first.
    pub safety: f64,
    /// The length of its legs, metres (over the map's plane; the fan from the vehicle not included).
    pub length_m: f64,
    /// Everything wrong, in words (empty when the mission is fine).
    pub violations: Vec<String>,
    /// What the trace could not check, in words.
    pub warnings: Vec<String>,
}

/// Traces `mission` (as sent to an autopilot of `flavour`, with its
/// default parameters) over `map`, from its first item, without a vehicle
/// position: how a recording or a changed map is audited.
pub fn trace_mission(mission: &[MissionItem], flavour: Flavour, map: &RiskMap, threshold: f64) -> MissionTrace {
    match flown_path(mission, flavour, &FlightParams::defaults(flavour), None, None, &map.georef) {
        Ok(path) => trace_path(&path, map, threshold),
        Err(problems) => MissionTrace {
            cells: Vec::new(),
            ends: None,
            safety: 0.0,
            length_m: 0.0,
            violations: problems,
            warnings: Vec::new(),
        },
    }
}

/// Lays a flown path over `map`.
pub fn trace_path(path: &FlownPath, map: &RiskMap, threshold: f64) -> MissionTrace {
    let g = &map.grid;
    let grid = |p: LatLon| map.georef.latlon_to_grid(p);
    let mut violations = Vec::new();
    // A point far off the map is refused as it is: a leg to it is not walked
    // cell by cell (a leg to 0°, 0° would cross millions of cells).
    let near = |p: (f64, f64)| map.within_a_cell(p);
    let mut far = std::collections::BTreeSet::new();
    for p in &path.points {
        let at = grid(p.at);
        if !near(at) && far.insert(p.seq) {
            violations.push(format!(
                "mission item {} lies outside the map, at grid position ({:.0}, {:.0}) of a {} x {} map",
                p.seq,
                at.0,
                at.1,
                g.width(),
                g.height()
            ));
        }
    }
    let margin = margin_cells(map.georef.cell_size_m);
    let cell_m = map.georef.cell_size_m;
    let floor = |p: (f64, f64)| (p.0.floor() as i64, p.1.floor() as i64);
    let band = |l: &Leg| {
        let r = l.radius_m / cell_m;
        let r = if l.on_top_of_margin { r + margin } else { r.max(margin) };
        band_cells(grid(l.from), grid(l.to), r)
    };
    let walkable = |l: &Leg| near(grid(l.from)) && near(grid(l.to));
    if path.all_legs().any(|l| !walkable(l)) && far.is_empty() {
        violations.push("the flight from where the vehicle is starts outside the map".into());
    }
    // Groups of cells whose risks count once: the fan as one, then each leg.
    let mut groups: Vec<(GridXY, Vec<GridXY>)> = Vec::new();
    if let Some(first) = path.transition.first().filter(|_| path.transition.iter().all(walkable)) {
        let mut cells: Vec<GridXY> = path.transition.iter().flat_map(band).collect();
        let mut seen = std::collections::HashSet::new();
        cells.retain(|c| seen.insert(*c));
        groups.push((floor(grid(first.from)), cells));
    }
    for l in path.legs.iter().filter(|l| walkable(l)) {
        groups.push((floor(grid(l.from)), band(l)));
    }
    let mut cells: Vec<Cell> = Vec::new();
    let mut off_map = Vec::new();
    let mut reported = std::collections::HashSet::new();
    let (mut safety, mut log_sum) = (1.0f64, 0.0f64);
    for (from, leg) in &groups {
        for &(x, y) in leg {
            if x < 0 || y < 0 || x >= g.width() as i64 || y >= g.height() as i64 {
                off_map.push((x, y));
                continue;
            }
            let c = Cell::new(x as u32, y as u32);
            let i = g.index(c);
            if reported.insert(c) {
                if map.fenced[i] {
                    violations.push(format!("the mission crosses the geofence at cell {c}"));
                } else if g.is_blocked(i) {
                    violations.push(format!("the mission crosses blocked cell {c}"));
                }
            }
            if (x, y) != *from {
                let r = g.risk(i).min(1.0);
                safety *= 1.0 - r;
                log_sum += crate::grid::step_cost(r);
            }
            if cells.last() != Some(&c) {
                cells.push(c);
            }
        }
    }
    if let Some((x, y)) = off_map.first() {
        let more = if off_map.len() > 1 { format!(" and {} more cells", off_map.len() - 1) } else { String::new() };
        violations.push(format!("the mission leaves the map at grid cell ({x}, {y}){more}"));
    }
    if log_sum > -threshold.ln() {
        violations.push(format!("the mission's safety {safety:.6} is below the threshold {threshold}"));
    }
    let ends = match (path.points.first(), path.points.last()) {
        (Some(a), Some(b)) => map.cell_on(a.at).zip(map.cell_on(b.at)),
        _ => None,
    };
    let mut warnings = path.warnings.clone();
    if path.points.is_empty() {
        warnings.push("the mission flies to no position".into());
    }
    let length_m = path
        .points
        .windows(2)
        .map(|p| {
            let (a, b) = (grid(p[0].at), grid(p[1].at));
            (b.0 - a.0).hypot(b.1 - a.1)
        })
        .sum::<f64>()
        * cell_m;
    MissionTrace { cells, ends, safety, length_m, violations, warnings }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::line::segment_cells;
    use crate::grid::{GeoRef, RiskGrid};
    use crate::mission::{route_to_mission, EndAction, MissionOptions};

    #[test]
    fn axis_and_diagonal_segments() {
        assert_eq!(segment_cells((0.5, 0.5), (3.5, 0.5), 0.0), vec![(0, 0), (1, 0), (2, 0), (3, 0)]);
        // Exactly through the corner between (0, 0) and (1, 1): both side cells too.
        assert_eq!(segment_cells((0.5, 0.5), (1.5, 1.5), 0.0), vec![(0, 0), (0, 1), (1, 0), (1, 1)]);
        let s = segment_cells((0.5, 0.5), (2.5, 1.5), 0.1);
        assert_eq!(s.first(), Some(&(0, 0)));
        assert_eq!(s.last(), Some(&(2, 1)));
    }

    #[test]
    fn a_planned_route_traces_back_to_its_own_cells() {
        let grid = RiskGrid::new(5, 4, vec![0.01; 20], "t").unwrap();
        let map = RiskMap::new(grid, GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 25.0 }, 30.0, "t");
        let route: Vec<Cell> =
            [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (3, 2)].iter().map(|&(x, y)| Cell::new(x, y)).collect();
        let opts = MissionOptions {
            altitude_m: 30.0,
            end: EndAction::Land,
            speed_mps: None,
            flavour: Flavour::ArduPilot,
            home: None,
        };
        let m = route_to_mission(&route, &map.georef, &opts).unwrap();
        let t = trace_mission(&m, Flavour::ArduPilot, &map, 0.9);
        assert_eq!(t.cells, route);
        assert!(t.violations.is_empty(), "{:?}", t.violations);
        assert!((t.safety - 0.99f64.powi(5)).abs() < 1e-12);
    }
}
