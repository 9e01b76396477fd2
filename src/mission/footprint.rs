//! What the vehicle flies for a mission, per autopilot: the legs between
//! the points it flies to, each with how far off its straight line the
//! vehicle may be, in the order it flies them (DO_JUMP repeats included),
//! starting from where the vehicle is.
//!
//! The model, per item (the README's footprint table says the same):
//! - `NAV_WAYPOINT`: the vehicle may turn for the next leg once it is
//!   within the acceptance radius, and then flies from there: the leg
//!   that leaves the waypoint lies within that radius of its straight
//!   line. PX4 honours param2 (0: `NAV_ACC_RAD`, 10 m); ArduPilot drops
//!   param2 at upload and, with `WPNAV_RADIUS` at its 2 m default, was
//!   measured to round corners by under 1 m: 1 m is used.
//! - `NAV_LOITER_TURNS`, `_UNLIM`, `_TIME`: a circle of the item's radius
//!   (param3; 0: ArduPilot `WP_LOITER_RAD` 60 m, PX4 `NAV_LOITER_RAD` 80 m)
//!   round the item, entered from the leg that arrives and left from any
//!   point of it: both legs lie within the radius (plus the cross-track
//!   margin) of their lines. PX4 refuses `LOITER_TURNS` at upload.
//! - `NAV_SPLINE_WAYPOINT`: refused. ArduCopter bulged 50 m outside the
//!   straight legs of a 200 m square; riskplan has no bound it can defend,
//!   and PX4 refuses the command at upload.
//! - `NAV_TAKEOFF`: autopilots take off where they stand. With the
//!   vehicle's position known, a take-off elsewhere than the vehicle's cell
//!   is refused, and in the air a take-off at or after the first item flown
//!   is refused (PX4 turns back towards it; ArduCopter skips it).
//! - `DO_JUMP`: followed, with its repeat count (at least once); a jump
//!   that repeats forever or lands outside the mission is refused.
//! - From where the vehicle is: the first stretch is a fan from every point
//!   the vehicle may start it from (its position and take-off point on the
//!   ground; in the air its position and every point along its braking
//!   distance on its current heading) to the first point of the mission it
//!   flies to. The fan's cells count once in the safety product.
//!
//! Pure: nothing here touches a link or a clock.

use super::commands::*;
use super::{
    Flavour, MissionItem, CMD_NAV_LAND, CMD_NAV_RETURN_TO_LAUNCH, CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, CMD_RALLY_POINT,
};
use crate::grid::{GeoRef, LatLon};

/// The gate's warning when it had no vehicle position to trace the first leg from.
pub const NO_VEHICLE: &str =
    "the leg from where the vehicle is to the mission's first point was not checked (no vehicle position)";

/// The most items a mission's jumps may expand to before the gate gives up.
pub const MAX_FLOWN_ITEMS: usize = 100_000;

/// Seconds of reaction and deceleration (m/s²) of the braking model: at
/// 5 m/s this gives 24 m; ArduCopter's SITL was measured to go on about
/// 19 m, PX4's about 8 m, before turning for a new mission.
const BRAKE_REACTION_S: f64 = 1.5;
const BRAKE_DECEL_MPS2: f64 = 0.75;

/// The autopilot parameters the footprint reads where an item leaves its
/// own at 0 (the defaults of each flavour unless read from the vehicle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightParams {
    /// How far off the next leg's line the vehicle may be after a waypoint,
    /// m: PX4's `NAV_ACC_RAD` (used when param2 is 0); for ArduPilot, which
    /// ignores param2, the corner rounding measured with `WPNAV_RADIUS` at
    /// its default 2 m (under 1 m).
    pub acceptance_m: f64,
    /// The loiter radius when a loiter item's radius is 0, m: ArduPilot's
    /// `WP_LOITER_RAD`, PX4's `NAV_LOITER_RAD`.
    pub loiter_m: f64,
}

