//! The daemon's TOML configuration, validated at start with errors that
//! name the key and the reason. Every key is documented in the README.

use crate::request::{
    LinkSettings, MissionSettings, Names, RawLink, RawMission, RawSearch, RequestError, SearchSettings,
};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Why the configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown key, or a value of the wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// What toml said (with the key and line).
        message: String,
    },
    /// A value that is well-typed but not allowed.
    #[error("{file}: `{key}` {reason}")]
    Invalid {
        /// The file.
        file: String,
        /// The key, as `table.key`.
        key: String,
        /// Why.
        reason: String,
    },
}

/// `[link]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSection {
    /// rust-mavlink address.
    pub address: String,
    /// Our system id.
    #[serde(default = "d_system")]
    pub system_id: u8,
    /// Our component id.
    #[serde(default = "d_component")]
    pub component_id: u8,
    /// Mission-protocol timeout, ms.
    #[serde(default = "d_timeout")]
    pub timeout_ms: u64,
    /// Timeout per requested item during downloads, ms.
    #[serde(default = "d_item_timeout")]
    pub item_timeout_ms: u64,
    /// Retries per message.
    #[serde(default = "d_retries")]
    pub retries: u32,
    /// Reconnect when the autopilot has been silent this long, ms.
    #[serde(default = "d_silence")]
    pub silence_timeout_ms: u64,
    /// First reconnect delay, ms (doubles up to `reconnect_max_ms`).
    #[serde(default = "d_backoff")]
    pub reconnect_min_ms: u64,
    /// Longest reconnect delay, ms.
    #[serde(default = "d_backoff_max")]
    pub reconnect_max_ms: u64,
    /// MAVLink 2 signing key file (32 raw bytes or 64 hex digits).
    pub signing_key: Option<PathBuf>,
    /// Systems besides the autopilot whose `DO_REPOSITION` goals are taken
    /// (ground stations); goals from any other system are refused.
    #[serde(default)]
    pub goal_systems: Vec<u8>,
    /// `udpin` only: peers (`IP` or `IP:PORT`) whose datagrams are taken;
    /// empty takes only the address the autopilot's first heartbeat came
    /// from. A `udpout` link takes only its destination's.
    #[serde(default)]
    pub allow_peers: Vec<String>,
}

/// `[planner]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSection {
    /// The map file.
    pub map: PathBuf,
    /// Heuristic name, as `riskplan plan --heuristic`.
    #[serde(default = "d_heuristic")]
    pub heuristic: String,
    /// Search algorithm, as `--search`: `asd` or `asd-paper`.
    #[serde(default = "d_search")]
    pub search: String,
    /// Minimum accumulated safety (default 0.9), or instead:
    pub threshold: Option<f64>,
    /// A target level of safety, fatalities per flight hour, as `--tls`:
    /// the threshold becomes exp(-tls x flight_hours).
    pub tls: Option<f64>,
    /// The flight's duration for `tls`, hours, as `--flight-hours`.
    pub flight_hours: Option<f64>,
    /// FOCAL bound, as `--focal-w` (1 keeps routes optimal).
    #[serde(default = "d_focal_w")]
    pub focal_w: f64,
    /// How routes are flown, as `--legs`: `straight` (default), `grid` or `shortest`.
    #[serde(default = "d_legs")]
    pub legs: String,
    /// Prune by the least remaining risk (`--no-risk-bound` turns it off).
    #[serde(default = "d_true")]
    pub risk_bound: bool,
    /// Settle queries in set-up when possible (`--no-shortcut` turns it off).
    #[serde(default = "d_true")]
    pub shortcut: bool,
    /// Highest altitude above home any item may have, m.
    #[serde(default = "d_max_alt")]
    pub max_alt_m: f32,
    /// Flight altitude above home, m (default: the map's).
    pub altitude_m: Option<f32>,
    /// `land`, `rtl` or `none`.
    #[serde(default = "d_end")]
    pub end: String,
    /// Mission ground speed, m/s.
    pub speed_mps: Option<f32>,
    /// Upload a fence with every mission.
    #[serde(default = "d_true")]
    pub fence: bool,
    /// Most fence vertices.
    #[serde(default = "d_fence_vertices")]
    pub fence_max_vertices: usize,
    /// Replan and upload again when a map change breaks the active mission.
    #[serde(default = "d_true")]
    pub replan_on_map_change: bool,
    /// Directory with the transformer models (for the learned heuristics).
    pub models: Option<PathBuf>,
    /// For a GeoTIFF map: the cell size it is resampled to, m (default: its pixel size).
    pub cell_size_m: Option<f64>,
    /// For a GeoTIFF map, as `--risk-model`: `direct` or `density[:area=..,failure=..,shelter=..]`.
    pub risk_model: Option<String>,
    /// The Riskmap2.0 model file, as `--model`.
    pub model: Option<PathBuf>,
}

