//! The goal inbox: JSON goal files claimed atomically and finished exactly
//! once, even across crashes.
//!
//! A file `inbox/X.json` is claimed by renaming it to `processing/X.json`
//! (atomic on one filesystem). It is finished by writing `done/ID.json` or
//! `failed/ID.json` (to a temporary name, then renamed) and only then
//! removing the claimed file. At start, anything left in `processing/` is
//! taken up again first; a claimed goal whose result already exists is a
//! goal that finished just before a crash, and is only tidied away. A new
//! goal whose id was used before is not: it fails under a name of its own.
//! Only complete files are claimed: names starting with `.` (the usual
//! "being written" name) are left alone until renamed. A goal whose result
//! cannot be written is set aside instead of being taken up again.

use crate::grid::{Cell, LatLon};
use crate::request::GoalId;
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
    pub id: GoalId,
    /// Where to go.
    pub goal: Target,
    /// Where to start (default: the vehicle's position).
    pub start: Option<Target>,
}

fn target(t: TargetJson, field: &str) -> Result<Target, String> {
    match (t.lat, t.lon, t.cell) {
        (Some(lat), Some(lon), None) => {
            LatLon::new(lat, lon).map(Target::LatLon).map_err(|reason| format!("`{field}` {reason}"))
        }
        (None, None, Some([x, y])) => Ok(Target::Cell(Cell::new(x, y))),
        _ => Err(format!("`{field}` must be {{\"lat\": .., \"lon\": ..}} or {{\"cell\": [x, y]}}")),
    }
}

/// Parses goal file text; the error says, in words, what is wrong.
pub fn parse_goal(text: &str) -> Result<Goal, String> {
    crate::strict_json::check_unique_keys(text).map_err(|e| format!("not a valid goal file: {e}"))?;
    let g: GoalJson = serde_json::from_str(text).map_err(|e| format!("not a valid goal file: {e}"))?;
    let id = GoalId::new(&g.id).map_err(|e| format!("`id` {}", e.reason))?;
    Ok(Goal { id, goal: target(g.goal, "goal")?, start: g.start.map(|s| target(s, "start")).transpose()? })
}

/// Reads and parses a goal file of at most `max_bytes` (UTF-8 JSON).
pub fn read_goal_file(path: &Path, max_bytes: u64) -> Result<Goal, String> {
    let text =
        crate::bounded::read_bounded_text(path, max_bytes).map_err(|e| format!("cannot read the goal file: {e}"))?;
    parse_goal(&text)
}

/// A claimed goal file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Claimed {
    /// Taken up again from `processing/` (left there by a crash), not freshly claimed.
    pub recovered: bool,
    /// Its path under `processing/`.
    pub path: PathBuf,
    /// Its file stem (the result's name when the id cannot be read).
    pub stem: String,
}

/// The inbox and its subdirectories, locked for one daemon.
#[derive(Debug)]
pub struct Inbox {
    root: PathBuf,
    max_bytes: u64,
    /// Claims set aside whose files could not even be renamed: never offered again.
    stuck: std::collections::HashSet<PathBuf>,
    /// Entries already reported as not taken (links, FIFOs, `.JSON`).
    reported: std::collections::HashSet<PathBuf>,
    /// `.riskplan.lock`, locked while this daemon runs (released when the process ends, even by kill -9).
    _lock: std::fs::File,
}

/// Why an inbox cannot be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// A directory or the lock file could not be made.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Another daemon works on it.
    #[error("{inbox}: another riskplan daemon (pid {pid}) works on this inbox; one daemon per inbox (stop it, or give this one its own goals.inbox)")]
    Locked {
        /// The inbox.
        inbox: String,
        /// The other daemon's process id, as it wrote it.
        pid: String,
    },
}

