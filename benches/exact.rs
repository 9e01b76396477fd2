//! riskplan's exact search on the shared instances of the fastest C++ exact
//! solvers (`../shared/bench/exact/`, or `$RISKPLAN_BENCH_EXACT`): each
//! task timed in-process on one reused solver, set-up included (as the
//! peers time their backward searches), the median of repeated runs; per
//! size the median and mean over tasks, beside WC-A*'s and WC-EBBA*'s
//! recorded times, and their ratio, for all tasks and the binding subset.
//! Every answer is checked against the recorded optimum.
//!
//! `cargo bench --bench exact` (or `make bench`).

use riskplan::eval::tasks::read_task_files;
use riskplan::grid::LoadOptions;
use riskplan::heuristic::ExactDistance;
use riskplan::search::{Algorithm, SearchOptions, Solver};
use std::path::PathBuf;
use std::time::Instant;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

struct Row {
    ours: Vec<f64>,
    wca: Vec<f64>,
    ebba: Vec<f64>,
}

fn main() {
    let dir = std::env::var_os("RISKPLAN_BENCH_EXACT")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/bench/exact"));
    if !dir.is_dir() {
        eprintln!("no instances at {} (set RISKPLAN_BENCH_EXACT); nothing to bench", dir.display());
        return;
    }
    let repeats: usize = std::env::var("RISKPLAN_BENCH_REPEATS").ok().and_then(|v| v.parse().ok()).unwrap_or(21);
    println!("riskplan exact ASD A* on {} ({repeats} runs per task, median), microseconds per task", dir.display());
    println!(
        "{:>5} {:>6} | {:>9} {:>9} | {:>9} {:>9} | {:>9} {:>9} | {:>7} {:>7}",
        "size", "tasks", "ours med", "ours mean", "WC-A* med", "mean", "EBBA* med", "mean", "med/WCA", "mean/WCA"
    );
    let mut binding_lines = Vec::new();
    for size in [16, 32, 64, 128, 256, 1024, 4096] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                name.starts_with(&format!("thirds{size}-")) && name.ends_with(".tasks.jsonl")
            })
            .collect();
        if files.is_empty() {
            continue;
        }
        files.sort();
        let set = read_task_files(&files, &LoadOptions::default()).expect("the shared instances load");
        let mut solver = Solver::new();
        let mut h = ExactDistance::default();
        let opts = SearchOptions::default();
        let (mut all, mut bind) =
            (Row { ours: vec![], wca: vec![], ebba: vec![] }, Row { ours: vec![], wca: vec![], ebba: vec![] });
        for (task, line) in set.tasks.iter().zip(&set.lines) {
            let grid = &set.maps[task.map].grid;
            let mut times = Vec::with_capacity(repeats);
            let mut length = None;
            for _ in 0..repeats {
                let t0 = Instant::now();
                let res = solver.solve(grid, task.start, task.goal, &mut h, Algorithm::Asd, &opts).unwrap();
                times.push(t0.elapsed().as_secs_f64() * 1e6);
                length = res.route.map(|r| r.length());
            }
            let want = line["optimal_length"].as_u64().map(|l| l as usize);
            assert_eq!(length, want, "{}: task {line}", set.maps[task.map].source);
            let us = median(&mut times);
            for row in std::iter::once(&mut all).chain(line["binding"].as_bool().unwrap_or(false).then_some(&mut bind))
            {
                row.ours.push(us);
                row.wca.push(line["wca_us"].as_f64().unwrap_or(f64::NAN));
                row.ebba.push(line["wcebba_us"].as_f64().unwrap_or(f64::NAN));
            }
        }
        let line = |r: &mut Row| {
            let (om, oa, wm, wa) = (median(&mut r.ours), mean(&r.ours), median(&mut r.wca), mean(&r.wca));
            let (em, ea) = (median(&mut r.ebba), mean(&r.ebba));
            format!(
                "{:>5} {:>6} | {:>9.2} {:>9.2} | {:>9.2} {:>9.2} | {:>9.2} {:>9.2} | {:>7.3} {:>7.3}",
                size,
                r.ours.len(),
                om,
                oa,
                wm,
                wa,
                em,
                ea,
                om / wm,
                oa / wa
            )
        };
        println!("{}", line(&mut all));
        if !bind.ours.is_empty() {
            binding_lines.push(line(&mut bind));
        }
    }
    println!("binding subset (the optimum is longer than the shortest route ignoring risk):");
    for l in binding_lines {
        println!("{l}");
    }
    generated(repeats);
}

