//! `riskplan plan` and `riskplan render`.

use super::args::{PlanArgs, RenderArgs};
use super::{Failure, EXIT_INFEASIBLE, EXIT_OK};
use crate::grid::{load_map, Cell};
use crate::mission::Legs;
use crate::planner::Planner;
use crate::render::{render_png, Picture};
use crate::request::{Names, PlanRequest, SearchSettings};
use serde::Serialize;

#[derive(Serialize)]
struct PlanJson<'a> {
    status: &'a str,
    path: Vec<[u32; 2]>,
    length: Option<usize>,
    safety: Option<f64>,
    nodes_explored: u64,
    nodes_generated: u64,
    search_ms: f64,
    heuristic_ms: f64,
    heuristic: &'a str,
    search: &'a str,
    /// The FOCAL bound w used.
    focal_w: f64,
    /// What the route's length is guaranteed to be.
    guarantee: String,
    /// The model file a learned heuristic used (null otherwise).
    model: Option<String>,
    /// How the route is flown: `straight` legs or the `grid` route's corners.
    legs: Option<&'a str>,
    /// The points flown through, one mission waypoint each (start first).
    waypoints: Vec<[u32; 2]>,
    /// The grid route's length in metres (`length` x cell size).
    grid_m: Option<f64>,
    /// The length flown through `waypoints`, in metres.
    flown_m: Option<f64>,
    /// The safety of the route as flown (every cell its legs touch).
    flown_safety: Option<f64>,
}

pub(super) fn run(a: PlanArgs) -> Result<u8, Failure> {
    let settings = SearchSettings::new(&a.search.raw(&a.heuristic), Names::Flags)?;
    let map = load_map(&a.map.map, &a.map.load_options())?;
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
        let out = PlanJson {
            status: if res.route.is_some() { "ok" } else { "infeasible" },
            path: path.iter().map(|c| [c.x, c.y]).collect(),
            length: route.map(|r| r.length()),
            safety: route.map(|r| r.grid_safety()),
            nodes_explored: res.stats.nodes_explored,
            nodes_generated: res.stats.nodes_generated,
            search_ms,
            heuristic_ms,
            heuristic: s.heuristic(),
            search: alg.name(),
            focal_w: s.focal_w(),
            guarantee: planner.guarantee(),
            model: planner.model().map(|p| p.display().to_string()),
            legs: route.map(|r| r.legs().name()),
            waypoints: route.map(|r| r.points().iter().map(|c| [c.x, c.y]).collect()).unwrap_or_default(),
            grid_m: route.map(|r| r.length() as f64 * cell_m),
            flown_m: route.map(|r| r.flown_length() * cell_m),
            flown_safety: route.map(|r| r.safety()),
        };
        say!("{}", serde_json::to_string(&out)?);
    } else {
        match route {
            Some(r) => {
                say!("route: {} moves, safety {:.6} (threshold {threshold})", r.length(), r.grid_safety());
                let cells: Vec<String> = path.iter().map(|c| c.to_string()).collect();
                say!("path: {}", cells.join(" -> "));
                let flown: Vec<String> = r.points().iter().map(|c| c.to_string()).collect();
                say!(
                    "flown as {} legs: {} waypoints, {:.0} m instead of {:.0} m on the grid, safety {:.6}: {}",
                    r.legs().name(),
                    r.points().len(),
                    r.flown_length() * cell_m,
                    r.length() as f64 * cell_m,
                    r.safety(),
                    flown.join(" -> ")
                );
            }
            None => {
                say!("no feasible route from {} to {}: every route's safety is below {threshold}", a.from, a.to)
            }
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
    let map = load_map(&a.map.map, &a.map.load_options())?;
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
