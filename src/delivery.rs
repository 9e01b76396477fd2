//! One delivery path, shared by `upload` and the daemon: a checked route
//! or a plan file, plus where the vehicle is, becomes lists that only the
//! gate can make ([`CheckedLists`]); they go up (fence, rally points,
//! mission), are read back and compared, the item the flight was checked
//! from is made current, and one result says what the vehicle holds.
//!
//! [`prepare`] is pure (build the lists, gate them); [`send`] does the link
//! work; [`route_json`] is the one description of a planned route that
//! `plan --json`, `upload --json` and the daemon's results all print.

use crate::grid::RiskMap;
use crate::link::ops::{self, Cancel};
use crate::link::{Autopilot, Link, Lists, TransferConfig, UploadError, UploadReport};
use crate::mission::footprint::{flies_to, flown_path};
use crate::mission::{
    fence_items, gate, route_to_mission, trace_path, CheckedLists, FenceCapacity, FenceOptions, Flavour, FlightParams,
    GateError, GateInput, MissionError, MissionItem, MissionOptions, PlanFile, VehicleFix, CMD_NAV_TAKEOFF,
};
use crate::planner::CheckedRoute;
use crate::request::{MissionSettings, Threshold};
use serde_json::{json, Value};

/// What to deliver.
#[derive(Debug, Clone, Copy)]
pub enum Source<'a> {
    /// A planned route, flown at `altitude_m` above home over `map`.
    Route {
        /// The map it was planned on.
        map: &'a RiskMap,
        /// The route.
        route: &'a CheckedRoute,
        /// Flight altitude above home, m.
        altitude_m: f32,
    },
    /// A plan file, checked against `map` when there is one.
    Plan {
        /// The file's lists.
        plan: &'a PlanFile,
        /// The map to check it on.
        map: Option<&'a RiskMap>,
    },
}

/// Everything delivery needs to know besides the vehicle.
#[derive(Debug, Clone, Copy)]
pub struct Order<'a> {
    /// The route or the plan.
    pub source: Source<'a>,
    /// Altitude, speed, end action and the gate's limits.
    pub mission: &'a MissionSettings,
    /// The safety threshold the flight must keep.
    pub threshold: Threshold,
    /// Send a fence with at most this many vertices (the map's, or the plan's).
    pub fence: Option<usize>,
    /// Leave a plan file's fence off on purpose (it is never dropped silently).
    pub skip_plan_fence: bool,
    /// The item to make current, when the operator named one.
    pub set_current: Option<u16>,
}

impl Order<'_> {
    fn map(&self) -> Option<&RiskMap> {
        match self.source {
            Source::Route { map, .. } => Some(map),
            Source::Plan { map, .. } => map,
        }
    }
}

