//! `riskplan eval`: the paper's Table I on any set of maps.
//!
//! Tasks (distinct free start and goal, optionally at least a Manhattan
//! distance apart) are sampled round-robin over the maps from a seed. Each
//! task is first solved exactly (exact ASD A*) for its optimal length, and
//! by plain BFS for its unconstrained shortest length; then every
//! heuristic solves it, and every route is verified by the independent
//! checker. Per heuristic: tasks solved, mean labels expanded, mean search
//! and heuristic time, SPL (Anderson et al. 2018) and the share solved
//! optimally over the feasible tasks, and the same on the tasks where the
//! constraint binds (optimal length > unconstrained shortest length).

mod report;
pub mod tasks;

pub use report::{format_table, HeuristicSummary, Report, SubsetSummary};

use crate::check::check_route;
use crate::grid::RiskMap;
use crate::heuristic::{DistanceTable, ExactDistance, Heuristic, HeuristicError};
use crate::rng::Rng;
use crate::search::by_name_with;
use crate::search::{Algorithm, SearchError, SearchOptions, Solver, Threshold};

/// Errors from an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// No maps were given.
    #[error("no maps to evaluate on")]
    NoMaps,
    /// A map cannot host a task.
    #[error("{file}: cannot sample a task: {reason}")]
    NoTask {
        /// The map file.
        file: String,
        /// Why.
        reason: String,
    },
    /// A heuristic is unknown or failed.
    #[error(transparent)]
    Heuristic(#[from] HeuristicError),
    /// A search failed.
    #[error(transparent)]
    Search(#[from] SearchError),
    /// A task file is malformed.
    #[error("{file}: {}{reason}", if *line == 0 { String::new() } else { format!("line {line}: ") })]
    TaskFile {
        /// The task file.
        file: String,
        /// 1-based line (0: the file itself).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A map named by a task file cannot be loaded.
    #[error(transparent)]
    Map(#[from] crate::grid::GridError),
}

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct EvalConfig {
    /// Number of tasks.
    pub tasks: usize,
    /// Seed for task sampling.
    pub seed: u64,
    /// Heuristic names.
    pub heuristics: Vec<String>,
    /// The search every heuristic runs in.
    pub algorithm: Algorithm,
    /// Search options (threshold, bounds).
    pub options: SearchOptions,
    /// Minimum Manhattan distance between start and goal.
    pub min_manhattan: u32,
    /// Runs per task and heuristic; the time is their median.
    pub repeat: usize,
    /// The `lagrange` heuristic's multipliers (empty: its defaults).
    pub lambdas: Vec<f64>,
    /// Also find each feasible task's shortest flight (`--legs shortest`).
    pub flight: bool,
    /// After how many expanded labels `focal` runs its model (`None`: its default).
    pub focal_model_after: Option<u64>,
    /// Where learned heuristics find their models and ONNX Runtime.
    pub runtime: crate::heuristic::onnx::RuntimeSettings,
}

/// One sampled task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Task {
    /// Index into the maps.
    pub map: usize,
    /// Start cell index.
    pub start: usize,
    /// Goal cell index.
    pub goal: usize,
}

/// Samples `n` tasks round-robin over `maps`.
pub fn sample_tasks(maps: &[RiskMap], n: usize, seed: u64, min_manhattan: u32) -> Result<Vec<Task>, EvalError> {
    if maps.is_empty() {
        return Err(EvalError::NoMaps);
    }
    let free: Vec<Vec<usize>> =
        maps.iter().map(|m| (0..m.grid.len()).filter(|&i| !m.grid.is_blocked(i)).collect()).collect();
    let mut rng = Rng::new(seed);
    let mut tasks = Vec::with_capacity(n);
    for k in 0..n {
        let mi = k % maps.len();
        let (g, cells) = (&maps[mi].grid, &free[mi]);
        let no_task = |reason: String| EvalError::NoTask { file: maps[mi].source.clone(), reason };
        if cells.len() < 2 {
            return Err(no_task("it has fewer than two free cells".into()));
        }
        let mut found = None;
        for _ in 0..10_000 {
            let s = cells[rng.below(cells.len() as u64) as usize];
            let t = cells[rng.below(cells.len() as u64) as usize];
            let (a, b) = (g.cell(s), g.cell(t));
            if s != t && a.x.abs_diff(b.x) + a.y.abs_diff(b.y) >= min_manhattan {
                found = Some((s, t));
                break;
            }
        }
        let (start, goal) =
            found.ok_or_else(|| no_task(format!("no two free cells at Manhattan distance >= {min_manhattan}")))?;
        tasks.push(Task { map: mi, start, goal });
    }
    Ok(tasks)
}

/// Reference values of one task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Optimal feasible length, if any.
    pub optimal: Option<usize>,
    /// Shortest length ignoring risk, if reachable.
    pub unconstrained: Option<usize>,
    /// The optimal route flown in straight legs (feasible tasks only).
    pub legs: Option<LegSaving>,
}

/// What flying the optimal route in straight legs saves.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LegSaving {
    /// The grid route's length, metres.
    pub grid_m: f64,
    /// The straight legs' length, metres.
    pub flown_m: f64,
    /// Waypoints of the grid route (its corners, start and goal included).
    pub grid_waypoints: usize,
    /// Waypoints of the straight legs.
    pub straight_waypoints: usize,
    /// The shortest flight's length, metres (`--flight`; the straight legs'
    /// when nothing is shorter).
    pub shortest_m: Option<f64>,
    /// The shortest flight's waypoints (`--flight`).
    pub shortest_waypoints: Option<usize>,
}

