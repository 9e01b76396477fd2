//! `riskplan eval`.

use super::args::EvalArgs;
use super::{Failure, InputError, EXIT_OK};
use crate::eval::{evaluate, format_table, EvalConfig};
use crate::grid::{load_map, LoadOptions, RiskMap};
use crate::request::{Names, SearchSettings};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Expands the `--maps` arguments: plain paths and quoted globs, sorted per pattern.
fn expand(patterns: &[String]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for p in patterns {
        if p.contains(['*', '?', '[']) {
            let paths = glob::glob(p).map_err(|e| InputError(format!("--maps `{p}` is not a valid glob: {e}")))?;
            let mut found: Vec<PathBuf> = paths.filter_map(Result::ok).collect();
            if found.is_empty() {
                return Err(InputError(format!("--maps `{p}` matches no file")));
            }
            found.sort();
            out.extend(found);
        } else {
            out.push(PathBuf::from(p));
        }
    }
    Ok(out)
}

pub(super) fn run(a: EvalArgs) -> Result<u8, Failure> {
    // Each heuristic is checked by name in `evaluate`; the rest of the settings here.
    let settings = SearchSettings::new(&a.search.raw("exact"), Names::Flags)?;
    let (algorithm, options) = (settings.algorithm(), settings.options(false));
    if a.tasks == 0 {
        return Err(InputError("--tasks must be at least 1".into()).into());
    }
    let paths = expand(&a.maps)?;
    let opts = LoadOptions { origin: a.origin, cell_size_m: a.cell_size };
    let maps: Vec<RiskMap> = paths.iter().map(|p| load_map(p, &opts)).collect::<Result<_, _>>()?;
    let cfg = EvalConfig {
        tasks: a.tasks,
        seed: a.seed,
        heuristics: a.heuristic.clone(),
        algorithm,
        options,
        min_manhattan: a.min_manhattan,
    };
    let bar = ProgressBar::new(a.tasks as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} tasks, {elapsed} elapsed, eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("eval {} maps", maps.len()));
    let report = evaluate(&maps, &cfg, || bar.inc(1))?;
    bar.finish_and_clear();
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
