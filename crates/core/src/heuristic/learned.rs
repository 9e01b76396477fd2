//! Learned heuristics through ONNX Runtime (`ort`, loaded dynamically).
//!
//! The runtime and the model directory are found by [`super::onnx`]. One
//! session per model, created on first use and reused.
//!
//! `riskmap2`: the Riskmap2.0 model's expected class value per cell (the
//! mean of its class distribution over the free classes), its off-route
//! part weighted by [`OffRouteWeight`], used as the A* heuristic (not
//! admissible); `riskmap2-argmax` uses the most likely class
//! instead, as the paper decodes. Both come from the same model; the
//! expected value ranks cells by how sure the model is that they are on
//! the route, where the class alone ties most of them. `focal`: optimal search
//! with an admissible f (the `lagrange` bound: the exact distance tightened
//! by the label's remaining budget), the model only ordering the labels of
//! equal f (a FOCAL list with bound w = 1). The model is chosen by the
//! map's size and kind from the model directory:
//! `riskmap2-city<size>.onnx` for city maps when there is one, else
//! `riskmap2-<size>.onnx`.
//!
//! `state`: Riskmap-state, the cost-to-go of each label (x, y, safety), not
//! admissible: the `lagrange` bound of the label ([`state_bound`], cheap and
//! known) plus the model's learned non-negative correction. Its map encoder
//! runs once per query
//! (`riskmap-state.encoder.onnx`, the map padded with blocked cells to
//! 64 x 64, projected to each block's keys and values), and each batch of
//! labels costs one small step (`riskmap-state.step.onnx`) that attends to
//! the cached encoding, computing only its queries.

use super::lagrange::Lagrange;
use super::onnx::{OffRouteWeight, RuntimeSettings};
use super::{DistanceTable, Heuristic, HeuristicError, LabelRef, Properties, Query};
use ort::session::{HasSelectedOutputs, OutputSelector, RunOptions, Session};
use ort::value::TensorRef;
use std::path::{Path, PathBuf};

fn failed(reason: String) -> HeuristicError {
    failed_as("riskmap2", reason)
}

fn failed_state(reason: String) -> HeuristicError {
    failed_as("state", reason)
}

fn missing(name: &str, reason: String) -> HeuristicError {
    HeuristicError::Missing { name: name.into(), reason }
}

fn failed_as(name: &str, reason: String) -> HeuristicError {
    HeuristicError::Failed { name: name.into(), reason }
}

/// One Riskmap2.0 model session.
pub struct Riskmap2Model {
    session: Session,
    /// Asks for `classes` only, so the runtime skips the logits.
    only_classes: RunOptions<HasSelectedOutputs>,
    /// Asks for `logits` only, so the runtime skips the argmax.
    only_logits: RunOptions<HasSelectedOutputs>,
    size: usize,
    path: PathBuf,
}

impl Riskmap2Model {
    /// Loads `path` (a model for `size` x `size` maps) with `runtime`.
    pub fn load(runtime: &RuntimeSettings, path: &Path, size: usize) -> Result<Self, HeuristicError> {
        let session = runtime.session(path, "riskmap2")?; // loads the runtime first: RunOptions need it
        let cells = session.inputs().iter().find(|i| i.name() == "risk").and_then(|i| match i.dtype() {
            ort::value::ValueType::Tensor { shape, .. } if shape.len() == 2 && shape[1] > 0 => Some(shape[1] as usize),
            _ => None,
        });
        if let Some(cells) = cells.filter(|&c| c != size * size) {
            let side = (cells as f64).sqrt().round() as usize;
            return Err(missing(
                "riskmap2",
                format!(
                    "{} is a model for {side} x {side} maps ({cells} cells), this map is {size} x {size}",
                    path.display()
                ),
            ));
        }
        let only = |name: &str| {
            RunOptions::new()
                .map(|o| o.with_outputs(OutputSelector::no_default().with(name)))
                .map_err(|e| failed(e.to_string()))
        };
        let (only_classes, only_logits) = (only("classes")?, only("logits")?);
        Ok(Riskmap2Model { session, only_classes, only_logits, size, path: path.to_path_buf() })
    }

