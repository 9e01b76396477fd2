//! The goal inbox: JSON goal files claimed atomically and finished exactly
//! once, even across crashes.
//!
//! A file `inbox/X.json` is claimed by renaming it to `processing/X.json`
//! (atomic on one filesystem). It is finished by writing `done/ID.json` or
//! `failed/ID.json` (to a temporary name, then renamed) and only then
//! removing the claimed file. At start, anything left in `processing/` is
//! taken up again first; a claimed goal whose result already exists is a
//! goal that finished just before a crash, and is only tidied away.

use crate::grid::{Cell, LatLon};
use serde::Deserialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Where a goal (or a start) is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// A geodetic position, snapped to the cell that contains it.
    LatLon(LatLon),
    /// A grid cell.
    Cell(Cell),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetJson {
    lat: Option<f64>,
    lon: Option<f64>,
    cell: Option<[u32; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GoalJson {
    id: String,
    goal: TargetJson,
    start: Option<TargetJson>,
}

/// A validated goal file.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// Its id (safe as a file name).
    pub id: String,
    /// Where to go.
    pub goal: Target,
    /// Where to start (default: the vehicle's position).
    pub start: Option<Target>,
}

fn target(t: TargetJson, field: &str) -> Result<Target, String> {
    match (t.lat, t.lon, t.cell) {
        (Some(lat), Some(lon), None) => {
            if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
                return Err(format!("`{field}` ({lat}, {lon}) is not a valid latitude/longitude"));
            }
            Ok(Target::LatLon(LatLon { lat, lon }))
        }
        (None, None, Some([x, y])) => Ok(Target::Cell(Cell::new(x, y))),
        _ => Err(format!("`{field}` must be {{\"lat\": .., \"lon\": ..}} or {{\"cell\": [x, y]}}")),
    }
}

/// Parses goal file text; the error says, in words, what is wrong.
pub fn parse_goal(text: &str) -> Result<Goal, String> {
    let g: GoalJson = serde_json::from_str(text).map_err(|e| format!("not a valid goal file: {e}"))?;
    if g.id.is_empty()
        || g.id.len() > 64
        || !g.id.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        || g.id.starts_with('.')
    {
        return Err(format!("`id` \"{}\" must be 1 to 64 letters, digits, '-', '_' or '.'", g.id));
    }
    Ok(Goal { id: g.id, goal: target(g.goal, "goal")?, start: g.start.map(|s| target(s, "start")).transpose()? })
}

/// A claimed goal file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Claimed {
    /// Its path under `processing/`.
    pub path: PathBuf,
    /// Its file stem (the result's name when the id cannot be read).
    pub stem: String,
}

/// The inbox and its subdirectories.
#[derive(Debug, Clone)]
pub struct Inbox {
    root: PathBuf,
    max_bytes: u64,
}

impl Inbox {
    /// Opens (creating) the inbox at `root`.
    pub fn open(root: &Path, max_bytes: u64) -> std::io::Result<Inbox> {
        for d in ["", "processing", "done", "failed"] {
            std::fs::create_dir_all(root.join(d))?;
        }
        Ok(Inbox { root: root.into(), max_bytes })
    }

    fn dir(&self, d: &str) -> PathBuf {
        self.root.join(d)
    }

    fn json_files(dir: &Path) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|e| e == "json") && p.is_file())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }

    /// The next goal to work on: one left in `processing/` first, else the
    /// oldest-named file of the inbox, claimed.
    pub fn next(&self) -> Option<Claimed> {
        let stem = |p: &Path| p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if let Some(p) = Self::json_files(&self.dir("processing")).into_iter().next() {
            return Some(Claimed { stem: stem(&p), path: p });
        }
        for p in Self::json_files(&self.root) {
            let to = self.dir("processing").join(p.file_name()?);
            if std::fs::rename(&p, &to).is_ok() {
                return Some(Claimed { stem: stem(&to), path: to });
            }
        }
        None
    }

    /// Reads and validates a claimed goal (size-limited).
    pub fn read(&self, c: &Claimed) -> Result<Goal, String> {
        let len = std::fs::metadata(&c.path).map_err(|e| format!("cannot read the goal file: {e}"))?.len();
        if len > self.max_bytes {
            return Err(format!("the goal file is {len} bytes, over the limit of {}", self.max_bytes));
        }
        let text = std::fs::read_to_string(&c.path).map_err(|e| format!("cannot read the goal file: {e}"))?;
        parse_goal(&text)
    }

    /// True when a result for `id` exists already.
    pub fn finished(&self, id: &str) -> bool {
        self.dir("done").join(format!("{id}.json")).exists() || self.dir("failed").join(format!("{id}.json")).exists()
    }

    /// Writes the result and removes the claimed file.
    pub fn finish(&self, c: &Claimed, id: &str, done: bool, result: &Value) -> std::io::Result<PathBuf> {
        let dir = self.dir(if done { "done" } else { "failed" });
        let out = dir.join(format!("{id}.json"));
        let tmp = dir.join(format!(".{id}.json.tmp"));
        std::fs::write(&tmp, serde_json::to_vec_pretty(result).expect("serialisable"))?;
        std::fs::rename(&tmp, &out)?;
        std::fs::remove_file(&c.path)?;
        Ok(out)
    }

    /// Removes a claimed file whose result already exists.
    pub fn discard(&self, c: &Claimed) {
        let _ = std::fs::remove_file(&c.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goals_parse_and_bad_ones_say_why() {
        let g = parse_goal(r#"{"id": "g-1", "goal": {"cell": [3, 4]}}"#).unwrap();
        assert_eq!(g.goal, Target::Cell(Cell::new(3, 4)));
        let g = parse_goal(r#"{"id": "g2", "goal": {"lat": 32.7, "lon": -117.1}, "start": {"cell": [0, 0]}}"#).unwrap();
        assert!(matches!(g.start, Some(Target::Cell(_))));
        for (text, needle) in [
            (r#"{"id": "../x", "goal": {"cell": [1, 1]}}"#, "`id`"),
            (r#"{"id": "a", "goal": {"cell": [1, 1], "lat": 3}}"#, "`goal` must be"),
            (r#"{"id": "a", "goal": {"lat": 95, "lon": 0}}"#, "not a valid latitude"),
            (r#"{"id": "a", "goal": {"cell": [1, 1]}, "extra": 1}"#, "unknown field"),
            (r#"{"id": "a"#, "not a valid goal file"),
        ] {
            let e = parse_goal(text).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }

    #[test]
    fn claims_are_atomic_and_processing_comes_first() {
        let d = tempfile::tempdir().unwrap();
        let inbox = Inbox::open(d.path(), 1024).unwrap();
        std::fs::write(d.path().join("b.json"), "{}").unwrap();
        std::fs::write(d.path().join("processing/a.json"), "{}").unwrap();
        let first = inbox.next().unwrap();
        assert_eq!(first.stem, "a");
        inbox.finish(&first, "a", true, &serde_json::json!({"ok": true})).unwrap();
        assert!(inbox.finished("a"));
        let second = inbox.next().unwrap();
        assert_eq!(second.path, d.path().join("processing/b.json"));
        assert!(!d.path().join("b.json").exists());
        assert_eq!(inbox.next(), Some(second), "an unfinished claim is offered again");
    }
}