impl Inbox {
    /// Opens (creating) the inbox at `root` and locks it for this process.
    pub fn open(root: &Path, max_bytes: u64) -> Result<Inbox, OpenError> {
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |source| OpenError::Io { path, source }
        };
        for d in ["", "processing", "done", "failed"] {
            std::fs::create_dir_all(root.join(d)).map_err(io(&root.join(d)))?;
        }
        let lock_path = root.join(".riskplan.lock");
        let mut lock = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&lock_path)
            .map_err(io(&lock_path))?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let pid = std::fs::read_to_string(&lock_path).unwrap_or_default().trim().to_string();
                let pid = if pid.is_empty() { "unknown".into() } else { pid };
                return Err(OpenError::Locked { inbox: root.display().to_string(), pid });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(&lock_path)(e)),
        }
        {
            use std::io::Write;
            lock.set_len(0).map_err(io(&lock_path))?;
            writeln!(lock, "{}", std::process::id()).map_err(io(&lock_path))?;
        }
        Ok(Inbox { root: root.into(), max_bytes, stuck: Default::default(), reported: Default::default(), _lock: lock })
    }

    fn dir(&self, d: &str) -> PathBuf {
        self.root.join(d)
    }

    /// The goal files of `dir` (regular `*.json` files, not links), sorted,
    /// and the entries that look meant as goals but are not taken, with why.
    fn json_files(dir: &Path) -> (Vec<PathBuf>, Vec<(PathBuf, &'static str)>) {
        let (mut goals, mut refused) = (Vec::new(), Vec::new());
        for e in std::fs::read_dir(dir).into_iter().flatten().filter_map(Result::ok) {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            // `symlink_metadata`: a link is never followed (its target may be anything, anywhere).
            let Ok(meta) = std::fs::symlink_metadata(&p) else { continue };
            if name.starts_with('.') || meta.is_dir() {
                continue;
            }
            let json = p.extension().is_some_and(|e| e == "json");
            if json && meta.file_type().is_file() {
                goals.push(p);
            } else if json && meta.file_type().is_symlink() {
                refused.push((p, "a symbolic link: goals must be regular files in the inbox (links are not followed)"));
            } else if json {
                refused.push((p, "not a regular file (a FIFO, a device or a socket)"));
            } else if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) {
                refused.push((p, "its extension is not `.json` in lower case, which is all the inbox takes"));
            }
        }
        goals.sort();
        (goals, refused)
    }

    /// Says once, per entry, why something in the inbox is not taken as a goal.
    fn report_refused(&mut self, refused: Vec<(PathBuf, &'static str)>) {
        for (p, why) in refused {
            if self.reported.insert(p.clone()) {
                tracing::warn!(file = %p.display(), "not taken as a goal: {why}");
            }
        }
    }

    /// The next goal to work on: one left in `processing/` first, else the
    /// oldest-named file of the inbox, claimed.
    pub fn claim_next(&mut self) -> Option<Claimed> {
        let stem = |p: &Path| p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let (claimed, refused) = Self::json_files(&self.dir("processing"));
        self.report_refused(refused);
        if let Some(p) = claimed.into_iter().find(|p| !self.stuck.contains(p)) {
            return Some(Claimed { recovered: true, stem: stem(&p), path: p });
        }
        let (goals, refused) = Self::json_files(&self.root);
        self.report_refused(refused);
        for p in goals {
            let to = self.dir("processing").join(p.file_name()?);
            if to.exists() {
                continue; // a claim of the same name is set aside
            }
            if std::fs::rename(&p, &to).is_ok() {
                return Some(Claimed { recovered: false, stem: stem(&to), path: to });
            }
        }
        None
    }

    /// Reads and validates a claimed goal (size-limited).
    pub fn read(&self, c: &Claimed) -> Result<Goal, String> {
        read_goal_file(&c.path, self.max_bytes)
    }

    /// True when a result for `id` exists already.
    pub fn finished(&self, id: &str) -> bool {
        self.dir("done").join(format!("{id}.json")).exists() || self.dir("failed").join(format!("{id}.json")).exists()
    }

    /// Writes the result and removes the claimed file.
    pub fn finish(&self, c: &Claimed, id: &str, done: bool, result: &Value) -> std::io::Result<PathBuf> {
        self.finish_as(c, id, done, result)
    }

    /// A goal whose id is already used: it fails as `failed/ID.dup-STEM-MS.json`,
    /// and the first goal's result stays as it is.
    pub fn finish_duplicate(&self, c: &Claimed, id: &str, result: &Value) -> std::io::Result<PathBuf> {
        let ms = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis());
        self.finish_as(c, &format!("{id}.dup-{}-{ms}", c.stem), false, result)
    }

    /// Sets a claim aside when its result cannot be written, so that it is
    /// not taken up (and uploaded) again and again: renamed to
    /// `processing/NAME.json.unfinished`, or, if even that fails, skipped
    /// for as long as the daemon runs.
    pub fn set_aside(&mut self, c: &Claimed) {
        let mut aside = c.path.clone().into_os_string();
        aside.push(".unfinished");
        if std::fs::rename(&c.path, &aside).is_err() {
            self.stuck.insert(c.path.clone());
        }
    }

    /// Writes the result as `NAME.json`, or, when a result of that name is
    /// there already (a result is never overwritten), `NAME.N.json`.
    fn finish_as(&self, c: &Claimed, name: &str, done: bool, result: &Value) -> std::io::Result<PathBuf> {
        let dir = self.dir(if done { "done" } else { "failed" });
        let tmp = dir.join(format!(".{name}.json.tmp"));
        std::fs::write(&tmp, serde_json::to_vec_pretty(result).expect("serialisable"))?;
        let mut n = 0u32;
        let out = loop {
            let out = dir.join(if n == 0 { format!("{name}.json") } else { format!("{name}.{n}.json") });
            // A hard link fails where the name exists: no result is replaced.
            match std::fs::hard_link(&tmp, &out) {
                Ok(()) => break out,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 10_000 => n += 1,
                Err(e) => {
                    let _ = std::fs::remove_file(&tmp);
                    return Err(e);
                }
            }
        };
        std::fs::remove_file(&tmp)?;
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
            (r#"{"id": "a", "goal": {"lat": 95, "lon": 0}}"#, "`goal` (95, 0) is not a latitude in [-90, 90]"),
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
        let mut inbox = Inbox::open(d.path(), 1024).unwrap();
        match Inbox::open(d.path(), 1024) {
            Err(e @ OpenError::Locked { .. }) => {
                assert!(e.to_string().contains(&format!("pid {}", std::process::id())), "{e}")
            }
            other => panic!("a second open of a locked inbox: {other:?}"),
        }
        std::fs::write(d.path().join("b.json"), "{}").unwrap();
        std::fs::write(d.path().join("processing/a.json"), "{}").unwrap();
        let first = inbox.claim_next().unwrap();
        assert_eq!(first.stem, "a");
        inbox.finish(&first, "a", true, &serde_json::json!({"ok": true})).unwrap();
        assert!(inbox.finished("a"));
        let second = inbox.claim_next().unwrap();
        assert_eq!(second.path, d.path().join("processing/b.json"));
        assert!(!d.path().join("b.json").exists());
        assert_eq!(
            inbox.claim_next().map(|c| c.path),
            Some(second.path.clone()),
            "an unfinished claim is offered again"
        );
        assert!(inbox.claim_next().unwrap().recovered);
    }

    #[test]
    #[cfg(unix)]
    fn links_fifos_and_upper_case_names_are_not_goals() {
        let d = tempfile::tempdir().unwrap();
        let outside = d.path().join("outside.json");
        std::fs::write(&outside, r#"{"id": "secret", "goal": {"cell": [1, 1]}}"#).unwrap();
        let root = d.path().join("inbox");
        let mut inbox = Inbox::open(&root, 1024).unwrap();
        std::os::unix::fs::symlink(&outside, root.join("link.json")).unwrap();
        std::os::unix::fs::symlink("/dev/zero", root.join("zero.json")).unwrap();
        std::fs::write(root.join("UPPER.JSON"), "{}").unwrap();
        let fifo = std::process::Command::new("mkfifo").arg(root.join("pipe.json")).status().unwrap();
        assert!(fifo.success());
        assert_eq!(inbox.claim_next(), None, "none of them is claimed, and nothing hangs");
        assert_eq!(inbox.reported.len(), 4, "each is reported once: {:?}", inbox.reported);
        assert!(root.join("link.json").exists() && outside.exists(), "nothing is moved");
    }

    #[test]
    fn files_being_written_are_left_alone_and_stuck_claims_set_aside() {
        let d = tempfile::tempdir().unwrap();
        let mut inbox = Inbox::open(d.path(), 1024).unwrap();
        std::fs::write(d.path().join(".half.json"), "{").unwrap();
        std::fs::write(d.path().join("goal.json.tmp"), "{").unwrap();
        assert_eq!(inbox.claim_next(), None, "dot-files and .tmp files are not goals yet");
        std::fs::write(d.path().join("goal.json"), "{}").unwrap();
        let c = inbox.claim_next().unwrap();
        assert!(!c.recovered);
        inbox.set_aside(&c);
        assert_eq!(inbox.claim_next(), None, "a claim set aside is not offered again");
        assert!(d.path().join("processing/goal.json.unfinished").exists());
        std::fs::write(d.path().join("goal.json"), "{}").unwrap();
        let again = inbox.claim_next().unwrap();
        let r = inbox.finish(&again, "a", true, &serde_json::json!({"first": true})).unwrap();
        std::fs::write(d.path().join("goal.json"), "{}").unwrap();
        let dup = inbox.claim_next().unwrap();
        let f = inbox.finish_duplicate(&dup, "a", &serde_json::json!({"status": "failed"})).unwrap();
        assert_ne!(f, r);
        assert!(f.file_name().unwrap().to_string_lossy().starts_with("a.dup-goal-"), "{f:?}");
        assert!(std::fs::read_to_string(&r).unwrap().contains("first"), "the first result is kept");
    }
}