    /// Runs the model on one (map, start, goal), asking only for the output
    /// `decode` reads (`logits` for the expected value, `classes` for the argmax).
    fn run<T: ort::value::PrimitiveTensorElementType + Copy + std::fmt::Debug>(
        &mut self,
        risk: &[f32],
        start: i64,
        goal: i64,
        decode: Decode,
    ) -> Result<(Vec<i64>, Vec<T>), HeuristicError> {
        let n = self.size * self.size;
        let err = |e: ort::Error| failed(e.to_string());
        let (s, g) = ([start], [goal]);
        let inputs = ort::inputs![
            "risk" => TensorRef::from_array_view(([1usize, n], risk)).map_err(err)?,
            "start" => TensorRef::from_array_view(([1usize], &s[..])).map_err(err)?,
            "goal" => TensorRef::from_array_view(([1usize], &g[..])).map_err(err)?,
        ];
        let (options, name) = match decode {
            Decode::Expected => (&self.only_logits, "logits"),
            Decode::Argmax => (&self.only_classes, "classes"),
        };
        let out = self.session.run_with_options(inputs, options).map_err(err)?;
        let (shape, values) = out[name].try_extract_tensor::<T>().map_err(err)?;
        Ok((shape.to_vec(), values.to_vec()))
    }

    /// The most likely class of every cell for one (map, start, goal).
    pub fn classes(&mut self, risk: &[f32], start: i64, goal: i64) -> Result<Vec<i64>, HeuristicError> {
        self.run::<i64>(risk, start, goal, Decode::Argmax).map(|(_, c)| c)
    }

    /// The expected class value of every cell for one (map, start, goal)
    /// ([`expected_values`]).
    pub fn expected(&mut self, risk: &[f32], start: i64, goal: i64) -> Result<Vec<f64>, HeuristicError> {
        let (shape, logits) = self.run::<f32>(risk, start, goal, Decode::Expected)?;
        let classes = shape.last().copied().unwrap_or(0).max(0) as usize;
        if classes < 2 || logits.len() != self.size * self.size * classes {
            return Err(failed(format!(
                "{}: logits of shape {shape:?}, want [1, cells, classes]",
                self.path.display()
            )));
        }
        Ok(expected_values(&logits, classes))
    }
}

/// Per cell (one row of `classes` logits each), the mean class value under
/// the softmax over every class but the last (blocked: the heuristic is
/// asked only about free cells). Classes scoring 30 or more below the
/// row's best weigh under 1e-13 and are skipped.
pub fn expected_values(logits: &[f32], classes: usize) -> Vec<f64> {
    logits
        .chunks_exact(classes)
        .map(|row| {
            let free = &row[..classes - 1];
            let best = free.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let (mut weight, mut sum) = (0.0f64, 0.0f64);
            for (k, &l) in free.iter().enumerate() {
                if l > best - 30.0 {
                    let w = f64::from(l - best).exp();
                    weight += w;
                    sum += w * k as f64;
                }
            }
            sum / weight
        })
        .collect()
}

/// How `riskmap2` turns the model's class distribution into a value.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Decode {
    /// The expected class value (`riskmap2`).
    #[default]
    Expected,
    /// The most likely class, as the paper decodes (`riskmap2-argmax`).
    Argmax,
}

/// The Riskmap2.0 file for `n` x `n` maps of generator `kind` in `dir`:
/// `riskmap2-<kind><n>.onnx` when the kind is not `random` and that file
/// exists, else `riskmap2-<n>.onnx`.
pub fn riskmap2_file(dir: &Path, n: usize, kind: Option<&str>) -> PathBuf {
    let general = dir.join(format!("riskmap2-{n}.onnx"));
    if let Some(k) = kind.filter(|k| *k != "random") {
        let special = dir.join(format!("riskmap2-{k}{n}.onnx"));
        if special.exists() {
            return special;
        }
        tracing::warn!("no {k} model {}, using {}", special.display(), general.display());
    }
    general
}

