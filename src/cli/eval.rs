//! `riskplan eval`.

use super::args::{flags_of, EvalArgs};
use super::progress::Progress;
use super::{Failure, InputError, EXIT_OK};
use crate::eval::tasks::read_task_files;
use crate::eval::{evaluate, evaluate_tasks, format_table, EvalConfig, Reference, Run, Task};
use crate::grid::{load_map, RiskMap};
use crate::request::{Names, SearchSettings};
use serde_json::{json, Value};
use std::io::Write;
use std::path::PathBuf;

/// Expands the arguments of `flag` (`--maps`, `--task-file`): plain paths
/// and quoted globs, sorted per pattern.
fn expand(flag: &str, patterns: &[String]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for p in patterns {
        if p.contains(['*', '?', '[']) {
            let paths = glob::glob(p).map_err(|e| InputError(format!("{flag} `{p}` is not a valid glob: {e}")))?;
            let mut found: Vec<PathBuf> = paths.filter_map(Result::ok).collect();
            if found.is_empty() {
                return Err(InputError(format!("{flag} `{p}` matches no file")));
            }
            found.sort();
            out.extend(found);
        } else {
            out.push(PathBuf::from(p));
        }
    }
    Ok(out)
}

pub(super) fn run(a: EvalArgs, runtime: crate::heuristic::onnx::RuntimeSettings) -> Result<u8, Failure> {
    // Each heuristic is checked by name in `evaluate`; the rest of the settings here.
    let settings = SearchSettings::new(&a.search.raw("exact"), Names::Flags(&flags_of::<EvalArgs>()))?;
    let (algorithm, options) = (settings.algorithm(), settings.options(false));
    if a.tasks == 0 {
        return Err(InputError("--tasks must be at least 1".into()).into());
    }
    if a.repeat == 0 {
        return Err(InputError("--repeat must be at least 1".into()).into());
    }
    let opts = a.load.options();
    let (maps, given, lines) = if a.task_file.is_empty() {
        let paths = expand("--maps", &a.maps)?;
        let maps: Vec<RiskMap> = paths.iter().map(|p| load_map(p, &opts)).collect::<Result<_, _>>()?;
        (maps, None, Vec::new())
    } else {
        let files = expand("--task-file", &a.task_file)?;
        let set = read_task_files(&files, &opts)?;
        (set.maps, Some(set.tasks), set.lines)
    };
    let cfg = EvalConfig {
        tasks: given.as_ref().map_or(a.tasks, Vec::len),
        seed: a.seed,
        heuristics: a.heuristic.clone(),
        algorithm,
        options,
        min_manhattan: a.min_manhattan,
        repeat: a.repeat,
        lambdas: a.lambdas.clone(),
        flight: a.flight,
        focal_model_after: a.focal_model_after,
        runtime,
    };
    if a.lambdas.iter().any(|l| !(*l >= 0.0 && l.is_finite())) {
        return Err(InputError(format!("--lambdas {:?}: each multiplier must be a number >= 0", a.lambdas)).into());
    }
    let mut per_task = match &a.per_task {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).map_err(|e| InputError(format!("--per-task {}: {e}", p.display())))?,
        )),
        None => None,
    };
    let mut write_error: Option<std::io::Error> = None;
    let bar = Progress::new(cfg.tasks as u64, &format!("eval {} maps", maps.len()), "tasks");
    let mut k = 0;
    let mut tick = |task: &Task, r: &Reference, runs: &[Run]| {
        bar.inc();
        if let (Some(out), None) = (per_task.as_mut(), &write_error) {
            let line = lines.get(k).cloned();
            // The multiplier model's input, once per task (the same for every heuristic).
            let features = task_features(&maps, task, cfg.options.threshold.budget());
            for (name, run) in a.heuristic.iter().zip(runs) {
                let v = per_task_line(&maps, task, r, name, run, line.as_ref(), &features);
                if let Err(e) = writeln!(out, "{v}") {
                    write_error = Some(e);
                }
            }
        }
        k += 1;
    };
    let report = match &given {
        Some(tasks) => evaluate_tasks(&maps, tasks, &cfg, &mut tick)?,
        None => evaluate(&maps, &cfg, &mut tick)?,
    };
    if let Some(mut out) = per_task {
        if let Some(e) = write_error.or_else(|| out.flush().err()) {
            return Err(InputError(format!("--per-task: cannot write: {e}")).into());
        }
    }
    bar.finish();
    if let Some(path) = &a.json_out {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
            .map_err(|e| InputError(format!("cannot write {}: {e}", path.display())))?;
    }
    if a.json {
        say!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        say!("{}", format_table(&report).trim_end());
    }
    Ok(EXIT_OK)
}

/// What `lagrange-learned`'s model would see of `task` ([`crate::heuristic::lagrange::query_features`]).
fn task_features(maps: &[RiskMap], task: &Task, budget: f64) -> Vec<f32> {
    let g = &maps[task.map].grid;
    let mut table = crate::heuristic::DistanceTable::default();
    table.start(&crate::heuristic::Query {
        grid: g,
        start: task.start,
        goal: task.goal,
        budget,
        upper: f64::INFINITY,
        upper_risk: f64::INFINITY,
    });
    crate::heuristic::lagrange::query_features(g, &mut table, task.start, task.goal, budget).to_vec()
}

/// One line of `--per-task`: the task, what the heuristic did, the verdict,
/// and the task file's own fields (a peer's time, an optimum) under `task`.
fn per_task_line(
    maps: &[RiskMap],
    task: &Task,
    r: &Reference,
    heuristic: &str,
    run: &Run,
    line: Option<&Value>,
    features: &[f32],
) -> Value {
    let g = &maps[task.map].grid;
    let (s, t) = (g.cell(task.start), g.cell(task.goal));
    let verdict = match (run.length, r.optimal) {
        _ if run.rejected => "rejected",
        (Some(l), Some(o)) if l == o => "optimal",
        (Some(_), Some(_)) => "suboptimal",
        (None, None) => "infeasible",
        (None, Some(_)) => "missed",
        (Some(_), None) => "rejected",
    };
    json!({
        "map": maps[task.map].source,
        "start": [s.x, s.y],
        "goal": [t.x, t.y],
        "heuristic": heuristic,
        "time_us": run.search_ms * 1e3,
        "labels_expanded": run.nodes_explored,
        "labels_generated": run.nodes_generated,
        "length": run.length,
        "optimal_length": r.optimal,
        "shortest_ignoring_risk": r.unconstrained,
        "binding": r.binding(),
        "verdict": verdict,
        "query_features": features,
        "task": line,
    })
}
