//! The mission gate: every list (mission, fence, rally) passes here before
//! anything is sent, whatever produced it (a planned route, a `.plan` or
//! `.waypoints` file, a download uploaded again), and only the gate makes
//! the [`CheckedLists`] that delivery sends.
//!
//! It judges what the vehicle will fly ([`super::footprint`]), not only the
//! items: from where the vehicle is, with each item's acceptance radius and
//! loiter circle as the autopilot's flavour reads them, through DO_JUMP
//! repeats, over the map (cells crossed, blocked cells, geofence, safety
//! product) and against the fence it sends (every leg's band inside every
//! inclusion zone, out of every exclusion zone). It allows only commands
//! riskplan understands; it refuses non-finite or out-of-range
//! coordinates, altitudes (of every frame, turned into metres above home)
//! outside `[min, max]`, terrain frames (the maps carry no terrain), speeds
//! that are not finite and positive, lists longer than the protocol's
//! 65,535 items, an empty mission, rally points off the map or in blocked
//! cells, fence vertices and circles more than a cell off the map. An item
//! it cannot check is refused with its seq, its command and why, unless the
//! operator passes `--allow-unchecked`, which turns those refusals into
//! warnings.

use super::commands::*;
use super::footprint::{flown_path, FlightParams, VehicleFix};
use super::trace::trace_path;
use super::zones::{breaks, zones};
use super::{
    Flavour, MissionItem, CMD_DO_CHANGE_SPEED, CMD_FENCE_POLYGON_EXCLUSION, CMD_FENCE_POLYGON_INCLUSION, CMD_NAV_LAND,
    CMD_NAV_RETURN_TO_LAUNCH, CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, CMD_RALLY_POINT, FRAME_GLOBAL, FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_MISSION,
};
use crate::grid::{Cell, LatLon, RiskMap};
use crate::search::Threshold;

/// MAV_FRAME_GLOBAL_TERRAIN_ALT.
pub const FRAME_GLOBAL_TERRAIN_ALT: u8 = 10;
/// MAV_FRAME_GLOBAL_TERRAIN_ALT_INT.
pub const FRAME_GLOBAL_TERRAIN_ALT_INT: u8 = 11;

/// Mission commands that fly to a position: traced over the map.
pub const POSITIONAL: [u16; 8] = [
    CMD_NAV_WAYPOINT,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_LOITER_TURNS,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
    CMD_NAV_SPLINE_WAYPOINT,
    CMD_RALLY_POINT,
];

/// Frames whose x, y are latitude and longitude (the altitude's reference differs).
pub const GLOBAL_FRAMES: [u8; 6] = [
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
];

/// The protocol's largest list (MISSION_COUNT is a u16).
pub const MAX_ITEMS: usize = 65_535;

/// The largest fence circle riskplan sends, m.
pub const MAX_FENCE_RADIUS_M: f32 = 100_000.0;

/// The highest ceiling (`--max-alt`) riskplan accepts, m above home.
pub const MAX_CEILING_M: f32 = 10_000.0;

/// What the gate allows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateLimits {
    /// Lowest flight altitude above home, metres (takeoff and waypoints; a landing may be lower).
    pub min_alt_m: f32,
    /// Highest altitude above home, metres.
    pub max_alt_m: f32,
    /// Highest DO_CHANGE_SPEED, m/s.
    pub max_speed_mps: f32,
    /// Turn refusals of what cannot be checked into warnings (`--allow-unchecked`).
    pub allow_unchecked: bool,
}

impl Default for GateLimits {
    /// 1 to 120 m above home (the usual ceiling for small drones), speeds up to 30 m/s.
    fn default() -> Self {
        GateLimits { min_alt_m: 1.0, max_alt_m: 120.0, max_speed_mps: 30.0, allow_unchecked: false }
    }
}

/// The lists to check; ArduPilot's mission carries its home at seq 0.
#[derive(Debug, Clone, Copy)]
pub struct GateInput<'a> {
    /// The mission, as it will be sent.
    pub mission: &'a [MissionItem],
    /// The fence, if any.
    pub fence: Option<&'a [MissionItem]>,
    /// Rally points, if any.
    pub rally: Option<&'a [MissionItem]>,
    /// The autopilot family (ArduPilot's seq 0 is home, not flown to).
    pub flavour: Flavour,
    /// The item to make current after the upload (`--set-current`), where the flight starts.
    pub set_current: Option<u16>,
    /// Where the vehicle is, fresh from its autopilot (`None`: the stretch
    /// from the vehicle to the mission is not checked, and frames 0 and 5
    /// cannot be placed in height).
    pub vehicle: Option<&'a VehicleFix>,
    /// The autopilot's footprint parameters.
    pub params: FlightParams,
}