/// The Riskmap2.0 file for `n` x `n` maps of generator `kind`: `--model`
/// when given (checked when loaded), else the model directory's file for
/// the size and kind if there is one.
fn find_model(rt: &RuntimeSettings, n: usize, kind: Option<&str>) -> Option<PathBuf> {
    rt.model.clone().or_else(|| Some(riskmap2_file(&rt.model_dir(), n, kind)).filter(|p| p.exists()))
}

/// Loads `path` for `n` x `n` maps; `--model` naming no file is an error.
fn load_model(rt: &RuntimeSettings, path: &Path, n: usize) -> Result<Riskmap2Model, HeuristicError> {
    if rt.model.is_some() && !path.is_file() {
        return Err(missing("riskmap2", format!("--model {}: no such model file", path.display())));
    }
    Riskmap2Model::load(rt, path, n)
}

/// There is no model for `n` x `n` maps: says which there are.
fn no_model(rt: &RuntimeSettings, n: usize) -> HeuristicError {
    let dir = rt.model_dir();
    let mut sizes: Vec<String> = glob::glob(&format!("{}/riskmap2-*.onnx", dir.display()))
        .map(|g| {
            g.filter_map(Result::ok)
                .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().trim_start_matches("riskmap2-").to_string()))
                .collect()
        })
        .unwrap_or_default();
    sizes.sort();
    let there = if !dir.is_dir() {
        format!(
            "the model directory {} does not exist (looked for --models, $RISKPLAN_MODELS, the installed share/riskplan/models, ./models): run `make install`, or pass --models DIR",
            dir.display()
        )
    } else if sizes.is_empty() {
        format!("{} holds no riskmap2 model", dir.display())
    } else {
        format!("{} holds models for {}", dir.display(), sizes.join(", "))
    };
    missing("riskmap2", format!("no model for {n} x {n} maps: {there}"))
}

/// Per cell, the heuristic value of a Riskmap2.0 class (`class(i)`), infinite where blocked.
pub(crate) fn class_values(g: &crate::grid::RiskGrid, class: impl Fn(usize) -> f64, out: &mut Vec<f64>) {
    out.clear();
    out.extend((0..g.len()).map(|i| if g.is_blocked(i) { f64::INFINITY } else { class(i) }));
}

/// The Riskmap2.0 heuristic (the paper's: not admissible).
#[derive(Default)]
pub struct Riskmap2 {
    runtime: RuntimeSettings,
    decode: Decode,
    /// Per map size and generator kind, its model (`None`: there is none),
    /// looked up once; a few entries, so a scan that allocates nothing.
    models: Vec<(usize, Option<String>, Option<Riskmap2Model>)>,
    values: Vec<f64>,
    /// The model file the last query used.
    used: Option<PathBuf>,
}

impl Riskmap2 {
    /// Decoding the model's output with `decode`, its models found and run by `runtime`.
    pub fn new(runtime: RuntimeSettings, decode: Decode) -> Self {
        Riskmap2 { runtime, decode, ..Riskmap2::default() }
    }

    /// The model for maps like `g`, loaded on first use; `None` when there
    /// is no model for its size.
    fn try_model_for(&mut self, g: &crate::grid::RiskGrid) -> Result<Option<&mut Riskmap2Model>, HeuristicError> {
        if g.width() != g.height() {
            return Err(failed(format!("the model needs a square map, this one is {} x {}", g.width(), g.height())));
        }
        let n = g.width();
        let k = match self.models.iter().position(|(size, kind, _)| *size == n && kind.as_deref() == g.kind()) {
            Some(k) => k,
            None => {
                let rt = &self.runtime;
                let model = find_model(rt, n, g.kind()).map(|path| load_model(rt, &path, n)).transpose()?;
                self.models.push((n, g.kind().map(str::to_string), model));
                self.models.len() - 1
            }
        };
        Ok(self.models[k].2.as_mut())
    }

