//! Expert datasets for the transformer heuristics (the paper's section III),
//! solved exactly, written as `.npz`. The layout is in `models/README.md`.
//!
//! - Riskmap2.0: for each (map, goal, start) with a feasible route, a class
//!   per cell: its Manhattan distance to the goal, plus `penalty` when the
//!   cell is off the optimal route found, and a reserved class for blocked
//!   cells.
//! - Riskmap-state: for each (map, goal) and labels (x, y, safety) with
//!   safety drawn in [epsilon, 1], the exact constrained cost-to-go from the
//!   label (the shortest route from the cell whose safety product is at
//!   least epsilon / safety), or -1 when there is none; and the label's
//!   Lagrangian bound, the known part of that cost the model corrects.
//!
//! Maps come from seeds derived from (seed, split, index), so training,
//! validation and test maps never share a seed. Work is spread over
//! threads by map, and each map's tasks come from its own generator, so the
//! bytes depend on the seed only, never on the number of threads.

pub mod npz;

use crate::grid::RiskGrid;
use crate::heuristic::learned::state_bound;
use crate::heuristic::{ExactDistance, LabelRef, Query};
use crate::mapgen::{city_map, random_map, CityParams, RandomParams};
use crate::rng::{derive_seed, Rng};
use crate::search::{Algorithm, SearchOptions, Solver, Threshold};
use npz::{le_bytes, Array, Dtype};

/// Which part of the data a map belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// Training maps.
    Train,
    /// Validation maps.
    Val,
    /// Test maps.
    Test,
}

impl Split {
    /// Parses `train`, `val` or `test`.
    pub fn from_name(s: &str) -> Option<Split> {
        match s {
            "train" => Some(Split::Train),
            "val" => Some(Split::Val),
            "test" => Some(Split::Test),
            _ => None,
        }
    }
}

/// The seed of map `index` of `split` in a dataset seeded by `seed`.
pub fn dataset_map_seed(seed: u64, split: Split, index: u64) -> u64 {
    let salt = 0xDA7A_5E70 + split as u64;
    derive_seed(derive_seed(seed, salt), index)
}

/// Where the maps come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MapSource {
    /// The paper's random maps.
    Random(RandomParams),
    /// City wind-risk maps.
    City(CityParams),
}

impl MapSource {
    fn make(&self, seed: u64) -> RiskGrid {
        match self {
            MapSource::Random(p) => random_map(p, seed),
            MapSource::City(p) => city_map(p, seed).grid,
        }
    }

    fn size(&self) -> usize {
        match self {
            MapSource::Random(p) => p.size,
            MapSource::City(p) => p.size,
        }
    }
}

/// Runs `work(i)` for every map index on `threads` threads; results in index order.
fn par_maps<T: Send>(n: usize, threads: usize, tick: &(dyn Fn() + Sync), work: &(dyn Fn(usize) -> T + Sync)) -> Vec<T> {
    let threads = threads.max(1).min(n.max(1));
    let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                s.spawn(move || {
                    (t..n)
                        .step_by(threads)
                        .map(|i| {
                            let r = work(i);
                            tick();
                            (i, r)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for (i, r) in h.join().expect("dataset worker panicked") {
                out[i] = Some(r);
            }
        }
    });
    out.into_iter().map(|r| r.expect("every map done")).collect()
}

fn free_cells(g: &RiskGrid) -> Vec<usize> {
    (0..g.len()).filter(|&i| !g.is_blocked(i)).collect()
}

/// Riskmap2.0 recipe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Riskmap2Params {
    /// Map recipe (and size).
    pub source: MapSource,
    /// Number of maps.
    pub maps: usize,
    /// Tasks per map.
    pub tasks_per_map: usize,
    /// Dataset seed.
    pub seed: u64,
    /// Split.
    pub split: Split,
    /// Added to the Manhattan distance of cells off the optimal route.
    pub penalty: u32,
    /// Safety threshold.
    pub threshold: Threshold,
}

/// A Riskmap2.0 dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Riskmap2Data {
    /// Side length.
    pub size: usize,
    /// Maps, `[maps, size, size]`.
    pub maps: Vec<f32>,
    /// Per entry: the map.
    pub map_index: Vec<i32>,
    /// Per entry: start token `y * size + x`.
    pub start: Vec<i64>,
    /// Per entry: goal token.
    pub goal: Vec<i64>,
    /// Per entry: a class per cell, `[entries, size * size]`.
    pub labels: Vec<u8>,
    /// Per entry: optimal route length.
    pub length: Vec<i32>,
    /// Number of classes (the last is "blocked").
    pub num_classes: u32,
    /// The penalty used.
    pub penalty: u32,
}

