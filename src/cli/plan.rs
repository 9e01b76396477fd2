//! `riskplan plan` and `riskplan render`.

use super::args::{PlanArgs, RenderArgs};
use super::{Failure, EXIT_INFEASIBLE, EXIT_OK};
use crate::grid::{load_map, Cell};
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
        let pic = Picture {
            grid,
            fenced: Some(&map.fenced),
            start: Some(grid.index(a.from)),
            goal: Some(grid.index(a.to)),
            route: cells.as_deref(),
            expansions: Some(&res.expansions),
        };
        render_png(&pic, png)?;
    }
    let s = planner.settings();
    let (alg, threshold) = (s.algorithm(), s.threshold().get());
    let search_ms = res.stats.total_time.as_secs_f64() * 1e3;
    let heuristic_ms = res.stats.heuristic_time.as_secs_f64() * 1e3;
    if a.json {
        let out = PlanJson {
            status: if res.route.is_some() { "ok" } else { "infeasible" },
            path: path.iter().map(|c| [c.x, c.y]).collect(),
            length: route.map(|r| r.length()),
            safety: route.map(|r| r.safety()),
            nodes_explored: res.stats.nodes_explored,
            nodes_generated: res.stats.nodes_generated,
            search_ms,
            heuristic_ms,
            heuristic: s.heuristic(),
            search: alg.name(),
            focal_w: s.focal_w(),
            guarantee: planner.guarantee(),
            model: planner.model().map(|p| p.display().to_string()),
        };
        say!("{}", serde_json::to_string(&out)?);
    } else {
        match route {
            Some(r) => {
                say!("route: {} moves, safety {:.6} (threshold {threshold})", r.length(), r.safety());
                let cells: Vec<String> = path.iter().map(|c| c.to_string()).collect();
                say!("path: {}", cells.join(" -> "));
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
    let pic =
        Picture { grid: &map.grid, fenced: Some(&map.fenced), start: None, goal: None, route: None, expansions: None };
    render_png(&pic, &a.png)?;
    say!("{}", a.png.display());
    Ok(EXIT_OK)
}
