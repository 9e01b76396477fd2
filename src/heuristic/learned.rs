//! Learned heuristics through ONNX Runtime (`ort`, loaded dynamically).
//!
//! The runtime library is looked up from `RISKPLAN_ORT_LIB`, then
//! `ORT_DYLIB_PATH`, then the project's `.venv` (the PyPI `onnxruntime`
//! wheel that `make setup` installs). One session per model, created on
//! first use and reused; one intra-op thread.
//!
//! `riskmap2`: the Riskmap2.0 model's class per cell, used as the A*
//! heuristic as in the paper (not admissible). `focal`: optimal search
//! with the admissible `exact` distance as f, the model only ordering the
//! labels of equal f (a FOCAL list with bound w = 1). The model is chosen by the
//! map's size from `$RISKPLAN_MODELS` (default `models/`):
//! `riskmap2-<size>.onnx`.

use super::{DistanceTable, ExactDistance, Heuristic, HeuristicError, LabelRef, Properties, Query};
use ort::session::Session;
use ort::value::TensorRef;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn failed(reason: String) -> HeuristicError {
    HeuristicError::Failed { name: "riskmap2".into(), reason }
}

/// Finds `libonnxruntime` (see the module docs for the order).
pub fn find_runtime() -> Result<PathBuf, HeuristicError> {
    for var in ["RISKPLAN_ORT_LIB", "ORT_DYLIB_PATH"] {
        if let Some(p) = std::env::var_os(var) {
            return Ok(PathBuf::from(p));
        }
    }
    let roots = [PathBuf::from(".venv"), Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv")];
    for root in roots {
        let pattern = format!("{}/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*", root.display());
        if let Some(p) = glob::glob(&pattern).ok().and_then(|mut g| g.find_map(Result::ok)) {
            return Ok(p);
        }
    }
    Err(failed(
        "the ONNX Runtime library was not found: run `make setup` (it installs the PyPI wheel onnxruntime==1.31.1 into .venv), \
         or set ORT_DYLIB_PATH to libonnxruntime.so.1.31.1"
            .into(),
    ))
}

static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

fn environment() -> Result<&'static ort::environment::Environment, HeuristicError> {
    let env = ENV.get_or_init(|| {
        let lib = find_runtime().map_err(|e| e.to_string())?;
        ort::init_from(&lib)
            .map_err(|e| format!("cannot load {}: {e}", lib.display()))?
            .build()
            .map_err(|e| format!("cannot start ONNX Runtime: {e}"))
    });
    env.as_ref().map_err(|e| failed(e.clone()))
}

/// One Riskmap2.0 model session.
pub struct Riskmap2Model {
    session: Session,
    size: usize,
}

impl Riskmap2Model {
    /// Loads `path` (a model for `size` x `size` maps).
    pub fn load(path: &Path, size: usize) -> Result<Self, HeuristicError> {
        let env = environment()?;
        let session = Session::builder(env)
            .and_then(|b| Ok(b.with_intra_threads(1)?))
            .and_then(|mut b| b.commit_from_file(path))
            .map_err(|e| failed(format!("{}: {e}", path.display())))?;
        Ok(Riskmap2Model { session, size })
    }

    /// The class of every cell for one (map, start, goal).
    pub fn classes(&mut self, risk: &[f32], start: i64, goal: i64) -> Result<Vec<i64>, HeuristicError> {
        let n = self.size * self.size;
        let err = |e: ort::Error| failed(e.to_string());
        let (s, g) = ([start], [goal]);
        let inputs = ort::inputs![
            "risk" => TensorRef::from_array_view(([1usize, n], risk)).map_err(err)?,
            "start" => TensorRef::from_array_view(([1usize], &s[..])).map_err(err)?,
            "goal" => TensorRef::from_array_view(([1usize], &g[..])).map_err(err)?,
        ];
        let out = self.session.run(inputs).map_err(err)?;
        let (_, classes) = out["classes"].try_extract_tensor::<i64>().map_err(err)?;
        Ok(classes.to_vec())
    }
}

/// The models there are, by size.
fn model_dir() -> PathBuf {
    std::env::var_os("RISKPLAN_MODELS").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("models"))
}

/// Loads `riskmap2-<n>.onnx` from the model directory, or says which sizes there are.
fn load_for_size(n: usize) -> Result<Riskmap2Model, HeuristicError> {
    let dir = model_dir();
    let path = dir.join(format!("riskmap2-{n}.onnx"));
    if !path.exists() {
        let mut sizes: Vec<String> = glob::glob(&format!("{}/riskmap2-*.onnx", dir.display()))
            .map(|g| {
                g.filter_map(Result::ok)
                    .filter_map(|p| {
                        p.file_stem().map(|s| s.to_string_lossy().trim_start_matches("riskmap2-").to_string())
                    })
                    .collect()
            })
            .unwrap_or_default();
        sizes.sort();
        return Err(failed(format!(
            "no model for {n} x {n} maps in {} (there are: {})",
            dir.display(),
            if sizes.is_empty() { "none".into() } else { sizes.join(", ") }
        )));
    }
    Riskmap2Model::load(&path, n)
}

/// The Riskmap2.0 heuristic (the paper's: not admissible).
#[derive(Default)]
pub struct Riskmap2 {
    models: HashMap<usize, Riskmap2Model>,
    values: Vec<f64>,
}

impl Heuristic for Riskmap2 {
    fn name(&self) -> &str {
        "riskmap2"
    }

    fn properties(&self) -> Properties {
        Properties { admissible: false, consistent: false }
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        let g = q.grid;
        if g.width() != g.height() {
            return Err(failed(format!("the model needs a square map, this one is {} x {}", g.width(), g.height())));
        }
        let n = g.width();
        let model = match self.models.entry(n) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => e.insert(load_for_size(n)?),
        };
        let risk: Vec<f32> = g.risks().iter().map(|&r| r as f32).collect();
        let classes = model.classes(&risk, q.start as i64, q.goal as i64)?;
        self.values.clear();
        self.values.extend((0..g.len()).map(|i| if g.is_blocked(i) { f64::INFINITY } else { classes[i] as f64 }));
        Ok(())
    }

    fn estimate(&mut self, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        out.extend(labels.iter().map(|l| self.values[l.cell]));
        Ok(())
    }
}

/// Exact distance for f, the Riskmap2.0 value to order equal f: optimal.
#[derive(Default)]
pub struct Focal {
    exact: ExactDistance,
    learned: Riskmap2,
}

impl Heuristic for Focal {
    fn name(&self) -> &str {
        "focal"
    }

    fn properties(&self) -> Properties {
        self.exact.properties()
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.exact.prepare(q)?;
        self.learned.prepare(q)
    }

    fn estimate(&mut self, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        self.exact.estimate(labels, out)
    }

    fn tiebreak(&self, cell: usize) -> f64 {
        self.learned.values[cell]
    }

    fn distance_table(&self) -> Option<&DistanceTable> {
        self.exact.distance_table()
    }
}
