//! One goal, from file (or MAVLink command) to verified mission: resolve
//! start and goal, plan off the async threads, check independently, build
//! the mission and fence, upload, verify, set the current item, record the
//! result. Also the reactions to a changed map and a rebooted autopilot.

use super::desk::{ack, key_of, Command, CommandKey};
use super::inbox::{Claimed, Target};
use super::State;
use crate::delivery::{self, Order, Source};
use crate::grid::{Cell, RiskMap};
use crate::link::driver::DriveError;
use crate::link::ops::{self, Cancel, OpsError};
use crate::link::transfer::TransferError;
use crate::link::{Autopilot, Link, Lists, TransferConfig};
use crate::mission::{trace_mission, Flavour, FlightParams, MissionItem, MissionType, VehicleFix};
use crate::planner::CheckedRoute;
use crate::request::PlanRequest;
use crate::search::SearchStats;
use mavlink::dialects::ardupilotmega::MavResult;
use serde_json::{json, Value};
use std::sync::Arc;
use std::time::Duration;
use tracing::{error, info, warn};

/// The mission the autopilot flies now, as we uploaded it.
#[derive(Debug, Clone)]
pub(crate) struct ActiveMission {
    pub(crate) id: String,
    pub(crate) goal: Cell,
    pub(crate) items: Vec<MissionItem>,
}

/// The connected autopilot and how to talk to it.
pub(crate) struct Session<'a> {
    pub(crate) link: &'a Link,
    pub(crate) ap: Autopilot,
    pub(crate) tcfg: TransferConfig,
    pub(crate) cancel: &'a Cancel,
}

/// What became of a claimed goal.
pub(crate) enum GoalOutcome {
    /// Done or failed, result written.
    Finished,
    /// The link failed: keep the claim and reconnect.
    Retry,
    /// Shutting down: keep the claim for the next start.
    Stopped,
}

struct PlannedGoal {
    start: Cell,
    goal: Cell,
    route: CheckedRoute,
    stats: SearchStats,
    /// The model file a learned heuristic used.
    model: Option<String>,
}

pub(crate) fn resolve(map: &RiskMap, t: Target, what: &'static str) -> Result<Cell, String> {
    let cell = match t {
        Target::Cell(c) => c,
        Target::LatLon(p) => {
            map.cell_on(p).ok_or_else(|| format!("the {what} ({}, {}) is outside the map", p.lat, p.lon))?
        }
    };
    map.grid.check_endpoint(what, cell, &map.source).map_err(|e| e.to_string())?;
    Ok(cell)
}

async fn plan(st: &State, start: Cell, goal: Cell) -> Result<PlannedGoal, String> {
    let (map, planner, done) = (Arc::clone(&st.map), Arc::clone(&st.planner), st.done.clone());
    let threshold = st.cfg.search.threshold();
    tokio::task::spawn_blocking(move || {
        let _done = done; // shutdown waits for this thread
        #[cfg(feature = "test-hooks")]
        if let Some(ms) = std::env::var("RISKPLAN_TEST_PLAN_DELAY_MS").ok().and_then(|v| v.parse().ok()) {
            std::thread::sleep(Duration::from_millis(ms)); // lets tests kill the daemon while it plans
        }
        let req = PlanRequest::new(&map, start, goal).map_err(|e| e.to_string())?;
        let mut planner = planner.lock().map_err(|_| "the planner crashed earlier".to_string())?;
        let res = planner.plan(&map.grid, &req, false).map_err(|e| e.to_string())?;
        let why = res.none;
        let route = res.route.ok_or_else(|| match why {
            Some(why) => format!("no feasible route from {start} to {goal}: {why}"),
            None => format!("no feasible route from {start} to {goal} at the threshold {threshold}"),
        })?;
        let model = planner.model().map(|p| p.display().to_string());
        Ok(PlannedGoal { start, goal, route, stats: res.stats, model })
    })
    .await
    .map_err(|e| format!("the planner crashed: {e}"))?
}

enum DeliverError {
    Refused(String),
    Link(String),
    Cancelled,
}

