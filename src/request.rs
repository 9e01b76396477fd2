//! Validated requests: what the command line, the daemon's TOML and goal
//! files say, checked once into types that cannot hold a bad value.
//!
//! Every entry point (`plan`, `upload`, the daemon, `replay`) fills a raw
//! struct ([`RawSearch`], [`RawMission`]) from its own syntax and calls the
//! one validation here, which names the offending field the way that entry
//! point spells it (`--threshold` or `planner.threshold`).

use crate::grid::{Cell, GridError, RiskMap};
use crate::heuristic::onnx::RuntimeSettings;
use crate::mission::legs::{self, Legs};
use crate::mission::{EndAction, GateLimits};
use crate::search::{Algorithm, SearchOptions};

/// A value that does not make sense, with the field as its source spells it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct RequestError {
    /// The flag or key, e.g. `--threshold` or `planner.threshold`.
    pub field: String,
    /// Why the value is refused.
    pub reason: String,
}

/// How an entry point spells its fields.
#[derive(Debug, Clone, Copy)]
pub enum Names<'a> {
    /// The flags of a command line as its clap definition names them: the
    /// argument whose id is the canonical field (`altitude_m`) gives its
    /// long flag (`--alt`).
    Flags(&'a clap::Command),
    /// Keys of a TOML section: `planner.threshold`.
    Section(&'a str),
}

impl Names<'_> {
    /// The name of canonical field `key` for this entry point.
    pub fn of(self, key: &str) -> String {
        match self {
            Names::Flags(cmd) => match cmd.get_arguments().find(|a| a.get_id() == key).and_then(|a| a.get_long()) {
                Some(long) => format!("--{long}"),
                None => format!("--{}", key.replace('_', "-")),
            },
            Names::Section(s) => format!("{s}.{key}"),
        }
    }

    fn bad<T>(self, key: &str, reason: String) -> Result<T, RequestError> {
        Err(RequestError { field: self.of(key), reason })
    }
}

pub use crate::search::Threshold;

/// [`Threshold::new`], naming field `threshold` as `names` spells it.
pub fn threshold(v: f64, names: Names) -> Result<Threshold, RequestError> {
    Threshold::new(v).map_err(|e| RequestError { field: names.of("threshold"), reason: e.to_string() })
}

/// Raw search settings, as an entry point read them.
#[derive(Debug, Clone)]
pub struct RawSearch {
    /// Heuristic name (see [`crate::search::HEURISTIC_NAMES`]).
    pub heuristic: String,
    /// The search.
    pub search: Algorithm,
    /// Safety threshold.
    pub threshold: Threshold,
    /// Prune by the least remaining risk.
    pub risk_bound: bool,
    /// Settle queries in set-up when the least-risk shortest route is feasible.
    pub shortcut: bool,
    /// FOCAL bound.
    pub focal_w: f64,
    /// How routes are flown.
    pub legs: Legs,
}

impl Default for RawSearch {
    fn default() -> Self {
        RawSearch {
            heuristic: "exact".into(),
            search: Algorithm::Asd,
            threshold: Threshold::default(),
            risk_bound: true,
            shortcut: true,
            focal_w: 1.0,
            legs: Legs::Straight,
        }
    }
}

/// Validated search settings: every option `plan` has, for every entry point.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSettings {
    heuristic: &'static str,
    /// Where a learned heuristic finds its model and ONNX Runtime.
    runtime: RuntimeSettings,
    algorithm: Algorithm,
    threshold: Threshold,
    risk_bound: bool,
    shortcut: bool,
    focal_w: f64,
    legs: Legs,
}