impl<'a> GateInput<'a> {
    /// Just a mission for `flavour`, with the flavour's default parameters and no vehicle.
    pub fn mission(mission: &'a [MissionItem], flavour: Flavour) -> Self {
        GateInput {
            mission,
            fence: None,
            rally: None,
            flavour,
            set_current: None,
            vehicle: None,
            params: FlightParams::defaults(flavour),
        }
    }
}

/// Why the gate refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}; nothing uploaded", .problems.join("; "))]
pub struct GateError {
    /// Every problem found, in words, each naming its list and item.
    pub problems: Vec<String>,
}

/// Lists that passed the gate, as they will be sent: only [`gate`] makes
/// one, and delivery sends nothing else.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedLists {
    mission: Vec<MissionItem>,
    fence: Option<Vec<MissionItem>>,
    rally: Option<Vec<MissionItem>>,
    set_current: Option<u16>,
    flavour: Flavour,
    safety: Option<f64>,
    checked_cells: Vec<Cell>,
    warnings: Vec<String>,
}

impl CheckedLists {
    /// Every cell the flight was traced over (the stretch from the
    /// vehicle, the legs' bands, loiter circles), sorted; empty without a map.
    pub fn checked_cells(&self) -> &[Cell] {
        &self.checked_cells
    }

    /// The mission.
    pub fn mission(&self) -> &[MissionItem] {
        &self.mission
    }

    /// The fence, if one is sent.
    pub fn fence(&self) -> Option<&[MissionItem]> {
        self.fence.as_deref()
    }

    /// The rally points, if sent.
    pub fn rally(&self) -> Option<&[MissionItem]> {
        self.rally.as_deref()
    }

    /// The item to make current, the one the flight was checked from.
    pub fn set_current(&self) -> Option<u16> {
        self.set_current
    }

    /// The autopilot family the lists were checked for.
    pub fn flavour(&self) -> Flavour {
        self.flavour
    }

    /// The safety product of the flight as traced (from the vehicle when known).
    pub fn safety(&self) -> Option<f64> {
        self.safety
    }

