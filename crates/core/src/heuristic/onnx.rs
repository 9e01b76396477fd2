//! ONNX Runtime for the learned heuristics: where the runtime library and
//! the models are, the runtime loaded once, and one session per model file.
//!
//! Each learned heuristic holds the [`RuntimeSettings`] it was built with
//! (see [`crate::search::by_name_with`]); nothing reads settings from a
//! global. The one process-wide thing is the loaded library itself: ONNX
//! Runtime is one shared object per process, so the first session loads
//! it from its settings' library and later ones share it.
//!
//! The runtime library (`libonnxruntime.so`, from the PyPI `onnxruntime`
//! wheel) is looked for, in order: `--ort-lib`; `$RISKPLAN_ORT_LIB`;
//! `$ORT_DYLIB_PATH`; the installed copy next to the binary
//! (`<prefix>/share/riskplan/lib/`, which `make install` writes); the
//! `.venv` of the current directory (a checkout after `make setup`).
//!
//! The model directory is, in order: `--models` (the daemon's
//! `planner.models`, relative to its config file); `$RISKPLAN_MODELS`; the
//! installed models next to the binary (`<prefix>/share/riskplan/models`);
//! `models/` in the current directory (a checkout). Nothing is looked for in
//! the build tree, so an installed binary works from any directory.

use super::HeuristicError;
use ort::session::Session;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Where the learned heuristics find their runtime and models, and how
/// many threads each inference uses. Unset fields fall back to the
/// environment and the search order above (the default: all unset).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RuntimeSettings {
    /// `libonnxruntime.so` to load.
    pub library: Option<PathBuf>,
    /// The model directory.
    pub models: Option<PathBuf>,
    /// Intra-op threads per session (default 1).
    pub intra_threads: Option<usize>,
    /// The Riskmap2.0 model for every map (`--model`), instead of the one
    /// picked from the model directory by the map's size and kind.
    pub model: Option<PathBuf>,
    /// How much `riskmap2`'s expected off-route penalty counts
    /// (`--off-route-weight`; default [`OffRouteWeight::DEFAULT`]).
    pub off_route_weight: Option<OffRouteWeight>,
}

/// `riskmap2`'s value of a cell is m + w (E - m): m its Manhattan distance
/// to the goal, E the model's expected class (m plus the off-route penalty
/// times the probability that the cell is off the route), w this weight.
/// 1 is the plain expected class; larger w trusts the model's "off the
/// route" more. A finite number >= 0, checked here once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffRouteWeight(f64);

impl OffRouteWeight {
    /// The default, 2: chosen on the validation maps only (`make eval-val`,
    /// seeds 7016, 7024, 7032, 7116), never on the test maps of Table I.
    pub const DEFAULT: OffRouteWeight = OffRouteWeight(2.0);

    /// The weight `w`, or why it cannot be one.
    pub fn new(w: f64) -> Result<Self, String> {
        if w.is_finite() && w >= 0.0 {
            Ok(OffRouteWeight(w))
        } else {
            Err(format!("the off-route weight must be a finite number >= 0, not {w}"))
        }
    }

    /// The weight.
    pub fn get(self) -> f64 {
        self.0
    }
}

impl std::str::FromStr for OffRouteWeight {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let w: f64 = s.trim().parse().map_err(|_| format!("not a number: {s:?}"))?;
        Self::new(w)
    }
}

/// `<prefix>/share/riskplan` for a binary installed as `<prefix>/bin/riskplan`.
pub fn installed_share() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?.canonicalize().ok()?;
    Some(exe.parent()?.parent()?.join("share").join("riskplan"))
}