impl SearchSettings {
    /// Validates `raw`.
    pub fn new(raw: &RawSearch, names: Names) -> Result<Self, RequestError> {
        let Some(&heuristic) = crate::search::HEURISTIC_NAMES.iter().find(|n| **n == raw.heuristic) else {
            return names.bad(
                "heuristic",
                format!(
                    "unknown heuristic `{}`; use one of {}",
                    raw.heuristic,
                    crate::search::HEURISTIC_NAMES.join(", ")
                ),
            );
        };
        if !(raw.focal_w >= 1.0 && raw.focal_w.is_finite()) {
            return names.bad("focal_w", format!("{} must be a number >= 1 (1 keeps routes optimal)", raw.focal_w));
        }
        Ok(SearchSettings {
            legs: raw.legs,
            heuristic,
            algorithm: raw.search,
            threshold: raw.threshold,
            risk_bound: raw.risk_bound,
            shortcut: raw.shortcut,
            focal_w: raw.focal_w,
            runtime: RuntimeSettings::default(),
        })
    }

    /// The same settings, a learned heuristic finding its model and ONNX
    /// Runtime by `runtime` (the default: the environment and search order
    /// of [`crate::heuristic::onnx`]).
    pub fn with_runtime(self, runtime: RuntimeSettings) -> Self {
        SearchSettings { runtime, ..self }
    }

    /// Where a learned heuristic finds its model and runtime.
    pub fn runtime(&self) -> &RuntimeSettings {
        &self.runtime
    }

    /// Exact ASD A* with the exact-distance heuristic at `threshold`.
    pub fn exact(threshold: Threshold) -> Self {
        SearchSettings { threshold, ..SearchSettings::default() }
    }

    /// The heuristic's name.
    pub fn heuristic(&self) -> &'static str {
        self.heuristic
    }

    /// The search algorithm.
    pub fn algorithm(&self) -> Algorithm {
        self.algorithm
    }

    /// The safety threshold.
    pub fn threshold(&self) -> Threshold {
        self.threshold
    }

    /// How routes are flown.
    pub fn legs(&self) -> Legs {
        self.legs
    }

    /// The FOCAL bound w.
    pub fn focal_w(&self) -> f64 {
        self.focal_w
    }

    /// The options for one search; `record` keeps the expansion order (pictures).
    pub fn options(&self, record: bool) -> SearchOptions {
        SearchOptions {
            threshold: self.threshold,
            risk_bound: self.risk_bound,
            shortcut: self.shortcut,
            record_expansions: record,
            focal_w: self.focal_w,
        }
    }
}

impl Default for SearchSettings {
    /// Exact ASD A*, exact heuristic, threshold 0.9.
    fn default() -> Self {
        SearchSettings::new(&RawSearch::default(), Names::Section("defaults")).expect("the defaults are valid")
    }
}

/// One planning query: start and goal on a map, both free cells on its grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanRequest {
    start: Cell,
    goal: Cell,
    margin: f64,
}

impl PlanRequest {
    /// Checks that `start` and `goal` lie on `map` and are not blocked.
    pub fn new(map: &RiskMap, start: Cell, goal: Cell) -> Result<Self, GridError> {
        map.grid.check_endpoint("start", start, &map.source)?;
        map.grid.check_endpoint("goal", goal, &map.source)?;
        Ok(PlanRequest { start, goal, margin: legs::planning_margin_cells(map.georef.cell_size_m) })
    }

    /// The cross-track margin straight legs keep, in cells (from the map's cell size).
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// The start cell.
    pub fn start(&self) -> Cell {
        self.start
    }

    /// The goal cell.
    pub fn goal(&self) -> Cell {
        self.goal
    }
}

/// Raw mission settings, as an entry point read them.
#[derive(Debug, Clone)]
pub struct RawMission {
    /// Flight altitude above home, m (default: the map's).
    pub altitude_m: Option<f32>,
    /// Ground speed, m/s (default: the autopilot's).
    pub speed_mps: Option<f32>,
    /// What the vehicle does at the goal.
    pub end: EndAction,
    /// Highest altitude above home any item may have, m.
    pub max_alt_m: f32,
}

