//! `riskplan upload`, `download` and `clear`: everything is validated
//! before the link is opened, so bad input never reaches the autopilot.

use super::args::{ClearArgs, DownloadArgs, LinkArgs, TypeName, UploadArgs};
use super::{Failure, InputError, EXIT_INFEASIBLE, EXIT_OK};
use crate::grid::{load_map, LoadOptions, RiskMap};
use crate::link::codec::check_items;
use crate::link::ops::Cancel;
use crate::link::{ops, Autopilot, Link, LinkConfig, Lists, SigningKey, TransferConfig, UploadError};
use crate::mission::{
    fence_items, gate, read_plan_file, route_to_mission, write_plan_file, FenceCapacity, FenceOptions, Flavour,
    GateError, GateInput, MissionItem, MissionOptions, MissionType, PlanFile,
};
use crate::planner::{CheckedRoute, Planner};
use crate::request::{MissionSettings, Names, PlanRequest, RawMission, SearchSettings, Threshold};
use serde_json::json;
use std::time::Duration;

fn link_config(a: &LinkArgs) -> Result<(LinkConfig, TransferConfig), InputError> {
    let mut cfg = LinkConfig::new(&a.link);
    cfg.system_id = a.system_id;
    cfg.component_id = a.component_id;
    cfg.discover_timeout = Duration::from_millis(a.discover_timeout_ms);
    cfg.allow_peers = a.allow_peer.clone();
    if let Some(p) = &a.signing_key {
        cfg.signing = Some(SigningKey::from_file(p).map_err(InputError)?);
        if SigningKey::readable_by_others(p) {
            eprintln!("warning: the signing key {} is readable by other users; chmod 600 it", p.display());
        }
    }
    let t = TransferConfig {
        timeout: Duration::from_millis(a.timeout_ms),
        item_timeout: Duration::from_millis(a.item_timeout_ms),
        retries: a.retries,
    };
    Ok((cfg, t))
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().expect("a tokio runtime")
}

/// What to upload, decided before the link is opened. The mission depends
/// on the autopilot's flavour (ArduPilot's home item), so it is built once
/// the autopilot is known.
enum Source {
    Route { map: Box<RiskMap>, route: CheckedRoute, altitude_m: f32 },
    Plan(PlanFile, Option<Box<RiskMap>>),
}

/// Everything `upload` was asked, validated before the link is opened.
struct UploadRequest {
    source: Source,
    threshold: Threshold,
    mission: MissionSettings,
    set_current: Option<u16>,
}

