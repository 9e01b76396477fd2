//! The mission gate: every list (mission, fence, rally) passes here before
//! a link is opened, whatever produced it (a planned route, a `.plan` or
//! `.waypoints` file, a download uploaded again).
//!
//! It allows only commands riskplan understands; it traces every item with
//! a position, in every frame it can place, over the map (cells crossed,
//! blocked cells, geofence, safety product); it refuses non-finite or
//! out-of-range coordinates, altitudes outside `[min, max]` above home,
//! speeds that are not finite and positive, lists longer than the
//! protocol's 65,535 items, an empty mission, and rally points or fence
//! vertices off the map or in blocked cells. An item it cannot check is
//! refused with its seq, its command and why, unless the operator passes
//! `--allow-unchecked`, which turns those refusals into warnings.

use super::trace::trace_mission;
use super::{
    Flavour, MissionItem, CMD_DO_CHANGE_SPEED, CMD_FENCE_POLYGON_EXCLUSION, CMD_FENCE_POLYGON_INCLUSION, CMD_NAV_LAND,
    CMD_NAV_RETURN_TO_LAUNCH, CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, CMD_RALLY_POINT, FRAME_GLOBAL, FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_MISSION,
};
use crate::grid::{LatLon, RiskMap};

/// MAV_CMD_NAV_LOITER_UNLIM.
pub const CMD_NAV_LOITER_UNLIM: u16 = 17;
/// MAV_CMD_NAV_LOITER_TURNS.
pub const CMD_NAV_LOITER_TURNS: u16 = 18;
/// MAV_CMD_NAV_LOITER_TIME.
pub const CMD_NAV_LOITER_TIME: u16 = 19;
/// MAV_CMD_NAV_SPLINE_WAYPOINT.
pub const CMD_NAV_SPLINE_WAYPOINT: u16 = 82;
/// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION.
pub const CMD_FENCE_CIRCLE_INCLUSION: u16 = 5003;
/// MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION.
pub const CMD_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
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
    /// The item to make current after the upload (`--set-current`).
    pub set_current: Option<u16>,
}

/// Why the gate refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}; nothing uploaded", .problems.join("; "))]
pub struct GateError {
    /// Every problem found, in words, each naming its list and item.
    pub problems: Vec<String>,
}

/// What passed, with the warnings to show.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GateReport {
    /// What could not be checked but was allowed, or is worth saying.
    pub warnings: Vec<String>,
}

fn command_name(c: u16) -> &'static str {
    match c {
        CMD_NAV_WAYPOINT => "NAV_WAYPOINT",
        CMD_NAV_LOITER_UNLIM => "NAV_LOITER_UNLIM",
        CMD_NAV_LOITER_TURNS => "NAV_LOITER_TURNS",
        CMD_NAV_LOITER_TIME => "NAV_LOITER_TIME",
        CMD_NAV_RETURN_TO_LAUNCH => "NAV_RETURN_TO_LAUNCH",
        CMD_NAV_LAND => "NAV_LAND",
        CMD_NAV_TAKEOFF => "NAV_TAKEOFF",
        CMD_NAV_SPLINE_WAYPOINT => "NAV_SPLINE_WAYPOINT",
        CMD_DO_CHANGE_SPEED => "DO_CHANGE_SPEED",
        CMD_FENCE_POLYGON_INCLUSION => "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
        CMD_FENCE_POLYGON_EXCLUSION => "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
        CMD_FENCE_CIRCLE_INCLUSION => "NAV_FENCE_CIRCLE_INCLUSION",
        CMD_FENCE_CIRCLE_EXCLUSION => "NAV_FENCE_CIRCLE_EXCLUSION",
        CMD_RALLY_POINT => "NAV_RALLY_POINT",
        _ => "a command riskplan does not know",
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
    if it.x.unsigned_abs() > 900_000_000 || it.y.unsigned_abs() > 1_800_000_000 {
        return Err(format!("its position ({}, {}) is not a latitude and longitude", it.lat(), it.lon()));
    }
    Ok(LatLon { lat: it.lat(), lon: it.lon() })
}