impl Default for RawMission {
    fn default() -> Self {
        RawMission {
            altitude_m: None,
            speed_mps: None,
            end: EndAction::Land,
            max_alt_m: GateLimits::default().max_alt_m,
        }
    }
}

/// Validated mission settings: finite altitudes within the limits, a finite
/// positive speed, a known end action.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionSettings {
    altitude_m: Option<f32>,
    speed_mps: Option<f32>,
    end: EndAction,
    limits: GateLimits,
}

impl MissionSettings {
    /// Validates `raw`; `allow_unchecked` is the operator's explicit flag.
    pub fn new(raw: &RawMission, allow_unchecked: bool, names: Names) -> Result<Self, RequestError> {
        let defaults = GateLimits::default();
        let highest = crate::mission::gate::MAX_CEILING_M;
        if !(raw.max_alt_m.is_finite() && raw.max_alt_m >= defaults.min_alt_m && raw.max_alt_m <= highest) {
            return names.bad(
                "max_alt_m",
                format!("{} m is not a ceiling in [{}, {highest}] m", raw.max_alt_m, defaults.min_alt_m),
            );
        }
        let limits = GateLimits { max_alt_m: raw.max_alt_m, allow_unchecked, ..defaults };
        if let Some(alt) = raw.altitude_m {
            altitude_in(alt, &limits).map_err(|reason| RequestError { field: names.of("altitude_m"), reason })?;
        }
        if let Some(v) = raw.speed_mps {
            if !(v.is_finite() && v > 0.0 && v <= limits.max_speed_mps) {
                return names.bad("speed_mps", format!("{v} m/s is not in (0, {}]", limits.max_speed_mps));
            }
        }
        Ok(MissionSettings { altitude_m: raw.altitude_m, speed_mps: raw.speed_mps, end: raw.end, limits })
    }

    /// The flight altitude over `map`: the requested one, else the map's own
    /// (checked against the limits, as a map file is input too).
    pub fn altitude_over(&self, map: &RiskMap) -> Result<f32, RequestError> {
        if let Some(a) = self.altitude_m {
            return Ok(a);
        }
        let alt = map.flight_alt_m as f32;
        altitude_in(alt, &self.limits).map_err(|reason| RequestError {
            field: format!("{}: flight_alt_m", map.source),
            reason: format!("{reason}; give an altitude explicitly"),
        })?;
        Ok(alt)
    }

    /// The ground speed, if one was asked for.
    pub fn speed_mps(&self) -> Option<f32> {
        self.speed_mps
    }

    /// What the mission does at the goal.
    pub fn end(&self) -> EndAction {
        self.end
    }

    /// The limits the mission gate applies.
    pub fn limits(&self) -> &GateLimits {
        &self.limits
    }
}

impl Default for MissionSettings {
    fn default() -> Self {
        MissionSettings::new(&RawMission::default(), false, Names::Section("defaults")).expect("the defaults are valid")
    }
}

fn altitude_in(alt: f32, limits: &GateLimits) -> Result<(), String> {
    if alt.is_finite() && (limits.min_alt_m..=limits.max_alt_m).contains(&alt) {
        Ok(())
    } else {
        Err(format!("{alt} m is not in [{}, {}] m above home", limits.min_alt_m, limits.max_alt_m))
    }
}

/// A goal id: 1 to 64 characters of letters, digits, `-`, `_` and `.`, not
/// starting with `.` (it names result files).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct GoalId(String);

impl GoalId {
    /// Checks `s`.
    pub fn new(s: &str) -> Result<Self, RequestError> {
        let ok = !s.is_empty()
            && s.len() <= 64
            && !s.starts_with('.')
            && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
        if ok {
            Ok(GoalId(s.into()))
        } else {
            Err(RequestError {
                field: "id".into(),
                reason: format!(
                    "{s:?} is not a goal id (1-64 letters, digits, '-', '_' or '.', not starting with '.')"
                ),
            })
        }
    }

