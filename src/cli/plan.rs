//! `riskplan plan` and `riskplan render`.

use super::args::{PlanArgs, RenderArgs, SearchArgs, SearchName};
use super::{InputError, EXIT_INFEASIBLE, EXIT_OK};
use crate::check::check_route;
use crate::grid::{load_map, Cell};
use crate::heuristic::by_name;
use crate::render::{render_png, Picture};
use crate::search::{guarantee, solve, Algorithm, SearchOptions};
use anyhow::Context;
use serde::Serialize;

/// Validated search settings from the flags.
pub(super) fn search_settings(a: &SearchArgs, record: bool) -> Result<(Algorithm, SearchOptions), InputError> {
    if !(a.threshold > 0.0 && a.threshold <= 1.0) {
        return Err(InputError(format!("--threshold {} is not in (0, 1]", a.threshold)));
    }
    if !(a.focal_w >= 1.0 && a.focal_w.is_finite()) {
        return Err(InputError(format!("--focal-w {} must be a number >= 1 (1 keeps routes optimal)", a.focal_w)));
    }
    let alg = match a.search {
        SearchName::Asd => Algorithm::Asd,
        SearchName::AsdPaper => Algorithm::AsdPaper,
    };
    Ok((
        alg,
        SearchOptions {
            threshold: a.threshold,
            risk_bound: !a.no_risk_bound,
            shortcut: !a.no_shortcut,
            record_expansions: record,
            focal_w: a.focal_w,
        },
    ))
}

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
}

pub(super) fn run(a: PlanArgs) -> anyhow::Result<u8> {
    let map = load_map(&a.map.map, &a.map.load_options())?;
    let grid = &map.grid;
    let start = grid.check_endpoint("start", a.from, &map.source)?;
    let goal = grid.check_endpoint("goal", a.to, &map.source)?;
    let (alg, opts) = search_settings(&a.search, a.png.is_some())?;
    let mut h = by_name(&a.heuristic)?;
    let res = solve(grid, start, goal, h.as_mut(), alg, &opts)?;
    let path: Vec<Cell> = res.route.as_ref().map(|r| r.to_cells(grid)).unwrap_or_default();
    if res.route.is_some() {
        let verdict = check_route(grid, &path, a.from, a.to, opts.threshold);
        if !verdict.ok() {
            anyhow::bail!(
                "the {} search returned a route that fails the independent check ({}); it was discarded. \
                 Use --search asd for an exact answer",
                alg.name(),
                verdict.explain()
            );
        }
    }
    if let Some(png) = &a.png {
        let cells = res.route.as_ref().map(|r| r.cells.as_slice());
        let pic = Picture {
            grid,
            fenced: Some(&map.fenced),
            start: Some(start),
            goal: Some(goal),
            route: cells,
            expansions: Some(&res.expansions),
        };
        render_png(&pic, png)?;
    }
    let search_ms = res.stats.total_time.as_secs_f64() * 1e3;
    let heuristic_ms = res.stats.heuristic_time.as_secs_f64() * 1e3;
    if a.json {
        let out = PlanJson {
            status: if res.route.is_some() { "ok" } else { "infeasible" },
            path: path.iter().map(|c| [c.x, c.y]).collect(),
            length: res.route.as_ref().map(|r| r.length()),
            safety: res.route.as_ref().map(|r| r.safety),
            nodes_explored: res.stats.nodes_explored,
            nodes_generated: res.stats.nodes_generated,
            search_ms,
            heuristic_ms,
            heuristic: h.name(),
            search: alg.name(),
            focal_w: opts.focal_w,
            guarantee: guarantee(h.properties(), alg, &opts),
        };
        say!("{}", serde_json::to_string(&out)?);
    } else {
        match &res.route {
            Some(r) => {
                say!("route: {} moves, safety {:.6} (threshold {})", r.length(), r.safety, opts.threshold);
                let cells: Vec<String> = path.iter().map(|c| c.to_string()).collect();
                say!("path: {}", cells.join(" -> "));
            }
            None => {
                say!("no feasible route from {} to {}: every route's safety is below {}", a.from, a.to, opts.threshold)
            }
        }
        say!(
            "search: {} with the {} heuristic, {} labels expanded, {} generated, {:.3} ms (heuristic {:.3} ms)",
            alg.name(),
            h.name(),
            res.stats.nodes_explored,
            res.stats.nodes_generated,
            search_ms,
            heuristic_ms
        );
        if res.route.is_some() {
            say!("length guarantee: {}", guarantee(h.properties(), alg, &opts));
        }
        if let Some(png) = &a.png {
            say!("picture: {}", png.display());
        }
    }
    Ok(if res.route.is_some() { EXIT_OK } else { EXIT_INFEASIBLE })
}

pub(super) fn render(a: RenderArgs) -> anyhow::Result<u8> {
    let map = load_map(&a.map.map, &a.map.load_options())?;
    let pic =
        Picture { grid: &map.grid, fenced: Some(&map.fenced), start: None, goal: None, route: None, expansions: None };
    render_png(&pic, &a.png).with_context(|| format!("drawing {}", map.source))?;
    say!("{}", a.png.display());
    Ok(EXIT_OK)
}