/// Maps the shared set lacks: thirds at 4096 x 4096, and maps where the
/// constraint binds more often (low risk U(0, 0.05)), with tasks sampled
/// as the shared ones are (free cells 30 to 80 moves apart by Manhattan
/// distance, 8 to 30 on the U(0, 0.05) maps, where longer tasks are
/// nearly all infeasible; feasible ones only). No peer times: riskplan's alone, each answer
/// checked by the independent checker and against a search without the
/// set-up shortcut and risk bound.
fn generated(repeats: usize) {
    use riskplan::check::check_route;
    use riskplan::mapgen::{random_map, RandomParams};
    use riskplan::rng::Rng;
    println!("generated maps: riskplan alone, microseconds per task");
    println!(
        "{:>24} {:>6} {:>8} | {:>9} {:>9} | {:>9} {:>9}",
        "map", "tasks", "binding", "med", "mean", "bind med", "bind mean"
    );
    let sizes: Vec<(usize, f64)> = match std::env::var("RISKPLAN_BENCH_GENERATED").ok().as_deref() {
        Some("none") => return,
        _ => vec![(64, 0.05), (256, 0.05), (1024, 0.05), (1024, 0.01), (4096, 0.01), (4096, 0.05)],
    };
    for (size, low_max) in sizes {
        let grid = random_map(&RandomParams { size, low_max, ..RandomParams::default() }, 2026 + size as u64);
        let mut rng = Rng::new(size as u64);
        // At U(0, 0.05) a feasible route holds only a few risky cells: shorter tasks.
        let span = if low_max > 0.02 { 8..=30 } else { 30..=80 };
        let mut solver = Solver::new();
        let mut h = ExactDistance::default();
        let opts = SearchOptions::default();
        let plain = SearchOptions { shortcut: false, risk_bound: false, ..SearchOptions::default() };
        let (mut all, mut bind) = (Vec::new(), Vec::new());
        let mut tries = 0;
        while all.len() < 30 && tries < 100_000 {
            tries += 1;
            // A start anywhere, a goal within 80 cells of it.
            let s = rng.below(grid.len() as u64) as usize;
            let a = grid.cell(s);
            let (dx, dy) = (rng.below(161) as i64 - 80, rng.below(161) as i64 - 80);
            let (x, y) = (a.x as i64 + dx, a.y as i64 + dy);
            if x < 0 || y < 0 || x >= size as i64 || y >= size as i64 {
                continue;
            }
            let t = y as usize * size + x as usize;
            let b = grid.cell(t);
            let d = a.x.abs_diff(b.x) + a.y.abs_diff(b.y);
            if grid.is_blocked(s) || grid.is_blocked(t) || !span.contains(&d) {
                continue;
            }
            let Some(route) = solver.solve(&grid, s, t, &mut h, Algorithm::Asd, &opts).unwrap().route else { continue };
            let cells = route.to_cells(&grid);
            assert!(check_route(&grid, &cells, a, b, 0.9).ok());
            let slow = solver.solve(&grid, s, t, &mut h, Algorithm::Asd, &plain).unwrap().route.map(|r| r.length());
            assert_eq!(slow, Some(route.length()), "{size}: the set-up changed the optimum");
            let mut dt = riskplan::heuristic::DistanceTable::default();
            dt.start(&riskplan::heuristic::Query {
                grid: &grid,
                start: s,
                goal: t,
                budget: f64::INFINITY,
                upper: f64::INFINITY,
                upper_risk: f64::INFINITY,
            });
            let binding = route.length() > dt.distance(&grid, s) as usize;
            let mut times = Vec::with_capacity(repeats);
            for _ in 0..repeats {
                let t0 = Instant::now();
                let _ = solver.solve(&grid, s, t, &mut h, Algorithm::Asd, &opts).unwrap();
                times.push(t0.elapsed().as_secs_f64() * 1e6);
            }
            let us = median(&mut times);
            all.push(us);
            if binding {
                bind.push(us);
            }
        }
        let name = format!("thirds{size} U(0, {low_max})");
        if all.is_empty() {
            println!("{name:>24}: no feasible task found");
            continue;
        }
        let (bm, ba) = if bind.is_empty() { (f64::NAN, f64::NAN) } else { (median(&mut bind.clone()), mean(&bind)) };
        println!(
            "{:>24} {:>6} {:>8} | {:>9.2} {:>9.2} | {:>9.2} {:>9.2}",
            name,
            all.len(),
            bind.len(),
            median(&mut all.clone()),
            mean(&all),
            bm,
            ba
        );
    }
}