/// Link trouble is retried after a reconnect; anything else fails the goal,
/// saying what the vehicle now holds when that is not its previous mission
/// (and what a held vehicle does now).
fn classify(e: delivery::DeliverError) -> DeliverError {
    let e = match e {
        // A failure after the vehicle was held is not retried: the hold itself changed its flight.
        delivery::DeliverError::Upload { error, after: delivery::AfterHold::NotHeld } => error,
        other => return DeliverError::Refused(other.to_string()),
    };
    let said = if e.state.changed() { format!("{e}") } else { e.cause.to_string() };
    match e.cause {
        OpsError::Drive(DriveError::Transfer(TransferError::Cancelled)) => DeliverError::Cancelled,
        OpsError::Drive(DriveError::Link(_)) | OpsError::Drive(DriveError::Transfer(TransferError::Timeout { .. })) => {
            DeliverError::Link(said)
        }
        _ => DeliverError::Refused(said),
    }
}

async fn deliver(st: &mut State, s: &Session<'_>, p: &PlannedGoal, id: &str) -> Result<Value, DeliverError> {
    let (c, m) = (&st.cfg.planner, &st.cfg.mission);
    let altitude_m = m.altitude_over(&st.map).map_err(|e| DeliverError::Refused(e.to_string()))?;
    let fix = fresh_fix(st);
    let first = u16::from(s.ap.flavour == Flavour::ArduPilot);
    let in_air = fix.is_some_and(|f| f.in_air);
    let order = Order {
        source: Source::Route { map: &st.map, route: &p.route, altitude_m },
        mission: m,
        threshold: st.cfg.search.threshold(),
        fence: c.fence.then_some(c.fence_max_vertices),
        skip_plan_fence: false,
        // On the ground the mission restarts at its first item; in the air at the first that moves it on.
        set_current: (!in_air).then_some(first),
    };
    let params = FlightParams::defaults(s.ap.flavour);
    st.events.write("uploading", json!({"id": id, "in_air": in_air}));
    let done = delivery::deliver(s.link, &s.ap, &order, fix, params, true, s.tcfg, s.cancel).await.map_err(classify)?;
    for n in &done.notes {
        info!(goal = id, "{n}");
    }
    for n in &done.report.notes {
        warn!(goal = id, "{n}");
    }
    let lists = &done.lists;
    for w in lists.warnings() {
        warn!(goal = id, "{w}");
    }
    let items = lists.mission().to_vec();
    st.active = Some(ActiveMission { id: id.into(), goal: p.goal, items: items.clone() });
    let sent: Vec<Value> = items.iter().map(MissionItem::summary_json).collect();
    let report = &done.report;
    Ok(json!({
        "id": id,
        "status": "done",
        "start": [p.start.x, p.start.y],
        "goal": [p.goal.x, p.goal.y],
        "route": delivery::route_json(Some(&p.route), st.map.georef.cell_size_m),
        // As in `upload --json`: the mission items; `route.waypoints` are the cells they fly through.
        "items": sent,
        "flight_safety": lists.safety(),
        "vehicle": fix.map(|f| json!({"lat": f.position.lat, "lon": f.position.lon, "in_air": f.in_air})),
        "statistics": {
            "heuristic": st.cfg.search.heuristic(),
            "search": st.cfg.search.algorithm().name(),
            "model": p.model,
            "nodes_explored": p.stats.nodes_explored,
            "nodes_generated": p.stats.nodes_generated,
            "search_ms": p.stats.total_time.as_secs_f64() * 1e3,
            "heuristic_ms": p.stats.heuristic_time.as_secs_f64() * 1e3,
        },
        "upload": {
            "target_system": s.ap.endpoint.system,
            "verified": report.verified,
            "fence_items": report.fence_items,
            "duration_ms": report.duration.as_secs_f64() * 1e3,
            "current": done.current,
            "held": done.held,
            "notes": report.notes,
        },
        "checked_cells": lists.checked_cells().iter().map(|c| [c.x, c.y]).collect::<Vec<_>>(),
    }))
}

/// How old a position may be and still be used, s.
const FRESH_S: u64 = 3;

/// The vehicle's position if it came on this connection within the last few seconds.
fn fresh_fix(st: &State) -> Option<VehicleFix> {
    st.position.filter(|(_, t)| t.elapsed() < Duration::from_secs(FRESH_S)).map(|(f, _)| f)
}