    /// The model for maps like `g`, or why there is none.
    fn model_for(&mut self, g: &crate::grid::RiskGrid) -> Result<&mut Riskmap2Model, HeuristicError> {
        let n = g.width();
        let rt = self.runtime.clone();
        self.try_model_for(g)?.ok_or_else(|| no_model(&rt, n))
    }
}

impl Heuristic for Riskmap2 {
    fn name(&self) -> &str {
        match self.decode {
            Decode::Expected => "riskmap2",
            Decode::Argmax => "riskmap2-argmax",
        }
    }

    fn properties(&self) -> Properties {
        Properties { admissible: false, consistent: false }
    }

    fn load(&mut self, grid: &crate::grid::RiskGrid) -> Result<(), HeuristicError> {
        self.model_for(grid).map(|_| ())
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        let g = q.grid;
        let decode = self.decode;
        let model = self.model_for(g)?;
        let path = model.path.clone();
        let risk: Vec<f32> = g.risks().iter().map(|&r| r as f32).collect();
        let (start, goal) = (q.start as i64, q.goal as i64);
        let in_model = |e: HeuristicError| failed(format!("model {}: {e}", path.display()));
        match decode {
            Decode::Expected => {
                let values = model.expected(&risk, start, goal).map_err(in_model)?;
                // m + w (E - m), m the cell's class on the route.
                let w = self.runtime.off_route_weight.unwrap_or(OffRouteWeight::DEFAULT).get();
                let on = |i: usize| f64::from(super::labels::on_route_class(g.width(), q.goal, i));
                class_values(g, |i| on(i) + w * (values[i] - on(i)), &mut self.values);
            }
            Decode::Argmax => {
                let classes = model.classes(&risk, start, goal).map_err(in_model)?;
                class_values(g, |i| classes[i] as f64, &mut self.values);
            }
        }
        self.used = Some(path);
        Ok(())
    }

    fn estimate(&mut self, _q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        out.extend(labels.iter().map(|l| self.values[l.cell]));
        Ok(())
    }

    fn model(&self) -> Option<PathBuf> {
        self.used.clone()
    }
}

/// The Lagrangian bound for f (the exact distance tightened by the label's
/// remaining budget, [`Lagrange`]), the Riskmap2.0 value to order equal f:
/// admissible, so the route is optimal; the model decides only among
/// equally good labels.
///
/// The model runs only once a search has expanded `model_after`
/// labels (by default [`FOCAL_LABELS_PER_CELL`] per map cell); until then
/// equal f are ordered as in `lagrange`. A query the set-up settles, or a
/// search that ends sooner, never pays for a model call. On maps with no
/// Riskmap2.0 model (64 x 64 and up) it never runs: `focal` is then
/// `lagrange` (with a warning in the log, once).
pub struct Focal {
    bound: Lagrange,
    /// The most likely class (`riskmap2-argmax`): among equal f and depth
    /// the search prefers less risk, and an expected value, which ties
    /// nothing, would override that (measured: 5-10% more labels).
    learned: Riskmap2,
    /// Per cell, the model's value less the cell's Manhattan distance to the
    /// goal: 0 where it puts the cell on the route, the penalty elsewhere.
    /// Empty until the model has run for this query.
    off_route: Vec<f64>,
    model_after: Option<u64>,
    /// [`Heuristic::load`] found no model for this map's size.
    no_model: bool,
}

impl Default for Focal {
    fn default() -> Self {
        Focal::new(RuntimeSettings::default())
    }
}

/// `focal`'s default: the model runs once a search has expanded this many
/// labels per map cell. About where the search has spent what one model
/// call costs (0.36 ms for a 16 x 16 query, 1.5 ms at 32 x 32, against
/// 0.3-0.5 us per expanded label), so the call at most doubles a query's
/// time, and searches that small never pay for it.
pub const FOCAL_LABELS_PER_CELL: u64 = 4;

impl Focal {
    /// `focal` with its model found and run by `runtime`.
    pub fn new(runtime: RuntimeSettings) -> Self {
        Focal {
            bound: Lagrange::default(),
            learned: Riskmap2::new(runtime, Decode::Argmax),
            off_route: Vec::new(),
            model_after: None,
            no_model: false,
        }
    }