/// Why nothing was sent.
#[derive(Debug, thiserror::Error)]
pub enum DeliveryError {
    /// The mission or fence could not be built.
    #[error(transparent)]
    Mission(#[from] MissionError),
    /// The gate refused a list.
    #[error("the mission gate refused: {0}")]
    Gate(#[from] GateError),
    /// The request does not make sense for these lists.
    #[error("{0}; nothing uploaded")]
    Input(String),
}

impl crate::error::Kind for DeliveryError {
    fn kind(&self) -> crate::error::ErrorKind {
        crate::error::ErrorKind::Input
    }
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

/// Lists ready to send, with what is worth telling the operator about how
/// they were built (a fence merged to fit).
#[derive(Debug, Clone)]
pub struct Prepared {
    /// What the gate passed.
    pub lists: CheckedLists,
    /// Notes about how the lists were built.
    pub notes: Vec<String>,
}

/// Builds the lists for an autopilot of `flavour` and gates them, from
/// where `vehicle` is (when known).
pub fn prepare(
    order: &Order,
    flavour: Flavour,
    vehicle: Option<&VehicleFix>,
    params: FlightParams,
) -> Result<Prepared, DeliveryError> {
    let mut notes = Vec::new();
    let capacity = FenceCapacity::of(flavour);
    let in_air = vehicle.is_some_and(|v| v.in_air);
    let (mission, fence, rally) = match order.source {
        Source::Plan { plan, .. } => {
            let mission = plan.mission_for(flavour);
            let fence = match (order.fence, plan.fence.is_empty()) {
                (_, true) => None,
                (Some(max_vertices), false) => {
                    check_fence_fits(&plan.fence, capacity, max_vertices)?;
                    Some(plan.fence.clone())
                }
                (None, false) if order.skip_plan_fence => None,
                (None, false) => {
                    return Err(DeliveryError::Input(format!(
                        "the plan file holds a fence of {} items, which would not go up with its mission: pass --fence to upload it too, or --skip-plan-fence to leave the vehicle's fence as it is",
                        plan.fence.len()
                    )))
                }
            };
            let rally = (!plan.rally.is_empty()).then(|| plan.rally.clone());
            (mission, fence, rally)
        }
        Source::Route { map, route, altitude_m } => {
            let options = MissionOptions {
                altitude_m,
                end: order.mission.end(),
                speed_mps: order.mission.speed_mps(),
                flavour,
                home: None,
            };
            let mission = route_to_mission(route.points(), &map.georef, &options)?;
            let fence = match order.fence {
                Some(max_vertices) => {
                    // Nothing merged over the cells the flight may cross, from the vehicle on.
                    let start = start_item(&mission, flavour, order.set_current, in_air);
                    let mut protect = route.flown_cells();
                    if let Ok(path) = flown_path(&mission, flavour, &params, vehicle, start, &map.georef) {
                        protect.extend(trace_path(&path, map, 1.0).cells);
                    }
                    protect.sort_by_key(|c| (c.y, c.x));
                    protect.dedup();
                    let f = fence_items(map, &FenceOptions { max_vertices, capacity, protect })?;
                    notes.extend(f.merge_note());
                    Some(f.items)
                }
                None => None,
            };
            (mission, fence, None)
        }
    };
    let set_current = start_item(&mission, flavour, order.set_current, in_air);
    let input = GateInput {
        mission: &mission,
        fence: fence.as_deref(),
        rally: rally.as_deref(),
        flavour,
        set_current,
        vehicle,
        params,
    };
    let lists = gate(&input, order.map(), order.threshold.get(), order.mission.limits())?;
    Ok(Prepared { lists, notes })
}

/// A fence from a file is sent as it is: refuse it when the autopilot cannot hold it.
fn check_fence_fits(fence: &[MissionItem], capacity: FenceCapacity, max_vertices: usize) -> Result<(), DeliveryError> {
    let used = capacity.used_by(fence);
    if used > capacity.limit() || fence.len() > max_vertices {
        return Err(DeliveryError::Input(format!(
            "the plan's fence has {} items ({used} {}), more than the autopilot holds ({} {}) or --fence-max-vertices {max_vertices}",
            fence.len(),
            capacity.unit(),
            capacity.limit(),
            capacity.unit()
        )));
    }
    Ok(())
}

/// What a delivery did.
#[derive(Debug, Clone)]
pub struct Delivered {
    /// The upload's report (items, verification, what the vehicle holds).
    pub report: UploadReport,
    /// The item made current and confirmed by MISSION_CURRENT, if one was set.
    pub current: Option<u16>,
}

/// Uploads the checked lists, reads them back (with `verify`) and makes
/// the checked start item current, once. On failure the error says what
/// the vehicle holds.
pub async fn send(
    link: &Link,
    ap: &Autopilot,
    lists: &CheckedLists,
    verify: bool,
    tcfg: TransferConfig,
    cancel: &Cancel,
) -> Result<Delivered, UploadError> {
    let wire = Lists { mission: lists.mission(), fence: lists.fence(), rally: lists.rally() };
    let report = ops::upload(link, ap, wire, verify, tcfg, cancel).await?;
    if let Some(seq) = lists.set_current() {
        if let Err(cause) = ops::set_current(link, ap, seq, tcfg).await {
            return Err(UploadError { cause, state: report.state });
        }
    }
    Ok(Delivered { report, current: lists.set_current() })
}

/// The one description of a planned route: `path` (grid cells), `length`
/// (moves), `safety` (grid route), `legs`, `waypoints` (the cells flown
/// through), `grid_m`, `flown_m`, `flown_safety`; null fields without a route.
pub fn route_json(route: Option<&CheckedRoute>, cell_m: f64) -> serde_json::Map<String, Value> {
    let cells = |c: &[crate::grid::Cell]| c.iter().map(|c| [c.x, c.y]).collect::<Vec<_>>();
    let v = json!({
        "path": route.map(|r| cells(r.cells())).unwrap_or_default(),
        "length": route.map(|r| r.length()),
        "safety": route.map(|r| r.grid_safety()),
        "legs": route.map(|r| r.legs().name()),
        "waypoints": route.map(|r| cells(r.points())).unwrap_or_default(),
        "grid_m": route.map(|r| r.length() as f64 * cell_m),
        "flown_m": route.map(|r| r.flown_length() * cell_m),
        "flown_safety": route.map(|r| r.safety()),
    });
    match v {
        Value::Object(m) => m,
        _ => unreachable!("a JSON object"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{MissionType, CMD_NAV_LAND, CMD_NAV_WAYPOINT};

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
}