/// `[goals]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalsSection {
    /// Directory where goal files arrive.
    pub inbox: PathBuf,
    /// Largest accepted goal file, bytes.
    #[serde(default = "d_max_bytes")]
    pub max_file_bytes: u64,
    /// How often the inbox is looked at, ms.
    #[serde(default = "d_poll")]
    pub poll_ms: u64,
    /// Attempts per goal when the link fails before it is marked failed.
    #[serde(default = "d_attempts")]
    pub attempts: u32,
}

/// `[record]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordSection {
    /// Directory for the `.tlog` and `.jsonl` recordings.
    pub dir: PathBuf,
}

/// The whole configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The link.
    pub link: LinkSection,
    /// The planner.
    pub planner: PlannerSection,
    /// The inbox.
    pub goals: GoalsSection,
    /// The recordings.
    pub record: RecordSection,
    /// `[planner]`'s search settings, validated.
    #[serde(skip)]
    pub search: SearchSettings,
    /// `[planner]`'s mission settings, validated.
    #[serde(skip)]
    pub mission: MissionSettings,
    /// `[link]`, validated (set by [`Config::load`]).
    #[serde(skip)]
    link_settings: Option<LinkSettings>,
    /// How `planner.map` is read (`planner.cell_size_m`, `planner.risk_model`), validated.
    #[serde(skip)]
    pub load: crate::grid::LoadOptions,
}

fn d_system() -> u8 {
    245
}
fn d_component() -> u8 {
    191
}
fn d_timeout() -> u64 {
    1500
}
fn d_item_timeout() -> u64 {
    250
}
fn d_retries() -> u32 {
    crate::link::transfer::DEFAULT_RETRIES
}
fn d_silence() -> u64 {
    3000
}
fn d_backoff() -> u64 {
    250
}
fn d_backoff_max() -> u64 {
    5000
}
fn d_heuristic() -> String {
    "exact".into()
}
/// A named choice of the TOML, read by the same table as its flag (clap's
/// [`clap::ValueEnum`] on the domain type).
fn choice<T: clap::ValueEnum>(file: &str, key: &str, value: &str) -> Result<T, ConfigError> {
    T::from_str(value, false).map_err(|_| {
        let names: Vec<String> = T::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value())
            .map(|v| v.get_name().to_string())
            .collect();
        ConfigError::Invalid {
            file: file.into(),
            key: key.into(),
            reason: format!("unknown value \"{value}\"; use {}", names.join(", ")),
        }
    })
}

/// `planner.threshold`, or the one `planner.tls` gives over `planner.flight_hours`.
fn threshold_of(p: &PlannerSection) -> Result<crate::search::Threshold, RequestError> {
    let names = Names::Section("planner");
    let bad = |key: &str, reason: String| Err(RequestError { field: names.of(key), reason });
    match (p.threshold, p.tls, p.flight_hours) {
        (Some(_), Some(_), _) => {
            bad("tls", "give planner.threshold or planner.tls (with flight_hours), not both".into())
        }
        (_, Some(t), Some(h)) => match crate::search::Threshold::from_target(t, h) {
            Some(threshold) => Ok(threshold),
            None => bad("tls", format!("tls {t} and flight_hours {h} must both be positive numbers")),
        },
        (_, Some(_), None) => bad("flight_hours", "planner.tls needs the flight's duration in hours".into()),
        (_, None, Some(_)) => bad("tls", "planner.flight_hours is the duration for planner.tls".into()),
        (t, None, None) => crate::request::threshold(t.unwrap_or(0.9), names),
    }
}

fn d_search() -> String {
    "asd".into()
}
fn d_legs() -> String {
    "straight".into()
}
fn d_focal_w() -> f64 {
    1.0
}
fn d_max_alt() -> f32 {
    crate::mission::GateLimits::default().max_alt_m
}
fn d_end() -> String {
    "land".into()
}
fn d_true() -> bool {
    true
}
fn d_fence_vertices() -> usize {
    256
}
fn d_max_bytes() -> u64 {
    64 * 1024
}
fn d_poll() -> u64 {
    50
}
fn d_attempts() -> u32 {
    5
}

/// The largest configuration file read, bytes.
const MAX_CONFIG_BYTES: u64 = 1 << 20;

impl Config {
    /// `[link]`, validated once by [`Config::load`].
    pub fn link_settings(&self) -> &LinkSettings {
        self.link_settings.as_ref().expect("Config::load validates [link]")
    }