pub use crate::heuristic::labels::{riskmap2_classes, riskmap2_labels};

/// Generates a Riskmap2.0 dataset.
pub fn riskmap2(p: &Riskmap2Params, threads: usize, tick: &(dyn Fn() + Sync)) -> Riskmap2Data {
    let n = p.source.size();
    let num_classes = riskmap2_classes(n, p.penalty);
    let blocked = (num_classes - 1) as u8;
    let per_map = par_maps(p.maps, threads, tick, &|i| {
        let seed = dataset_map_seed(p.seed, p.split, i as u64);
        let g = p.source.make(seed);
        let free = free_cells(&g);
        let mut rng = Rng::new(seed ^ 0x7A5C);
        let mut solver = Solver::new();
        let mut h = ExactDistance::default();
        let opts = SearchOptions { threshold: p.threshold, ..SearchOptions::default() };
        let mut tasks = Vec::new();
        if free.len() >= 2 {
            for _ in 0..p.tasks_per_map {
                for _ in 0..50 {
                    let goal = free[rng.below(free.len() as u64) as usize];
                    let start = free[rng.below(free.len() as u64) as usize];
                    if start == goal {
                        continue;
                    }
                    let res = solver.solve(&g, start, goal, &mut h, Algorithm::Asd, &opts).expect("valid threshold");
                    if let Some(route) = res.route {
                        tasks.push((
                            start,
                            goal,
                            route.length(),
                            riskmap2_labels(&g, goal, &route.cells, p.penalty, blocked),
                        ));
                        break;
                    }
                }
            }
        }
        (g, tasks)
    });
    let mut d = Riskmap2Data {
        size: n,
        maps: Vec::with_capacity(p.maps * n * n),
        map_index: Vec::new(),
        start: Vec::new(),
        goal: Vec::new(),
        labels: Vec::new(),
        length: Vec::new(),
        num_classes,
        penalty: p.penalty,
    };
    for (mi, (g, tasks)) in per_map.into_iter().enumerate() {
        d.maps.extend(g.risks().iter().map(|&r| r as f32));
        for (s, t, len, labels) in tasks {
            d.map_index.push(mi as i32);
            d.start.push(s as i64);
            d.goal.push(t as i64);
            d.length.push(len as i32);
            d.labels.extend(labels);
        }
    }
    d
}

impl Riskmap2Data {
    /// Writes the dataset as `.npz`.
    pub fn write(&self, out: impl std::io::Write) -> std::io::Result<()> {
        let (n, e, m) = (self.size, self.start.len(), self.maps.len() / (self.size * self.size));
        let meta = [n as i64, self.num_classes as i64, self.num_classes as i64 - 1, self.penalty as i64];
        let (maps, mi, st, go, len, me) = (
            le_bytes(&self.maps, f32::to_le_bytes),
            le_bytes(&self.map_index, i32::to_le_bytes),
            le_bytes(&self.start, i64::to_le_bytes),
            le_bytes(&self.goal, i64::to_le_bytes),
            le_bytes(&self.length, i32::to_le_bytes),
            le_bytes(&meta, i64::to_le_bytes),
        );
        npz::write_npz(
            out,
            &[
                Array { name: "maps", dtype: Dtype::F32, shape: vec![m, n, n], bytes: &maps },
                Array { name: "map_index", dtype: Dtype::I32, shape: vec![e], bytes: &mi },
                Array { name: "start", dtype: Dtype::I64, shape: vec![e], bytes: &st },
                Array { name: "goal", dtype: Dtype::I64, shape: vec![e], bytes: &go },
                Array { name: "labels", dtype: Dtype::U8, shape: vec![e, n * n], bytes: &self.labels },
                Array { name: "length", dtype: Dtype::I32, shape: vec![e], bytes: &len },
                Array { name: "meta", dtype: Dtype::I64, shape: vec![4], bytes: &me },
            ],
        )
    }
}

