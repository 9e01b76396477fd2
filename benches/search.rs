//! Search benchmarks: exact ASD A* per task (heuristic and risk-bound
//! set-up included, as exact constrained solvers are timed), on random
//! thirds maps (low-risk U(0, 0.01)) at 16, 32 and 64, on city maps, the
//! authors' search with Manhattan, and one 1024 x 1024 map.
//!
//! Prints a table of per-task median and mean (each task timed as the mean
//! of repeated runs), then runs criterion groups over the same task sets.
//! `cargo bench --bench search` (or `make bench`).

use criterion::{black_box, Criterion};
use riskplan::eval::{sample_tasks, Task};
use riskplan::grid::{GeoRef, RiskMap};
use riskplan::heuristic::Heuristic;
use riskplan::mapgen::{city_map, map_seed, random_map, CityParams, RandomParams};
use riskplan::search::by_name;
use riskplan::search::{Algorithm, SearchOptions, Solver};
use std::time::{Duration, Instant};

fn random_maps(size: usize, count: usize, seed: u64) -> Vec<RiskMap> {
    let p = RandomParams { size, ..RandomParams::default() };
    (0..count)
        .map(|i| RiskMap::new(random_map(&p, map_seed(seed, i as u64)), GeoRef::default(), 30.0, "bench"))
        .collect()
}

fn city_maps(count: usize, seed: u64) -> Vec<RiskMap> {
    (0..count)
        .map(|i| {
            let m = city_map(&CityParams::default(), map_seed(seed, i as u64));
            RiskMap::new(m.grid, GeoRef::default(), 30.0, "bench")
        })
        .collect()
}

struct Case {
    name: String,
    maps: Vec<RiskMap>,
    tasks: Vec<Task>,
    heuristic: &'static str,
    algorithm: Algorithm,
}

fn run_task(solver: &mut Solver, case: &Case, h: &mut dyn Heuristic, t: &Task) -> Option<usize> {
    let opts = SearchOptions::default();
    let res = solver.solve(&case.maps[t.map].grid, t.start, t.goal, h, case.algorithm, &opts).unwrap();
    res.route.map(|r| r.length())
}

/// Per-task mean over `reps` runs; returns (all tasks, feasible tasks) in microseconds.
fn per_task_times(case: &Case, reps: usize) -> (Vec<f64>, Vec<f64>) {
    let mut h = by_name(case.heuristic).unwrap();
    let mut solver = Solver::new();
    let (mut all, mut feasible) = (Vec::new(), Vec::new());
    for t in &case.tasks {
        let found = run_task(&mut solver, case, h.as_mut(), t).is_some();
        let t0 = Instant::now();
        for _ in 0..reps {
            black_box(run_task(&mut solver, case, h.as_mut(), t));
        }
        let us = t0.elapsed().as_secs_f64() * 1e6 / reps as f64;
        all.push(us);
        if found {
            feasible.push(us);
        }
    }
    (all, feasible)
}

fn median_mean(xs: &mut [f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (0.0, 0.0);
    }
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    let med = if n % 2 == 1 { xs[n / 2] } else { (xs[n / 2 - 1] + xs[n / 2]) / 2.0 };
    (med, xs.iter().sum::<f64>() / n as f64)
}

