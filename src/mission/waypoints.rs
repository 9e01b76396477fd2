//! From a grid route to mission items.
//!
//! Cell centres become lat/lon through the map's georeference. Only
//! turning points are kept: a 4-connected route's straight runs collapse to
//! their ends, and since every leg then runs along a row or a column
//! through cell centres, it stays inside the route's own cells. The
//! mission is a `NAV_TAKEOFF` at the start, an optional `DO_CHANGE_SPEED`,
//! one `NAV_WAYPOINT` per turning point and the goal (its acceptance
//! radius, for PX4, a quarter of a cell and at most 2 m), then
//! `RETURN_TO_LAUNCH`, `LAND` at the goal, or nothing. Positions are in
//! `MAV_FRAME_GLOBAL_RELATIVE_ALT_INT` (lat/lon * 1e7, altitude above
//! home). For ArduPilot, seq 0 is the home position.

use super::{
    renumber, MissionError, MissionItem, MissionType, CMD_DO_CHANGE_SPEED, CMD_NAV_LAND, CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_MISSION,
};
use crate::grid::{Cell, GeoRef, LatLon};

/// The autopilot family, for its mission conventions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Flavour {
    /// PX4: items start at seq 0.
    Px4,
    /// ArduPilot: seq 0 is home, the plan starts at seq 1.
    #[value(name = "ardupilot")]
    ArduPilot,
}

impl std::fmt::Display for Flavour {
    /// As the projects spell themselves: `PX4`, `ArduPilot`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Flavour::Px4 => "PX4",
            Flavour::ArduPilot => "ArduPilot",
        })
    }
}

/// What the vehicle does after the last waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EndAction {
    /// Return to launch.
    #[value(name = "rtl")]
    ReturnToLaunch,
    /// Land at the goal.
    Land,
    /// Nothing (the autopilot's own mission-end behaviour).
    None,
}

/// How a route becomes a mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionOptions {
    /// Altitude above home, metres.
    pub altitude_m: f32,
    /// After the last waypoint.
    pub end: EndAction,
    /// Ground speed for the mission, m/s (a DO_CHANGE_SPEED item).
    pub speed_mps: Option<f32>,
    /// The autopilot family.
    pub flavour: Flavour,
    /// Home position for ArduPilot's seq 0 (default: the start cell's centre, altitude 0).
    pub home: Option<LatLon>,
}

/// The route's turning points: first, last, and every cell where the direction changes.
pub fn turning_points(route: &[Cell]) -> Vec<Cell> {
    let mut out = Vec::new();
    for (k, &c) in route.iter().enumerate() {
        if k == 0 || k + 1 == route.len() {
            out.push(c);
            continue;
        }
        let (a, b) = (route[k - 1], route[k + 1]);
        let d1 = (c.x as i64 - a.x as i64, c.y as i64 - a.y as i64);
        let d2 = (b.x as i64 - c.x as i64, b.y as i64 - c.y as i64);
        if d1 != d2 {
            out.push(c);
        }
    }
    out
}

/// The acceptance radius of each waypoint (NAV_WAYPOINT param2): a
/// quarter of a cell, at most 2 m (both autopilots' default), so that the
/// vehicle turns well inside the corner cell instead of cutting it. Set
/// for PX4, which honours it per item; ArduCopter does not store it and
/// uses `WPNAV_RADIUS` (see the README).
pub fn acceptance_radius_m(cell_size_m: f64) -> f32 {
    (cell_size_m / 4.0).min(2.0) as f32
}