    /// Calling its model once `labels` labels are expanded (0: as soon as
    /// the search starts).
    pub fn with_model_after(self, labels: u64) -> Self {
        Focal { model_after: Some(labels), ..self }
    }
}

/// A failure of `focal`'s model, named as `focal`'s (the user asked for
/// `focal`, not `riskmap2`).
fn as_focal(e: HeuristicError) -> HeuristicError {
    match e {
        HeuristicError::Failed { reason, .. } => failed_as("focal", reason),
        HeuristicError::Missing { reason, .. } => HeuristicError::Missing { name: "focal".into(), reason },
        e => e,
    }
}

impl Heuristic for Focal {
    fn name(&self) -> &str {
        "focal"
    }

    fn properties(&self) -> Properties {
        self.bound.properties()
    }

    fn load(&mut self, grid: &crate::grid::RiskGrid) -> Result<(), HeuristicError> {
        let missing = grid.width() != grid.height() || self.learned.try_model_for(grid).map_err(as_focal)?.is_none();
        if missing && !self.no_model {
            tracing::warn!(
                "no Riskmap2.0 model for {} x {} maps: focal orders equal f as lagrange does",
                grid.width(),
                grid.height()
            );
        }
        self.no_model = missing;
        Ok(())
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.off_route.clear();
        self.bound.prepare(q)
    }

    fn begin_search(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.bound.begin_search(q)
    }

    fn incumbent(&mut self) -> Option<Vec<usize>> {
        self.bound.incumbent()
    }

    fn retie_after(&self, q: &Query) -> Option<u64> {
        if self.no_model {
            return None;
        }
        Some(self.model_after.unwrap_or(FOCAL_LABELS_PER_CELL * q.grid.len() as u64).max(1))
    }

    fn retie(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.learned.prepare(q).map_err(as_focal)?;
        // Among equal f the Manhattan part of the class says nothing new;
        // whether the model puts the cell on the route does.
        let (g, goal) = (q.grid, q.grid.cell(q.goal));
        self.off_route.clear();
        self.off_route.extend(self.learned.values.iter().enumerate().map(|(i, v)| {
            let c = g.cell(i);
            v - f64::from(c.x.abs_diff(goal.x) + c.y.abs_diff(goal.y))
        }));
        Ok(())
    }

    fn estimate(&mut self, q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        self.bound.estimate(q, labels, out)
    }

    fn tiebreak(&self, cell: usize) -> f64 {
        self.off_route.get(cell).copied().unwrap_or(0.0)
    }

    /// The model file, when this query's search ran the model.
    fn model(&self) -> Option<PathBuf> {
        if self.off_route.is_empty() {
            None
        } else {
            self.learned.model()
        }
    }

    fn distance_table(&mut self) -> Option<&mut DistanceTable> {
        self.bound.distance_table()
    }
}

/// The side every Riskmap-state input is padded to.
pub const STATE_PAD: usize = 64;

/// The Riskmap-state model: a map encoder and a label step, two sessions.
pub struct StateModel {
    encoder: Session,
    step: Session,
    memory: Vec<f32>,
    memory_shape: Vec<usize>,
    risk: Vec<f32>,
    goal: [f32; 2],
}

impl StateModel {
    /// Loads `<stem>.encoder.onnx` and `<stem>.step.onnx` with `runtime`.
    pub fn load(runtime: &RuntimeSettings, stem: &Path) -> Result<Self, HeuristicError> {
        let with = |ext: &str| PathBuf::from(format!("{}{ext}", stem.display()));
        Ok(StateModel {
            encoder: runtime.session(&with(".encoder.onnx"), "state")?,
            step: runtime.session(&with(".step.onnx"), "state")?,
            memory: Vec::new(),
            memory_shape: Vec::new(),
            risk: Vec::new(),
            goal: [0.0; 2],
        })
    }

