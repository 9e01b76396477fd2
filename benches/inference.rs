//! Transformer inference through ONNX Runtime (one intra-op thread): one
//! Riskmap2.0 query (map, start, goal -> the expected class value per cell,
//! `riskmap2`, and the most likely class, `riskmap2-argmax`) at 16, 24 and
//! 32, the city model, and Riskmap-state's two parts: the map encoding
//! (once per query) and one step for a batch of 4 labels (one expansion).
//! `cargo bench --bench inference` (needs `make setup` for the runtime).

use criterion::{black_box, Criterion};
use riskplan::heuristic::learned::{Riskmap2Model, StateModel, STATE_PAD};
use riskplan::heuristic::onnx::RuntimeSettings;
use riskplan::mapgen::{map_seed, random_map, RandomParams};
use std::path::Path;

fn main() {
    let mut c = Criterion::default().configure_from_args().sample_size(50);
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    for (stem, n) in [("riskmap2-16", 16), ("riskmap2-city16", 16), ("riskmap2-24", 24), ("riskmap2-32", 32)] {
        let mut m = Riskmap2Model::load(&RuntimeSettings::default(), &models.join(format!("{stem}.onnx")), n)
            .expect("make setup");
        let g = random_map(&RandomParams { size: n, ..RandomParams::default() }, map_seed(5, 0));
        let risk: Vec<f32> = g.risks().iter().map(|&r| r as f32).collect();
        let goal = (n * n - 1) as i64;
        c.bench_function(&format!("{stem} query"), |b| b.iter(|| black_box(m.expected(&risk, 0, goal).unwrap())));
        c.bench_function(&format!("{stem} query (argmax)"), |b| {
            b.iter(|| black_box(m.classes(&risk, 0, goal).unwrap()))
        });
    }
    let mut s = StateModel::load(&RuntimeSettings::default(), &models.join("riskmap-state")).expect("make setup");
    let g = random_map(&RandomParams { size: 16, ..RandomParams::default() }, map_seed(5, 1));
    let mut risk = vec![1.0f32; STATE_PAD * STATE_PAD];
    for y in 0..16 {
        for x in 0..16 {
            risk[y * STATE_PAD + x] = g.risk(y * 16 + x) as f32;
        }
    }
    c.bench_function("state encode (per query)", |b| b.iter(|| s.encode(risk.clone(), [15.0, 15.0]).unwrap()));
    let labels = [[3.0, 4.0, 0.97], [4.0, 3.0, 0.96], [2.0, 3.0, 0.99], [3.0, 2.0, 0.95]];
    let bounds = [22.0, 22.0, 24.0, 24.0];
    c.bench_function("state step, 4 labels (per expansion)", |b| {
        b.iter(|| black_box(s.costs(&labels, &bounds).unwrap()))
    });
    c.final_summary();
}