fn fail(st: &mut State, c: &Claimed, id: &str, reason: String) -> GoalOutcome {
    warn!(goal = id, status = "failed", reason = %reason, "goal failed");
    st.events.write("failed", json!({"id": id, "reason": reason}));
    let written = st.inbox.finish(c, id, false, &json!({"id": id, "status": "failed", "reason": reason}));
    result_written(st, c, id, written)
}

/// A result that cannot be written (a full disk, a read-only inbox) must not
/// make the goal run again: say so loudly and set its claim aside.
fn result_written(st: &mut State, c: &Claimed, id: &str, written: std::io::Result<std::path::PathBuf>) -> GoalOutcome {
    if let Err(e) = written {
        error!(goal = id, cause = %e, claim = %c.path.display(), "CANNOT WRITE THE GOAL'S RESULT; the goal is set aside and will not be retried");
        st.events.write("result_unwritable", json!({"id": id, "reason": e.to_string()}));
        st.inbox.set_aside(c);
    }
    GoalOutcome::Finished
}

/// Makes sure a fresh position is at hand: waits (up to 10 s) for one from
/// the autopilot when the last is older than a few seconds or from before a
/// reconnect; in the air, where seconds are tens of metres, always takes
/// the next one.
async fn await_position(st: &mut State, s: &Session<'_>) {
    let flying = match fresh_fix(st) {
        Some(f) if !f.in_air => return,
        Some(_) => true,
        None => false,
    };
    let wait = Duration::from_secs(if flying { 2 } else { 10 });
    if let Some(fix) = ops::vehicle_fix(s.link, &s.ap, wait).await {
        st.position = Some((fix, tokio::time::Instant::now()));
    }
}

/// The start cell: the one given, or where the vehicle will be once it
/// has braked (in the air) or is (on the ground).
async fn start_cell(st: &State, start: Option<Target>) -> Result<Cell, String> {
    match start {
        Some(t) => resolve(&st.map, t, "start"),
        None => match fresh_fix(st) {
            Some(f) => resolve(&st.map, Target::LatLon(f.stop_point(&st.map.georef)), "start"),
            None => Err(format!(
                "no start was given and no fresh vehicle position (GLOBAL_POSITION_INT within {FRESH_S} s, on this connection) has arrived"
            )),
        },
    }
}

/// Works on one claimed goal file.
pub(crate) async fn handle_goal(st: &mut State, s: &Session<'_>, claimed: &Claimed) -> GoalOutcome {
    let goal = match st.inbox.read(claimed) {
        Ok(g) => g,
        Err(reason) => return fail(st, claimed, &claimed.stem.clone(), reason),
    };
    let id = goal.id.as_str().to_string();
    if st.inbox.finished(&id) {
        if claimed.recovered {
            info!(goal = %id, "already finished before a restart; tidying its claim");
            st.inbox.discard(claimed);
            return GoalOutcome::Finished;
        }
        let reason = format!("the id `{id}` was already used by an earlier goal, whose result is kept");
        warn!(goal = %id, "{reason}");
        st.events.write("failed", json!({"id": id, "reason": reason}));
        let written = st.inbox.finish_duplicate(claimed, &id, &json!({"id": id, "status": "failed", "reason": reason}));
        return result_written(st, claimed, &id, written);
    }
    st.events.write("goal", json!({"id": id}));
    // Where the vehicle is matters even with a start given: the flight begins there.
    await_position(st, s).await;
    let start = match start_cell(st, goal.start).await {
        Ok(c) => c,
        Err(r) => return fail(st, claimed, &id, r),
    };
    let target = match resolve(&st.map, goal.goal, "goal") {
        Ok(c) => c,
        Err(r) => return fail(st, claimed, &id, r),
    };
    let planned = match plan(st, start, target).await {
        Ok(p) => p,
        Err(r) => return fail(st, claimed, &id, r),
    };
    st.events.write("planned", json!({"id": id, "start": [start.x, start.y], "goal": [target.x, target.y], "length": planned.route.length(), "safety": planned.route.safety()}));
    match deliver(st, s, &planned, &id).await {
        Ok(result) => {
            info!(goal = %id, status = "done", length = planned.route.length(), safety = planned.route.safety(), "goal done: mission verified on the autopilot");
            st.events.write("done", result.clone());
            let written = st.inbox.finish(claimed, &id, true, &result);
            result_written(st, claimed, &id, written)
        }
        Err(DeliverError::Refused(r)) => fail(st, claimed, &id, r),
        Err(DeliverError::Cancelled) => {
            info!(goal = %id, "upload cancelled by shutdown; the goal stays claimed for the next start");
            GoalOutcome::Stopped
        }
        Err(DeliverError::Link(r)) => {
            let n = {
                let n = st.attempts.entry(id.clone()).or_insert(0);
                *n += 1;
                *n
            };
            if n >= st.cfg.goals.attempts {
                return fail(st, claimed, &id, format!("the link failed {n} times: {r}"));
            }
            warn!(goal = %id, attempt = n, cause = %r, "link failed during upload; reconnecting to try again");
            GoalOutcome::Retry
        }
    }
}