    /// Encodes one map (row-major, `STATE_PAD` squared, padded with 1.0)
    /// and goal (x, y) once; later [`StateModel::costs`] reuse it.
    pub fn encode(&mut self, risk: Vec<f32>, goal: [f32; 2]) -> Result<(), HeuristicError> {
        let err = |e: ort::Error| failed_state(e.to_string());
        let n = STATE_PAD * STATE_PAD;
        if risk.len() != n {
            return Err(failed_state(format!("the padded map has {} cells, expected {n}", risk.len())));
        }
        let inputs = ort::inputs![
            "risk" => TensorRef::from_array_view(([1usize, n], &risk[..])).map_err(err)?,
            "goal" => TensorRef::from_array_view(([1usize, 2], &goal[..])).map_err(err)?,
        ];
        let out = self.encoder.run(inputs).map_err(err)?;
        let (shape, memory) = out["memory"].try_extract_tensor::<f32>().map_err(err)?;
        self.memory_shape = shape.iter().map(|&d| d as usize).collect();
        self.memory = memory.to_vec();
        drop(out);
        self.risk = risk;
        self.goal = goal;
        Ok(())
    }

    /// Cost-to-go and feasibility logit of each label (x, y, safety), in
    /// one batched call against the cached encoding. `bounds` holds each
    /// label's Lagrangian bound ([`state_bound`]); the model adds its
    /// correction to it.
    pub fn costs(&mut self, labels: &[[f32; 3]], bounds: &[f32]) -> Result<(Vec<f32>, Vec<f32>), HeuristicError> {
        let err = |e: ort::Error| failed_state(e.to_string());
        // The encoding: per block of the step, the map's keys and values, [1, blocks, T+1, 2d].
        let [m0, m1, m2, m3] = self.memory_shape[..] else {
            return Err(failed_state("costs asked before a map was encoded".into()));
        };
        if bounds.len() != labels.len() {
            return Err(failed_state(format!("{} bounds for {} labels", bounds.len(), labels.len())));
        }
        let flat: Vec<f32> = labels.iter().flatten().copied().collect();
        let n = STATE_PAD * STATE_PAD;
        let ms = [m0, m1, m2, m3];
        let inputs = ort::inputs![
            "memory" => TensorRef::from_array_view((ms, &self.memory[..])).map_err(err)?,
            "risk" => TensorRef::from_array_view(([1usize, n], &self.risk[..])).map_err(err)?,
            "goal" => TensorRef::from_array_view(([1usize, 2], &self.goal[..])).map_err(err)?,
            "label" => TensorRef::from_array_view(([1usize, labels.len(), 3], &flat[..])).map_err(err)?,
            "bound" => TensorRef::from_array_view(([1usize, labels.len()], bounds)).map_err(err)?,
        ];
        let out = self.step.run(inputs).map_err(err)?;
        let (_, cost) = out["cost"].try_extract_tensor::<f32>().map_err(err)?;
        let (_, logit) = out["feasible_logit"].try_extract_tensor::<f32>().map_err(err)?;
        Ok((cost.to_vec(), logit.to_vec()))
    }
}

/// The known part of a label's cost-to-go that Riskmap-state corrects:
/// the `lagrange` bound (the exact distance tightened by the label's
/// remaining budget, [`Lagrange`] with its fixed multipliers), the same in
/// the dataset (`dataset state`) and the search.
pub fn state_bound() -> StateBound {
    StateBound(Lagrange::with_lambdas(super::lagrange::LAMBDAS.to_vec()))
}

/// [`state_bound`]'s heuristic, always run on its query without the upper
/// bound, so that every value is the exact bound the model was trained on,
/// never a cap (see [`Query::upper`]).
pub struct StateBound(Lagrange);

impl StateBound {
    fn unbounded<'a>(q: &Query<'a>) -> Query<'a> {
        Query { upper: f64::INFINITY, upper_risk: f64::INFINITY, ..*q }
    }

    /// Prepares the bound for `q`'s map, goal and budget.
    pub fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        let q = Self::unbounded(q);
        self.0.prepare(&q)?;
        self.0.begin_search(&q)
    }

    /// Appends each label's bound to `out` (infinite where the goal cannot be reached).
    pub fn estimate(&mut self, q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        self.0.estimate(&Self::unbounded(q), labels, out)
    }
}

