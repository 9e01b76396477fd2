//! `riskplan upload`, `download` and `clear`: everything is validated
//! before the link is opened, so bad input never reaches the autopilot.

use super::args::{ClearArgs, DownloadArgs, EndName, LinkArgs, TypeName, UploadArgs};
use super::{InputError, EXIT_INFEASIBLE, EXIT_OK};
use crate::check::check_route;
use crate::grid::{load_map, Cell, LoadOptions, RiskMap};
use crate::heuristic::by_name;
use crate::link::codec::check_items;
use crate::link::ops::Cancel;
use crate::link::{ops, Autopilot, Link, LinkConfig, SigningKey, TransferConfig};
use crate::mission::{
    fence_items, read_plan_file, route_to_mission, trace_mission, write_plan_file, EndAction, FenceOptions, Flavour,
    MissionItem, MissionOptions, MissionType, PlanFile,
};
use crate::search::{solve, Algorithm, SearchOptions};
use serde_json::json;
use std::time::Duration;

fn link_config(a: &LinkArgs) -> Result<(LinkConfig, TransferConfig), InputError> {
    let mut cfg = LinkConfig::new(&a.link);
    cfg.system_id = a.system_id;
    cfg.component_id = a.component_id;
    cfg.discover_timeout = Duration::from_millis(a.discover_timeout_ms);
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
    Route { map: Box<RiskMap>, route: Vec<Cell>, options: MissionOptions },
    Plan(PlanFile, Option<Box<RiskMap>>),
}

/// The independent check of what will actually be uploaded.
fn check_mission(
    mission: &[MissionItem],
    flavour: Flavour,
    map: &RiskMap,
    threshold: f64,
    what: &str,
) -> Result<(), InputError> {
    let t = trace_mission(mission, flavour, map, threshold);
    for w in &t.warnings {
        eprintln!("warning: {w}");
    }
    if t.violations.is_empty() {
        Ok(())
    } else {
        Err(InputError(format!("{what} breaks {}: {}; nothing uploaded", map.source, t.violations.join("; "))))
    }
}

/// What to upload and the fence, or the exit code when there is nothing to upload.
type Prepared = Result<(Source, Option<Vec<MissionItem>>), u8>;

fn prepare(a: &UploadArgs) -> anyhow::Result<Prepared> {
    let end = match a.end {
        EndName::Rtl => EndAction::ReturnToLaunch,
        EndName::Land => EndAction::Land,
        EndName::None => EndAction::None,
    };
    if let Some(p) = &a.plan {
        let plan = read_plan_file(p)?;
        check_items(&plan.mission)?;
        check_items(&plan.fence)?;
        check_items(&plan.rally)?;
        let map = match &a.map {
            Some(m) => Some(Box::new(load_map(m, &LoadOptions::default())?)),
            None => None,
        };
        let fence = (a.fence && !plan.fence.is_empty()).then(|| plan.fence.clone());
        return Ok(Ok((Source::Plan(plan, map), fence)));
    }
    let (Some(map_path), Some(from), Some(to)) = (&a.map, a.from, a.to) else {
        return Err(InputError("give either --plan FILE, or --map FILE --from X,Y --to X,Y".into()).into());
    };
    if !(a.threshold > 0.0 && a.threshold <= 1.0) {
        return Err(InputError(format!("--threshold {} is not in (0, 1]", a.threshold)).into());
    }
    let map = load_map(map_path, &LoadOptions::default())?;
    let g = &map.grid;
    let start = g.check_endpoint("start", from, &map.source)?;
    let goal = g.check_endpoint("goal", to, &map.source)?;
    let mut h = by_name(&a.heuristic)?;
    let opts = SearchOptions { threshold: a.threshold, ..SearchOptions::default() };
    let res = solve(g, start, goal, h.as_mut(), Algorithm::Asd, &opts)?;
    let Some(route) = res.route else {
        eprintln!("no feasible route from {from} to {to} at threshold {}; nothing uploaded", a.threshold);
        return Ok(Err(EXIT_INFEASIBLE));
    };
    let cells = route.to_cells(g);
    let verdict = check_route(g, &cells, from, to, a.threshold);
    if !verdict.ok() {
        anyhow::bail!("the route failed the independent safety check ({}); nothing uploaded", verdict.explain());
    }
    let fence =
        if a.fence { Some(fence_items(&map, &FenceOptions { max_vertices: a.fence_max_vertices })?) } else { None };
    let options = MissionOptions {
        altitude_m: a.alt.unwrap_or(map.flight_alt_m as f32),
        end,
        speed_mps: a.speed,
        flavour: crate::mission::Flavour::Px4,
        home: None,
    };
    Ok(Ok((Source::Route { map: Box::new(map), route: cells, options }, fence)))
}