/// Straight legs for a checked grid route (the checker traces them too).
fn leg_saving(map: &RiskMap, cells: &[crate::grid::Cell], threshold: Threshold, flight: bool) -> LegSaving {
    use crate::mission::legs::{flown_length, planning_margin_cells};
    let margin = planning_margin_cells(map.georef.cell_size_m);
    let corners = crate::mission::waypoints::turning_points(cells);
    let points = crate::planner::checked_straight_legs(&map.grid, cells, &corners, threshold.get(), margin)
        .map_or_else(|| corners.clone(), |(points, _)| points);
    let cell = map.georef.cell_size_m;
    let shortest = flight.then(|| {
        let ends = (cells[0], cells[cells.len() - 1]);
        match crate::planner::checked_shortest_flight(&map.grid, ends, threshold, margin, flown_length(&points)) {
            Ok(Some((flown, _))) => flown,
            _ => points.clone(),
        }
    });
    LegSaving {
        shortest_m: shortest.as_ref().map(|p| flown_length(p) * cell),
        shortest_waypoints: shortest.as_ref().map(Vec::len),
        grid_m: (cells.len() - 1) as f64 * cell,
        flown_m: flown_length(&points) * cell,
        grid_waypoints: corners.len(),
        straight_waypoints: points.len(),
    }
}

impl Reference {
    /// True when the safety constraint makes the optimal route longer.
    pub fn binding(&self) -> bool {
        matches!((self.optimal, self.unconstrained), (Some(o), Some(u)) if o > u)
    }
}

/// The outcome of one heuristic on one task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    /// Length of the verified route, if one was returned and passed the checker.
    pub length: Option<usize>,
    /// A route was returned but failed the independent check.
    pub rejected: bool,
    /// Labels expanded.
    pub nodes_explored: u64,
    /// Labels generated.
    pub nodes_generated: u64,
    /// Whole query, milliseconds (the median of the repeats).
    pub search_ms: f64,
    /// Heuristic part, milliseconds.
    pub heuristic_ms: f64,
}

/// Solves `task` exactly: its reference values.
pub fn reference(
    solver: &mut Solver,
    maps: &[RiskMap],
    task: &Task,
    threshold: Threshold,
    flight: bool,
) -> Result<Reference, EvalError> {
    let grid = &maps[task.map].grid;
    let mut exact = ExactDistance::default();
    let opts = SearchOptions { threshold, ..SearchOptions::default() };
    let res = solver.solve(grid, task.start, task.goal, &mut exact, Algorithm::Asd, &opts)?;
    let mut table = DistanceTable::default();
    table.start(&crate::heuristic::Query {
        grid,
        start: task.start,
        goal: task.goal,
        budget: f64::INFINITY,
        upper: f64::INFINITY,
        upper_risk: f64::INFINITY,
    });
    let d = table.distance(grid, task.start);
    let unconstrained = (d != crate::heuristic::exact::UNREACHABLE).then_some(d as usize);
    let legs = res.route.as_ref().map(|r| leg_saving(&maps[task.map], &r.to_cells(grid), threshold, flight));
    Ok(Reference { optimal: res.route.map(|r| r.length()), unconstrained, legs })
}