    /// What could not be checked but was allowed, or is worth saying.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// The position of an item in a global frame, when it has a valid one.
fn position(it: &MissionItem) -> Result<LatLon, String> {
    if !GLOBAL_FRAMES.contains(&it.frame) {
        return Err(format!("frame {} is not a global frame riskplan can place on the map", it.frame));
    }
    if it.x == 0 && it.y == 0 {
        return Err("its position is 0°, 0° (a missing or NaN coordinate)".into());
    }
    LatLon::new(it.lat(), it.lon()).map_err(|reason| format!("its position {reason}"))
}

/// An item's altitude in metres above home, by its frame.
fn above_home(it: &MissionItem, home_amsl_m: Option<f64>) -> Result<f64, String> {
    if !it.z.is_finite() {
        return Err("its altitude is not a number".into());
    }
    match it.frame {
        FRAME_GLOBAL_RELATIVE_ALT | FRAME_GLOBAL_RELATIVE_ALT_INT => Ok(it.z as f64),
        FRAME_GLOBAL | FRAME_GLOBAL_INT => match home_amsl_m {
            Some(h) => Ok(it.z as f64 - h),
            None => Err(format!(
                "its altitude {} m is above mean sea level (frame {}), and without the vehicle's home altitude riskplan cannot hold it to the ceiling; use frame 3 or 6 (above home) or upload with the vehicle's position",
                it.z, it.frame
            )),
        },
        FRAME_GLOBAL_TERRAIN_ALT | FRAME_GLOBAL_TERRAIN_ALT_INT => Err(format!(
            "its altitude is above terrain (frame {}), and riskplan's maps carry no terrain heights to check it against; use frame 3 or 6 (above home)",
            it.frame
        )),
        f => Err(format!("frame {f} is not a global frame riskplan can place")),
    }
}

/// Refuses an item whose altitude, above home, is outside `[lowest, highest]` m.
fn altitude_within(it: &MissionItem, home_amsl_m: Option<f64>, lowest: f64, highest: f64) -> Result<(), String> {
    let z = above_home(it, home_amsl_m)?;
    if (lowest..=highest).contains(&z) {
        Ok(())
    } else {
        Err(format!("its altitude {z} m above home is outside [{lowest}, {highest}] m"))
    }
}

/// Checks the lists against `map` (when there is one) and `limits`; what
/// passes comes back as the [`CheckedLists`] delivery may send.
pub fn gate(
    input: &GateInput,
    map: Option<&RiskMap>,
    threshold: Threshold,
    limits: &GateLimits,
) -> Result<CheckedLists, GateError> {
    let mut f = Findings { problems: Vec::new(), warnings: Vec::new(), allow_unchecked: limits.allow_unchecked };
    if !(limits.max_alt_m.is_finite() && limits.max_alt_m <= MAX_CEILING_M) {
        f.refuse(format!("the ceiling {} m is above the {MAX_CEILING_M} m riskplan accepts", limits.max_alt_m));
    }
    let home_amsl = input.vehicle.and_then(|v| v.home_amsl_m);
    let home = usize::from(input.flavour == Flavour::ArduPilot);
    if input.mission.len() <= home {
        f.refuse("the mission is empty (use `riskplan clear` to clear the vehicle's mission)".into());
    }
    if let Some(seq) = input.set_current {
        if usize::from(seq) >= input.mission.len() {
            f.refuse(format!(
                "--set-current {seq} is not an item of the mission (seq 0 to {})",
                input.mission.len().saturating_sub(1)
            ));
        }
    }
    let lists = [("mission", Some(input.mission)), ("fence", input.fence), ("rally", input.rally)];
    for (name, items) in lists {
        if let Some(items) = items {
            if items.len() > MAX_ITEMS {
                f.refuse(format!("the {name} has {} items, more than the protocol's {MAX_ITEMS}", items.len()));
            }
        }
    }
    if let Some(h) = input.mission.first().filter(|_| home == 1) {
        // ArduPilot rewrites its home on upload, but the item still goes out.
        if let Err(why) = position(h) {
            f.refuse(format!("mission item 0 (home): {why}"));
        } else if !(h.z.is_finite() && h.z.abs() <= MAX_CEILING_M) {
            f.refuse(format!("mission item 0 (home): its altitude {} m is not a real altitude", h.z));
        }
    }
    for it in input.mission.iter().skip(home) {
        let (seq, cmd) = (it.seq, it.command);
        let name = command_name(cmd);
        if POSITIONAL.contains(&cmd) && cmd != CMD_RALLY_POINT {
            if let Err(why) = position(it) {
                f.refuse(format!("mission item {seq} ({name}): {why}"));
                continue;
            }
            let lowest = if cmd == CMD_NAV_LAND { 0.0 } else { limits.min_alt_m as f64 };
            if let Err(why) = altitude_within(it, home_amsl, lowest, limits.max_alt_m as f64) {
                f.refuse(format!("mission item {seq} ({name}): {why}"));
            }
        } else if cmd == CMD_DO_CHANGE_SPEED {
            let speed = it.params[1];
            if !(speed.is_finite() && (speed == -1.0 || (speed > 0.0 && speed <= limits.max_speed_mps))) {
                f.refuse(format!(
                    "mission item {seq} (DO_CHANGE_SPEED): speed {speed} m/s is not in (0, {}] (or -1, no change)",
                    limits.max_speed_mps
                ));
            }
        } else if cmd == CMD_NAV_RETURN_TO_LAUNCH {
            if it.frame != FRAME_MISSION && !GLOBAL_FRAMES.contains(&it.frame) {
                f.refuse(format!("mission item {seq} (NAV_RETURN_TO_LAUNCH): frame {} is not one it uses", it.frame));
            }
        } else if cmd != CMD_DO_JUMP {
            // DO_JUMP is followed by the footprint, which refuses a bad one.
            f.unchecked(format!("mission item {seq} ({name}, command {cmd}): riskplan cannot check it"));
        }
    }
    if let Some(fence) = input.fence {
        check_fence(fence, map, &mut f);
    }
    for it in input.rally.unwrap_or_default() {
        let seq = it.seq;
        if it.command != CMD_RALLY_POINT {
            f.unchecked(format!("rally item {seq} (command {}): not a rally point", it.command));
            continue;
        }
        match position(it) {
            Err(why) => f.refuse(format!("rally point {seq}: {why}")),
            Ok(p) => {
                if let Err(why) = altitude_within(it, home_amsl, limits.min_alt_m as f64, limits.max_alt_m as f64) {
                    f.refuse(format!("rally point {seq}: {why}"));
                }
                if let Some(map) = map {
                    if let Some(why) = blocked_at(map, p) {
                        f.refuse(format!("rally point {seq}: {why}"));
                    }
                }
            }
        }
    }
    let mut safety = None;
    let mut checked_cells = Vec::new();
    match map {
        Some(map) => {
            let start = input.set_current;
            match flown_path(input.mission, input.flavour, &input.params, input.vehicle, start, &map.georef) {
                Err(problems) => problems.into_iter().for_each(|p| f.refuse(p)),
                Ok(path) => {
                    path.refusals.iter().for_each(|r| f.refuse(r.clone()));
                    let t = trace_path(&path, map, threshold.get());
                    t.violations.into_iter().for_each(|v| f.refuse(format!("{v} ({})", map.source)));
                    t.warnings.into_iter().for_each(|w| f.warn(w));
                    safety = Some(t.safety);
                    checked_cells = t.cells;
                    checked_cells.sort_by_key(|c| (c.y, c.x));
                    checked_cells.dedup();
                    if let Some(fence) = input.fence {
                        check_flight_in_fence(&path, fence, map, &mut f);
                    }
                }
            }
        }
        None => f.unchecked("no map was given, so the mission's legs are not checked against one".into()),
    }
    if f.problems.is_empty() {
        Ok(CheckedLists {
            mission: input.mission.to_vec(),
            fence: input.fence.map(<[_]>::to_vec),
            rally: input.rally.map(<[_]>::to_vec),
            set_current: input.set_current,
            flavour: input.flavour,
            safety,
            checked_cells,
            warnings: f.warnings,
        })
    } else {
        Err(GateError { problems: f.problems })
    }
}

/// Every leg of the flight, with its band, inside every inclusion zone and
/// out of every exclusion zone of the fence that goes up with it.
fn check_flight_in_fence(path: &super::footprint::FlownPath, fence: &[MissionItem], map: &RiskMap, f: &mut Findings) {
    let zones = zones(fence, &map.georef);
    let margin = super::legs::margin_cells(map.georef.cell_size_m);
    let grid = |p: LatLon| map.georef.latlon_to_grid(p);
    let mut reported = std::collections::HashSet::new();
    for leg in path.all_legs() {
        let r = leg.radius_m / map.georef.cell_size_m;
        let r = if leg.on_top_of_margin { r + margin } else { r.max(margin) };
        for z in &zones {
            if breaks(z, grid(leg.from), grid(leg.to), r) && reported.insert(z.seq) {
                let what = if z.inclusion {
                    "the flight leaves the inclusion zone"
                } else {
                    "the flight enters the exclusion zone"
                };
                f.refuse(format!("fence item {}: {what} that starts there", z.seq));
            }
        }
    }
}

/// What the gate found so far.
struct Findings {
    problems: Vec<String>,
    warnings: Vec<String>,
    allow_unchecked: bool,
}

impl Findings {
    fn refuse(&mut self, what: String) {
        self.problems.push(what);
    }

