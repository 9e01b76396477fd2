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
}