/// Runs one heuristic on one task and verifies what it returns.
pub fn run_one(
    solver: &mut Solver,
    maps: &[RiskMap],
    task: &Task,
    h: &mut dyn Heuristic,
    algorithm: Algorithm,
    opts: &SearchOptions,
) -> Result<Run, EvalError> {
    let grid = &maps[task.map].grid;
    let res = solver.solve(grid, task.start, task.goal, h, algorithm, opts)?;
    let mut run = Run {
        length: None,
        rejected: false,
        nodes_explored: res.stats.nodes_explored,
        nodes_generated: res.stats.nodes_generated,
        search_ms: res.stats.total_time.as_secs_f64() * 1e3,
        heuristic_ms: res.stats.heuristic_time.as_secs_f64() * 1e3,
    };
    if let Some(route) = res.route {
        let verdict =
            check_route(grid, &route.to_cells(grid), grid.cell(task.start), grid.cell(task.goal), opts.threshold.get());
        if verdict.ok() {
            run.length = Some(route.length());
        } else {
            run.rejected = true;
        }
    }
    Ok(run)
}

/// Runs the whole evaluation on sampled tasks; `tick` is called once per task.
pub fn evaluate(
    maps: &[RiskMap],
    cfg: &EvalConfig,
    tick: impl FnMut(&Task, &Reference, &[Run]),
) -> Result<Report, EvalError> {
    let tasks = sample_tasks(maps, cfg.tasks, cfg.seed, cfg.min_manhattan)?;
    evaluate_tasks(maps, &tasks, cfg, tick)
}

/// Runs the evaluation on `tasks`; `tick` sees each task's reference and
/// runs (one per heuristic) as they are made.
pub fn evaluate_tasks(
    maps: &[RiskMap],
    tasks: &[Task],
    cfg: &EvalConfig,
    mut tick: impl FnMut(&Task, &Reference, &[Run]),
) -> Result<Report, EvalError> {
    let make = |n: &String| -> Result<Box<dyn Heuristic>, crate::heuristic::HeuristicError> {
        if n == "lagrange" && !cfg.lambdas.is_empty() {
            return Ok(Box::new(crate::heuristic::lagrange::Lagrange::with_lambdas(cfg.lambdas.clone())));
        }
        if let (true, Some(k)) = (n == "focal", cfg.focal_model_after) {
            return Ok(Box::new(crate::heuristic::learned::Focal::new(cfg.runtime.clone()).with_model_after(k)));
        }
        by_name_with(n, &cfg.runtime)
    };
    let mut heuristics: Vec<Box<dyn Heuristic>> = cfg.heuristics.iter().map(make).collect::<Result<_, _>>()?;
    let mut solver = Solver::new();
    let mut refs = Vec::with_capacity(tasks.len());
    let mut runs: Vec<Vec<Run>> = vec![Vec::with_capacity(tasks.len()); heuristics.len()];
    let mut these = Vec::with_capacity(heuristics.len());
    let mut models = vec![std::collections::BTreeSet::new(); heuristics.len()];
    for task in tasks {
        let r = reference(&mut solver, maps, task, cfg.options.threshold, cfg.flight)?;
        these.clear();
        for (k, h) in heuristics.iter_mut().enumerate() {
            // Loading a model is a one-off, not a query's cost: outside the timing.
            h.load(&maps[task.map].grid)?;
            let mut run = run_one(&mut solver, maps, task, h.as_mut(), cfg.algorithm, &cfg.options)?;
            if cfg.repeat > 1 {
                let mut ms = vec![run.search_ms];
                for _ in 1..cfg.repeat {
                    ms.push(run_one(&mut solver, maps, task, h.as_mut(), cfg.algorithm, &cfg.options)?.search_ms);
                }
                ms.sort_by(f64::total_cmp);
                run.search_ms = ms[ms.len() / 2];
            }
            if let Some(m) = h.model() {
                models[k].insert(m.display().to_string());
            }
            runs[k].push(run);
            these.push(run);
        }
        tick(task, &r, &these);
        refs.push(r);
    }
    let guarantees: Vec<String> =
        heuristics.iter().map(|h| crate::search::guarantee(h.properties(), cfg.algorithm, &cfg.options)).collect();
    Ok(Report::build(cfg, &guarantees, &models, &refs, &runs))
}

// What kind of failure this is, for the exit code (`crate::error`).
impl crate::error::Kind for EvalError {
    fn kind(&self) -> crate::error::ErrorKind {
        match self {
            Self::NoMaps | Self::NoTask { .. } | Self::TaskFile { .. } => crate::error::ErrorKind::Input,
            Self::Map(e) => crate::error::Kind::kind(e),
            Self::Heuristic(e) => crate::error::Kind::kind(e),
            Self::Search(e) => crate::error::Kind::kind(e),
        }
    }
}