/// Riskmap-state recipe.
#[derive(Debug, Clone, PartialEq)]
pub struct StateParams {
    /// Map recipes, one per size.
    pub sources: Vec<MapSource>,
    /// Maps per size.
    pub maps_per_size: usize,
    /// Labels per map (one goal per map).
    pub labels_per_map: usize,
    /// Dataset seed.
    pub seed: u64,
    /// Split.
    pub split: Split,
    /// Safety threshold epsilon.
    pub threshold: Threshold,
}

/// A Riskmap-state dataset; maps are padded with blocked cells to `pad`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateData {
    /// Padded side.
    pub pad: usize,
    /// Maps, `[maps, pad, pad]`, padding = 1 (blocked).
    pub maps: Vec<f32>,
    /// Per map: its real side.
    pub map_size: Vec<i32>,
    /// Per entry: the map.
    pub map_index: Vec<i32>,
    /// Per entry: label cell x, y and safety.
    pub x: Vec<i32>,
    /// Label y.
    pub y: Vec<i32>,
    /// Label safety in [epsilon, 1].
    pub safety: Vec<f32>,
    /// Goal x.
    pub goal_x: Vec<i32>,
    /// Goal y.
    pub goal_y: Vec<i32>,
    /// Exact constrained cost-to-go, or -1.
    pub target: Vec<f32>,
    /// The label's Lagrangian bound, the known part of its cost that the
    /// model corrects ([`crate::heuristic::learned::state_bound`]), or -1
    /// where the goal cannot be reached at all.
    pub bound: Vec<f32>,
}

/// Generates a Riskmap-state dataset.
pub fn state(p: &StateParams, threads: usize, tick: &(dyn Fn() + Sync)) -> StateData {
    let pad = p.sources.iter().map(MapSource::size).max().unwrap_or(1);
    let total = p.sources.len() * p.maps_per_size;
    let per_map = par_maps(total, threads, tick, &|i| {
        let source = p.sources[i / p.maps_per_size];
        let seed = dataset_map_seed(p.seed ^ source.size() as u64, p.split, (i % p.maps_per_size) as u64);
        let g = source.make(seed);
        let free = free_cells(&g);
        let mut rng = Rng::new(seed ^ 0x57A7E);
        let mut solver = Solver::new();
        let mut h = ExactDistance::default();
        let mut bound = state_bound();
        let mut rows = Vec::new();
        if free.len() >= 2 {
            let goal = free[rng.below(free.len() as u64) as usize];
            let q = Query {
                grid: &g,
                start: goal,
                goal,
                budget: -p.threshold.get().ln(),
                upper: f64::INFINITY,
                upper_risk: f64::INFINITY,
            };
            bound.prepare(&q).expect("the bound needs no model");
            let mut b = Vec::with_capacity(1);
            for _ in 0..p.labels_per_map {
                let cell = free[rng.below(free.len() as u64) as usize];
                let s = rng.uniform(p.threshold.get(), 1.0);
                let opts = SearchOptions { threshold: p.threshold.after(s), ..SearchOptions::default() };
                let res = solver.solve(&g, cell, goal, &mut h, Algorithm::Asd, &opts).expect("valid threshold");
                let target = res.route.map_or(-1.0, |r| r.length() as f32);
                b.clear();
                let label = LabelRef { cell, g: 0, risk: -s.ln() };
                bound.estimate(&q, &[label], &mut b).expect("the bound needs no model");
                let lb = if b[0].is_finite() { b[0] as f32 } else { -1.0 };
                rows.push((cell, s as f32, goal, target, lb));
            }
        }
        (g, rows)
    });
    let mut d = StateData {
        pad,
        maps: Vec::with_capacity(total * pad * pad),
        map_size: Vec::new(),
        map_index: Vec::new(),
        x: Vec::new(),
        y: Vec::new(),
        safety: Vec::new(),
        goal_x: Vec::new(),
        goal_y: Vec::new(),
        target: Vec::new(),
        bound: Vec::new(),
    };
    for (mi, (g, rows)) in per_map.into_iter().enumerate() {
        let w = g.width();
        for y in 0..pad {
            for x in 0..pad {
                d.maps.push(if x < w && y < g.height() { g.risk(y * w + x) as f32 } else { 1.0 });
            }
        }
        d.map_size.push(w as i32);
        for (cell, s, goal, target, lb) in rows {
            d.map_index.push(mi as i32);
            d.x.push((cell % w) as i32);
            d.y.push((cell / w) as i32);
            d.safety.push(s);
            d.goal_x.push((goal % w) as i32);
            d.goal_y.push((goal / w) as i32);
            d.target.push(target);
            d.bound.push(lb);
        }
    }
    d
}

