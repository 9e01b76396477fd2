//! `riskplan plan` and `riskplan render`.

use super::args::{flags_of, PlanArgs, RenderArgs};
use super::{Failure, EXIT_INFEASIBLE, EXIT_OK};
use crate::grid::{load_map, Cell};
use crate::heuristic::onnx::RuntimeSettings;
use crate::mission::Legs;
use crate::planner::Planner;
use crate::render::{render_png, Picture};
use crate::request::{Names, PlanRequest, SearchSettings};

pub(super) fn run(a: PlanArgs, runtime: RuntimeSettings) -> Result<u8, Failure> {
    let settings =
        SearchSettings::new(&a.search.raw(&a.heuristic), Names::Flags(&flags_of::<PlanArgs>()))?.with_runtime(runtime);
    let map = load_map(&a.map.map, &a.map.load.options())?;
    let req = PlanRequest::new(&map, a.from, a.to)?;
    let mut planner = Planner::new(settings)?;
    let res = planner.plan(&map.grid, &req, a.png.is_some())?;
    let grid = &map.grid;
    let route = res.route.as_ref();
    let path: &[Cell] = route.map(|r| r.cells()).unwrap_or_default();
    if let Some(png) = &a.png {
        let cells: Option<Vec<usize>> = route.map(|r| r.cells().iter().map(|&c| grid.index(c)).collect());
        let legs: Option<Vec<usize>> =
            route.filter(|r| r.legs() == Legs::Straight).map(|r| r.points().iter().map(|&c| grid.index(c)).collect());
        let pic = Picture {
            grid,
            fenced: Some(&map.fenced),
            start: Some(grid.index(a.from)),
            goal: Some(grid.index(a.to)),
            route: cells.as_deref(),
            legs: legs.as_deref(),
            expansions: Some(&res.expansions),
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
    Ok(if res.route.is_some() { EXIT_OK } else { EXIT_INFEASIBLE })
}

pub(super) fn render(a: RenderArgs) -> Result<u8, Failure> {
    let map = load_map(&a.map.map, &a.map.load.options())?;
    let pic = Picture {
        grid: &map.grid,
        fenced: Some(&map.fenced),
        start: None,
        goal: None,
        route: None,
        legs: None,
        expansions: None,
    };
    render_png(&pic, &a.png)?;
    say!("{}", a.png.display());
    Ok(EXIT_OK)
}