    fn warn(&mut self, what: String) {
        self.warnings.push(what);
    }

    /// Something riskplan cannot check: refused, or a warning with `--allow-unchecked`.
    fn unchecked(&mut self, what: String) {
        if self.allow_unchecked {
            self.warn(format!("{what} (allowed by --allow-unchecked)"));
        } else {
            self.refuse(format!("{what} (pass --allow-unchecked to upload it anyway)"));
        }
    }
}

/// Why a point cannot be a rally point on `map`, if it cannot.
fn blocked_at(map: &RiskMap, p: LatLon) -> Option<String> {
    let g = &map.grid;
    let (gx, gy) = map.georef.latlon_to_grid(p);
    if gx < 0.0 || gy < 0.0 || gx >= g.width() as f64 || gy >= g.height() as f64 {
        return Some(format!("({}, {}) is outside the map {}", p.lat, p.lon, map.source));
    }
    let i = gy as usize * g.width() + gx as usize;
    (g.is_blocked(i) || map.fenced[i])
        .then(|| format!("({}, {}) is in a blocked or geofenced cell of {}", p.lat, p.lon, map.source))
}

/// Polygons are runs of vertices whose param1 is the run's length (at
/// least 3); circles carry a positive radius in param1; every vertex a valid position.
fn check_fence(fence: &[MissionItem], map: Option<&RiskMap>, f: &mut Findings) {
    let off_map = |v: &MissionItem| {
        let map = map?;
        let (x, y) = map.georef.latlon_to_grid(LatLon { lat: v.lat(), lon: v.lon() });
        (!map.within_a_cell((x, y))).then(|| {
            format!(
                "({}, {}) is more than a cell off the map {} (grid position {x:.0}, {y:.0})",
                v.lat(),
                v.lon(),
                map.source
            )
        })
    };
    let mut k = 0;
    while k < fence.len() {
        let it = &fence[k];
        let name = command_name(it.command);
        if let Err(why) = position(it) {
            f.refuse(format!("fence item {} ({name}): {why}", it.seq));
        } else if let Some(why) = off_map(it) {
            f.refuse(format!("fence item {} ({name}): {why}", it.seq));
        }
        match it.command {
            CMD_FENCE_POLYGON_INCLUSION | CMD_FENCE_POLYGON_EXCLUSION => {
                let n = it.params[0];
                let whole = n.is_finite() && n >= 3.0 && n.fract() == 0.0;
                let run = if whole { n as usize } else { 0 };
                let fits = whole
                    && k + run <= fence.len()
                    && fence[k..k + run].iter().all(|v| v.command == it.command && v.params[0] == n);
                if !fits {
                    f.refuse(format!(
                        "fence item {} ({name}): param1 {n} is not the vertex count of a polygon of at least 3 vertices that follow",
                        it.seq
                    ));
                    return;
                }
                for v in &fence[k + 1..k + run] {
                    if let Err(why) = position(v) {
                        f.refuse(format!("fence item {} ({name}): {why}", v.seq));
                    } else if let Some(why) = off_map(v) {
                        f.refuse(format!("fence item {} ({name}): {why}", v.seq));
                    }
                }
                k += run;
            }
            CMD_FENCE_CIRCLE_INCLUSION | CMD_FENCE_CIRCLE_EXCLUSION => {
                let r = it.params[0];
                if !(r.is_finite() && r > 0.0 && r <= MAX_FENCE_RADIUS_M) {
                    f.refuse(format!(
                        "fence item {} ({name}): radius {r} m is not in (0, {MAX_FENCE_RADIUS_M}] m",
                        it.seq
                    ));
                }
                k += 1;
            }
            other => {
                f.refuse(format!("fence item {} (command {other}): not a fence vertex or circle", it.seq));
                k += 1;
            }
        }
    }
}

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Input: GateError);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GeoRef, RiskGrid};
    use crate::mission::{route_to_mission, EndAction, MissionOptions, MissionType};

    fn map() -> RiskMap {
        let mut risk = vec![0.0; 25];
        risk[2 * 5 + 2] = 1.0; // (2, 2) blocked
        let grid = RiskGrid::new(5, 5, risk, "gate-map").unwrap();
        RiskMap::new(grid, GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 20.0 }, 30.0, "gate-map")
    }

    fn at(map: &RiskMap, cmd: u16, frame: u8, x: f64, y: f64, z: f32) -> MissionItem {
        let p = map.georef.grid_to_latlon(x, y);
        MissionItem::at(cmd, frame, p.lat, p.lon, z, MissionType::Mission)
    }

    /// A valid PX4 mission along row 0, then the item `extra` inserted before the landing.
    fn mission(map: &RiskMap, extra: Option<MissionItem>) -> Vec<MissionItem> {
        let mut m = vec![at(map, CMD_NAV_TAKEOFF, 6, 0.5, 0.5, 30.0), at(map, CMD_NAV_WAYPOINT, 6, 4.5, 0.5, 30.0)];
        m.extend(extra);
        m.push(at(map, CMD_NAV_LAND, 6, 4.5, 0.5, 0.0));
        crate::mission::renumber(&mut m);
        m
    }

    fn check(map: &RiskMap, m: &[MissionItem]) -> Result<CheckedLists, GateError> {
        let input = GateInput::mission(m, Flavour::Px4);
        gate(&input, Some(map), Threshold::default(), &GateLimits::default())
    }

    fn refused(map: &RiskMap, m: &[MissionItem], needle: &str) {
        let e = check(map, m).expect_err(needle).to_string();
        assert!(e.contains(needle), "expected `{needle}` in: {e}");
        assert!(e.ends_with("nothing uploaded"), "{e}");
    }

    #[test]
    fn a_planned_mission_passes() {
        let map = map();
        let route: Vec<crate::grid::Cell> = (0..5).map(|x| crate::grid::Cell::new(x, 0)).collect();
        for flavour in [Flavour::Px4, Flavour::ArduPilot] {
            let opts =
                MissionOptions { altitude_m: 30.0, end: EndAction::Land, speed_mps: Some(5.0), flavour, home: None };
            let m = route_to_mission(&route, &map.georef, &opts).unwrap();
            let input = GateInput::mission(&m, flavour);
            assert!(gate(&input, Some(&map), Threshold::default(), &GateLimits::default()).is_ok(), "{flavour:?}");
        }
        assert!(check(&map, &mission(&map, None)).is_ok());
    }

    #[test]
    fn every_positional_command_in_every_global_frame_is_traced() {
        let map = map();
        for cmd in [CMD_NAV_WAYPOINT, CMD_NAV_LOITER_UNLIM, CMD_NAV_LOITER_TIME] {
            for frame in [3, 6] {
                let m = mission(&map, Some(at(&map, cmd, frame, 2.5, 2.5, 30.0)));
                refused(&map, &m, "blocked cell 2,2");
            }
            for frame in [10, 11] {
                let m = mission(&map, Some(at(&map, cmd, frame, 2.5, 2.5, 30.0)));
                refused(&map, &m, "above terrain");
            }
        }
        let m = mission(&map, Some(at(&map, CMD_NAV_SPLINE_WAYPOINT, 6, 3.5, 0.5, 30.0)));
        refused(&map, &m, "spline waypoints are refused");
        let m = mission(&map, Some(at(&map, CMD_NAV_LOITER_TURNS, 6, 3.5, 0.5, 30.0)));
        refused(&map, &m, "PX4 refuses NAV_LOITER_TURNS");
    }

    #[test]
    fn bad_values_are_refused_with_their_item() {
        let map = map();
        let mut nan = at(&map, CMD_NAV_WAYPOINT, 6, 3.5, 0.5, 30.0);
        (nan.x, nan.y) = (0, 0);
        refused(&map, &mission(&map, Some(nan)), "mission item 2 (NAV_WAYPOINT): its position is 0°, 0°");
        refused(&map, &mission(&map, Some(at(&map, 16, 6, 3.5, 0.5, f32::NAN))), "altitude is not a number");
        refused(&map, &mission(&map, Some(at(&map, 16, 6, 3.5, 0.5, -5.0))), "outside [1, 120] m");
        refused(&map, &mission(&map, Some(at(&map, 16, 6, 3.5, 0.5, 500.0))), "outside [1, 120] m");
        refused(&map, &mission(&map, Some(at(&map, 16, 1, 3.5, 0.5, 30.0))), "frame 1 is not a global frame");
        let mut speed = at(&map, CMD_DO_CHANGE_SPEED, 2, 0.0, 0.0, 0.0);
        speed.params = [1.0, f32::NAN, -1.0, 0.0];
        refused(&map, &mission(&map, Some(speed)), "speed NaN m/s");
        speed.params[1] = -3.0;
        refused(&map, &mission(&map, Some(speed)), "speed -3 m/s");
        let unknown = at(&map, 183, 2, 0.0, 0.0, 0.0); // DO_SET_SERVO
        refused(&map, &mission(&map, Some(unknown)), "mission item 2 (a command riskplan does not know, command 183)");
        let input_ok = mission(&map, Some(unknown));
        let input = GateInput::mission(&input_ok, Flavour::Px4);
        let loud = GateLimits { allow_unchecked: true, ..GateLimits::default() };
        let r = gate(&input, Some(&map), Threshold::default(), &loud).unwrap();
        assert!(r.warnings().iter().any(|w| w.contains("--allow-unchecked")), "{:?}", r.warnings());
        let input = GateInput::mission(&[], Flavour::Px4);
        assert!(gate(&input, Some(&map), Threshold::default(), &GateLimits::default())
            .unwrap_err()
            .to_string()
            .contains("the mission is empty"));
        let good = mission(&map, None);
        let input = GateInput::mission(&good, Flavour::Px4);
        assert!(gate(&input, None, Threshold::default(), &GateLimits::default())
            .unwrap_err()
            .to_string()
            .contains("no map was given"));
    }

    #[test]
    fn fences_and_rally_points_are_checked_too() {
        let map = map();
        let good = mission(&map, None);
        let vertex = |x: f64, y: f64, n: f32| {
            let mut v = at(&map, CMD_FENCE_POLYGON_INCLUSION, 0, x, y, 0.0);
            v.mission_type = MissionType::Fence;
            v.params[0] = n;
            v
        };
        let fence = vec![vertex(0.0, 0.0, 4.0), vertex(5.0, 0.0, 4.0), vertex(5.0, 5.0, 4.0), vertex(0.0, 5.0, 4.0)];
        let mut rally = at(&map, CMD_RALLY_POINT, 6, 0.5, 1.5, 40.0);
        rally.mission_type = MissionType::Rally;
        let input = GateInput {
            fence: Some(&fence),
            rally: Some(std::slice::from_ref(&rally)),
            ..GateInput::mission(&good, Flavour::Px4)
        };
        assert!(gate(&input, Some(&map), Threshold::default(), &GateLimits::default()).is_ok());
        let short = vec![vertex(0.0, 0.0, 5.0), vertex(5.0, 0.0, 5.0), vertex(5.0, 5.0, 5.0)];
        let input = GateInput { fence: Some(&short), ..input };
        assert!(gate(&input, Some(&map), Threshold::default(), &GateLimits::default())
            .unwrap_err()
            .to_string()
            .contains("vertex count"));
        let mut blocked = rally;
        let p = map.georef.grid_to_latlon(2.5, 2.5);
        (blocked.x, blocked.y) = (crate::mission::degrees_to_e7(p.lat), crate::mission::degrees_to_e7(p.lon));
        let input = GateInput { fence: Some(&fence), rally: Some(std::slice::from_ref(&blocked)), ..input };
        assert!(gate(&input, Some(&map), Threshold::default(), &GateLimits::default())
            .unwrap_err()
            .to_string()
            .contains("rally point 0"));
    }

    fn fence_vertex(map: &RiskMap, cmd: u16, x: f64, y: f64, n: f32) -> MissionItem {
        let mut v = at(map, cmd, 0, x, y, 0.0);
        v.mission_type = MissionType::Fence;
        v.params[0] = n;
        v
    }

    fn with_fence(map: &RiskMap, m: &[MissionItem], fence: &[MissionItem]) -> Result<CheckedLists, GateError> {
        let input = GateInput { fence: Some(fence), ..GateInput::mission(m, Flavour::Px4) };
        gate(&input, Some(map), Threshold::default(), &GateLimits::default())
    }

    #[test]
    fn fences_far_off_the_map_or_over_the_mission_are_refused() {
        let map = map();
        let m = mission(&map, None);
        let square = |cmd, x0: f64, y0: f64, x1: f64, y1: f64| {
            [(x0, y0), (x1, y0), (x1, y1), (x0, y1)].map(|(x, y)| fence_vertex(&map, cmd, x, y, 4.0)).to_vec()
        };
        assert!(with_fence(&map, &m, &square(CMD_FENCE_POLYGON_EXCLUSION, 2.0, 2.0, 3.0, 3.0)).is_ok());
        let e = with_fence(&map, &m, &square(CMD_FENCE_POLYGON_EXCLUSION, 0.0, 0.0, 5.0, 5.0)).unwrap_err();
        assert!(e.to_string().contains("fence item 0: the flight enters the exclusion zone"), "{e}");
        let mut far = square(CMD_FENCE_POLYGON_INCLUSION, 0.0, 0.0, 5.0, 5.0);
        crate::mission::renumber(&mut far);
        let p = LatLon { lat: 10.0, lon: 10.0 };
        (far[2].x, far[2].y) = (crate::mission::degrees_to_e7(p.lat), crate::mission::degrees_to_e7(p.lon));
        let e = with_fence(&map, &m, &far).unwrap_err().to_string();
        assert!(e.contains("fence item 2") && e.contains("more than a cell off the map"), "{e}");
        let small = square(CMD_FENCE_POLYGON_INCLUSION, 0.0, 1.0, 5.0, 5.0);
        let e = with_fence(&map, &m, &small).unwrap_err().to_string();
        assert!(e.contains("leaves the inclusion zone"), "row 0 is outside it: {e}");
        let mut circle = fence_vertex(&map, CMD_FENCE_CIRCLE_EXCLUSION, 2.5, 2.5, 1e30);
        let e = with_fence(&map, &m, std::slice::from_ref(&circle)).unwrap_err().to_string();
        assert!(e.contains("radius 1000000000000000000000000000000 m is not in (0, 100000]"), "{e}");
        circle.params[0] = 10.0;
        assert!(with_fence(&map, &m, std::slice::from_ref(&circle)).is_ok(), "10 m round the blocked cell's centre");
        circle.params[0] = 45.0;
        assert!(with_fence(&map, &m, std::slice::from_ref(&circle))
            .unwrap_err()
            .to_string()
            .contains("exclusion zone"));
    }

    #[test]
    fn altitudes_of_every_frame_are_held_above_home() {
        let map = map();
        let limits = GateLimits::default();
        let home_at_500 =
            VehicleFix { home_amsl_m: Some(500.0), ..VehicleFix::parked(map.georef.grid_to_latlon(0.5, 0.5)) };
        let check_with = |m: &[MissionItem], v: Option<&VehicleFix>| {
            let input = GateInput { vehicle: v, ..GateInput::mission(m, Flavour::Px4) };
            gate(&input, Some(&map), Threshold::default(), &limits)
        };
        for (z, ok) in [(530.0, true), (100_000.0, false), (-500.0, false), (499.5, false)] {
            let m = mission(&map, Some(at(&map, CMD_NAV_WAYPOINT, 0, 3.5, 0.5, z)));
            assert_eq!(check_with(&m, Some(&home_at_500)).is_ok(), ok, "frame 0 at {z} m");
            let e = check_with(&m, None).unwrap_err().to_string();
            assert!(e.contains("above mean sea level"), "{e}");
        }
        let m = mission(&map, Some(at(&map, CMD_NAV_WAYPOINT, 10, 3.5, 0.5, 5000.0)));
        assert!(check_with(&m, Some(&home_at_500)).unwrap_err().to_string().contains("above terrain"));
        let input = GateInput::mission(&m, Flavour::Px4);
        let sky = GateLimits { max_alt_m: 1e30, ..limits };
        let good = mission(&map, None);
        let input = GateInput { mission: &good, ..input };
        assert!(gate(&input, Some(&map), Threshold::default(), &sky).unwrap_err().to_string().contains("ceiling"));
        let mut rally = at(&map, CMD_RALLY_POINT, 6, 0.5, 1.5, -50.0);
        rally.mission_type = MissionType::Rally;
        let input = GateInput { rally: Some(std::slice::from_ref(&rally)), ..input };
        assert!(gate(&input, Some(&map), Threshold::default(), &limits)
            .unwrap_err()
            .to_string()
            .contains("rally point 0: its altitude -50"));
        // ArduPilot's home item: a real position and altitude.
        let mut ap = vec![at(&map, CMD_NAV_WAYPOINT, 0, 0.5, 0.5, f32::INFINITY)];
        ap.extend(mission(&map, None));
        crate::mission::renumber(&mut ap);
        ap[0].x = 950_000_000;
        let e = gate(&GateInput::mission(&ap, Flavour::ArduPilot), Some(&map), Threshold::default(), &limits)
            .unwrap_err()
            .to_string();
        assert!(e.contains("mission item 0 (home)"), "{e}");
    }

    #[test]
    fn the_stretch_from_the_vehicle_is_traced_and_counted() {
        let mut risk = vec![0.0; 25];
        for y in 0..4 {
            risk[y * 5 + 2] = 1.0; // a wall in column 2, open at row 4
        }
        let grid = RiskGrid::new(5, 5, risk, "wall").unwrap();
        let map =
            RiskMap::new(grid, GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 20.0 }, 30.0, "wall");
        let mut m = vec![
            at(&map, CMD_NAV_WAYPOINT, 0, 3.5, 0.5, 0.0),
            at(&map, CMD_NAV_TAKEOFF, 6, 3.5, 0.5, 30.0),
            at(&map, CMD_NAV_WAYPOINT, 6, 4.5, 0.5, 30.0),
        ];
        crate::mission::renumber(&mut m);
        let check_from = |x: f64, y: f64| {
            let v = VehicleFix::parked(map.georef.grid_to_latlon(x, y));
            let input = GateInput { vehicle: Some(&v), ..GateInput::mission(&m, Flavour::ArduPilot) };
            gate(&input, Some(&map), Threshold::default(), &GateLimits::default())
        };
        let e = check_from(0.5, 0.5).unwrap_err().to_string();
        assert!(e.contains("crosses blocked cell 2,0"), "parked behind the wall: {e}");
        assert!(e.contains("mission item 1 (NAV_TAKEOFF) is 60 m from where the vehicle is"), "{e}");
        assert!(check_from(3.4, 0.6).is_ok(), "parked at the start");
        // In the air heading west at 5 m/s beside the wall: it brakes into the wall.
        let flying = VehicleFix {
            velocity_ne: (0.0, -5.0),
            in_air: true,
            ..VehicleFix::parked(map.georef.grid_to_latlon(3.9, 0.5))
        };
        let input =
            GateInput { vehicle: Some(&flying), set_current: Some(2), ..GateInput::mission(&m, Flavour::ArduPilot) };
        let e = gate(&input, Some(&map), Threshold::default(), &GateLimits::default()).unwrap_err().to_string();
        assert!(e.contains("crosses blocked cell 2,0"), "{e}");
    }
}