    /// The id.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for GoalId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Input: RequestError);

/// The link's raw values, as an entry point read them (peers already parsed).
#[derive(Debug, Clone)]
pub struct RawLink {
    /// `scheme:...` address.
    pub address: String,
    /// Our system id.
    pub system_id: u8,
    /// Our component id.
    pub component_id: u8,
    /// How long to wait for the autopilot's heartbeat, ms.
    pub discover_timeout_ms: u64,
    /// Mission-protocol timeout, ms.
    pub timeout_ms: u64,
    /// A download's per-item timeout, ms.
    pub item_timeout_ms: u64,
    /// Retries per message.
    pub retries: u32,
    /// `udpin` only: the peers taken.
    pub allow_peers: Vec<crate::link::Peer>,
    /// A MAVLink 2 signing key file (32 raw bytes or 64 hex digits).
    pub signing_key: Option<std::path::PathBuf>,
}

/// The address schemes riskplan opens.
pub const LINK_SCHEMES: [&str; 6] = ["udpin", "udpout", "udpbcast", "tcpin", "tcpout", "serial"];

/// A link's settings, checked once for the command line and the daemon alike:
/// an address of a known scheme, ids 1-255 (0 is broadcast), positive
/// timeouts, peers only on `udpin`.
#[derive(Debug, Clone)]
pub struct LinkSettings {
    link: crate::link::LinkConfig,
    transfer: crate::link::TransferConfig,
    exposed_key: Option<std::path::PathBuf>,
}

impl LinkSettings {
    /// Checks `raw`, naming fields as `names` spells them.
    pub fn new(raw: &RawLink, names: Names) -> Result<Self, RequestError> {
        let scheme = raw.address.split(':').next().unwrap_or("");
        if raw.address.split(':').count() < 2 || !LINK_SCHEMES.contains(&scheme) {
            return names.bad(
                "address",
                format!(
                    "\"{}\" is not an address like udpout:HOST:PORT or serial:PORT:BAUD (schemes: {})",
                    raw.address,
                    LINK_SCHEMES.join(", ")
                ),
            );
        }
        for (key, id) in [("system_id", raw.system_id), ("component_id", raw.component_id)] {
            if id == 0 {
                return names.bad(key, "is 0, which MAVLink reserves for broadcast; use 1 to 255".into());
            }
        }
        for (key, ms) in [
            ("discover_timeout_ms", raw.discover_timeout_ms),
            ("timeout_ms", raw.timeout_ms),
            ("item_timeout_ms", raw.item_timeout_ms),
        ] {
            if ms == 0 {
                return names.bad(key, "is 0; it must be positive".into());
            }
        }
        if !raw.allow_peers.is_empty() && scheme != "udpin" {
            return names.bad(
                "allow_peers",
                "applies to udpin links only (a udpout link takes only its destination's datagrams)".into(),
            );
        }
        let mut link = crate::link::LinkConfig::new(&raw.address);
        link.system_id = raw.system_id;
        link.component_id = raw.component_id;
        link.discover_timeout = std::time::Duration::from_millis(raw.discover_timeout_ms);
        link.allow_peers = raw.allow_peers.clone();
        let mut exposed_key = None;
        if let Some(p) = &raw.signing_key {
            link.signing = Some(
                crate::link::SigningKey::from_file(p)
                    .map_err(|reason| RequestError { field: names.of("signing_key"), reason })?,
            );
            if crate::link::SigningKey::readable_by_others(p) {
                exposed_key = Some(p.clone());
            }
        }
        let transfer = crate::link::TransferConfig {
            timeout: std::time::Duration::from_millis(raw.timeout_ms),
            item_timeout: std::time::Duration::from_millis(raw.item_timeout_ms),
            retries: raw.retries,
        };
        Ok(LinkSettings { link, transfer, exposed_key })
    }

    /// The connection's settings, the signing key read.
    pub fn link(&self) -> &crate::link::LinkConfig {
        &self.link
    }

