//! Explicit tasks from JSON-lines files (`riskplan eval --task-file`), as
//! in `../shared/bench/exact/*.tasks.jsonl`: one object a line with
//! `start` and `goal` as `[x, y]` cells, and optionally `map`, a map file
//! relative to the task file. Without `map`, the map is the task file's
//! sibling of the same stem (`thirds64-m3.tasks.jsonl` names
//! `thirds64-m3.npy` or `.json`). Other fields (an optimum, a peer's time)
//! are kept and copied into the per-task output.

use super::{EvalError, Task};
use crate::grid::{load_map, Cell, LoadOptions, RiskMap};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Tasks read from files, with the maps they name.
#[derive(Debug, Default)]
pub struct TaskSet {
    /// The maps, loaded once each.
    pub maps: Vec<RiskMap>,
    /// The tasks, indexing `maps`.
    pub tasks: Vec<Task>,
    /// Each task's line, as written (for the per-task output).
    pub lines: Vec<Value>,
}

fn sibling_map(file: &Path) -> Option<PathBuf> {
    let name = file.file_name()?.to_str()?;
    let stem = name.strip_suffix(".tasks.jsonl").or_else(|| name.strip_suffix(".jsonl"))?;
    ["npy", "json"].iter().map(|ext| file.with_file_name(format!("{stem}.{ext}"))).find(|p| p.is_file())
}

/// Reads task files; each map is loaded once with `opts`.
pub fn read_task_files(files: &[PathBuf], opts: &LoadOptions) -> Result<TaskSet, EvalError> {
    let mut set = TaskSet::default();
    let mut paths: Vec<PathBuf> = Vec::new();
    for file in files {
        let name = file.display().to_string();
        let bad = |line: usize, reason: String| EvalError::TaskFile { file: name.clone(), line, reason };
        let text = crate::bounded::read_bounded_text(file, crate::bounded::MAX_PLAN_BYTES)
            .map_err(|e| bad(0, e.to_string()))?;
        for (k, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let n = k + 1;
            crate::strict_json::check_unique_keys(line).map_err(|e| bad(n, e.to_string()))?;
            let v: Value = serde_json::from_str(line).map_err(|e| bad(n, format!("not JSON: {e}")))?;
            let map_path = match v.get("map").and_then(Value::as_str) {
                Some(m) => file.parent().unwrap_or(Path::new(".")).join(m),
                None => sibling_map(file).ok_or_else(|| {
                    bad(n, "no `map` field and no map beside the file with the same stem (.npy or .json)".into())
                })?,
            };
            let mi = match paths.iter().position(|p| *p == map_path) {
                Some(i) => i,
                None => {
                    set.maps.push(load_map(&map_path, opts)?);
                    paths.push(map_path);
                    paths.len() - 1
                }
            };
            let grid = &set.maps[mi].grid;
            let cell = |key: &str| -> Result<usize, EvalError> {
                let c = v.get(key).and_then(Value::as_array).filter(|a| a.len() == 2);
                let xy = c.and_then(|a| Some((a[0].as_u64()?, a[1].as_u64()?)));
                let (x, y) = xy.ok_or_else(|| bad(n, format!("`{key}` must be [x, y], two cell coordinates")))?;
                let c = Cell::new(u32::try_from(x).unwrap_or(u32::MAX), u32::try_from(y).unwrap_or(u32::MAX));
                grid.check_endpoint(if key == "start" { "start" } else { "goal" }, c, &set.maps[mi].source)
                    .map_err(|e| bad(n, e.to_string()))
            };
            let (start, goal) = (cell("start")?, cell("goal")?);
            set.tasks.push(Task { map: mi, start, goal });
            set.lines.push(v);
        }
    }
    if set.tasks.is_empty() {
        return Err(EvalError::NoMaps);
    }
    Ok(set)
}