/// The mission items for `route` (cells from start to goal).
pub fn route_to_mission(
    route: &[Cell],
    georef: &GeoRef,
    opts: &MissionOptions,
) -> Result<Vec<MissionItem>, MissionError> {
    if route.len() < 2 {
        return Err(MissionError::RouteTooShort(route.len()));
    }
    let nav = |cmd: u16, c: Cell| {
        let p = georef.cell_center(c);
        MissionItem::at(cmd, FRAME_GLOBAL_RELATIVE_ALT_INT, p.lat, p.lon, opts.altitude_m, MissionType::Mission)
    };
    let mut items = Vec::new();
    if opts.flavour == Flavour::ArduPilot {
        let home = opts.home.unwrap_or_else(|| georef.cell_center(route[0]));
        items.push(MissionItem::at(CMD_NAV_WAYPOINT, FRAME_GLOBAL, home.lat, home.lon, 0.0, MissionType::Mission));
    }
    items.push(nav(CMD_NAV_TAKEOFF, route[0]));
    if let Some(speed) = opts.speed_mps {
        let mut it = MissionItem::at(CMD_DO_CHANGE_SPEED, FRAME_MISSION, 0.0, 0.0, 0.0, MissionType::Mission);
        it.params = [1.0, speed, -1.0, 0.0]; // ground speed, m/s, no throttle change
        items.push(it);
    }
    let turns = turning_points(route);
    let acceptance = if opts.flavour == Flavour::Px4 { acceptance_radius_m(georef.cell_size_m) } else { 0.0 };
    for &c in &turns[1..] {
        let mut wp = nav(CMD_NAV_WAYPOINT, c);
        wp.params[1] = acceptance;
        items.push(wp);
    }
    match opts.end {
        EndAction::ReturnToLaunch => {
            items.push(MissionItem::at(CMD_NAV_RETURN_TO_LAUNCH, FRAME_MISSION, 0.0, 0.0, 0.0, MissionType::Mission))
        }
        EndAction::Land => {
            let mut it = nav(CMD_NAV_LAND, *route.last().unwrap());
            it.z = 0.0;
            items.push(it);
        }
        EndAction::None => {}
    }
    renumber(&mut items);
    Ok(items)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn l_route() -> Vec<Cell> {
        // East 3, then south 2, then east 1.
        [(0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2), (4, 2)].iter().map(|&(x, y)| Cell::new(x, y)).collect()
    }

    #[test]
    fn straight_runs_collapse_to_their_ends() {
        let t = turning_points(&l_route());
        assert_eq!(t, vec![Cell::new(0, 0), Cell::new(3, 0), Cell::new(3, 2), Cell::new(4, 2)]);
    }

    #[test]
    fn mission_shape_for_both_flavours() {
        let g = GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 };
        let opts = MissionOptions {
            altitude_m: 30.0,
            end: EndAction::ReturnToLaunch,
            speed_mps: Some(5.0),
            flavour: Flavour::Px4,
            home: None,
        };
        let m = route_to_mission(&l_route(), &g, &opts).unwrap();
        let cmds: Vec<u16> = m.iter().map(|i| i.command).collect();
        assert_eq!(cmds, vec![22, 178, 16, 16, 16, 20]);
        assert!(m.iter().enumerate().all(|(k, i)| i.seq as usize == k));
        let c = g.cell_center(Cell::new(3, 2));
        assert_eq!((m[3].x, m[3].y), ((c.lat * 1e7).round() as i32, (c.lon * 1e7).round() as i32));
        assert_eq!(m[3].frame, 6);
        let ap = route_to_mission(
            &l_route(),
            &g,
            &MissionOptions { flavour: Flavour::ArduPilot, end: EndAction::Land, speed_mps: None, ..opts },
        )
        .unwrap();
        let cmds: Vec<u16> = ap.iter().map(|i| i.command).collect();
        assert_eq!(cmds, vec![16, 22, 16, 16, 16, 21]);
        assert_eq!(ap[0].seq, 0);
        assert_eq!((ap[0].x, ap[0].y), (m[0].x, m[0].y), "home defaults to the start");
    }

    #[test]
    fn every_leg_stays_inside_route_cells() {
        let g = GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 };
        let route = l_route();
        let opts = MissionOptions {
            altitude_m: 30.0,
            end: EndAction::None,
            speed_mps: None,
            flavour: Flavour::Px4,
            home: None,
        };
        let m = route_to_mission(&route, &g, &opts).unwrap();
        for leg in m.windows(2) {
            for k in 0..=100 {
                let t = k as f64 / 100.0;
                let p = LatLon {
                    lat: leg[0].lat() + t * (leg[1].lat() - leg[0].lat()),
                    lon: leg[0].lon() + t * (leg[1].lon() - leg[0].lon()),
                };
                let (gx, gy) = g.latlon_to_grid(p);
                let cell = Cell::new(gx.floor() as u32, gy.floor() as u32);
                assert!(route.contains(&cell), "leg point {p:?} in {cell} off the route");
            }
        }
    }
}