/// The mission gate over what will actually be uploaded: every list, checked
/// against the map, before the first byte goes out.
fn check_lists(req: &UploadRequest, built: &Built, flavour: Flavour) -> Result<(), GateError> {
    let map = match &req.source {
        Source::Plan(_, map) => map.as_deref(),
        Source::Route { map, .. } => Some(&**map),
    };
    let input = GateInput {
        mission: &built.mission,
        fence: built.fence.as_deref(),
        rally: built.rally.as_deref(),
        flavour,
        set_current: req.set_current,
    };
    let report = gate(&input, map, req.threshold.get(), req.mission.limits())?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

/// Loads a map to fly on: with `--origin` and `--cell-size` applied, and
/// refused when it has no georeference.
fn flyable_map(path: &std::path::Path, a: &UploadArgs) -> Result<RiskMap, crate::grid::GridError> {
    let map = load_map(path, &LoadOptions { origin: a.origin, cell_size_m: a.cell_size, risk_model: a.risk_model })?;
    map.require_georeference()?;
    Ok(map)
}

/// What to upload, or the exit code when there is nothing to upload.
type Prepared = Result<UploadRequest, u8>;

fn prepare(a: &UploadArgs) -> Result<Prepared, Failure> {
    let raw = RawMission { altitude_m: a.alt, speed_mps: a.speed, end: a.end.name().into(), max_alt_m: a.max_alt };
    let mission = MissionSettings::new(&raw, a.allow_unchecked, Names::Flags)?;
    let settings = SearchSettings::new(&a.search.raw(&a.heuristic), Names::Flags)?;
    let threshold = settings.threshold();
    if let Some(p) = &a.plan {
        let plan = read_plan_file(p)?;
        check_items(&plan.mission)?;
        check_items(&plan.fence)?;
        check_items(&plan.rally)?;
        let map = a.map.as_deref().map(|m| flyable_map(m, a).map(Box::new)).transpose()?;
        return Ok(Ok(UploadRequest {
            source: Source::Plan(plan, map),
            threshold,
            mission,
            set_current: a.set_current,
        }));
    }
    let (Some(map_path), Some(from), Some(to)) = (&a.map, a.from, a.to) else {
        return Err(InputError("give either --plan FILE, or --map FILE --from X,Y --to X,Y".into()).into());
    };
    let map = flyable_map(map_path, a)?;
    let altitude_m = mission.altitude_over(&map)?;
    let req = PlanRequest::new(&map, from, to)?;
    let planned = Planner::new(settings)?.plan(&map.grid, &req, false)?;
    let Some(route) = planned.route else {
        eprintln!("no feasible route from {from} to {to} at threshold {}; nothing uploaded", threshold.get());
        return Ok(Err(EXIT_INFEASIBLE));
    };
    Ok(Ok(UploadRequest {
        source: Source::Route { map: Box::new(map), route, altitude_m },
        threshold,
        mission,
        set_current: a.set_current,
    }))
}

/// The lists to send to this autopilot, built and checked: the mission
/// (its home item depends on the flavour), the fence sized to the
/// autopilot's storage, and the rally points of a plan file.
struct Built {
    mission: Vec<MissionItem>,
    fence: Option<Vec<MissionItem>>,
    rally: Option<Vec<MissionItem>>,
}

fn build(a: &UploadArgs, req: &UploadRequest, flavour: Flavour) -> Result<Built, Failure> {
    let capacity = FenceCapacity::of(flavour);
    match &req.source {
        Source::Plan(plan, _) => {
            let mission = plan.mission_for(flavour);
            let fence = (a.fence && !plan.fence.is_empty()).then(|| plan.fence.clone());
            if let Some(f) = &fence {
                check_fence_fits(f, capacity, a.fence_max_vertices)?;
            }
            let rally = (!plan.rally.is_empty()).then(|| plan.rally.clone());
            Ok(Built { mission, fence, rally })
        }
        Source::Route { map, route, altitude_m } => {
            let options = MissionOptions {
                altitude_m: *altitude_m,
                end: req.mission.end(),
                speed_mps: req.mission.speed_mps(),
                flavour,
                home: None,
            };
            let mission = route_to_mission(route.points(), &map.georef, &options)?;
            let fence = if a.fence {
                let opts = FenceOptions { max_vertices: a.fence_max_vertices, capacity, protect: route.flown_cells() };
                let f = fence_items(map, &opts)?;
                if let Some(note) = f.merge_note() {
                    eprintln!("note: {note}");
                }
                Some(f.items)
            } else {
                None
            };
            Ok(Built { mission, fence, rally: None })
        }
    }
}

/// A fence from a file is sent as it is: refuse it when the autopilot cannot hold it.
fn check_fence_fits(fence: &[MissionItem], capacity: FenceCapacity, max_vertices: usize) -> Result<(), InputError> {
    let used = capacity.used_by(fence);
    if used > capacity.limit() || fence.len() > max_vertices {
        return Err(InputError(format!(
            "the plan's fence has {} items ({used} {}), more than the autopilot holds ({} {}) or --fence-max-vertices {max_vertices}; nothing uploaded",
            fence.len(),
            capacity.unit(),
            capacity.limit(),
            capacity.unit()
        )));
    }
    Ok(())
}

pub(super) fn upload(a: UploadArgs) -> Result<u8, Failure> {
    let (link_cfg, tcfg) = link_config(&a.link)?;
    let req = match prepare(&a)? {
        Ok(x) => x,
        Err(code) => return Ok(code),
    };
    runtime().block_on(async {
        let (link, ap) = Link::connect(&link_cfg).await?;
        let checked = build(&a, &req, ap.flavour)
            .and_then(|built| check_lists(&req, &built, ap.flavour).map(|()| built).map_err(Into::into));
        let built = match checked {
            Ok(b) => b,
            Err(e) => {
                if a.json {
                    say!("{}", json!({"status": "refused", "error": format!("{e:#}"), "vehicle_changed": false}));
                }
                return Err(e);
            }
        };
        let (trigger, cancel) = Cancel::new();
        tokio::spawn(async move {
            if tokio::signal::ctrl_c().await.is_ok() {
                trigger.cancel();
            }
        });
        let lists = Lists { mission: &built.mission, fence: built.fence.as_deref(), rally: built.rally.as_deref() };
        let report = match ops::upload(&link, &ap, lists, !a.no_verify, tcfg, &cancel).await {
            Ok(r) => r,
            Err(e) => {
                if a.json {
                    let out = json!({
                        "status": "failed",
                        "error": e.cause.to_string(),
                        "vehicle_changed": e.state.changed(),
                        "vehicle_state": e.state.to_json(),
                    });
                    say!("{out}");
                }
                return Err(e.into());
            }
        };
        if let Some(seq) = a.set_current {
            if let Err(e) = ops::set_current(&link, &ap, seq, tcfg).await {
                return Err(UploadError { cause: e, state: report.state }.into());
            }
        }
        if a.json {
            let items: Vec<_> = report.items.iter().map(MissionItem::summary_json).collect();
            let route = match &req.source {
                Source::Route { map, route, .. } => json!({
                    "legs": route.legs().name(),
                    "length": route.length(),
                    "grid_m": route.length() as f64 * map.georef.cell_size_m,
                    "flown_m": route.flown_length() * map.georef.cell_size_m,
                    "waypoints": route.points().len(),
                    "safety": route.safety(),
                }),
                Source::Plan(..) => serde_json::Value::Null,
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
                "vehicle_state": report.state.to_json(),
                "duration_ms": report.duration.as_secs_f64() * 1e3,
            });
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
                "uploaded {} to system {} ({:?}){} in {:.0} ms",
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

fn mission_type(t: TypeName) -> MissionType {
    match t {
        TypeName::Mission => MissionType::Mission,
        TypeName::Fence => MissionType::Fence,
        TypeName::Rally => MissionType::Rally,
    }
}

async fn connect(a: &LinkArgs) -> Result<(Link, Autopilot, TransferConfig), Failure> {
    let (cfg, t) = link_config(a)?;
    let (link, ap) = Link::connect(&cfg).await?;
    Ok((link, ap, t))
}

pub(super) fn download(a: DownloadArgs) -> Result<u8, Failure> {
    let ext = a.out.extension().and_then(|e| e.to_str()).unwrap_or("");
    if !matches!(ext, "plan" | "waypoints") {
        return Err(InputError(format!("--out {}: use a .plan or .waypoints file", a.out.display())).into());
    }
    let t = mission_type(a.kind);
    if ext == "waypoints" && t != MissionType::Mission {
        return Err(InputError(format!(
            "--out {}: a QGC WPL .waypoints file holds only a mission, not a {} list; use a .plan file",
            a.out.display(),
            t.name()
        ))
        .into());
    }
    runtime().block_on(async {
        let (link, ap, tcfg) = connect(&a.link).await?;
        let items = ops::download(&link, &ap, t, tcfg).await?;
        let plan = match t {
            MissionType::Mission => PlanFile::from_wire(&items, ap.flavour),
            MissionType::Fence => PlanFile { fence: items.clone(), ..PlanFile::default() },
            MissionType::Rally => PlanFile { rally: items.clone(), ..PlanFile::default() },
        };
        write_plan_file(&plan, &a.out, ap.flavour)?;
        say!("downloaded {} {} items from system {} to {}", items.len(), t.name(), ap.endpoint.system, a.out.display());
        Ok(EXIT_OK)
    })
}

pub(super) fn clear(a: ClearArgs) -> Result<u8, Failure> {
    let t = mission_type(a.kind);
    runtime().block_on(async {
        let (link, ap, tcfg) = connect(&a.link).await?;
        ops::clear(&link, &ap, t, tcfg).await?;
        say!("cleared the {} list of system {}", t.name(), ap.endpoint.system);
        Ok(EXIT_OK)
    })
}