pub(super) fn upload(a: UploadArgs) -> anyhow::Result<u8> {
    let (link_cfg, tcfg) = link_config(&a.link)?;
    let (source, fence) = match prepare(&a)? {
        Ok(x) => x,
        Err(code) => return Ok(code),
    };
    runtime().block_on(async {
        let (link, ap) = Link::connect(&link_cfg).await?;
        let mission = match &source {
            Source::Plan(plan, map) => {
                let m = plan.mission_for(ap.flavour);
                if let Some(map) = map {
                    check_mission(&m, ap.flavour, map, a.threshold, "the plan")?;
                }
                m
            }
            Source::Route { map, route, options } => {
                let m = route_to_mission(route, &map.georef, &MissionOptions { flavour: ap.flavour, ..*options })?;
                check_mission(&m, ap.flavour, map, a.threshold, "the mission built from the route")?;
                m
            }
        };
        let (trigger, cancel) = Cancel::new();
        tokio::spawn(async move {
            if tokio::signal::ctrl_c().await.is_ok() {
                trigger.cancel();
            }
        });
        let report = ops::upload(&link, &ap, &mission, fence.as_deref(), !a.no_verify, tcfg, &cancel).await?;
        if let Source::Plan(plan, _) = &source {
            if !plan.rally.is_empty() {
                ops::upload_list(&link, &ap, &plan.rally, MissionType::Rally, !a.no_verify, tcfg, &cancel).await?;
            }
        }
        if let Some(seq) = a.set_current {
            ops::set_current(&link, &ap, seq, tcfg).await?;
        }
        if a.json {
            let items: Vec<_> = report.items.iter().map(MissionItem::summary_json).collect();
            let out = json!({
                "status": "uploaded",
                "target_system": ap.endpoint.system,
                "items": items,
                "fence_items": report.fence_items,
                "verified": report.verified,
                "duration_ms": report.duration.as_secs_f64() * 1e3,
            });
            println!("{out}");
        } else {
            println!(
                "uploaded {} mission items{} to system {} ({:?}){} in {:.0} ms",
                report.items.len(),
                if report.fence_items > 0 { format!(" and {} fence items", report.fence_items) } else { String::new() },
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

async fn connect(a: &LinkArgs) -> anyhow::Result<(Link, Autopilot, TransferConfig)> {
    let (cfg, t) = link_config(a)?;
    let (link, ap) = Link::connect(&cfg).await?;
    Ok((link, ap, t))
}

pub(super) fn download(a: DownloadArgs) -> anyhow::Result<u8> {
    let ext = a.out.extension().and_then(|e| e.to_str()).unwrap_or("");
    if !matches!(ext, "plan" | "waypoints") {
        return Err(InputError(format!("--out {}: use a .plan or .waypoints file", a.out.display())).into());
    }
    let t = mission_type(a.kind);
    runtime().block_on(async {
        let (link, ap, tcfg) = connect(&a.link).await?;
        let items = ops::download(&link, &ap, t, tcfg).await?;
        let plan = match t {
            MissionType::Mission => PlanFile::from_wire(&items, ap.flavour),
            MissionType::Fence => PlanFile { fence: items.clone(), ..PlanFile::default() },
            MissionType::Rally => PlanFile { rally: items.clone(), ..PlanFile::default() },
        };
        write_plan_file(&plan, &a.out, ap.flavour)?;
        println!(
            "downloaded {} {} items from system {} to {}",
            items.len(),
            t.name(),
            ap.endpoint.system,
            a.out.display()
        );
        Ok(EXIT_OK)
    })
}

pub(super) fn clear(a: ClearArgs) -> anyhow::Result<u8> {
    let t = mission_type(a.kind);
    runtime().block_on(async {
        let (link, ap, tcfg) = connect(&a.link).await?;
        ops::clear(&link, &ap, t, tcfg).await?;
        println!("cleared the {} list of system {}", t.name(), ap.endpoint.system);
        Ok(EXIT_OK)
    })
}
