//! `riskplan plan` and `riskplan render`.

use super::args::{flags_of, PlanArgs, RenderArgs};
use super::{Failure, InputError, EXIT_INFEASIBLE, EXIT_OK};
use crate::delivery;
use crate::grid::{load_map, Cell, RiskMap};
use crate::heuristic::onnx::RuntimeSettings;
use crate::mission::export::{write_mission_file, write_route_file, RouteFormat, RouteShape};
use crate::mission::footprint::NO_VEHICLE;
use crate::mission::plan_file::check_plan_path;
use crate::mission::{FlightParams, Legs};
use crate::planner::{CheckedRoute, Planner};
use crate::render::{render_png, Picture};
use crate::request::{MissionSettings, Names, PlanRequest, SearchSettings, Threshold};

pub(super) fn run(a: PlanArgs, runtime: RuntimeSettings) -> Result<u8, Failure> {
    let flags = flags_of::<PlanArgs>();
    let settings = SearchSettings::new(&a.search.raw(&a.heuristic), Names::Flags(&flags))?.with_runtime(runtime);
    let mission = MissionSettings::new(&a.mission.raw(), false, Names::Flags(&flags))?;
    let formats = a.out.iter().map(|p| RouteFormat::of(p)).collect::<Result<Vec<_>, _>>()?;
    for (p, _) in a.out.iter().zip(&formats).filter(|(_, f)| **f == RouteFormat::Mission) {
        check_plan_path(p, a.mission.fence.then_some("a fence")).map_err(|e| InputError(format!("--out {e}")))?;
    }
    let map = load_map(&a.map.map, &a.map.load.options())?;
    if !a.out.is_empty() {
        map.require_georeference()?; // files hold latitudes and longitudes
    }
    let req = PlanRequest::new(&map, a.from, a.to)?;
    let mut planner = Planner::new(settings)?;
    let res = planner.plan(&map.grid, &req, a.png.is_some())?;
    let grid = &map.grid;
    let route = res.route.as_ref();
    let path: &[Cell] = route.map(|r| r.cells()).unwrap_or_default();
    if let Some(png) = &a.png {
        let cells: Option<Vec<usize>> = route.map(|r| r.cells().iter().map(|&c| grid.index(c)).collect());
        let legs: Option<Vec<usize>> =
            route.filter(|r| r.legs() != Legs::Grid).map(|r| r.points().iter().map(|&c| grid.index(c)).collect());
        let pic = Picture {
            start: Some(grid.index(a.from)),
            goal: Some(grid.index(a.to)),
            route: cells.as_deref(),
            legs: legs.as_deref(),
            expansions: Some(&res.expansions),
            ..Picture::of(&map, a.png_scale)
        };
        render_png(&pic, png)?;
    }
    let s = planner.settings();
    let (alg, threshold) = (s.algorithm(), s.threshold().get());
    let cell_m = map.georef.cell_size_m;
    let search_ms = res.stats.total_time.as_secs_f64() * 1e3;
    let heuristic_ms = res.stats.heuristic_time.as_secs_f64() * 1e3;
    if a.json {
        let mut out = serde_json::json!({
            "status": if res.route.is_some() { "ok" } else { "infeasible" },
            "nodes_explored": res.stats.nodes_explored,
            "nodes_generated": res.stats.nodes_generated,
            "search_ms": search_ms,
            "heuristic_ms": heuristic_ms,
            "heuristic": s.heuristic(),
            "search": alg.name(),
            "focal_w": s.focal_w(),
            "guarantee": planner.guarantee(),
            "model": planner.model().map(|p| p.display().to_string()),
        });
        if let serde_json::Value::Object(m) = &mut out {
            m.extend(crate::delivery::route_json(route, cell_m));
        }
        say!("{}", serde_json::to_string(&out)?);
    } else {
        match route {
            Some(r) => {
                say!("route: {} moves, safety {:.6} (threshold {threshold})", r.length(), r.grid_safety());
                let cells: Vec<String> = path.iter().map(|c| c.to_string()).collect();
                say!("path: {}", cells.join(" -> "));
                let flown: Vec<String> = r.points().iter().map(|c| c.to_string()).collect();
                say!(
                    "flown as {} legs: {} waypoint{}, {:.0} m instead of {:.0} m on the grid, safety {:.6}: {}",
                    r.legs().name(),
                    r.points().len(),
                    if r.points().len() == 1 { "" } else { "s" },
                    r.flown_length() * cell_m,
                    r.length() as f64 * cell_m,
                    r.safety(),
                    flown.join(" -> ")
                );
            }
            None => match &res.none {
                Some(why) => say!("no feasible route from {} to {}: {why}", a.from, a.to),
                None => say!("no feasible route from {} to {} at the threshold {threshold}", a.from, a.to),
            },
        }
        say!(
            "search: {} with the {} heuristic, {} labels expanded, {} generated, {:.3} ms (heuristic {:.3} ms)",
            alg.name(),
            s.heuristic(),
            res.stats.nodes_explored,
            res.stats.nodes_generated,
            search_ms,
            heuristic_ms
        );
        if res.route.is_some() {
            say!("length guarantee: {}", planner.guarantee());
        }
        if let Some(png) = &a.png {
            say!("picture: {}", png.display());
        }
    }
    if let Some(r) = route {
        for (path, &format) in a.out.iter().zip(&formats) {
            let said = write_out(&a, &map, r, &mission, s.threshold(), path, format)?;
            if !a.json {
                say!("{said}");
            }
        }
    }
    Ok(if res.route.is_some() { EXIT_OK } else { EXIT_INFEASIBLE })
}