impl FlightParams {
    /// The flavour's defaults.
    pub fn defaults(flavour: Flavour) -> FlightParams {
        match flavour {
            Flavour::Px4 => FlightParams { acceptance_m: 10.0, loiter_m: 80.0 },
            Flavour::ArduPilot => FlightParams { acceptance_m: 1.0, loiter_m: 60.0 },
        }
    }
}

/// Where the vehicle is, as its autopilot reported it moments ago (the
/// link decides what counts as fresh).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleFix {
    /// Its position.
    pub position: LatLon,
    /// Ground velocity north and east, m/s.
    pub velocity_ne: (f64, f64),
    /// Flying (more than a metre above home).
    pub in_air: bool,
    /// Home's altitude above mean sea level, m, for items in frames 0 and 5.
    pub home_amsl_m: Option<f64>,
    /// Where it stopped, when it was held (braked) after this fix: then the
    /// stretch from `position` to here replaces the braking model.
    pub stopped_at: Option<LatLon>,
}

impl VehicleFix {
    /// A vehicle standing still on the ground at `position`.
    pub fn parked(position: LatLon) -> VehicleFix {
        VehicleFix { position, velocity_ne: (0.0, 0.0), in_air: false, home_amsl_m: None, stopped_at: None }
    }

    /// How far it may go on along its heading before it turns, m.
    pub fn braking_m(&self) -> f64 {
        if !self.in_air {
            return 0.0;
        }
        let v = self.velocity_ne.0.hypot(self.velocity_ne.1);
        if !v.is_finite() {
            return 0.0;
        }
        v * BRAKE_REACTION_S + v * v / (2.0 * BRAKE_DECEL_MPS2)
    }

    /// This fix, taken before the vehicle was held, with where it stopped.
    pub fn braked_at(&self, stopped: LatLon) -> VehicleFix {
        VehicleFix { stopped_at: Some(stopped), ..*self }
    }

    /// The farthest point it may reach along its heading before it turns
    /// (where it stopped, once held).
    pub fn stop_point(&self, georef: &GeoRef) -> LatLon {
        if let Some(p) = self.stopped_at {
            return p;
        }
        let d = self.braking_m();
        let v = self.velocity_ne.0.hypot(self.velocity_ne.1);
        if d <= 0.0 || v <= 0.0 {
            return self.position;
        }
        let (e, n) = georef.latlon_to_enu(self.position);
        georef.enu_to_latlon(e + d * self.velocity_ne.1 / v, n + d * self.velocity_ne.0 / v)
    }
}

/// One stretch of flight: the vehicle stays within `radius_m` of the
/// segment (plus the cross-track margin the trace adds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Where it starts.
    pub from: LatLon,
    /// Where it ends.
    pub to: LatLon,
    /// How far off the line the vehicle may be, m (0: only the margin).
    pub radius_m: f64,
    /// Added to the margin rather than compared with it (a circle flown with cross-track error).
    pub on_top_of_margin: bool,
}

/// A point the vehicle flies to, from the mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// The item's seq.
    pub seq: u16,
    /// The item's command.
    pub command: u16,
    /// Its position.
    pub at: LatLon,
    /// How far from it the vehicle may turn for the next leg, m.
    pub turn_m: f64,
    /// The radius of the circle it flies round the point, m (0: none).
    pub circle_m: f64,
}

/// What flying a mission looks like before it is laid on a map.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FlownPath {
    /// The stretch from where the vehicle is to the mission's first point:
    /// legs whose cells count once together (empty without a vehicle fix).
    pub transition: Vec<Leg>,
    /// The mission's legs in flight order.
    pub legs: Vec<Leg>,
    /// The mission's points in flight order (repeats included).
    pub points: Vec<Point>,
    /// What the model could not say, in words.
    pub warnings: Vec<String>,
    /// What must be refused about the flight from where the vehicle is (a
    /// take-off away from it, one behind it in the air), in words.
    pub refusals: Vec<String>,
}

impl FlownPath {
    /// Every leg, the transition's first.
    pub fn all_legs(&self) -> impl Iterator<Item = &Leg> {
        self.transition.iter().chain(&self.legs)
    }