    /// The signing key file, when other users may read it (for a warning: chmod 600 it).
    pub fn exposed_key(&self) -> Option<&std::path::Path> {
        self.exposed_key.as_deref()
    }

    /// The mission protocol's timeouts and retries.
    pub fn transfer(&self) -> crate::link::TransferConfig {
        self.transfer
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_values_name_their_field_as_the_entry_point_spells_it() {
        // The real command line's definitions: the names come from clap.
        let upload = crate::cli::args::flags_of::<crate::cli::args::UploadArgs>();
        let link = crate::cli::args::flags_of::<crate::cli::args::LinkArgs>();
        let flags = Names::Flags(&upload);
        assert_eq!(threshold(0.0, flags).unwrap_err().field, "--threshold");
        assert_eq!(threshold(0.0, Names::Section("planner")).unwrap_err().field, "planner.threshold");
        for t in [f64::NAN, -0.1, 1.5, f64::INFINITY] {
            assert!(threshold(t, flags).is_err(), "{t}");
        }
        assert_eq!("0.9".parse::<Threshold>().unwrap().get(), 0.9);
        assert!("0".parse::<Threshold>().unwrap_err().contains("not in (0, 1]"));
        assert!("x".parse::<Threshold>().unwrap_err().contains("not a number"));
        let raw = RawSearch { focal_w: 0.5, ..RawSearch::default() };
        assert_eq!(SearchSettings::new(&raw, flags).unwrap_err().field, "--focal-w");
        let raw = RawSearch { heuristic: "magic".into(), ..RawSearch::default() };
        let e = SearchSettings::new(&raw, flags).unwrap_err();
        assert!(e.reason.contains("exact") && e.field == "--heuristic", "{e}");
        for (alt, speed, field) in [
            (Some(f32::NAN), None, "--alt"),
            (Some(-3.0), None, "--alt"),
            (Some(500.0), None, "--alt"),
            (None, Some(0.0), "--speed"),
            (None, Some(f32::INFINITY), "--speed"),
        ] {
            let raw = RawMission { altitude_m: alt, speed_mps: speed, ..RawMission::default() };
            assert_eq!(MissionSettings::new(&raw, false, flags).unwrap_err().field, field);
            assert_eq!(
                MissionSettings::new(&raw, false, Names::Section("planner")).unwrap_err().field,
                format!("planner.{}", if field == "--alt" { "altitude_m" } else { "speed_mps" })
            );
        }
        let raw = RawMission { max_alt_m: f32::NAN, ..RawMission::default() };
        assert_eq!(MissionSettings::new(&raw, false, flags).unwrap_err().field, "--max-alt");
        let ok = RawLink {
            address: "udpout:127.0.0.1:14540".into(),
            system_id: 245,
            component_id: 191,
            discover_timeout_ms: 5000,
            timeout_ms: 1500,
            item_timeout_ms: 250,
            retries: 5,
            allow_peers: vec![],
            signing_key: None,
        };
        assert!(LinkSettings::new(&ok, Names::Flags(&link)).is_ok());
        let raw = RawLink { allow_peers: vec![crate::link::Peer::parse("10.0.0.1").unwrap()], ..ok.clone() };
        assert_eq!(LinkSettings::new(&raw, Names::Flags(&link)).unwrap_err().field, "--allow-peer");
        let raw = RawLink { address: "14550".into(), ..ok.clone() };
        assert_eq!(LinkSettings::new(&raw, Names::Flags(&link)).unwrap_err().field, "--link");
        let raw = RawLink { timeout_ms: 0, ..ok };
        assert_eq!(LinkSettings::new(&raw, Names::Flags(&link)).unwrap_err().field, "--timeout-ms");
        for id in ["", ".hidden", "a/b", "..", &"x".repeat(65), "é"] {
            assert!(GoalId::new(id).is_err(), "{id:?}");
        }
        assert!(GoalId::new("mission-1.a_b").is_ok());
    }
}
