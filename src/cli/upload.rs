//! `riskplan upload`, `download` and `clear`: flags and files are validated
//! before the link is opened; the lists are built and pass the mission gate
//! once the vehicle's position is known, before anything is sent, so bad
//! input never reaches the autopilot.

use super::args::{flags_of, ClearArgs, DownloadArgs, LinkArgs, StartArg, UploadArgs};
use super::{Failure, InputError, EXIT_INFEASIBLE, EXIT_OK};
use crate::delivery::{self, DeliverError};
use crate::grid::{load_map, RiskMap};
use crate::heuristic::onnx::RuntimeSettings;
use crate::link::codec::check_items;
use crate::link::ops::Cancel;
use crate::link::{ops, Autopilot, Link, LinkConfig, TransferConfig};
use crate::mission::export::write_mission_file;
use crate::mission::plan_file::check_plan_path;
use crate::mission::{read_plan_file, write_plan_file, FlightParams, MissionItem, MissionType, PlanFile, VehicleFix};
use crate::planner::{CheckedRoute, Planner};
use crate::request::{LinkSettings, MissionSettings, Names, PlanRequest, RawLink, SearchSettings, Threshold};
use serde_json::json;
use std::time::Duration;

fn link_config(a: &LinkArgs) -> Result<(LinkConfig, TransferConfig), InputError> {
    let raw = RawLink {
        address: a.address.clone(),
        system_id: a.system_id,
        component_id: a.component_id,
        discover_timeout_ms: a.discover_timeout_ms,
        timeout_ms: a.timeout_ms,
        item_timeout_ms: a.item_timeout_ms,
        retries: a.retries,
        allow_peers: a.allow_peers.clone(),
        signing_key: a.signing_key.clone(),
    };
    let settings =
        LinkSettings::new(&raw, Names::Flags(&flags_of::<LinkArgs>())).map_err(|e| InputError(e.to_string()))?;
    if let Some(p) = settings.exposed_key() {
        eprintln!("warning: the signing key {} is readable by other users; chmod 600 it", p.display());
    }
    Ok((settings.link().clone(), settings.transfer()))
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().expect("a tokio runtime")
}

/// What to upload, decided before the link is opened. The route is planned
/// once the vehicle's position is known (it starts there by default).
enum Source {
    Route { map: Box<RiskMap>, from: Start, to: crate::grid::Cell, altitude_m: f32, settings: SearchSettings },
    Plan(PlanFile, Option<Box<RiskMap>>),
}

/// Where a planned route starts.
#[derive(Debug, Clone, Copy)]
enum Start {
    /// The vehicle's cell (`--from vehicle`, the default).
    Vehicle,
    /// This cell, which must be the vehicle's.
    Cell(crate::grid::Cell),
    /// This cell; the vehicle will be moved there first (`--start-elsewhere`).
    Elsewhere(crate::grid::Cell),
}

/// Everything `upload` was asked, validated before the link is opened.
struct UploadRequest {
    source: Source,
    threshold: Threshold,
    mission: MissionSettings,
}

/// Loads a map to fly on: with `--origin` and `--cell-size` applied, and
/// refused when it has no georeference.
fn flyable_map(path: &std::path::Path, a: &UploadArgs) -> Result<RiskMap, crate::grid::GridError> {
    let map = load_map(path, &a.load.options())?;
    map.require_georeference()?;
    Ok(map)
}