/// Writes `route` to `path`: a mission file only from the lists the gate
/// passed (built for `--flavour` as an upload builds them, from the start
/// cell), or the route as GeoJSON or KML. Returns what was written.
fn write_out(
    a: &PlanArgs,
    map: &RiskMap,
    route: &CheckedRoute,
    mission: &MissionSettings,
    threshold: Threshold,
    path: &std::path::Path,
    format: RouteFormat,
) -> Result<String, Failure> {
    let altitude_m = mission.altitude_over(map)?;
    if format != RouteFormat::Mission {
        let shape = RouteShape {
            cells: route.cells(),
            points: route.points(),
            flown_safety: route.safety(),
            grid_safety: route.grid_safety(),
            threshold: threshold.get(),
            altitude_m: altitude_m.into(),
        };
        write_route_file(map, &shape, path)?;
        let kind = if format == RouteFormat::Kml { "KML" } else { "GeoJSON" };
        return Ok(format!("route as {kind}: {}", path.display()));
    }
    let order = delivery::Order {
        source: delivery::Source::Route { map, route, altitude_m },
        mission,
        threshold,
        fence: a.mission.fence.then_some(a.mission.fence_max_vertices),
        skip_plan_fence: false,
        set_current: None,
    };
    let prepared = delivery::prepare(&order, a.flavour, None, FlightParams::defaults(a.flavour))?;
    for n in prepared.notes.iter().chain(prepared.lists.warnings()).filter(|w| *w != NO_VEHICLE) {
        eprintln!("note: {n}");
    }
    write_mission_file(&prepared.lists, path)?;
    let l = &prepared.lists;
    Ok(format!(
        "mission for {}: {} ({} items{}; the gate checked it from a take-off at the start cell: \
         `riskplan upload --plan` checks the stretch from wherever the vehicle is)",
        a.flavour,
        path.display(),
        l.mission().len(),
        l.fence().map_or(String::new(), |f| format!(", {} fence items", f.len()))
    ))
}

pub(super) fn render(a: RenderArgs) -> Result<u8, Failure> {
    let map = load_map(&a.map.map, &a.map.load.options())?;
    render_png(&Picture::of(&map, a.png_scale), &a.png)?;
    say!("{}", a.png.display());
    Ok(EXIT_OK)
}
