//! Aggregating evaluation runs into the table and its JSON form.

use super::{EvalConfig, Reference, Run};
use serde::Serialize;

/// Statistics over a subset of tasks (the ones where the constraint binds).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SubsetSummary {
    /// Tasks in the subset.
    pub tasks: usize,
    /// Mean labels expanded.
    pub nodes_explored_mean: f64,
    /// Mean query time, ms.
    pub search_ms_mean: f64,
    /// Mean heuristic time, ms.
    pub heuristic_ms_mean: f64,
    /// SPL over the subset.
    pub spl: f64,
    /// Share solved with the optimal length.
    pub optimal_fraction: f64,
}

/// One heuristic's row.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HeuristicSummary {
    /// Heuristic name.
    pub heuristic: String,
    /// Search name.
    pub search: String,
    /// What the search guarantees about route length with this heuristic.
    pub guarantee: String,
    /// The model files its queries ran (learned heuristics), sorted.
    pub models: Vec<String>,
    /// Tasks with a verified route.
    pub solved: usize,
    /// Mean labels expanded over all tasks.
    pub nodes_explored_mean: f64,
    /// Mean query time over all tasks, ms.
    pub search_ms_mean: f64,
    /// Mean heuristic time over all tasks, ms.
    pub heuristic_ms_mean: f64,
    /// SPL over the feasible tasks.
    pub spl: f64,
    /// Share of feasible tasks solved with the optimal length.
    pub optimal_fraction: f64,
    /// Routes returned that failed the independent check (never used).
    pub rejected_routes: usize,
    /// Feasible tasks reported as having no route.
    pub false_infeasible: usize,
    /// The same statistics over the tasks that have a feasible route.
    pub feasible: SubsetSummary,
    /// The same statistics where the constraint binds.
    pub binding: SubsetSummary,
}

/// The whole evaluation.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Report {
    /// Tasks evaluated.
    pub tasks: usize,
    /// Tasks with a feasible route.
    pub feasible_tasks: usize,
    /// Tasks without one (counted apart from SPL).
    pub infeasible_tasks: usize,
    /// Share of feasible tasks where the constraint binds.
    pub binding_share: f64,
    /// Mean optimal length over feasible tasks.
    pub optimal_length_mean: f64,
    /// Safety threshold.
    pub threshold: f64,
    /// The FOCAL bound w of the search.
    pub focal_w: f64,
    /// One row per heuristic.
    pub results: Vec<HeuristicSummary>,
    /// Straight legs against the grid route, over the feasible tasks' optimal routes.
    pub straight_legs: StraightLegs,
}

/// Means over the feasible tasks of what straight legs save.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StraightLegs {
    /// Mean grid route length, metres.
    pub grid_m_mean: f64,
    /// Mean length flown in straight legs, metres.
    pub flown_m_mean: f64,
    /// Mean metres saved.
    pub metres_saved_mean: f64,
    /// Mean waypoints of the grid route.
    pub grid_waypoints_mean: f64,
    /// Mean waypoints with straight legs.
    pub straight_waypoints_mean: f64,
    /// Mean waypoints saved.
    pub waypoints_saved_mean: f64,
    /// Mean length of the shortest flights, metres (`eval --flight`).
    pub shortest_m_mean: Option<f64>,
    /// Mean waypoints of the shortest flights (`eval --flight`).
    pub shortest_waypoints_mean: Option<f64>,
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        0.0
    } else {
        s / n as f64
    }
}