fn prepare(a: &UploadArgs, onnx: RuntimeSettings) -> Result<UploadRequest, Failure> {
    if let Some(p) = &a.mission_out {
        check_plan_path(p, None).map_err(|e| InputError(format!("--mission-out {e}")))?;
    }
    let raw = a.mission.raw();
    let flags = flags_of::<UploadArgs>();
    let mission = MissionSettings::new(&raw, a.allow_unchecked, Names::Flags(&flags))?;
    let settings = SearchSettings::new(&a.search.raw(&a.heuristic), Names::Flags(&flags))?.with_runtime(onnx);
    let threshold = settings.threshold();
    if let Some(p) = &a.plan {
        let plan = read_plan_file(p)?;
        check_items(&plan.mission)?;
        check_items(&plan.fence)?;
        check_items(&plan.rally)?;
        let map = a.map.as_deref().map(|m| flyable_map(m, a).map(Box::new)).transpose()?;
        return Ok(UploadRequest { source: Source::Plan(plan, map), threshold, mission });
    }
    let (Some(map_path), Some(to)) = (&a.map, a.to) else {
        return Err(
            InputError("give either --plan FILE, or --map FILE --to X,Y (and --from X,Y or vehicle)".into()).into()
        );
    };
    let map = flyable_map(map_path, a)?;
    let altitude_m = mission.altitude_over(&map)?;
    let from = match (a.from, a.start_elsewhere) {
        (Some(StartArg::Cell(c)), true) => Start::Elsewhere(c),
        (Some(StartArg::Cell(c)), false) => Start::Cell(c),
        (_, true) => {
            return Err(
                InputError("--start-elsewhere needs --from X,Y: the cell the vehicle will be moved to".into()).into()
            )
        }
        (_, false) => Start::Vehicle,
    };
    // The endpoints are checked now, before the link is opened.
    match from {
        Start::Cell(c) | Start::Elsewhere(c) => {
            PlanRequest::new(&map, c, to)?;
        }
        Start::Vehicle => {
            map.grid.check_endpoint("goal", to, &map.source)?;
        }
    }
    Ok(UploadRequest {
        source: Source::Route { map: Box::new(map), from, to, altitude_m, settings },
        threshold,
        mission,
    })
}

/// Plans the route from where it starts: the vehicle's cell, or the cell given.
fn plan_route(
    map: &RiskMap,
    from: Start,
    to: crate::grid::Cell,
    settings: &SearchSettings,
    fix: Option<&VehicleFix>,
) -> Result<Result<CheckedRoute, u8>, Failure> {
    let vehicle_cell = fix.map(|f| map.cell_at(f.position));
    let start = match (from, vehicle_cell) {
        (Start::Elsewhere(c), _) => c,
        (Start::Vehicle, Some(Ok(c))) => c,
        (Start::Vehicle | Start::Cell(_), Some(Err(why))) => {
            return Err(
                InputError(format!("the vehicle is not on a free cell of the map: {why}; nothing uploaded")).into()
            )
        }
        (Start::Cell(c), Some(Ok(v))) if c != v => {
            let f = fix.expect("a fix gave the vehicle's cell");
            let d = map.georef.distance_m(map.georef.cell_center(c), f.position);
            return Err(InputError(format!(
                "--from {c} is not the vehicle's cell ({v}): the vehicle is {d:.0} m from its centre; plan from where it is (leave --from out, or --from vehicle), or pass --start-elsewhere if it will be moved to {c} before it flies; nothing uploaded"
            ))
            .into());
        }
        (Start::Cell(c), _) => c,
        (Start::Vehicle, None) => unreachable!("the vehicle's position is asked for unless --start-elsewhere"),
    };
    let req = PlanRequest::new(map, start, to)?;
    let planned = Planner::new(settings.clone())?.plan(&map.grid, &req, false)?;
    match planned.route {
        Some(r) => Ok(Ok(r)),
        None => {
            match planned.none {
                Some(why) => eprintln!("no feasible route from {start} to {to}: {why}; nothing uploaded"),
                None => eprintln!(
                    "no feasible route from {start} to {to} at the threshold {}; nothing uploaded",
                    settings.threshold()
                ),
            }
            Ok(Err(EXIT_INFEASIBLE))
        }
    }
}

/// How long `upload` waits for the vehicle's position after connecting.
fn position_wait(a: &UploadArgs) -> Duration {
    Duration::from_millis(a.position_timeout_ms)
}

pub(super) fn upload(a: UploadArgs, onnx: RuntimeSettings) -> Result<u8, Failure> {
    let told = std::cell::Cell::new(false);
    let r = upload_told(&a, onnx, &told);
    super::json_failure(a.json, told.get(), r)
}