    /// Reads and validates `path`; relative paths in it are relative to the file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let file = path.display().to_string();
        // A regular file of at most 1 MiB: /dev/zero or a FIFO must fail at once, not fill memory or hang.
        let text = crate::bounded::read_bounded_text(path, MAX_CONFIG_BYTES)
            .map_err(|source| ConfigError::Io { file: file.clone(), source })?;
        let mut cfg: Config =
            toml::from_str(&text).map_err(|e| ConfigError::Parse { file: file.clone(), message: e.to_string() })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let fix = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        fix(&mut cfg.planner.map);
        fix(&mut cfg.goals.inbox);
        fix(&mut cfg.record.dir);
        if let Some(k) = cfg.link.signing_key.as_mut() {
            fix(k);
        }
        if let Some(m) = cfg.planner.models.as_mut() {
            fix(m);
        }
        if let Some(m) = cfg.planner.model.as_mut() {
            fix(m);
        }
        let bad = |key: &str, reason: String| Err(ConfigError::Invalid { file: file.clone(), key: key.into(), reason });
        let p = &cfg.planner;
        let invalid = |e: RequestError| ConfigError::Invalid { file: file.clone(), key: e.field, reason: e.reason };
        let raw = RawSearch {
            heuristic: p.heuristic.clone(),
            search: choice(&file, "planner.search", &p.search)?,
            threshold: threshold_of(p).map_err(invalid)?,
            risk_bound: p.risk_bound,
            shortcut: p.shortcut,
            focal_w: p.focal_w,
            legs: choice(&file, "planner.legs", &p.legs)?,
        };
        let runtime = crate::heuristic::onnx::RuntimeSettings {
            models: p.models.clone(),
            model: p.model.clone(),
            ..Default::default()
        };
        cfg.search = SearchSettings::new(&raw, Names::Section("planner")).map_err(invalid)?.with_runtime(runtime);
        if let Some(c) = p.cell_size_m.filter(|c| !(*c > 0.0 && *c <= crate::grid::MAX_CELL_M)) {
            return bad(
                "planner.cell_size_m",
                format!("is {c}; it must be in (0, {}] metres", crate::grid::MAX_CELL_M),
            );
        }
        let risk_model = match p.risk_model.as_deref() {
            None => Default::default(),
            Some(s) => match crate::grid::geotiff::RiskModel::parse(s) {
                Ok(m) => m,
                Err(reason) => return bad("planner.risk_model", reason),
            },
        };
        cfg.load = crate::grid::LoadOptions { origin: None, cell_size_m: p.cell_size_m, risk_model };
        let raw = RawMission {
            altitude_m: p.altitude_m,
            speed_mps: p.speed_mps,
            end: choice(&file, "planner.end", &p.end)?,
            max_alt_m: p.max_alt_m,
        };
        cfg.mission = MissionSettings::new(&raw, false, Names::Section("planner")).map_err(invalid)?;
        let mut peers = Vec::new();
        for (k, p) in cfg.link.allow_peers.iter().enumerate() {
            match crate::link::Peer::parse(p) {
                Ok(peer) => peers.push(peer),
                Err(reason) => return bad(&format!("link.allow_peers[{k}]"), reason),
            }
        }
        let raw = RawLink {
            address: cfg.link.address.clone(),
            system_id: cfg.link.system_id,
            component_id: cfg.link.component_id,
            // The autopilot's heartbeat is awaited as long as its silence is tolerated.
            discover_timeout_ms: cfg.link.silence_timeout_ms.max(1000),
            timeout_ms: cfg.link.timeout_ms,
            item_timeout_ms: cfg.link.item_timeout_ms,
            retries: cfg.link.retries,
            allow_peers: peers,
            signing_key: cfg.link.signing_key.clone(),
        };
        cfg.link_settings = Some(LinkSettings::new(&raw, Names::Section("link")).map_err(invalid)?);
        if cfg.link.reconnect_min_ms == 0 || cfg.link.reconnect_max_ms < cfg.link.reconnect_min_ms {
            return bad("link.reconnect_min_ms", "must be positive and at most link.reconnect_max_ms".into());
        }
        if cfg.goals.attempts == 0 {
            return bad("goals.attempts", "must be at least 1".into());
        }
        let positive = [
            ("link.silence_timeout_ms", cfg.link.silence_timeout_ms),
            ("goals.poll_ms", cfg.goals.poll_ms),
            ("goals.max_file_bytes", cfg.goals.max_file_bytes),
            ("planner.fence_max_vertices", cfg.planner.fence_max_vertices as u64),
        ];
        if let Some((key, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return bad(key, "is 0; it must be positive".into());
        }
        if cfg.goals.inbox.exists() && !cfg.goals.inbox.is_dir() {
            return bad("goals.inbox", format!("{} is a file, not a directory", cfg.goals.inbox.display()));
        }
        if cfg.record.dir.exists() && !cfg.record.dir.is_dir() {
            return bad("record.dir", format!("{} is a file, not a directory", cfg.record.dir.display()));
        }
        if let Some(m) = &cfg.planner.models {
            if !m.is_dir() {
                return bad("planner.models", format!("{} is not a directory of ONNX models", m.display()));
            }
        }
        if let Some(m) = &cfg.planner.model {
            if !m.is_file() {
                return bad("planner.model", format!("{} is not an ONNX model file", m.display()));
            }
        }
        if !cfg.planner.map.exists() {
            return bad("planner.map", format!("{} does not exist", cfg.planner.map.display()));
        }
        Ok(cfg)
    }
}

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Input: ConfigError);