fn subset(refs: &[Reference], runs: &[Run], keep: impl Fn(&Reference) -> bool) -> SubsetSummary {
    let idx: Vec<usize> = (0..refs.len()).filter(|&i| keep(&refs[i])).collect();
    let feasible: Vec<usize> = idx.iter().copied().filter(|&i| refs[i].optimal.is_some()).collect();
    let spl_term = |i: usize| match (runs[i].length, refs[i].optimal) {
        (Some(p), Some(l)) => l as f64 / p.max(l) as f64,
        _ => 0.0,
    };
    let optimal = |i: usize| (runs[i].length.is_some() && runs[i].length == refs[i].optimal) as u8 as f64;
    SubsetSummary {
        tasks: idx.len(),
        nodes_explored_mean: mean(idx.iter().map(|&i| runs[i].nodes_explored as f64)),
        search_ms_mean: mean(idx.iter().map(|&i| runs[i].search_ms)),
        heuristic_ms_mean: mean(idx.iter().map(|&i| runs[i].heuristic_ms)),
        spl: mean(feasible.iter().map(|&i| spl_term(i))),
        optimal_fraction: mean(feasible.iter().map(|&i| optimal(i))),
    }
}

impl Report {
    pub(super) fn build(
        cfg: &EvalConfig,
        guarantees: &[String],
        models: &[std::collections::BTreeSet<String>],
        refs: &[Reference],
        runs: &[Vec<Run>],
    ) -> Report {
        let feasible = refs.iter().filter(|r| r.optimal.is_some()).count();
        let binding = refs.iter().filter(|r| r.binding()).count();
        let results = cfg
            .heuristics
            .iter()
            .zip(runs)
            .zip(guarantees)
            .zip(models)
            .map(|(((name, runs), guarantee), models)| {
                let all = subset(refs, runs, |_| true);
                HeuristicSummary {
                    heuristic: name.clone(),
                    search: cfg.algorithm.name().into(),
                    guarantee: guarantee.clone(),
                    models: models.iter().cloned().collect(),
                    solved: runs.iter().filter(|r| r.length.is_some()).count(),
                    nodes_explored_mean: all.nodes_explored_mean,
                    search_ms_mean: all.search_ms_mean,
                    heuristic_ms_mean: all.heuristic_ms_mean,
                    spl: all.spl,
                    optimal_fraction: all.optimal_fraction,
                    rejected_routes: runs.iter().filter(|r| r.rejected).count(),
                    false_infeasible: refs
                        .iter()
                        .zip(runs)
                        .filter(|(f, r)| f.optimal.is_some() && r.length.is_none() && !r.rejected)
                        .count(),
                    feasible: subset(refs, runs, |r| r.optimal.is_some()),
                    binding: subset(refs, runs, Reference::binding),
                }
            })
            .collect();
        Report {
            tasks: refs.len(),
            feasible_tasks: feasible,
            infeasible_tasks: refs.len() - feasible,
            binding_share: if feasible == 0 { 0.0 } else { binding as f64 / feasible as f64 },
            optimal_length_mean: mean(refs.iter().filter_map(|r| r.optimal).map(|l| l as f64)),
            threshold: cfg.options.threshold.get(),
            focal_w: cfg.options.focal_w,
            results,
            straight_legs: {
                let legs: Vec<_> = refs.iter().filter_map(|r| r.legs).collect();
                let m = |f: &dyn Fn(&super::LegSaving) -> f64| mean(legs.iter().map(f));
                StraightLegs {
                    grid_m_mean: m(&|l| l.grid_m),
                    flown_m_mean: m(&|l| l.flown_m),
                    metres_saved_mean: m(&|l| l.grid_m - l.flown_m),
                    grid_waypoints_mean: m(&|l| l.grid_waypoints as f64),
                    straight_waypoints_mean: m(&|l| l.straight_waypoints as f64),
                    waypoints_saved_mean: m(&|l| l.grid_waypoints as f64 - l.straight_waypoints as f64),
                    shortest_m_mean: legs
                        .iter()
                        .all(|l| l.shortest_m.is_some())
                        .then(|| m(&|l| l.shortest_m.unwrap_or(0.0))),
                    shortest_waypoints_mean: legs
                        .iter()
                        .all(|l| l.shortest_waypoints.is_some())
                        .then(|| m(&|l| l.shortest_waypoints.unwrap_or(0) as f64)),
                }
            },
        }
    }
}