/// `upload`; `told` is set once a JSON result has been printed.
fn upload_told(a: &UploadArgs, onnx: RuntimeSettings, told: &std::cell::Cell<bool>) -> Result<u8, Failure> {
    let (link_cfg, tcfg) = link_config(&a.link)?;
    let req = prepare(a, onnx)?;
    runtime().block_on(async {
        let (link, ap) = Link::connect(&link_cfg).await?;
        let refused = |e: Failure| {
            if a.json {
                told.set(super::say(format_args!("{}", super::failure_json(&e, "refused"))).is_ok());
            }
            e
        };
        let fix = if a.start_elsewhere {
            eprintln!("warning: --start-elsewhere: the stretch from where the vehicle is to the mission's start is not checked");
            None
        } else {
            match ops::vehicle_fix(&link, &ap, position_wait(a)).await {
                Some(f) => Some(f),
                None => {
                    return Err(refused(
                        NoPosition { system: ap.endpoint.system, waited_ms: a.position_timeout_ms }.into(),
                    ))
                }
            }
        };
        let route = match &req.source {
            Source::Route { map, from, to, settings, .. } => {
                match plan_route(map, *from, *to, settings, fix.as_ref()).map_err(refused)? {
                    Ok(r) => Some(r),
                    Err(code) => return Ok(code),
                }
            }
            Source::Plan(..) => None,
        };
        let source = match (&req.source, &route) {
            (Source::Route { map, altitude_m, .. }, Some(route)) => {
                delivery::Source::Route { map, route, altitude_m: *altitude_m }
            }
            (Source::Plan(plan, map), _) => delivery::Source::Plan { plan, map: map.as_deref() },
            _ => unreachable!("a route source has its route"),
        };
        let order = delivery::Order {
            source,
            mission: &req.mission,
            threshold: req.threshold,
            fence: a.mission.fence.then_some(a.mission.fence_max_vertices),
            skip_plan_fence: a.skip_plan_fence,
            set_current: a.set_current,
        };
        let (trigger, cancel) = Cancel::new();
        tokio::spawn(async move {
            if tokio::signal::ctrl_c().await.is_ok() {
                trigger.cancel();
            }
        });
        let params = FlightParams::defaults(ap.flavour);
        let done = match delivery::deliver(&link, &ap, &order, fix, params, !a.no_verify, tcfg, &cancel).await {
            Ok(r) => r,
            Err(e @ DeliverError::Refused { .. }) | Err(e @ DeliverError::Hold(_)) => return Err(refused(e.into())),
            Err(DeliverError::Upload { error, after }) => {
                if a.json {
                    let out = json!({
                        "status": "failed",
                        "error": error.cause.to_string(),
                        "vehicle_changed": error.state.changed(),
                        "vehicle_state": error.state.to_json(),
                        "held": after != delivery::AfterHold::NotHeld,
                    });
                    told.set(true);
                    say!("{out}");
                }
                return Err(DeliverError::Upload { error, after }.into());
            }
        };
        for n in &done.notes {
            eprintln!("note: {n}");
        }
        for n in &done.report.notes {
            eprintln!("warning: {n}");
        }
        let lists = &done.lists;
        for w in lists.warnings() {
            eprintln!("warning: {w}");
        }
        if let Some(p) = &a.mission_out {
            // The vehicle holds these lists now: a file that cannot be written does not change that.
            match write_mission_file(lists, p) {
                Ok(()) => eprintln!("wrote what went up to {}", p.display()),
                Err(e) => eprintln!("warning: the upload succeeded, but {e}"),
            }
        }
        let report = &done.report;
        if a.json {
            let items: Vec<_> = report.items.iter().map(MissionItem::summary_json).collect();
            let route = match (&req.source, &route) {
                (Source::Route { map, .. }, Some(r)) => delivery::route_json(Some(r), map.georef.cell_size_m).into(),
                _ => serde_json::Value::Null,
            };
            let out = json!({
                "route": route,
                "status": "uploaded",
                "target_system": ap.endpoint.system,
                "autopilot": ap.flavour,
                "items": items,
                "fence_items": report.fence_items,
                "rally_items": report.rally_items,
                "verified": report.verified,
                "current": done.current,
                "held": done.held,
                "notes": report.notes,
                "flight_safety": lists.safety(),
                "vehicle": fix.map(|f| json!({"lat": f.position.lat, "lon": f.position.lon, "in_air": f.in_air})),
                "vehicle_state": report.state.to_json(),
                "duration_ms": report.duration.as_secs_f64() * 1e3,
            });
            told.set(true);
            say!("{out}");
        } else {
            let mut parts = vec![format!("{} mission items", report.items.len())];
            if report.fence_items > 0 {
                parts.push(format!("{} fence items", report.fence_items));
            }
            if report.rally_items > 0 {
                parts.push(format!("{} rally points", report.rally_items));
            }
            say!(
                "uploaded {} to system {} ({}){} in {:.0} ms",
                parts.join(" and "),
                ap.endpoint.system,
                ap.flavour,
                if report.verified { ", verified by read-back" } else { ", not verified" },
                report.duration.as_secs_f64() * 1e3
            );
        }
        Ok(EXIT_OK)
    })
}