/// The runtime library, by the order of the module docs; an empty variable counts as unset.
fn runtime_path(settings: &RuntimeSettings) -> Result<PathBuf, String> {
    if let Some(p) = settings.library.clone() {
        return Ok(p);
    }
    for var in ["RISKPLAN_ORT_LIB", "ORT_DYLIB_PATH"] {
        if let Some(p) = std::env::var_os(var).filter(|p| !p.is_empty()) {
            return Ok(PathBuf::from(p));
        }
    }
    let mut patterns = Vec::new();
    if let Some(share) = installed_share() {
        patterns.push(format!("{}/lib/libonnxruntime.so*", share.display()));
    }
    patterns.push(".venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*".into());
    for pattern in &patterns {
        if let Some(p) = glob::glob(pattern).ok().and_then(|mut g| g.find_map(Result::ok)) {
            return Ok(p);
        }
    }
    Err(format!(
        "the ONNX Runtime library was not found (looked in {}): run `make install` (or `make setup` in a checkout), \
         or pass --ort-lib / set ORT_DYLIB_PATH to libonnxruntime.so.1.31.1",
        patterns.join(", ")
    ))
}

static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// The runtime, loaded once per process (from `settings`' library the first
/// time); the error is the reason, for the caller to name.
fn environment(settings: &RuntimeSettings) -> Result<&'static ort::environment::Environment, String> {
    let env = ENV.get_or_init(|| {
        let lib = runtime_path(settings)?;
        ort::init_from(&lib)
            .map_err(|e| format!("cannot load {}: {e}", lib.display()))?
            .build()
            .map_err(|e| format!("cannot start ONNX Runtime: {e}"))
    });
    env.as_ref().map_err(Clone::clone)
}

impl RuntimeSettings {
    /// One ONNX Runtime session on `path` (intra-op threads from these
    /// settings); errors name the heuristic `name`.
    pub fn session(&self, path: &Path, name: &str) -> Result<Session, HeuristicError> {
        let failed = |reason: String| HeuristicError::Failed { name: name.into(), reason };
        let missing = |reason: String| HeuristicError::Missing { name: name.into(), reason };
        // No runtime library is an installation to fix, like a missing model.
        let env = environment(self).map_err(missing)?;
        if !path.exists() {
            return Err(missing(format!(
                "{} does not exist (models are looked for in --models, $RISKPLAN_MODELS, the installed share/riskplan/models, ./models; see models/README.md to train one)",
                path.display()
            )));
        }
        let threads = self.intra_threads.unwrap_or(1).max(1);
        Session::builder(env)
            .and_then(|b| Ok(b.with_intra_threads(threads)?))
            .and_then(|mut b| b.commit_from_file(path))
            .map_err(|e| failed(format!("{}: {e}", path.display())))
    }

    /// The model directory, by the order of the module docs (the last,
    /// `models`, also when none exists, for the error to name).
    pub fn model_dir(&self) -> PathBuf {
        if let Some(d) = self.models.clone() {
            return d;
        }
        if let Some(d) = std::env::var_os("RISKPLAN_MODELS").filter(|p| !p.is_empty()) {
            return PathBuf::from(d);
        }
        if let Some(d) = installed_share().map(|s| s.join("models")).filter(|d| d.is_dir()) {
            return d;
        }
        PathBuf::from("models")
    }
}

#[cfg(test)]
mod tests {
    use super::OffRouteWeight;

    #[test]
    fn an_off_route_weight_is_a_finite_number_at_least_zero() {
        for ok in ["0", "1", "2", " 2.5 ", "1e3"] {
            let w: OffRouteWeight = ok.parse().unwrap_or_else(|e| panic!("{ok}: {e}"));
            assert_eq!(w.get(), ok.trim().parse::<f64>().unwrap());
        }
        for bad in ["-1", "-0.001", "NaN", "inf", "two", ""] {
            let e = bad.parse::<OffRouteWeight>().expect_err(bad);
            assert!(e.contains("finite number >= 0") || e.contains("not a number"), "{bad}: {e}");
        }
        assert_eq!(OffRouteWeight::DEFAULT.get(), 2.0, "the weight the validation sweep chose");
    }
}
