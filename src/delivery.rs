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
use crate::link::modes;
use crate::link::ops::{self, Cancel};
use crate::link::{Autopilot, Link, Lists, TransferConfig, UploadError, UploadReport};
use crate::mission::footprint::{flown_path, start_item};
use crate::mission::{
    fence_items, gate, route_to_mission, trace_path, CheckedLists, FenceCapacity, FenceOptions, Flavour, FlightParams,
    GateError, GateInput, MissionError, MissionItem, MissionOptions, PlanFile, VehicleFix,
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

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Input: DeliveryError);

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
    let lists = gate(&input, order.map(), order.threshold, order.mission.limits())?;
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
    /// The lists the gate passed and that went up.
    pub lists: CheckedLists,
    /// Notes about how the lists were built.
    pub notes: Vec<String>,
    /// The upload's report (items, verification, what the vehicle holds).
    pub report: UploadReport,
    /// The item made current and confirmed by MISSION_CURRENT, if one was set.
    pub current: Option<u16>,
    /// The vehicle was held (ArduCopter in BRAKE) while its mission was
    /// replaced, and sent on in AUTO from the new mission's start.
    pub held: bool,
}

/// What became of a vehicle that was held for the delivery, when it failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AfterHold {
    /// Not held: it flies what it flew.
    NotHeld,
    /// Back in AUTO, flying its previous mission.
    Resumed,
    /// Still holding its position in BRAKE.
    Holding,
}

impl AfterHold {
    fn say(self) -> &'static str {
        match self {
            AfterHold::NotHeld => "",
            AfterHold::Resumed => "; the vehicle was held in BRAKE and is back in AUTO on its previous mission",
            AfterHold::Holding => "; the vehicle holds its position in BRAKE (switch its mode to go on)",
        }
    }
}

/// Why a delivery failed, and what the vehicle does now.
#[derive(Debug, thiserror::Error)]
pub enum DeliverError {
    /// Nothing was sent: the lists could not be built or the gate refused.
    #[error("{error}{}", .after.say())]
    Refused {
        /// Why.
        error: DeliveryError,
        /// The vehicle after a hold.
        after: AfterHold,
    },
    /// The vehicle could not be held to replace its mission; nothing was sent
    /// (the message says what the vehicle does now).
    #[error("{0}; nothing uploaded")]
    Hold(String),
    /// The upload, verification or set-current failed.
    #[error("{error}{}", .after.say())]
    Upload {
        /// What failed and what the vehicle holds.
        error: UploadError,
        /// The vehicle after a hold.
        after: AfterHold,
    },
}

impl crate::error::Kind for DeliverError {
    fn kind(&self) -> crate::error::ErrorKind {
        match self {
            DeliverError::Refused { .. } => crate::error::ErrorKind::Input,
            DeliverError::Hold(_) => crate::error::ErrorKind::Link,
            DeliverError::Upload { error, .. } => error.kind(),
        }
    }
}

/// How long a held vehicle may take to stop.
const STOP_WAIT: std::time::Duration = std::time::Duration::from_secs(15);

/// Prepares, gates and sends `order` to the vehicle, from where it is.
///
/// In the air on an ArduPilot copter flying AUTO (which flies items as
/// they are written), the vehicle is first held in BRAKE; once it has
/// stopped, the lists are gated again from the stretch it actually flew
/// while braking, sent, the start item made current, and the copter sent
/// on in AUTO. If anything fails after the hold, it is sent back to AUTO
/// on its previous mission when that is what it holds, and left holding
/// otherwise. On PX4, which swaps lists atomically, nothing is held.
#[allow(clippy::too_many_arguments)]
pub async fn deliver(
    link: &Link,
    ap: &Autopilot,
    order: &Order<'_>,
    vehicle: Option<VehicleFix>,
    params: FlightParams,
    verify: bool,
    tcfg: TransferConfig,
    cancel: &Cancel,
) -> Result<Delivered, DeliverError> {
    let refused = |error| DeliverError::Refused { error, after: AfterHold::NotHeld };
    let mut prepared = prepare(order, ap.flavour, vehicle.as_ref(), params).map_err(refused)?;
    let in_air = vehicle.is_some_and(|v| v.in_air);
    let mode = if in_air && ap.flavour == Flavour::ArduPilot {
        modes::current(link, ap, std::time::Duration::from_secs(3)).await
    } else {
        None
    };
    let held = modes::must_hold(ap, in_air, mode).map_err(DeliverError::Hold)?;
    if let (true, Some(fix)) = (held, vehicle) {
        modes::set(link, ap, modes::COPTER_BRAKE, tcfg)
            .await
            .map_err(|e| DeliverError::Hold(format!("cannot hold the vehicle in BRAKE: {e}; it flies on as before")))?;
        let Some(still) = modes::wait_still(link, ap, STOP_WAIT).await else {
            let after = resume(link, ap, tcfg, true).await;
            return Err(DeliverError::Hold(format!(
                "the vehicle did not stop within {} s of BRAKE{}",
                STOP_WAIT.as_secs(),
                after.say()
            )));
        };
        let braked = fix.braked_at(still.position);
        prepared = match prepare(order, ap.flavour, Some(&braked), params) {
            Ok(p) => p,
            Err(error) => return Err(DeliverError::Refused { error, after: resume(link, ap, tcfg, true).await }),
        };
    }
    let lists = prepared.lists;
    let sent = send(link, ap, &lists, verify, tcfg, cancel).await;
    let (report, current) = match sent {
        Ok(d) => d,
        Err(error) => {
            let after = if held { resume(link, ap, tcfg, !error.state.changed()).await } else { AfterHold::NotHeld };
            return Err(DeliverError::Upload { error, after });
        }
    };
    if held {
        if let Err(e) = modes::set(link, ap, modes::COPTER_AUTO, tcfg).await {
            // The new mission is on board and current; only the mode did not change.
            let error = UploadError { cause: ops::OpsError::Mode(e), state: report.state.clone() };
            return Err(DeliverError::Upload { error, after: AfterHold::Holding });
        }
    }
    Ok(Delivered { lists, notes: prepared.notes, report, current, held })
}

/// Sends a held vehicle back to AUTO when `previous` says it holds its
/// previous mission; leaves it holding otherwise.
async fn resume(link: &Link, ap: &Autopilot, tcfg: TransferConfig, previous: bool) -> AfterHold {
    if previous && modes::set(link, ap, modes::COPTER_AUTO, tcfg).await.is_ok() {
        AfterHold::Resumed
    } else {
        AfterHold::Holding
    }
}

/// Uploads the checked lists, reads them back (with `verify`) and makes
/// the checked start item current, once. On failure the error says what
/// the vehicle holds.
async fn send(
    link: &Link,
    ap: &Autopilot,
    lists: &CheckedLists,
    verify: bool,
    tcfg: TransferConfig,
    cancel: &Cancel,
) -> Result<(UploadReport, Option<u16>), UploadError> {
    let wire = Lists { mission: lists.mission(), fence: lists.fence(), rally: lists.rally() };
    let report = ops::upload(link, ap, wire, verify, tcfg, cancel).await?;
    if let Some(seq) = lists.set_current() {
        if let Err(cause) = ops::set_current(link, ap, seq, tcfg).await {
            return Err(UploadError { cause, state: report.state });
        }
    }
    Ok((report, lists.set_current()))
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