/// The report as a table like the paper's Table I.
pub fn format_table(r: &Report) -> String {
    let mut s = format!(
        "{} tasks: {} feasible ({} infeasible, counted apart), mean optimal length {:.2}; the constraint binds on {:.1}% of feasible tasks\n\n",
        r.tasks,
        r.feasible_tasks,
        r.infeasible_tasks,
        r.optimal_length_mean,
        100.0 * r.binding_share
    );
    // The heuristic column fits the longest name.
    let w = r.results.iter().map(|h| h.heuristic.len()).max().unwrap_or(0).max(11);
    let header = format!(
        "{:<w$} {:<10} {:>7} {:>15} {:>11} {:>13} {:>8} {:>8} {:>9}\n",
        "heuristic", "search", "solved", "nodes explored", "search ms", "heuristic ms", "SPL", "optimal", "rejected"
    );
    s.push_str(&format!("All tasks (FOCAL bound w = {})\n", r.focal_w));
    s.push_str(&header);
    for h in &r.results {
        s.push_str(&format!(
            "{:<w$} {:<10} {:>7} {:>15.2} {:>11.4} {:>13.4} {:>7.2}% {:>7.1}% {:>9}\n",
            h.heuristic,
            h.search,
            h.solved,
            h.nodes_explored_mean,
            h.search_ms_mean,
            h.heuristic_ms_mean,
            100.0 * h.spl,
            100.0 * h.optimal_fraction,
            h.rejected_routes
        ));
    }
    s.push_str("\nGuarantee on route length:");
    for h in &r.results {
        s.push_str(&format!(" {}: {};", h.heuristic, h.guarantee));
    }
    s.push('\n');
    for h in r.results.iter().filter(|h| !h.models.is_empty()) {
        s.push_str(&format!("Models {} ran: {}\n", h.heuristic, h.models.join(", ")));
    }
    type Pick = fn(&HeuristicSummary) -> &SubsetSummary;
    let sections: [(&str, Pick); 2] =
        [("Tasks with a feasible route", |h| &h.feasible), ("Tasks where the constraint binds", |h| &h.binding)];
    for (title, pick) in sections {
        let n = r.results.first().map_or(0, |h| pick(h).tasks);
        s.push_str(&format!("\n{title} ({n})\n"));
        s.push_str(&format!(
            "{:<w$} {:<10} {:>15} {:>11} {:>13} {:>8} {:>8}\n",
            "heuristic", "search", "nodes explored", "search ms", "heuristic ms", "SPL", "optimal"
        ));
        for h in &r.results {
            let b = pick(h);
            s.push_str(&format!(
                "{:<w$} {:<10} {:>15.2} {:>11.4} {:>13.4} {:>7.2}% {:>7.1}%\n",
                h.heuristic,
                h.search,
                b.nodes_explored_mean,
                b.search_ms_mean,
                b.heuristic_ms_mean,
                100.0 * b.spl,
                100.0 * b.optimal_fraction
            ));
        }
    }
    let l = &r.straight_legs;
    if l.grid_m_mean > 0.0 {
        s.push_str(&format!(
            "\nStraight legs on the optimal routes (feasible tasks): {:.1} m flown instead of {:.1} m ({:.1} m, {:.1}% saved), \
             {:.2} waypoints instead of {:.2} ({:.2} saved)\n",
            l.flown_m_mean,
            l.grid_m_mean,
            l.metres_saved_mean,
            100.0 * l.metres_saved_mean / l.grid_m_mean,
            l.straight_waypoints_mean,
            l.grid_waypoints_mean,
            l.waypoints_saved_mean
        ));
        if let (Some(m), Some(w)) = (l.shortest_m_mean, l.shortest_waypoints_mean) {
            s.push_str(&format!(
                "Shortest flights (--legs shortest): {m:.1} m flown, {:.1} m ({:.1}%) less than straight legs, {w:.2} waypoints\n",
                l.flown_m_mean - m,
                100.0 * (l.flown_m_mean - m) / l.flown_m_mean,
            ));
        }
    }
    s
}