/// Plans `start` to `goal` and delivers it, for a goal that is not an inbox
/// file (a MAVLink command, a replan): any failure, link trouble included,
/// is its reason (nothing is claimed to be retried).
async fn plan_and_deliver(st: &mut State, s: &Session<'_>, start: Cell, goal: Cell, id: &str) -> Result<Value, String> {
    let planned = plan(st, start, goal).await?;
    match deliver(st, s, &planned, id).await {
        Ok(v) => Ok(v),
        Err(DeliverError::Refused(r)) | Err(DeliverError::Link(r)) => Err(r),
        Err(DeliverError::Cancelled) => Err("cancelled by shutdown".into()),
    }
}

/// How long after a MAVLink goal the same command counts as a retransmission of it.
const REPEAT_WINDOW: Duration = Duration::from_secs(10);

/// A MAVLink goal as it finished: its command's key, when, and the answer.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LastCommand {
    key: CommandKey,
    at: tokio::time::Instant,
    result: MavResult,
}

/// A COMMAND_INT MAV_CMD_DO_REPOSITION addressed to us (the desk took it):
/// plan from the vehicle's position to that point, upload, and answer with COMMAND_ACK.
pub(crate) async fn mavlink_goal(st: &mut State, s: &Session<'_>, cmd: &Command) {
    let (from_system, from_component, c) = (cmd.system, cmd.component, &cmd.command);
    let ack = |result| ack(from_system, from_component, result);
    if !cmd.allowed {
        warn!(
            system = from_system,
            "DO_REPOSITION from a system that is neither the autopilot nor in link.goal_systems; refused"
        );
        st.events.write("goal_refused", json!({"system": from_system, "reason": "not an allowed goal source"}));
        let _ = s.link.send(&ack(MavResult::MAV_RESULT_DENIED)).await;
        return;
    }
    // A ground station sends a command again when its ACK is slow: one command is one goal.
    let key = key_of(from_system, from_component, c);
    if let Some(last) = st.last_mavlink_goal.filter(|l| l.key == key && l.at.elapsed() < REPEAT_WINDOW) {
        info!(system = from_system, "DO_REPOSITION repeated; answering it again, not flying it twice");
        let _ = s.link.send(&ack(last.result)).await;
        return;
    }
    // Planning and the upload take a while: say so at once.
    let _ = s.link.send(&ack(MavResult::MAV_RESULT_IN_PROGRESS)).await;
    st.mavlink_goals += 1;
    let id = format!("mavlink-{}-{}", super::now_ms(), st.mavlink_goals);
    let target = Target::LatLon(crate::grid::LatLon { lat: c.x as f64 / 1e7, lon: c.y as f64 / 1e7 });
    st.events.write("goal", json!({"id": id, "source": "COMMAND_INT"}));
    await_position(st, s).await;
    let result = async {
        let start = start_cell(st, None).await?;
        let goal = resolve(&st.map, target, "goal")?;
        plan_and_deliver(st, s, start, goal, &id).await
    }
    .await;
    let ok = result.is_ok();
    let (status, value) = match result {
        Ok(v) => ("done", v),
        Err(r) => ("failed", json!({"id": id, "status": "failed", "reason": r})),
    };
    st.events.write(status, value);
    info!(goal = %id, status, "MAVLink goal finished");
    let result = if ok { MavResult::MAV_RESULT_ACCEPTED } else { MavResult::MAV_RESULT_FAILED };
    st.last_mavlink_goal = Some(LastCommand { key, at: tokio::time::Instant::now(), result });
    let _ = s.link.send(&ack(result)).await;
}