#[cfg(test)]
mod tests {
    use super::*;

    /// Loads a configuration with `link_extra` in `[link]` and `planner_extra` in `[planner]`.
    fn load(dir: &Path, link_extra: &str, planner_extra: &str, goals_extra: &str) -> Result<Config, ConfigError> {
        let map = Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/city/demo.json");
        let text = format!(
            "[link]\naddress = \"udpout:127.0.0.1:14550\"\n{link_extra}\n[planner]\nmap = \"{}\"\n{planner_extra}\n\
             [goals]\ninbox = \"inbox\"\n{goals_extra}\n[record]\ndir = \"logs\"\n",
            map.display()
        );
        let p = dir.join("d.toml");
        std::fs::write(&p, text).unwrap();
        Config::load(&p)
    }

    #[test]
    fn devices_and_unknown_link_schemes_fail_at_start() {
        let e = Config::load(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(e.contains("/dev/zero") && e.contains("not a regular file"), "{e}");
        let d = tempfile::tempdir().unwrap();
        let map = Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/city/demo.json");
        let p = d.path().join("d.toml");
        std::fs::write(
            &p,
            format!(
                "[link]\naddress = \"foo:bar\"\n[planner]\nmap = \"{}\"\n[goals]\ninbox = \"i\"\n[record]\ndir = \"l\"\n",
                map.display()
            ),
        )
        .unwrap();
        let e = Config::load(&p).unwrap_err().to_string();
        assert!(e.contains("`link.address`") && e.contains("schemes: udpin"), "{e}");
    }

    #[test]
    fn values_that_make_no_sense_fail_at_start_naming_the_key() {
        let d = tempfile::tempdir().unwrap();
        assert!(load(d.path(), "", "", "").is_ok());
        std::fs::write(d.path().join("afile"), "x").unwrap();
        let cases = [
            ("silence_timeout_ms = 0", "", "", "`link.silence_timeout_ms`"),
            ("timeout_ms = 0", "", "", "`link.timeout_ms`"),
            ("", "altitude_m = -5.0", "", "`planner.altitude_m`"),
            ("", "altitude_m = 1000.0", "", "`planner.altitude_m`"),
            ("", "speed_mps = 0.0", "", "`planner.speed_mps`"),
            ("", "models = \"no-such-dir\"", "", "`planner.models`"),
            ("", "threshold = 0.0", "", "`planner.threshold`"),
            ("", "threshold = 0.9\ntls = 1e-6\nflight_hours = 1.0", "", "`planner.tls`"),
            ("", "tls = 1e-6", "", "`planner.flight_hours`"),
            ("", "tls = -1.0\nflight_hours = 1.0", "", "`planner.tls`"),
            ("", "", "poll_ms = 0", "`goals.poll_ms`"),
            ("system_id = 0", "", "", "`link.system_id`"),
            ("component_id = 0", "", "", "`link.component_id`"),
        ];
        for (link, planner, goals, key) in cases {
            let e = load(d.path(), link, planner, goals).unwrap_err().to_string();
            assert!(e.contains(key), "{link} {planner} {goals}: {e}");
        }
        // A target level of safety instead of a threshold, as `--tls` and `--flight-hours`.
        let c = load(d.path(), "", "tls = 1e-6\nflight_hours = 0.5", "").unwrap();
        assert_eq!(c.search.threshold().get(), (-5e-7f64).exp());
        // An inbox that is a file.
        let map = Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/city/demo.json");
        let text = format!(
            "[link]\naddress = \"udpout:127.0.0.1:14550\"\n[planner]\nmap = \"{}\"\n[goals]\ninbox = \"afile\"\n[record]\ndir = \"logs\"\n",
            map.display()
        );
        std::fs::write(d.path().join("f.toml"), text).unwrap();
        let e = Config::load(&d.path().join("f.toml")).unwrap_err().to_string();
        assert!(e.contains("`goals.inbox`") && e.contains("is a file"), "{e}");
    }
}