impl StateData {
    /// Writes the dataset as `.npz`.
    pub fn write(&self, out: impl std::io::Write) -> std::io::Result<()> {
        let (pad, e, m) = (self.pad, self.x.len(), self.map_size.len());
        let i32s = |v: &Vec<i32>| le_bytes(v, i32::to_le_bytes);
        let f32s = |v: &Vec<f32>| le_bytes(v, f32::to_le_bytes);
        let (maps, ms, mi, x, y, s, gx, gy, t, b) = (
            f32s(&self.maps),
            i32s(&self.map_size),
            i32s(&self.map_index),
            i32s(&self.x),
            i32s(&self.y),
            f32s(&self.safety),
            i32s(&self.goal_x),
            i32s(&self.goal_y),
            f32s(&self.target),
            f32s(&self.bound),
        );
        let arr = |name, dtype, shape, bytes| Array { name, dtype, shape, bytes };
        npz::write_npz(
            out,
            &[
                arr("maps", Dtype::F32, vec![m, pad, pad], &maps),
                arr("map_size", Dtype::I32, vec![m], &ms),
                arr("map_index", Dtype::I32, vec![e], &mi),
                arr("x", Dtype::I32, vec![e], &x),
                arr("y", Dtype::I32, vec![e], &y),
                arr("safety", Dtype::F32, vec![e], &s),
                arr("goal_x", Dtype::I32, vec![e], &gx),
                arr("goal_y", Dtype::I32, vec![e], &gy),
                arr("target", Dtype::F32, vec![e], &t),
                arr("bound", Dtype::F32, vec![e], &b),
            ],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_follow_the_recipe() {
        // 3 x 2, blocked (1, 0); route (0, 0) -> (0, 1) -> (1, 1) -> (2, 1), goal (2, 1).
        let g = RiskGrid::new(3, 2, vec![0.0, 1.0, 0.0, 0.0, 0.0, 0.0], "t").unwrap();
        let l = riskmap2_labels(&g, 5, &[0, 3, 4, 5], 4, 9);
        assert_eq!(l, vec![3, 9, 1 + 4, 2, 1, 0]);
    }

    #[test]
    fn same_bytes_for_the_same_seed_whatever_the_threads() {
        let p = Riskmap2Params {
            source: MapSource::Random(RandomParams { size: 8, ..RandomParams::default() }),
            maps: 6,
            tasks_per_map: 5,
            seed: 3,
            split: Split::Train,
            penalty: 4,
            threshold: Threshold::default(),
        };
        let (a, b) = (riskmap2(&p, 1, &|| {}), riskmap2(&p, 3, &|| {}));
        assert_eq!(a, b);
        assert!(!a.start.is_empty());
        let v = riskmap2(&Riskmap2Params { split: Split::Val, ..p }, 2, &|| {});
        assert_ne!(a.maps, v.maps, "validation maps differ from training maps");
        let s = StateParams {
            sources: vec![p.source],
            maps_per_size: 3,
            labels_per_map: 10,
            seed: 1,
            split: Split::Train,
            threshold: Threshold::default(),
        };
        assert_eq!(state(&s, 1, &|| {}), state(&s, 2, &|| {}));
    }

    #[test]
    fn the_state_bound_never_exceeds_the_cost_it_bounds() {
        let s = StateParams {
            sources: vec![MapSource::Random(RandomParams { size: 16, low_max: 0.05, ..RandomParams::default() })],
            maps_per_size: 60,
            labels_per_map: 20,
            seed: 5,
            split: Split::Train,
            threshold: Threshold::default(),
        };
        let d = state(&s, 2, &|| {});
        let (mut tight, mut feasible) = (0, 0);
        for (&t, &b) in d.target.iter().zip(&d.bound) {
            if t >= 0.0 {
                feasible += 1;
                assert!((0.0..=t).contains(&b), "bound {b} above the cost {t}");
                tight += usize::from(b == t);
            } else {
                assert!(b == -1.0 || b >= 0.0, "{b}");
            }
        }
        assert!(feasible > 100 && tight > feasible / 2, "{tight} of {feasible} tight");
    }
}