/// Reloads the map, whose file changed to `stamp`; replans if the active mission now breaks it.
pub(crate) async fn check_map(st: &mut State, s: &Session<'_>, stamp: Option<(std::time::SystemTime, u64)>) {
    st.map_stamp = stamp;
    let loaded = crate::grid::load_map(&st.cfg.planner.map, &st.cfg.load);
    let map = match loaded.and_then(|m| m.require_georeference().map(|()| m)) {
        Ok(m) => m,
        Err(e) => {
            warn!(cause = %e, "the changed map is invalid; keeping the previous one");
            st.events.write("map_invalid", json!({"reason": e.to_string()}));
            return;
        }
    };
    st.map = Arc::new(map);
    st.events.write("map_reloaded", json!({}));
    info!("map reloaded");
    let Some(active) = st.active.clone() else { return };
    let trace = trace_mission(&active.items, s.ap.flavour, &st.map, st.cfg.search.threshold().get());
    if trace.violations.is_empty() {
        return;
    }
    warn!(goal = %active.id, reasons = %trace.violations.join("; "), "the active mission breaks the changed map");
    st.events.write("mission_invalid", json!({"id": active.id, "violations": trace.violations}));
    if !st.cfg.planner.replan_on_map_change {
        return;
    }
    await_position(st, s).await;
    let start = match fresh_fix(st).map(|f| resolve(&st.map, Target::LatLon(f.stop_point(&st.map.georef)), "start")) {
        Some(Ok(c)) => c,
        other => {
            let r = other.and_then(Result::err).unwrap_or_else(|| "no fresh vehicle position to replan from".into());
            warn!(goal = %active.id, reason = %r, "cannot replan from where the vehicle is");
            st.events.write("replan_failed", json!({"id": active.id, "reason": r}));
            return;
        }
    };
    let id = format!("{}-replan", active.id);
    match plan_and_deliver(st, s, start, active.goal, &id).await {
        Ok(v) => {
            info!(goal = %id, "replanned and uploaded after the map change");
            st.events.write("replanned", v);
        }
        Err(r) => {
            warn!(goal = %id, reason = %r, "replanning after the map change failed");
            st.events.write("replan_failed", json!({"id": id, "reason": r}));
        }
    }
}

/// After an autopilot reboot: make sure it still holds the active mission,
/// and upload it again only if the gate passes it from where the vehicle
/// is now (a vehicle that has flown it and landed elsewhere must not get
/// it back: it would take off there and fly a stretch nobody checked).
pub(crate) async fn reverify_active(st: &mut State, s: &Session<'_>) {
    let Some(active) = st.active.clone() else { return };
    let back = ops::download(s.link, &s.ap, MissionType::Mission, s.tcfg).await;
    let same = back.as_ref().is_ok_and(|b| ops::compare(&active.items, b, MissionType::Mission, s.ap.flavour).is_ok());
    if same {
        return;
    }
    await_position(st, s).await;
    let fix = fresh_fix(st);
    let input = crate::mission::GateInput {
        vehicle: fix.as_ref(),
        set_current: crate::mission::footprint::start_item(
            &active.items,
            s.ap.flavour,
            None,
            fix.is_some_and(|f| f.in_air),
        ),
        ..crate::mission::GateInput::mission(&active.items, s.ap.flavour)
    };
    let checked = match fix {
        None => Err("no fresh vehicle position to check it from".to_string()),
        Some(_) => crate::mission::gate(&input, Some(&st.map), st.cfg.search.threshold(), st.cfg.mission.limits())
            .map_err(|e| e.to_string()),
    };
    let lists = match checked {
        Ok(l) => l,
        Err(reason) => {
            warn!(goal = %active.id, reason = %reason, "the rebooted autopilot lost the mission; not uploading it again from where the vehicle is now");
            st.events.write("reupload_refused", json!({"id": active.id, "reason": reason}));
            st.active = None;
            return;
        }
    };
    warn!(goal = %active.id, "the rebooted autopilot lost the mission; uploading it again");
    let r = ops::upload(s.link, &s.ap, Lists::mission(lists.mission()), true, s.tcfg, s.cancel).await;
    st.events.write("reuploaded", json!({"id": active.id, "ok": r.is_ok()}));
}
