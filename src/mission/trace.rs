//! Which grid cells a mission flies over, for checking a mission (from a
//! plan file, or read back from an autopilot or a recording) against a map.
//!
//! Each leg between two positioned items is walked as a straight segment
//! in grid coordinates ([`crate::grid::line::segment_cells`]): every cell
//! the segment touches, widened by the cross-track margin the planner keeps
//! ([`crate::mission::legs::margin_cells`]), is listed, both side cells
//! when it passes through a corner, so the check is conservative. The
//! safety is the product of `(1 - r)` over every cell each leg touches
//! besides the one it starts from, as for planned routes.

use super::gate::{GLOBAL_FRAMES, POSITIONAL};
use super::legs::margin_cells;
use super::{Flavour, MissionItem};
use crate::grid::line::segment_cells;
use crate::grid::{Cell, LatLon, RiskMap};

/// A cell's column and row, possibly off the map.
type GridXY = (i64, i64);

/// What flying a mission over a map would do.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionTrace {
    /// Cells flown over, in order, without consecutive repeats.
    pub cells: Vec<Cell>,
    /// Product of (1 - r) over the cells entered after the first.
    pub safety: f64,
    /// The length of its legs, metres (over the map's plane).
    pub length_m: f64,
    /// Everything wrong, in words (empty when the mission is fine).
    pub violations: Vec<String>,
    /// What the trace could not check, in words.
    pub warnings: Vec<String>,
}

/// An item the vehicle flies to: every positional mission command (waypoints,
/// splines, loiters, take-off, land) in every global frame.
fn positioned(it: &MissionItem) -> bool {
    POSITIONAL.contains(&it.command) && GLOBAL_FRAMES.contains(&it.frame) && (it.x != 0 || it.y != 0)
}

/// Traces `mission` (as sent to an autopilot of `flavour`) over `map`.
pub fn trace_mission(mission: &[MissionItem], flavour: Flavour, map: &RiskMap, threshold: f64) -> MissionTrace {
    let g = &map.grid;
    let skip = usize::from(flavour == Flavour::ArduPilot);
    let points: Vec<(u16, (f64, f64))> = mission
        .iter()
        .skip(skip)
        .filter(|it| positioned(it))
        .map(|it| (it.seq, map.georef.latlon_to_grid(LatLon { lat: it.lat(), lon: it.lon() })))
        .collect();
    let mut violations = Vec::new();
    // A point far off the map is refused as it is: a leg to it is not walked
    // cell by cell (a leg to 0°, 0° would cross millions of cells).
    let (w, h) = (g.width() as f64, g.height() as f64);
    let near = |(x, y): (f64, f64)| x >= -1.0 && y >= -1.0 && x <= w + 1.0 && y <= h + 1.0;
    for (seq, p) in points.iter().filter(|(_, p)| !near(*p)) {
        violations.push(format!(
            "mission item {seq} lies outside the map, at grid position ({:.0}, {:.0}) of a {} x {} map",
            p.0,
            p.1,
            g.width(),
            g.height()
        ));
    }
    // Each leg's cells, with the cell it starts from (not entered by it).
    let floor = |p: (f64, f64)| (p.0.floor() as i64, p.1.floor() as i64);
    let margin = margin_cells(map.georef.cell_size_m);
    let mut legs: Vec<(GridXY, Vec<GridXY>)> = points
        .windows(2)
        .filter(|p| near(p[0].1) && near(p[1].1))
        .map(|p| (floor(p[0].1), segment_cells(p[0].1, p[1].1, margin)))
        .collect();
    if let [(_, p)] = points[..] {
        legs.push((floor(p), vec![floor(p)]));
    }
    let mut cells: Vec<Cell> = Vec::new();
    let mut off_map = Vec::new();
    let mut reported = std::collections::HashSet::new();
    let (mut safety, mut log_sum) = (1.0f64, 0.0f64);
    for (from, leg) in &legs {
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
    let mut warnings = Vec::new();
    if mission.iter().any(|it| it.command == super::CMD_NAV_RETURN_TO_LAUNCH) {
        warnings.push(
            "RETURN_TO_LAUNCH flies straight home at the autopilot's RTL altitude; that flight is not checked against the map"
                .into(),
        );
    }
    let length_m = points.windows(2).map(|p| (p[1].1 .0 - p[0].1 .0).hypot(p[1].1 .1 - p[0].1 .1)).sum::<f64>()
        * map.georef.cell_size_m;
    MissionTrace { cells, safety, length_m, violations, warnings }
}

#[cfg(test)]
mod tests {
    use super::*;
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