/// The Riskmap-state heuristic (the paper's: per label, not admissible).
#[derive(Default)]
pub struct State {
    runtime: RuntimeSettings,
    model: Option<StateModel>,
    width: usize,
    labels: Vec<[f32; 3]>,
    /// The known part of each label's cost ([`state_bound`]).
    bound: Option<StateBound>,
    bounds: Vec<f64>,
    bounds32: Vec<f32>,
}

impl State {
    /// Riskmap-state with its model found and run by `runtime`.
    pub fn new(runtime: RuntimeSettings) -> Self {
        State { runtime, ..State::default() }
    }
}

impl Heuristic for State {
    fn name(&self) -> &str {
        "state"
    }

    fn properties(&self) -> Properties {
        Properties { admissible: false, consistent: false }
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        let g = q.grid;
        if g.width() > STATE_PAD || g.height() > STATE_PAD {
            return Err(failed_state(format!(
                "the model takes maps up to {STATE_PAD} x {STATE_PAD}, this one is {} x {}",
                g.width(),
                g.height()
            )));
        }
        self.load(g)?;
        let mut risk = vec![1.0f32; STATE_PAD * STATE_PAD];
        for y in 0..g.height() {
            for x in 0..g.width() {
                risk[y * STATE_PAD + x] = g.risk(y * g.width() + x) as f32;
            }
        }
        let goal = g.cell(q.goal);
        self.width = g.width();
        self.bound.get_or_insert_with(state_bound).prepare(q)?;
        self.model.as_mut().expect("loaded above").encode(risk, [goal.x as f32, goal.y as f32])
    }

    fn load(&mut self, _grid: &crate::grid::RiskGrid) -> Result<(), HeuristicError> {
        if self.model.is_none() {
            self.model = Some(StateModel::load(&self.runtime, &self.runtime.model_dir().join("riskmap-state"))?);
        }
        Ok(())
    }

    fn estimate(&mut self, q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        let model = self.model.as_mut().ok_or_else(|| failed_state("estimate before prepare".into()))?;
        if labels.is_empty() {
            return Ok(());
        }
        let bound = self.bound.as_mut().ok_or_else(|| failed_state("estimate before prepare".into()))?;
        self.bounds.clear();
        bound.estimate(q, labels, &mut self.bounds)?;
        let w = self.width;
        self.labels.clear();
        self.labels.extend(labels.iter().map(|l| [(l.cell % w) as f32, (l.cell / w) as f32, l.safety() as f32]));
        // An unreachable goal (an infinite bound) stays infinite; the model sees 0 there.
        self.bounds32.clear();
        self.bounds32.extend(self.bounds.iter().map(|&b| if b.is_finite() { b as f32 } else { 0.0 }));
        // The feasibility output is not used: at 62% accuracy on 16 x 16 maps
        // it misled the search (61.4 labels against 50.4 without it).
        let (cost, _feasible) = model.costs(&self.labels, &self.bounds32)?;
        out.extend(cost.iter().zip(&self.bounds).map(|(&c, &b)| if b.is_finite() { f64::from(c) } else { b }));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::expected_values;

    #[test]
    fn the_expected_value_ignores_the_blocked_class_and_weighs_the_rest() {
        // Three equal free classes (0, 1, 2): their mean. A huge blocked score changes nothing.
        let v = expected_values(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 50.0], 4);
        assert_eq!(v.len(), 2);
        assert!((v[0] - 1.0).abs() < 1e-12, "{}", v[0]);
        assert!((v[1] - 1.0).abs() < 1e-12, "{}", v[1]);
        // The structured head's filler (-30 below) weighs nothing; ln 3 apart: 3 to 1.
        let v = expected_values(&[-30.0, 3f32.ln(), -30.0, 0.0, -30.0, 1.0], 6);
        assert!((v[0] - (1.0 * 0.75 + 3.0 * 0.25)).abs() < 1e-6, "{}", v[0]);
    }
}