    /// How far `p` lies outside the footprint, m (0 inside): outside every
    /// leg's band, each as wide as the trace makes it (its radius, with the
    /// cross-track margin of `georef`'s cells). How a flown track is held
    /// to the footprint the gate checked.
    pub fn outside_m(&self, georef: &GeoRef, p: LatLon) -> f64 {
        let margin_m = super::legs::margin_cells(georef.cell_size_m) * georef.cell_size_m;
        let (pe, pn) = georef.latlon_to_enu(p);
        self.all_legs()
            .map(|l| {
                let width = if l.on_top_of_margin { l.radius_m + margin_m } else { l.radius_m.max(margin_m) };
                let ((ae, an), (be, bn)) = (georef.latlon_to_enu(l.from), georef.latlon_to_enu(l.to));
                let (de, dn) = (be - ae, bn - an);
                let len2 = de * de + dn * dn;
                let t = if len2 > 0.0 { (((pe - ae) * de + (pn - an) * dn) / len2).clamp(0.0, 1.0) } else { 0.0 };
                ((pe - ae - t * de).hypot(pn - an - t * dn) - width).max(0.0)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

fn is_loiter(cmd: u16) -> bool {
    matches!(cmd, CMD_NAV_LOITER_UNLIM | CMD_NAV_LOITER_TURNS | CMD_NAV_LOITER_TIME)
}

/// Commands the vehicle flies to (rally points are not mission items).
pub fn flies_to(cmd: u16) -> bool {
    matches!(cmd, CMD_NAV_WAYPOINT | CMD_NAV_LAND | CMD_NAV_TAKEOFF | CMD_NAV_SPLINE_WAYPOINT) || is_loiter(cmd)
}

/// The item the flight starts from: the one named; in the air the first
/// item after any take-off that moves the vehicle on (never a take-off
/// behind it); on the ground, for the daemon, the mission's first item.
pub fn start_item(mission: &[MissionItem], flavour: Flavour, named: Option<u16>, in_air: bool) -> Option<u16> {
    if named.is_some() {
        return named;
    }
    let first = usize::from(flavour == Flavour::ArduPilot);
    if !in_air {
        return None;
    }
    mission.iter().skip(first).find(|it| flies_to(it.command) && it.command != CMD_NAV_TAKEOFF).map(|it| it.seq)
}

/// The item's footprint radii, or why it has none riskplan can defend.
fn radii(it: &MissionItem, flavour: Flavour, p: &FlightParams) -> Result<(f64, f64), String> {
    let bad = |what: &str, v: f32| format!("its {what} {v} is not a number of metres >= 0");
    match it.command {
        CMD_NAV_WAYPOINT => match flavour {
            Flavour::ArduPilot => Ok((p.acceptance_m, 0.0)),
            Flavour::Px4 => {
                let r = it.params[1];
                if !(r.is_finite() && r >= 0.0) {
                    return Err(bad("acceptance radius (param2)", r));
                }
                Ok((if r > 0.0 { r as f64 } else { p.acceptance_m }, 0.0))
            }
        },
        CMD_NAV_SPLINE_WAYPOINT => Err(
            "spline waypoints are refused: the autopilot flies a curve riskplan cannot bound (ArduCopter bulged 50 m \
             outside the straight legs of a 200 m square), and PX4 refuses them at upload; use NAV_WAYPOINT"
                .into(),
        ),
        CMD_NAV_LOITER_TURNS if flavour == Flavour::Px4 => {
            Err("PX4 refuses NAV_LOITER_TURNS at upload (MAV_MISSION_UNSUPPORTED); use NAV_LOITER_TIME".into())
        }
        c if is_loiter(c) => {
            let r = it.params[2];
            if !r.is_finite() {
                return Err(bad("loiter radius (param3)", r));
            }
            // A negative radius only sets the direction (counter-clockwise).
            let r = r.abs() as f64;
            let r = if r > 0.0 { r } else { p.loiter_m };
            Ok((r, r))
        }
        _ => Ok((0.0, 0.0)),
    }
}

/// The items in the order they are flown from `start`, following DO_JUMP.
fn flight_order(mission: &[MissionItem], start: usize, first: usize) -> Result<Vec<usize>, String> {
    let mut order = Vec::new();
    let mut left: std::collections::HashMap<usize, u32> = std::collections::HashMap::new();
    let mut i = start;
    while i < mission.len() {
        if order.len() >= MAX_FLOWN_ITEMS {
            return Err(format!(
                "its jumps make it fly more than {MAX_FLOWN_ITEMS} items; riskplan does not trace so many"
            ));
        }
        order.push(i);
        let it = &mission[i];
        if it.command == CMD_NAV_RETURN_TO_LAUNCH {
            break;
        }
        if it.command != CMD_DO_JUMP {
            i += 1;
            continue;
        }
        let (target, repeat) = (it.params[0], it.params[1]);
        let whole = |v: f32| v.is_finite() && v.fract() == 0.0;
        if !whole(target) || (target as usize) < first || target as usize >= mission.len() || target < 0.0 {
            return Err(format!(
                "mission item {} (DO_JUMP): its target {target} is not an item of the mission (seq {first} to {})",
                it.seq,
                mission.len() - 1
            ));
        }
        if !whole(repeat) || repeat < 0.0 {
            return Err(format!(
                "mission item {} (DO_JUMP): its repeat count {repeat} is not a whole number >= 0 (-1 repeats forever, which no safety product survives)",
                it.seq
            ));
        }
        let n = left.entry(i).or_insert((repeat as u32).max(1));
        if *n > 0 {
            *n -= 1;
            i = target as usize;
        } else {
            i += 1;
        }
    }
    Ok(order)
}

/// Legs from every start the vehicle may have (the segment `from`-`to`,
/// walked in steps of `step_m`) to `target`: the fan that holds each
/// straight flight from a point of the segment to the target.
fn fan(georef: &GeoRef, from: LatLon, to: LatLon, target: LatLon, step_m: f64) -> Vec<Leg> {
    let len = georef.distance_m(from, to);
    let n = (len / step_m).ceil().max(1.0) as usize;
    let (fe, fnorth) = georef.latlon_to_enu(from);
    let (te, tn) = georef.latlon_to_enu(to);
    let mut legs = vec![Leg { from, to, radius_m: step_m / 2.0, on_top_of_margin: false }];
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let s = georef.enu_to_latlon(fe + t * (te - fe), fnorth + t * (tn - fnorth));
        legs.push(Leg { from: s, to: target, radius_m: step_m / 2.0, on_top_of_margin: false });
    }
    legs
}

/// What the vehicle flies for `mission` (as sent to an autopilot of
/// `flavour`), starting at item `start` (the item made current; default
/// the first after ArduPilot's home), from `vehicle` when its position is
/// known. `Err` lists every item the model refuses.
pub fn flown_path(
    mission: &[MissionItem],
    flavour: Flavour,
    params: &FlightParams,
    vehicle: Option<&VehicleFix>,
    start: Option<u16>,
    georef: &GeoRef,
) -> Result<FlownPath, Vec<String>> {
    let first = usize::from(flavour == Flavour::ArduPilot);
    let start = start.map_or(first, usize::from).max(first);
    let mut problems = Vec::new();
    let mut out = FlownPath::default();
    let order = match flight_order(mission, start, first) {
        Ok(o) => o,
        Err(e) => return Err(vec![e]),
    };
    if order.iter().any(|&i| mission[i].command == CMD_NAV_RETURN_TO_LAUNCH) {
        out.warnings.push(
            "RETURN_TO_LAUNCH flies straight home at the autopilot's RTL altitude; that flight is not checked against the map"
                .into(),
        );
    }
    for &i in &order {
        let it = &mission[i];
        if !flies_to(it.command) || it.command == CMD_RALLY_POINT || (it.x == 0 && it.y == 0) {
            continue;
        }
        match radii(it, flavour, params) {
            Ok((turn_m, circle_m)) => out.points.push(Point {
                seq: it.seq,
                command: it.command,
                at: LatLon { lat: it.lat(), lon: it.lon() },
                turn_m,
                circle_m,
            }),
            Err(why) => problems.push(format!("mission item {} ({}): {why}", it.seq, super::command_name(it.command))),
        }
    }
    if !problems.is_empty() {
        problems.sort();
        problems.dedup();
        return Err(problems);
    }
    let step_m = (georef.cell_size_m * 2.0 * super::legs::margin_cells(georef.cell_size_m)).max(0.01);
    let mut points: &[Point] = &out.points;
    if let Some(v) = vehicle {
        let cell_of = |p: LatLon| {
            let (x, y) = georef.latlon_to_grid(p);
            (x.floor() as i64, y.floor() as i64)
        };
        let takeoff = points.first().filter(|p| p.command == CMD_NAV_TAKEOFF).copied();
        if let (true, Some(t)) = (v.in_air, takeoff) {
            problems.push(format!(
                "mission item {} (NAV_TAKEOFF) would be the first item flown while the vehicle is in the air: PX4 turns back towards a take-off's position; make current the first item that moves it on",
                t.seq
            ));
        } else if let Some(t) = takeoff {
            if cell_of(t.at) != cell_of(v.position) {
                problems.push(format!(
                    "mission item {} (NAV_TAKEOFF) is {:.0} m from where the vehicle is, outside its cell; autopilots take off where they stand",
                    t.seq,
                    georef.distance_m(t.at, v.position)
                ));
            }
        }
        // The fan from every point the vehicle may start from to the first point it flies to.
        let (src_to, rest) = match takeoff {
            Some(t) if !v.in_air => (t.at, &points[1..]),
            _ => (v.stop_point(georef), points),
        };
        match rest.first() {
            Some(target) => out.transition = fan(georef, v.position, src_to, target.at, step_m),
            None => out.transition = vec![Leg { from: v.position, to: src_to, radius_m: 0.0, on_top_of_margin: false }],
        }
        points = rest;
    } else {
        out.warnings.push(NO_VEHICLE.into());
    }
    // What is wrong about where the vehicle is goes with the path, so that its trace is reported too.
    out.refusals = problems;
    let leg = |a: &Point, b: &Point| {
        let (radius_m, on_top) = if a.circle_m > 0.0 || b.circle_m > 0.0 {
            (a.circle_m.max(b.circle_m).max(a.turn_m), true)
        } else {
            (a.turn_m, false)
        };
        Leg { from: a.at, to: b.at, radius_m, on_top_of_margin: on_top }
    };
    let mut legs: Vec<Leg> = points.windows(2).map(|w| leg(&w[0], &w[1])).collect();
    // A circle flown last, or a mission of one point, still covers its ground.
    if let Some(last) = points.last() {
        if points.len() == 1 || last.circle_m > 0.0 {
            legs.push(leg(last, last));
        }
    }
    out.legs = legs;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{MissionType, FRAME_GLOBAL_RELATIVE_ALT_INT};

    fn georef() -> GeoRef {
        GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 20.0 }
    }

    fn item(cmd: u16, x: f64, y: f64) -> MissionItem {
        let p = georef().grid_to_latlon(x, y);
        MissionItem::at(cmd, FRAME_GLOBAL_RELATIVE_ALT_INT, p.lat, p.lon, 30.0, MissionType::Mission)
    }

    fn mission(mut items: Vec<MissionItem>) -> Vec<MissionItem> {
        crate::mission::renumber(&mut items);
        items
    }

    /// The flight of `m` with the flavour's defaults, from its first item, without a vehicle.
    fn plain(m: &[MissionItem], flavour: Flavour) -> Result<FlownPath, Vec<String>> {
        flown_path(m, flavour, &FlightParams::defaults(flavour), None, None, &georef())
    }

    #[test]
    fn loiter_radii_follow_each_flavour() {
        let mut l = item(CMD_NAV_LOITER_TURNS, 5.5, 0.5);
        l.params[2] = 50.0;
        let m = mission(vec![item(CMD_NAV_WAYPOINT, 0.5, 0.5), l, item(CMD_NAV_WAYPOINT, 9.5, 0.5)]);
        let p = plain(&m, Flavour::Px4).unwrap_err();
        assert!(p[0].contains("PX4 refuses NAV_LOITER_TURNS"), "{p:?}");
        // ArduPilot: seq 0 is home and skipped, so the loiter is seq 1.
        let path = plain(&m, Flavour::ArduPilot).unwrap();
        assert_eq!(path.legs.len(), 1);
        assert_eq!(path.legs[0].radius_m, 50.0);
        let mut zero = l;
        zero.params[2] = 0.0;
        let m = mission(vec![item(CMD_NAV_WAYPOINT, 0.5, 0.5), item(CMD_NAV_WAYPOINT, 0.5, 0.5), zero]);
        let path = plain(&m, Flavour::ArduPilot).unwrap();
        assert_eq!(
            path.legs.last().unwrap().radius_m,
            60.0,
            "WP_LOITER_RAD when param3 is 0, and the circle flown last"
        );
    }

    #[test]
    fn acceptance_radius_is_read_as_each_autopilot_reads_it() {
        let mut a = item(CMD_NAV_WAYPOINT, 3.5, 0.5);
        a.params[1] = 100.0;
        let m = mission(vec![item(CMD_NAV_TAKEOFF, 0.5, 0.5), a, item(CMD_NAV_WAYPOINT, 3.5, 5.5)]);
        let px4 = plain(&m, Flavour::Px4).unwrap();
        assert_eq!(px4.legs.iter().map(|l| l.radius_m).collect::<Vec<_>>(), vec![0.0, 100.0]);
        let ap = plain(&m, Flavour::ArduPilot).unwrap();
        assert_eq!(ap.legs.iter().map(|l| l.radius_m).collect::<Vec<_>>(), vec![1.0], "param2 dropped: WPNAV_RADIUS");
        a.params[1] = 0.0;
        let m = mission(vec![item(CMD_NAV_TAKEOFF, 0.5, 0.5), a, item(CMD_NAV_WAYPOINT, 3.5, 5.5)]);
        let px4 = plain(&m, Flavour::Px4).unwrap();
        assert_eq!(px4.legs[1].radius_m, 10.0, "NAV_ACC_RAD when param2 is 0");
    }

    #[test]
    fn splines_are_refused_and_jumps_followed() {
        let m = mission(vec![item(CMD_NAV_WAYPOINT, 0.5, 0.5), item(CMD_NAV_SPLINE_WAYPOINT, 3.5, 0.5)]);
        assert!(plain(&m, Flavour::Px4).unwrap_err()[0].contains("spline"));
        let mut jump = item(CMD_DO_JUMP, 0.0, 0.0);
        (jump.x, jump.y, jump.params) = (0, 0, [0.0, 2.0, 0.0, 0.0]);
        let m = mission(vec![item(CMD_NAV_WAYPOINT, 0.5, 0.5), item(CMD_NAV_WAYPOINT, 3.5, 0.5), jump]);
        let path = plain(&m, Flavour::Px4).unwrap();
        assert_eq!(path.points.iter().map(|p| p.seq).collect::<Vec<_>>(), vec![0, 1, 0, 1, 0, 1]);
        let mut forever = jump;
        forever.params[1] = -1.0;
        let m = mission(vec![item(CMD_NAV_WAYPOINT, 0.5, 0.5), forever]);
        assert!(plain(&m, Flavour::Px4).unwrap_err()[0].contains("repeat count -1"));
        let mut far = jump;
        far.params[0] = 9.0;
        let m = mission(vec![item(CMD_NAV_WAYPOINT, 0.5, 0.5), far]);
        assert!(plain(&m, Flavour::Px4).unwrap_err()[0].contains("target 9"));
    }

    #[test]
    fn in_the_air_the_flight_starts_at_the_first_item_that_moves_the_vehicle_on() {
        let at = |cmd| MissionItem::at(cmd, 6, 47.0, 8.0, 30.0, MissionType::Mission);
        let mut m = vec![at(CMD_NAV_WAYPOINT), at(CMD_NAV_TAKEOFF), at(178), at(CMD_NAV_WAYPOINT), at(CMD_NAV_LAND)];
        crate::mission::renumber(&mut m);
        assert_eq!(start_item(&m, Flavour::ArduPilot, None, true), Some(3));
        assert_eq!(start_item(&m, Flavour::Px4, None, true), Some(0), "PX4 has no home item: seq 0 is a waypoint");
        assert_eq!(start_item(&m, Flavour::ArduPilot, None, false), None);
        assert_eq!(start_item(&m, Flavour::ArduPilot, Some(4), true), Some(4), "the operator's choice");
    }

    #[test]
    fn a_point_is_outside_the_footprint_by_its_distance_past_the_widest_band() {
        let g = georef();
        let mut l = item(CMD_NAV_LOITER_TURNS, 5.5, 0.5);
        l.params[2] = 30.0;
        let home = item(CMD_NAV_WAYPOINT, 0.5, 0.5);
        let m = mission(vec![home, item(CMD_NAV_WAYPOINT, 0.5, 0.5), l, item(CMD_NAV_LAND, 5.5, 3.5)]);
        let path = plain(&m, Flavour::ArduPilot).unwrap();
        let at = |x: f64, y: f64| g.grid_to_latlon(x, y);
        assert_eq!(path.outside_m(&g, at(3.0, 0.5)), 0.0, "on a leg");
        // 20 m cells: 40 m north of the loiter point is 8 m past its 30 m circle and the 2 m margin on top.
        let d = path.outside_m(&g, at(5.5, -1.5));
        assert!((d - 8.0).abs() < 0.01, "{d}");
    }

    #[test]
    fn the_first_stretch_starts_where_the_vehicle_is() {
        let g = georef();
        let p = FlightParams::defaults(Flavour::Px4);
        let m = mission(vec![item(CMD_NAV_TAKEOFF, 0.5, 0.5), item(CMD_NAV_WAYPOINT, 5.5, 0.5)]);
        let here = VehicleFix::parked(g.grid_to_latlon(0.4, 0.6));
        let path = flown_path(&m, Flavour::Px4, &p, Some(&here), None, &g).unwrap();
        assert!(path.transition.iter().skip(1).all(|l| l.to == path.transition[1].to));
        assert!(path.legs.iter().all(|l| l.from == l.to), "one point after the take-off: the fan is the whole flight");
        let away = VehicleFix::parked(g.grid_to_latlon(3.5, 3.5));
        let e = flown_path(&m, Flavour::Px4, &p, Some(&away), None, &g).unwrap().refusals;
        assert!(e[0].contains("NAV_TAKEOFF) is 85 m from where the vehicle is"), "{e:?}");
        // In the air, flying east at 5 m/s: it may go on 24 m before it turns.
        let flying = VehicleFix { velocity_ne: (0.0, 5.0), in_air: true, ..away };
        assert!((flying.braking_m() - 24.166).abs() < 0.01);
        let e = flown_path(&m, Flavour::Px4, &p, Some(&flying), None, &g).unwrap().refusals;
        assert!(e[0].contains("in the air"), "{e:?}");
        let path = flown_path(&m, Flavour::Px4, &p, Some(&flying), Some(1), &g).unwrap();
        let stop = g.latlon_to_grid(flying.stop_point(&g));
        assert!((stop.0 - (3.5 + 24.166 / 20.0)).abs() < 1e-3 && (stop.1 - 3.5).abs() < 1e-3, "{stop:?}");
        assert!(path.transition.len() > 3, "a fan from the braking segment");
    }
}