/// No position came from the vehicle, so the stretch from it cannot be checked.
#[derive(Debug, thiserror::Error)]
#[error("no position (GLOBAL_POSITION_INT with a fix) came from system {system} within {waited_ms} ms, so the flight from where the vehicle is cannot be checked; nothing uploaded (wait for a GPS fix, or pass --from X,Y --start-elsewhere if the vehicle will be moved there before it flies)")]
struct NoPosition {
    system: u8,
    waited_ms: u64,
}

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Link: NoPosition);

async fn connect(a: &LinkArgs) -> Result<(Link, Autopilot, TransferConfig), Failure> {
    let (cfg, t) = link_config(a)?;
    let (link, ap) = Link::connect(&cfg).await?;
    Ok((link, ap, t))
}

pub(super) fn download(a: DownloadArgs) -> Result<u8, Failure> {
    let json = a.json;
    super::json_failure(json, false, download_list(a))
}

fn download_list(a: DownloadArgs) -> Result<u8, Failure> {
    let t = a.kind;
    let list = format!("a {} list", t.name());
    check_plan_path(&a.out, (t != MissionType::Mission).then_some(list.as_str()))
        .map_err(|e| InputError(format!("--out {e}")))?;
    runtime().block_on(async {
        let (link, ap, tcfg) = connect(&a.link).await?;
        let items = ops::download(&link, &ap, t, tcfg).await?;
        let plan = match t {
            MissionType::Mission => PlanFile::from_wire(&items, ap.flavour),
            MissionType::Fence => PlanFile { fence: items.clone(), ..PlanFile::default() },
            MissionType::Rally => PlanFile { rally: items.clone(), ..PlanFile::default() },
        };
        write_plan_file(&plan, &a.out, ap.flavour)?;
        if a.json {
            let out = json!({"status": "downloaded", "type": t, "items": items.len(), "file": a.out.display().to_string(),
                             "target_system": ap.endpoint.system, "autopilot": ap.flavour});
            say!("{out}");
        } else {
            say!("downloaded {} {} items from system {} to {}", items.len(), t.name(), ap.endpoint.system, a.out.display());
        }
        Ok(EXIT_OK)
    })
}

pub(super) fn clear(a: ClearArgs) -> Result<u8, Failure> {
    let t = a.kind;
    let r = runtime().block_on(async {
        let (link, ap, tcfg) = connect(&a.link).await?;
        ops::clear(&link, &ap, t, tcfg).await?;
        if a.json {
            say!(
                "{}",
                json!({"status": "cleared", "type": t, "target_system": ap.endpoint.system, "autopilot": ap.flavour})
            );
        } else {
            say!("cleared the {} list of system {}", t.name(), ap.endpoint.system);
        }
        Ok(EXIT_OK)
    });
    super::json_failure(a.json, false, r)
}