fn main() {
    let mut cases = Vec::new();
    for (size, reps) in [(16usize, 200usize), (32, 100), (64, 40)] {
        let maps = random_maps(size, 30, 7000 + size as u64);
        let tasks = sample_tasks(&maps, 300, 11, 0).unwrap();
        for (heuristic, algorithm) in [("exact", Algorithm::Asd), ("manhattan", Algorithm::Asd)] {
            cases.push((
                Case {
                    name: format!("random{size}/{heuristic}/{}", algorithm.name()),
                    maps: maps.clone(),
                    tasks: tasks.clone(),
                    heuristic,
                    algorithm,
                },
                reps,
            ));
        }
        if size <= 32 {
            cases.push((
                Case {
                    name: format!("random{size}/manhattan/asd-paper"),
                    maps: maps.clone(),
                    tasks: tasks.clone(),
                    heuristic: "manhattan",
                    algorithm: Algorithm::AsdPaper,
                },
                reps / 10,
            ));
        }
    }
    let cmaps = city_maps(30, 7116);
    let ctasks = sample_tasks(&cmaps, 300, 11, 0).unwrap();
    for (heuristic, algorithm) in
        [("exact", Algorithm::Asd), ("manhattan", Algorithm::Asd), ("manhattan", Algorithm::AsdPaper)]
    {
        cases.push((
            Case {
                name: format!("city16/{heuristic}/{}", algorithm.name()),
                maps: cmaps.clone(),
                tasks: ctasks.clone(),
                heuristic,
                algorithm,
            },
            50,
        ));
    }

    println!("\nPer-task time in microseconds (set-up + search; each task timed as the mean of repeated runs)");
    println!(
        "{:<28} {:>6} {:>10} {:>10} {:>9} {:>12} {:>12}",
        "case", "tasks", "median", "mean", "feasible", "feas. median", "feas. mean"
    );
    for (case, reps) in &cases {
        let (mut all, mut feas) = per_task_times(case, *reps);
        let (m, a) = median_mean(&mut all);
        let (fm, fa) = median_mean(&mut feas);
        println!(
            "{:<28} {:>6} {:>10.2} {:>10.2} {:>9} {:>12.2} {:>12.2}",
            case.name,
            all.len(),
            m,
            a,
            feas.len(),
            fm,
            fa
        );
    }

    // 1024 x 1024 maps: the default recipe (most long tasks infeasible) and
    // low-max 0.001, where long routes are feasible and the constraint binds.
    for (low_max, min_manhattan) in [(0.01, 200), (0.01, 20), (0.001, 500)] {
        let p = RandomParams { size: 1024, low_max, ..RandomParams::default() };
        let big = vec![RiskMap::new(random_map(&p, 1024), GeoRef::default(), 30.0, "bench")];
        let big_tasks = sample_tasks(&big, 20, 5, min_manhattan).unwrap();
        let mut h = by_name("exact").unwrap();
        let mut solver = Solver::new();
        let (mut worst, mut total, mut feasible, mut binding, mut labels) =
            (Duration::ZERO, Duration::ZERO, 0, 0, 0u64);
        for t in &big_tasks {
            let t0 = Instant::now();
            let opts = SearchOptions::default();
            let res = solver.solve(&big[0].grid, t.start, t.goal, h.as_mut(), Algorithm::Asd, &opts).unwrap();
            let dt = t0.elapsed();
            worst = worst.max(dt);
            total += dt;
            feasible += res.route.is_some() as usize;
            binding += (res.stats.nodes_explored > 0) as usize;
            labels = labels.max(res.stats.nodes_generated);
        }
        println!(
            "random1024 low-max {low_max}, Manhattan >= {min_manhattan}: {} tasks, {feasible} feasible, {binding} searched \
             past set-up, mean {:.1} ms, worst {:.1} ms, most labels created {labels}",
            big_tasks.len(),
            total.as_secs_f64() * 1e3 / big_tasks.len() as f64,
            worst.as_secs_f64() * 1e3,
        );
    }

    let mut c = Criterion::default().configure_from_args().warm_up_time(Duration::from_millis(500));
    for (case, _) in &cases {
        if case.algorithm == Algorithm::AsdPaper {
            continue;
        }
        let mut h = by_name(case.heuristic).unwrap();
        let mut solver = Solver::new();
        c.bench_function(&format!("{} (all {} tasks)", case.name, case.tasks.len()), |b| {
            b.iter(|| {
                for t in &case.tasks {
                    black_box(run_task(&mut solver, case, h.as_mut(), t));
                }
            })
        });
    }
    c.final_summary();
}