/// Checks the lists against `map` (when there is one) and `limits`.
pub fn gate(
    input: &GateInput,
    map: Option<&RiskMap>,
    threshold: f64,
    limits: &GateLimits,
) -> Result<GateReport, GateError> {
    let mut f = Findings { problems: Vec::new(), warnings: Vec::new(), allow_unchecked: limits.allow_unchecked };
    if !(threshold > 0.0 && threshold <= 1.0) {
        f.refuse(format!("the safety threshold {threshold} is not in (0, 1]"));
    }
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
    for it in input.mission.iter().skip(home) {
        let (seq, cmd) = (it.seq, it.command);
        let name = command_name(cmd);
        if POSITIONAL.contains(&cmd) && cmd != CMD_RALLY_POINT {
            if let Err(why) = position(it) {
                f.refuse(format!("mission item {seq} ({name}): {why}"));
                continue;
            }
            let relative = matches!(it.frame, FRAME_GLOBAL_RELATIVE_ALT | FRAME_GLOBAL_RELATIVE_ALT_INT);
            let lowest = if cmd == CMD_NAV_LAND { 0.0 } else { limits.min_alt_m };
            if !it.z.is_finite() {
                f.refuse(format!("mission item {seq} ({name}): its altitude is not a number"));
            } else if relative && !(lowest..=limits.max_alt_m).contains(&it.z) {
                f.refuse(format!(
                    "mission item {seq} ({name}): its altitude {} m above home is outside [{lowest}, {}] m",
                    it.z, limits.max_alt_m
                ));
            } else if !relative {
                f.warn(format!(
                    "mission item {seq} ({name}): its altitude is in frame {}, not above home; its height is not checked",
                    it.frame
                ));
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
        } else {
            f.unchecked(format!("mission item {seq} ({name}, command {cmd}): riskplan cannot check it"));
        }
    }
    if let Some(fence) = input.fence {
        check_fence(fence, &mut f);
    }
    for it in input.rally.unwrap_or_default() {
        let seq = it.seq;
        if it.command != CMD_RALLY_POINT {
            f.unchecked(format!("rally item {seq} (command {}): not a rally point", it.command));
            continue;
        }
        match position(it) {
            Err(why) => f.refuse(format!("rally point {seq}: {why}")),
            Ok(_) if !it.z.is_finite() || it.z > limits.max_alt_m => {
                f.refuse(format!("rally point {seq}: its altitude {} m is not in range", it.z))
            }
            Ok(p) => {
                if let Some(map) = map {
                    if let Some(why) = blocked_at(map, p) {
                        f.refuse(format!("rally point {seq}: {why}"));
                    }
                }
            }
        }
    }
    match map {
        Some(map) => {
            let t = trace_mission(input.mission, input.flavour, map, threshold.clamp(f64::MIN_POSITIVE, 1.0));
            t.violations.into_iter().for_each(|v| f.refuse(format!("{v} ({})", map.source)));
            t.warnings.into_iter().for_each(|w| f.warn(w));
        }
        None => f.unchecked("no map was given, so the mission's legs are not checked against one".into()),
    }
    if f.problems.is_empty() {
        Ok(GateReport { warnings: f.warnings })
    } else {
        Err(GateError { problems: f.problems })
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
fn check_fence(fence: &[MissionItem], f: &mut Findings) {
    let mut k = 0;
    while k < fence.len() {
        let it = &fence[k];
        let name = command_name(it.command);
        if let Err(why) = position(it) {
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
                    }
                }
                k += run;
            }
            CMD_FENCE_CIRCLE_INCLUSION | CMD_FENCE_CIRCLE_EXCLUSION => {
                let r = it.params[0];
                if !(r.is_finite() && r > 0.0) {
                    f.refuse(format!("fence item {} ({name}): radius {r} m is not positive", it.seq));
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

    fn check(map: &RiskMap, m: &[MissionItem]) -> Result<GateReport, GateError> {
        let input = GateInput { mission: m, fence: None, rally: None, flavour: Flavour::Px4, set_current: None };
        gate(&input, Some(map), 0.9, &GateLimits::default())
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
            let input = GateInput { mission: &m, fence: None, rally: None, flavour, set_current: None };
            assert!(gate(&input, Some(&map), 0.9, &GateLimits::default()).is_ok(), "{flavour:?}");
        }
        assert!(check(&map, &mission(&map, None)).is_ok());
    }

    #[test]
    fn every_positional_command_in_every_global_frame_is_traced() {
        let map = map();
        for cmd in
            [CMD_NAV_WAYPOINT, CMD_NAV_SPLINE_WAYPOINT, CMD_NAV_LOITER_UNLIM, CMD_NAV_LOITER_TIME, CMD_NAV_LOITER_TURNS]
        {
            for frame in [3, 6, 10, 11] {
                let m = mission(&map, Some(at(&map, cmd, frame, 2.5, 2.5, 30.0)));
                refused(&map, &m, "blocked cell 2,2");
            }
        }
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
        let input =
            GateInput { mission: &input_ok, fence: None, rally: None, flavour: Flavour::Px4, set_current: None };
        let loud = GateLimits { allow_unchecked: true, ..GateLimits::default() };
        let r = gate(&input, Some(&map), 0.9, &loud).unwrap();
        assert!(r.warnings.iter().any(|w| w.contains("--allow-unchecked")), "{:?}", r.warnings);
        let input = GateInput { mission: &[], fence: None, rally: None, flavour: Flavour::Px4, set_current: None };
        assert!(gate(&input, Some(&map), 0.9, &GateLimits::default())
            .unwrap_err()
            .to_string()
            .contains("the mission is empty"));
        let good = mission(&map, None);
        let input = GateInput { mission: &good, fence: None, rally: None, flavour: Flavour::Px4, set_current: None };
        assert!(gate(&input, Some(&map), 0.0, &GateLimits::default()).unwrap_err().to_string().contains("threshold 0"));
        assert!(gate(&input, None, 0.9, &GateLimits::default()).unwrap_err().to_string().contains("no map was given"));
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
        let fence = vec![vertex(0.0, 0.0, 3.0), vertex(5.0, 0.0, 3.0), vertex(5.0, 5.0, 3.0)];
        let mut rally = at(&map, CMD_RALLY_POINT, 6, 0.5, 1.5, 40.0);
        rally.mission_type = MissionType::Rally;
        let input = GateInput {
            mission: &good,
            fence: Some(&fence),
            rally: Some(std::slice::from_ref(&rally)),
            flavour: Flavour::Px4,
            set_current: None,
        };
        assert!(gate(&input, Some(&map), 0.9, &GateLimits::default()).is_ok());
        let short = vec![vertex(0.0, 0.0, 4.0), vertex(5.0, 0.0, 4.0), vertex(5.0, 5.0, 4.0)];
        let input = GateInput { fence: Some(&short), ..input };
        assert!(gate(&input, Some(&map), 0.9, &GateLimits::default())
            .unwrap_err()
            .to_string()
            .contains("vertex count"));
        let mut blocked = rally;
        let p = map.georef.grid_to_latlon(2.5, 2.5);
        (blocked.x, blocked.y) = (crate::mission::degrees_to_e7(p.lat), crate::mission::degrees_to_e7(p.lon));
        let input = GateInput { fence: Some(&fence), rally: Some(std::slice::from_ref(&blocked)), ..input };
        assert!(gate(&input, Some(&map), 0.9, &GateLimits::default())
            .unwrap_err()
            .to_string()
            .contains("rally point 0"));
    }
}
