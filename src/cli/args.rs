//! Command-line flags and their parsers.

use crate::grid::geotiff::RiskModel;
use crate::grid::{Cell, LatLon, LoadOptions};
use crate::mission::legs::Legs;
use crate::mission::{EndAction, Flavour, MissionType};
use crate::render::Scale;
use crate::search::{Algorithm, Threshold};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Risk-constrained route planning for drones (ASD A*, Xiang & Chen).
///
/// A map is a grid of cells with risk in [0, 1] (1 = blocked). A route is
/// feasible when the product of (1 - risk) over the cells it enters is at
/// least the threshold (0.9). `plan` finds the shortest feasible route and
/// flies it in straight legs where every cell they touch is free and the
/// safety holds (`--legs grid` keeps the grid corners); `eval` compares
/// heuristics as in the paper's Table I; `gen-maps` makes seeded random
/// and city maps; `import` turns a GeoTIFF (risk or population density) into
/// a map; `render` draws a map. Maps: .json, .npy, or GeoTIFF .tif.
///
/// Exit codes: 0 done, 1 failure, 2 invalid input (nothing sent), 3 no
/// feasible route, 4 link or autopilot failure (the vehicle holds what it
/// held), 5 failure after the vehicle accepted a change (the message says
/// what it now holds), 6 replay found violations.
#[derive(Debug, Parser)]
#[command(
    name = "riskplan",
    version,
    about,
    long_about,
    after_help = "Examples:\n  riskplan plan --map maps/city/demo.json --from 2,15 --to 11,7 --png route.png\n  riskplan plan --map maps/city/demo.json --from 2,15 --to 11,7 --out mission.plan\n  riskplan eval --maps 'maps/random16/*.json' --tasks 1000 --seed 1 --heuristic manhattan,exact\n  riskplan gen-maps --kind random --size 16 --count 30 --seed 16 --out out/random16\n\nLogs go to stderr, coloured only on a terminal (NO_COLOR=1 turns colour off there too); RUST_LOG=debug says more, --log-format json writes one JSON object per line."
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// The ONNX Runtime library for the learned heuristics (default:
    /// $RISKPLAN_ORT_LIB, $ORT_DYLIB_PATH, the installed
    /// <prefix>/share/riskplan/lib, then the .venv of a checkout after `make setup`).
    #[arg(long, global = true, value_name = "FILE")]
    pub ort_lib: Option<PathBuf>,
    /// Intra-op threads per ONNX Runtime session.
    #[arg(long, global = true, value_name = "N", default_value_t = 1)]
    pub ort_threads: usize,
    /// How much riskmap2 trusts its model's "off the route": a cell's value is
    /// m + W (E - m), m its Manhattan distance to the goal, E the model's
    /// expected class (1: the plain expected class). The default, 2, was
    /// chosen on validation maps (make eval-val), never on Table I's test maps.
    #[arg(long, global = true, value_name = "W")]
    pub off_route_weight: Option<crate::heuristic::onnx::OffRouteWeight>,
    /// Directory of the ONNX models (default: $RISKPLAN_MODELS, the installed
    /// <prefix>/share/riskplan/models, then ./models of a checkout).
    #[arg(long, global = true, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// The Riskmap2.0 model for `riskmap2` and `focal` on every map, instead
    /// of the one picked from --models by the map's size and generator kind
    /// (a `.npy` map has no kind: name the city model here for city maps).
    #[arg(long, global = true, value_name = "FILE.onnx")]
    pub model: Option<PathBuf>,
    /// How log lines on stderr look: text (coloured only on a terminal) or
    /// json (one object per line, for journald or a log shipper).
    #[arg(long, global = true, value_enum, default_value = "text")]
    pub log_format: LogFormat,
}

/// `--log-format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines; colour only when stderr is a terminal and NO_COLOR is unset.
    Text,
    /// One JSON object per line.
    Json,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Find the shortest route that meets the safety threshold.
    ///
    /// Prints the route (or, with --json, one JSON object) and exits 0 when a
    /// route exists, 3 when none is feasible, 2 for invalid input. Every
    /// route is verified by an independent checker before it is printed.
    Plan(PlanArgs),
    /// Compare heuristics over sampled tasks (the paper's Table I).
    Eval(EvalArgs),
    /// Generate seeded random or city risk maps.
    GenMaps(GenMapsArgs),
    /// Draw a map as PNG.
    Render(RenderArgs),
    /// Turn a GeoTIFF risk raster into a riskplan JSON map.
    ///
    /// Reads a single-band GeoTIFF in EPSG:4326 or a WGS84 UTM zone
    /// (EPSG:326xx, 327xx), resamples it onto the local tangent plane at
    /// --cell-size (default: its own pixel size), each cell taking the
    /// largest risk of the pixels it overlaps (nodata and the outside of the
    /// raster are blocked), and writes our JSON map, for inspection, for
    /// `render`, and for boards that should not parse TIFFs in flight. It
    /// plans the same routes as the GeoTIFF itself. Example:
    ///   riskplan import population.tif --risk-model density --cell-size 25 --out city.json
    Import(ImportArgs),
    /// Plan a route (or read a plan file) and upload it to an autopilot over MAVLink.
    ///
    /// The route passes the independent safety check first; nothing is
    /// reported as uploaded unless the autopilot accepted it and, unless
    /// --no-verify, returned the same items on download. Exit codes: 0
    /// uploaded, 2 invalid input, 3 no feasible route, 4 link or autopilot
    /// failure (timeout, NACK: the message says which and why).
    Upload(UploadArgs),
    /// Download the autopilot's mission, fence or rally list to a .plan or .waypoints file.
    Download(DownloadArgs),
    /// Clear the autopilot's mission, fence or rally list.
    Clear(ClearArgs),
    /// Run on the companion board: goals from an inbox (and MAVLink) become verified missions.
    ///
    /// Goal files are JSON, {"id": "...", "goal": {"lat": .., "lon": ..} or
    /// {"cell": [x, y]}, "start": optional}, dropped into the inbox; each ends
    /// as done/ID.json or failed/ID.json exactly once. Stops cleanly on SIGINT
    /// and SIGTERM. Logs go to stderr (RUST_LOG=debug for more); MAVLink
    /// traffic and events are recorded in [record] dir.
    Daemon(DaemonArgs),
    /// Reconstruct and check the missions in a recorded .tlog.
    Replay(ReplayArgs),
    /// Generate expert datasets for the transformer heuristics (.npz).
    Dataset(DatasetArgs),
}

/// The clap definition of one group of flags, so that validation names a
/// field by its flag as clap spells it (`request::Names::Flags`).
pub fn flags_of<A: Args>() -> clap::Command {
    A::augment_args(clap::Command::new("riskplan"))
}

fn parse_positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v.is_finite() => Ok(v),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

impl SearchArgs {
    /// `--threshold`, or the one `--tls` over `--flight-hours` gives (never
    /// below the smallest positive number: no constraint at all).
    pub fn threshold(&self) -> Threshold {
        self.tls.zip(self.flight_hours).and_then(|(t, h)| Threshold::from_target(t, h)).unwrap_or(self.threshold)
    }

    /// The raw settings, for [`crate::request::SearchSettings::new`].
    pub fn raw(&self, heuristic: &str) -> crate::request::RawSearch {
        crate::request::RawSearch {
            heuristic: heuristic.into(),
            search: self.search,
            threshold: self.threshold(),
            risk_bound: !self.no_risk_bound,
            shortcut: !self.no_shortcut,
            focal_w: self.focal_w,
            legs: self.legs,
        }
    }
}

/// How a map file is read.
#[derive(Debug, Clone, Args)]
pub struct MapArgs {
    /// Map file: our georeferenced .json, a 2-D float .npy array, or a
    /// single-band GeoTIFF (.tif) in EPSG:4326 or a WGS84 UTM zone.
    #[arg(long, value_name = "FILE")]
    pub map: PathBuf,
    #[command(flatten)]
    pub load: LoadArgs,
}

/// How every map a command reads is read: the one group of map flags
/// (`plan`, `render`, `eval`, `upload`).
#[derive(Debug, Clone, Args)]
pub struct LoadArgs {
    /// Replace the map's origin (north-west corner of cell 0,0), e.g. 32.7157,-117.1611.
    #[arg(long, value_name = "LAT,LON", value_parser = parse_latlon, allow_hyphen_values = true)]
    pub origin: Option<LatLon>,
    /// Replace the map's cell size in metres (default for .npy: 10); a
    /// GeoTIFF is resampled to it (default: its own pixel size).
    #[arg(long, value_name = "M")]
    pub cell_size: Option<f64>,
    /// How a GeoTIFF band's values become risks: direct (values are risks in
    /// [0, 1]) or density[:area=M2,failure=P,shelter=S] (people per km²;
    /// r = failure * (1 - exp(-density/1e6 * area * (1 - shelter))), defaults
    /// area 8 m², failure 1e-3, shelter 0; see maps/README.md).
    #[arg(long, value_name = "MODEL", value_parser = parse_risk_model, default_value = "direct")]
    pub risk_model: RiskModel,
}

impl LoadArgs {
    /// The load overrides.
    pub fn options(&self) -> LoadOptions {
        LoadOptions { origin: self.origin, cell_size_m: self.cell_size, risk_model: self.risk_model }
    }
}

/// Search settings shared by plan and eval.
#[derive(Debug, Clone, Args)]
pub struct SearchArgs {
    /// Search algorithm.
    #[arg(long, value_enum, default_value = "asd")]
    pub search: Algorithm,
    /// Minimum accumulated safety, in (0, 1].
    #[arg(long, default_value = "0.9")]
    pub threshold: Threshold,
    /// Instead of --threshold: a target level of safety in fatalities per
    /// flight hour (SORA's is 1e-6), held over a flight of --flight-hours.
    /// The threshold becomes exp(-TLS x HOURS): a route's expected
    /// fatalities (the sum of its cells' risks in the density model) stay
    /// within TLS x HOURS.
    #[arg(long, value_name = "PER_HOUR", value_parser = parse_positive, conflicts_with = "threshold", requires = "flight_hours")]
    pub tls: Option<f64>,
    /// The flight's duration for --tls, hours.
    #[arg(long, value_name = "H", value_parser = parse_positive, requires = "tls")]
    pub flight_hours: Option<f64>,
    /// Turn off pruning by the least remaining risk (exact search).
    #[arg(long)]
    pub no_risk_bound: bool,
    /// Always search, even when the least-risk shortest route settles the query in set-up.
    #[arg(long)]
    pub no_shortcut: bool,
    /// FOCAL bound w >= 1 (asd): expand the label the heuristic's learned
    /// order ranks first among those with f <= w * f_min. With `focal`
    /// the route is at most w times optimal; 1 keeps it optimal.
    #[arg(long, value_name = "W", default_value_t = 1.0)]
    pub focal_w: f64,
    /// How the route is flown. straight: after the exact grid search, runs of
    /// cells become straight legs between cell centres wherever every cell a
    /// leg touches (corners and a cross-track margin of a quarter cell, at most
    /// 2 m, included) is free and inside the fence and the whole route's
    /// safety still meets the threshold; the independent checker traces every
    /// leg. grid: fly the 4-connected route, turning at its corners.
    /// shortest: the fewest metres flown, by an exact search over straight
    /// legs in 48 directions held to the same rules (never longer than
    /// straight; it falls back to straight after about a second of search).
    #[arg(long, value_enum, default_value = "straight")]
    pub legs: Legs,
}

/// `riskplan plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    #[command(flatten)]
    pub map: MapArgs,
    /// Start cell as column,row (x grows east, y grows south, 0,0 is north-west).
    #[arg(long, value_name = "X,Y", value_parser = parse_cell)]
    pub from: Cell,
    /// Goal cell as column,row.
    #[arg(long, value_name = "X,Y", value_parser = parse_cell)]
    pub to: Cell,
    /// Heuristic: exact (backward BFS distance, with a Lagrangian bound tuned to
    /// the query on long binding ones; default, optimal), manhattan
    /// (optimal), riskmap2 (the paper's Riskmap2.0 transformer, per cell, its
    /// expected class value; not admissible), riskmap2-argmax (the same model's
    /// most likely class, as the paper decodes), state (Riskmap-state, per label, not admissible) or focal
    /// (exact f, the transformer orders the FOCAL list: optimal at w = 1) or
    /// lagrange (exact distance tightened by Lagrangian bounds on the
    /// label's remaining budget: optimal, fewer labels where the constraint binds).
    /// Learned models are looked for in --models, $RISKPLAN_MODELS, the installed
    /// <prefix>/share/riskplan/models, then ./models (see the README).
    #[arg(long, default_value = "exact")]
    pub heuristic: String,
    #[command(flatten)]
    pub search: SearchArgs,
    /// Print one JSON object: status, path, length, safety, nodes_explored,
    /// nodes_generated, search_ms, heuristic_ms, heuristic, search, focal_w,
    /// guarantee (optimal, at most w x optimal, or none), model, legs,
    /// waypoints, grid_m, flown_m, flown_safety.
    #[arg(long)]
    pub json: bool,
    /// Draw the map, the route and the labels expanded per cell to this PNG
    /// (with cell coordinates, a legend in numbers, a scale bar and north).
    #[arg(long, value_name = "FILE")]
    pub png: Option<PathBuf>,
    /// The picture's risk colours: absolute (white at 0, orange at 1, the
    /// same on every map) or relative (orange at this map's highest risk).
    #[arg(long, value_enum, default_value = "absolute")]
    pub png_scale: Scale,
    /// Write the route to FILE, by its extension (repeat for several): a
    /// mission to fly later, .plan (QGroundControl: mission, and the fence
    /// with --fence) or .waypoints (QGC WPL 110), checked by the same gate
    /// as an upload; or the route to look at, .geojson (RFC 7946: the flown
    /// legs, the grid route, start and goal) or .kml (Google Earth).
    #[arg(long, value_name = "FILE")]
    pub out: Vec<PathBuf>,
    /// The autopilot a mission file is for: px4 (the plan starts with a
    /// take-off) or ardupilot (home first, as Mission Planner writes it).
    #[arg(long, value_enum, default_value = "px4")]
    pub flavour: Flavour,
    #[command(flatten)]
    pub mission: MissionArgs,
}

/// `riskplan eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The multipliers of the `lagrange` heuristic (default 95,285,950), e.g.
    /// to make the multiplier model's training data (models/train/train_lambda.py).
    #[arg(long, value_name = "L,L,...", value_delimiter = ',')]
    pub lambdas: Vec<f64>,
    /// Also find the shortest flight of each feasible task's optimal route
    /// (`plan --legs shortest`) and report what it saves against straight legs.
    #[arg(long)]
    pub flight: bool,
    /// Run `focal`'s model once a search has expanded this many labels
    /// (default 4 per map cell, about where the call pays for itself; 0: as
    /// soon as a search starts, to measure what the model's ordering does).
    #[arg(long, value_name = "LABELS")]
    pub focal_model_after: Option<u64>,
    /// Map files (.json or .npy); quoted globs such as 'maps/random16/*.json' are expanded.
    #[arg(long, value_name = "FILE", num_args = 1.., required_unless_present = "task_file")]
    pub maps: Vec<String>,
    /// Explicit tasks instead of sampled ones: JSON lines with `start` and
    /// `goal` ([x, y]) and optionally `map` (relative to the file; without
    /// it, the map beside the file with the same stem), as in
    /// ../shared/bench/exact/*.tasks.jsonl. Repeat for several files; quoted globs are expanded.
    #[arg(long, value_name = "FILE", num_args = 1.., conflicts_with = "maps")]
    pub task_file: Vec<String>,
    /// Write one JSON line per task and heuristic: the task, time_us,
    /// labels expanded and generated, length, optimal length and verdict
    /// (and the task file's other fields), to compare with another solver.
    #[arg(long, value_name = "FILE.jsonl")]
    pub per_task: Option<PathBuf>,
    /// Time each task and heuristic this many times and keep the median.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Number of tasks, sampled round-robin over the maps.
    #[arg(long, default_value_t = 1000)]
    pub tasks: usize,
    /// Seed for task sampling.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Comma-separated heuristics to compare: exact, manhattan, riskmap2, riskmap2-argmax, state,
    /// focal, lagrange, lagrange-learned, riskmap2-oracle (perfect Riskmap2.0 labels: the ceiling of
    /// training).
    #[arg(long, default_value = "manhattan,exact", value_delimiter = ',')]
    pub heuristic: Vec<String>,
    #[command(flatten)]
    pub search: SearchArgs,
    /// Only tasks whose start and goal are at least this Manhattan distance apart.
    #[arg(long, default_value_t = 0)]
    pub min_manhattan: u32,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON report to this file (the table still prints).
    #[arg(long, value_name = "FILE")]
    pub json_out: Option<PathBuf>,
    #[command(flatten)]
    pub load: LoadArgs,
}

/// Map kinds for gen-maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MapKind {
    /// The paper's recipe: shares of safe, low-risk and blocked cells, shuffled.
    Random,
    /// Buildings and their wind wakes (Röckle-type model), block-averaged.
    City,
}

/// City wake models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WakeName {
    /// Röckle-type zones: front eddy, cavity, far wake (QUIC-URB's).
    Rockle,
    /// Bastankhah & Porté-Agel's Gaussian wake, no cavity or front eddy.
    Gaussian,
}

/// `MIN,MAX` as two `T`s; a bad number's message ends with `what`.
fn parse_min_max<T: std::str::FromStr>(s: &str, what: &str) -> Result<(T, T), String>
where
    T::Err: std::fmt::Display,
{
    let (a, b) = parse_pair(s).ok_or_else(|| format!("`{s}`: expected MIN,MAX"))?;
    let num = |t: &str| t.parse::<T>().map_err(|e| format!("`{t}`: {e}{what}"));
    Ok((num(a)?, num(b)?))
}

/// `MIN,MAX` with 0 <= MIN <= MAX.
fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = parse_min_max::<f64>(s, "")?;
    if !(lo >= 0.0 && lo <= hi && hi.is_finite()) {
        return Err(format!("`{s}`: need 0 <= MIN <= MAX"));
    }
    Ok((lo, hi))
}

/// `MIN,MAX`, whole numbers with 0 <= MIN <= MAX.
fn parse_count_range(s: &str) -> Result<(u32, u32), String> {
    let (lo, hi) = parse_min_max::<u32>(s, " (a whole number)")?;
    if lo > hi {
        return Err(format!("`{s}`: need MIN <= MAX"));
    }
    Ok((lo, hi))
}

/// Output formats for gen-maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatName {
    /// Georeferenced JSON.
    Json,
    /// NumPy float64 array.
    Npy,
}

/// `riskplan gen-maps`.
#[derive(Debug, Args)]
pub struct GenMapsArgs {
    /// Map kind.
    #[arg(long, value_enum, default_value = "random")]
    pub kind: MapKind,
    /// Side length in cells.
    #[arg(long, default_value_t = 16)]
    pub size: usize,
    /// Number of maps.
    #[arg(long, default_value_t = 1)]
    pub count: usize,
    /// Seed; map i uses a seed derived from (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// File name stem (default: KIND-SIZE); with --count > 1 a 3-digit index is appended.
    #[arg(long)]
    pub name: Option<String>,
    /// Output format.
    #[arg(long, value_enum, default_value = "json")]
    pub format: FormatName,
    /// Share of safe cells, r = 0 (random).
    #[arg(long, default_value_t = 1.0 / 3.0)]
    pub safe_share: f64,
    /// Share of blocked cells, r = 1 (random); the rest are low-risk.
    #[arg(long, default_value_t = 1.0 / 3.0)]
    pub high_share: f64,
    /// Low-risk cells draw r from U(0, LOW_MAX) (random). The paper says 0.1,
    /// but at threshold 0.9 that makes most tasks infeasible; the authors' code used 0.01.
    #[arg(long, default_value_t = 0.01)]
    pub low_max: f64,
    /// Origin (north-west corner) written into JSON maps.
    #[arg(long, value_name = "LAT,LON", value_parser = parse_latlon, allow_hyphen_values = true, default_value = "32.7157,-117.1611")]
    pub origin: LatLon,
    /// Cell size in metres (default: 10 random, 20 city).
    #[arg(long, value_name = "M")]
    pub cell_size: Option<f64>,
    /// Flight altitude above home, metres (city: the wake is evaluated there).
    #[arg(long, default_value_t = 30.0)]
    pub alt: f64,
    /// City: fine simulation grid side, a multiple of --size (default: the
    /// multiple nearest 128, e.g. 128 for 16 and 32, 120 for 20 and 24).
    #[arg(long, value_name = "N")]
    pub fine: Option<usize>,
    /// City: wind speed at 10 m, m/s.
    #[arg(long, default_value_t = 8.0)]
    pub wind_speed: f64,
    /// City: direction the wind blows from, degrees (0 north, 90 east); default drawn per map.
    #[arg(long)]
    pub wind_dir: Option<f64>,
    /// City: critical turbulent kinetic energy k_crit in r = 1 - exp(-k / k_crit), m^2/s^2.
    #[arg(long, default_value_t = 300.0)]
    pub k_crit: f64,
    /// City: plain block means, as the paper (a coarse cell partly covered by a building is not blocked).
    #[arg(long)]
    pub pure_mean: bool,
    /// City: the wake model (a second one, to test models on another simulator's maps).
    #[arg(long, value_enum, default_value = "rockle")]
    pub wake: WakeName,
    /// City: number of buildings per map, drawn from MIN to MAX.
    #[arg(long, value_name = "MIN,MAX", value_parser = parse_count_range, default_value = "5,10")]
    pub buildings: (u32, u32),
    /// City: building footprint sides, drawn from MIN to MAX metres.
    #[arg(long, value_name = "MIN,MAX", value_parser = parse_range, default_value = "12,40")]
    pub side: (f64, f64),
    /// City: building heights, drawn from MIN to MAX metres.
    #[arg(long, value_name = "MIN,MAX", value_parser = parse_range, default_value = "15,60")]
    pub height: (f64, f64),
    /// City: draw the wind speed (4-14 m/s), building count (3-16) and sides (10-50 m) per map
    /// (overrides --wind-speed, --buildings and --side; the training data of a general model).
    #[arg(long)]
    pub vary: bool,
    /// Attach this geofence (GeoJSON FeatureCollection or our form) to every JSON map.
    #[arg(long, value_name = "FILE")]
    pub geofence: Option<PathBuf>,
}

/// `riskplan import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The GeoTIFF (.tif).
    #[arg(value_name = "FILE.tif")]
    pub tif: PathBuf,
    /// The JSON map to write.
    #[arg(long, value_name = "FILE.json")]
    pub out: PathBuf,
    /// Grid cell size in metres (default: the raster's pixel size, the larger side).
    #[arg(long, value_name = "M")]
    pub cell_size: Option<f64>,
    /// How the band's values become risks: direct (risks in [0, 1]) or
    /// density[:area=M2,failure=P,shelter=S] (people per km²; see maps/README.md).
    #[arg(long, value_name = "MODEL", value_parser = parse_risk_model, default_value = "direct")]
    pub risk_model: RiskModel,
    /// A geofence (GeoJSON, or our form) written into the map and applied to it.
    #[arg(long, value_name = "FILE")]
    pub geofence: Option<PathBuf>,
    /// Flight altitude above home written into the map, metres.
    #[arg(long, value_name = "M", default_value_t = 30.0)]
    pub flight_alt: f64,
    /// The map's name (default: the file's stem).
    #[arg(long)]
    pub name: Option<String>,
}

/// `riskplan render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub map: MapArgs,
    /// Output PNG.
    #[arg(long, value_name = "FILE")]
    pub png: PathBuf,
    /// The picture's risk colours: absolute (white at 0, orange at 1, the
    /// same on every map) or relative (orange at this map's highest risk).
    #[arg(long, value_enum, default_value = "absolute")]
    pub png_scale: Scale,
}

fn parse_pair(s: &str) -> Option<(&str, &str)> {
    let (a, b) = s.split_once(',')?;
    Some((a.trim(), b.trim()))
}

/// Parses `X,Y` as a cell.
pub fn parse_cell(s: &str) -> Result<Cell, String> {
    let err = || format!("`{s}` is not a cell: write column,row as two non-negative integers, e.g. 3,12");
    let (a, b) = parse_pair(s).ok_or_else(err)?;
    Ok(Cell::new(a.parse().map_err(|_| err())?, b.parse().map_err(|_| err())?))
}

/// Where `upload` starts a route: the vehicle's cell, or a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartArg {
    /// Wherever the vehicle is (`vehicle`).
    Vehicle,
    /// This cell.
    Cell(Cell),
}

/// Parses `--from` of `upload`: `vehicle` or `X,Y`.
pub fn parse_start(s: &str) -> Result<StartArg, String> {
    if s.trim() == "vehicle" {
        return Ok(StartArg::Vehicle);
    }
    parse_cell(s).map(StartArg::Cell).map_err(|e| format!("{e}, or `vehicle`"))
}

/// Parses `--risk-model`.
pub fn parse_risk_model(s: &str) -> Result<RiskModel, String> {
    RiskModel::parse(s)
}

/// Parses `LAT,LON` in degrees.
fn parse_latlon(s: &str) -> Result<LatLon, String> {
    let err = || format!("`{s}` is not a position: write latitude,longitude in degrees, e.g. 32.7157,-117.1611");
    let (a, b) = parse_pair(s).ok_or_else(err)?;
    let (lat, lon): (f64, f64) = (a.parse().map_err(|_| err())?, b.parse().map_err(|_| err())?);
    LatLon::new(lat, lon).map_err(|reason| format!("`{s}`: {reason}"))
}

/// How to reach the autopilot.
#[derive(Debug, Clone, Args)]
pub struct LinkArgs {
    /// MAVLink address: udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT or serial:PORT:BAUD
    /// (e.g. udpin:0.0.0.0:14540 for PX4 SITL, which sends its offboard
    /// stream there; udpout:127.0.0.1:14550 to a MAVProxy output;
    /// serial:/dev/ttyTHS1:921600 on a companion board).
    #[arg(long = "link", value_name = "ADDR")]
    pub address: String,
    /// Our MAVLink system id.
    #[arg(long, default_value_t = 245)]
    pub system_id: u8,
    /// Our MAVLink component id (191: onboard computer).
    #[arg(long, default_value_t = 191)]
    pub component_id: u8,
    /// Wait this long for the autopilot's heartbeat, ms.
    #[arg(long, default_value_t = 5000)]
    pub discover_timeout_ms: u64,
    /// Mission-protocol timeout, ms (the spec's default).
    #[arg(long, default_value_t = 1500)]
    pub timeout_ms: u64,
    /// Timeout for each item requested during a download, ms.
    #[arg(long, default_value_t = 250)]
    pub item_timeout_ms: u64,
    /// Retries per message before giving up (the spec says 5; 10 carry a 30%-loss link).
    #[arg(long, default_value_t = crate::link::transfer::DEFAULT_RETRIES)]
    pub retries: u32,
    /// MAVLink 2 signing key: a file holding 32 bytes (raw, or 64 hex digits).
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// udpin only: take datagrams only from this peer, IP or IP:PORT (repeat
    /// for several). Without it a udpin link takes only the address the
    /// autopilot's first heartbeat came from.
    /// (A udpout link always takes datagrams only from the address it sends to.)
    #[arg(long = "allow-peer", value_name = "IP[:PORT]", value_parser = parse_peer)]
    pub allow_peers: Vec<crate::link::Peer>,
}

fn parse_peer(s: &str) -> Result<crate::link::Peer, String> {
    crate::link::Peer::parse(s)
}

/// `riskplan upload`.
#[derive(Debug, Args)]
pub struct UploadArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    /// Upload this plan file (.plan or .waypoints) instead of planning a route
    /// (with --map, its legs are checked against the map first).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["from", "to"])]
    pub plan: Option<PathBuf>,
    /// Plan on this map (.json, .npy or GeoTIFF .tif) and upload the route. A .npy map
    /// needs --origin (and --cell-size): riskplan flies only georeferenced maps.
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    #[command(flatten)]
    pub load: LoadArgs,
    /// Start of the route: `vehicle` (the default: the cell the vehicle is
    /// in, from its GLOBAL_POSITION_INT), or a cell as column,row, which must
    /// be the vehicle's cell unless --start-elsewhere says it will be moved there.
    #[arg(long, value_name = "X,Y|vehicle", value_parser = parse_start)]
    pub from: Option<StartArg>,
    /// The vehicle will be moved to --from before it flies: do not ask where it
    /// is, and do not check the stretch from it to the mission (a warning says so).
    #[arg(long)]
    pub start_elsewhere: bool,
    /// How long to wait for the vehicle's position after connecting, ms.
    #[arg(long, default_value_t = 10000, value_name = "MS", value_parser = clap::value_parser!(u64).range(1..))]
    pub position_timeout_ms: u64,
    /// Goal cell as column,row.
    #[arg(long, value_name = "X,Y", value_parser = super::args::parse_cell)]
    pub to: Option<Cell>,
    /// Heuristic for planning, as for `riskplan plan` (every route is
    /// checked independently before upload, whatever found it).
    #[arg(long, default_value = "exact")]
    pub heuristic: String,
    #[command(flatten)]
    pub search: SearchArgs,
    #[command(flatten)]
    pub mission: MissionArgs,
    /// After the upload, make this mission item the current one.
    #[arg(long, value_name = "SEQ")]
    pub set_current: Option<u16>,
    /// Upload a plan file's mission without the fence it holds (without this
    /// or --fence, a plan with a fence is refused: it is never dropped silently).
    #[arg(long, conflicts_with = "fence")]
    pub skip_plan_fence: bool,
    /// Do not download the lists again to compare them item by item.
    #[arg(long)]
    pub no_verify: bool,
    /// Also write the lists that went up (and were verified) to this file:
    /// .plan (QGroundControl: mission, fence, rally) or .waypoints (QGC WPL 110).
    #[arg(long, value_name = "FILE")]
    pub mission_out: Option<PathBuf>,
    /// Upload items riskplan cannot check (commands it does not know, a
    /// plan without --map): each is listed in a warning instead of refused.
    #[arg(long)]
    pub allow_unchecked: bool,
    /// Print one JSON object: status, target_system, items, fence_items, verified, current,
    /// flight_safety, vehicle, duration_ms, and for a planned route `route`: the same object
    /// as `plan --json` prints (path, length, safety, legs, waypoints, grid_m, flown_m, flown_safety).
    #[arg(long)]
    pub json: bool,
}

/// How a route becomes a mission: the one group of mission flags (`upload`,
/// and `plan --out` writing a mission file).
#[derive(Debug, Clone, Args)]
pub struct MissionArgs {
    /// Flight altitude above home, m (default: the map's flight_alt_m).
    #[arg(long = "alt", value_name = "M")]
    pub altitude_m: Option<f32>,
    /// What the vehicle does at the goal. `rtl` flies straight home at the
    /// autopilot's RTL altitude, a flight the planner does not check.
    #[arg(long, value_enum, default_value = "land")]
    pub end: EndAction,
    /// Mission ground speed, m/s (adds a DO_CHANGE_SPEED item).
    #[arg(long = "speed", value_name = "M/S")]
    pub speed_mps: Option<f32>,
    /// Highest altitude above home any item may have, m (the mission gate's ceiling).
    #[arg(long = "max-alt", default_value_t = 120.0, value_name = "M")]
    pub max_alt_m: f32,
    /// A fence too: the map's inclusion polygon and exclusions over its blocked cells
    /// (or a plan file's geoFence). Every leg of the flight must keep inside it.
    #[arg(long)]
    pub fence: bool,
    /// Most fence vertices.
    #[arg(long, default_value_t = 256)]
    pub fence_max_vertices: usize,
}

impl MissionArgs {
    /// The raw settings, for [`crate::request::MissionSettings::new`].
    pub fn raw(&self) -> crate::request::RawMission {
        crate::request::RawMission {
            altitude_m: self.altitude_m,
            speed_mps: self.speed_mps,
            end: self.end,
            max_alt_m: self.max_alt_m,
        }
    }
}

/// `riskplan download`.
#[derive(Debug, Args)]
pub struct DownloadArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    /// Which list.
    #[arg(long = "type", value_enum, default_value = "mission")]
    pub kind: MissionType,
    /// Output file: .plan (QGroundControl) or .waypoints (QGC WPL 110).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Print one JSON object: status (downloaded), type, items, file,
    /// target_system, autopilot; on failure status, error, exit_code,
    /// vehicle_changed (false), vehicle_state ("previous").
    #[arg(long)]
    pub json: bool,
}

/// `riskplan clear`.
#[derive(Debug, Args)]
pub struct ClearArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    /// Which list.
    #[arg(long = "type", value_enum, default_value = "mission")]
    pub kind: MissionType,
    /// Print one JSON object: status (cleared), type, target_system,
    /// autopilot; on failure status, error, exit_code, vehicle_changed,
    /// vehicle_state.
    #[arg(long)]
    pub json: bool,
}

/// `riskplan daemon`.
#[derive(Debug, Args)]
pub struct DaemonArgs {
    /// The TOML configuration (see the README for every key).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Check the configuration (map, georeference, heuristic, key) and exit
    /// without opening the link: 0 when the daemon would start, 2 if not.
    #[arg(long)]
    pub check: bool,
    /// With --check: also check this goal file against the map (and plan it,
    /// when it names a start).
    #[arg(long, value_name = "FILE", requires = "check")]
    pub goal: Option<PathBuf>,
}

/// `riskplan replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// A telemetry log: ours, or one written by MAVProxy, QGroundControl or pymavlink.
    #[arg(value_name = "FILE.tlog")]
    pub tlog: PathBuf,
    /// Check every mission against this map and plan it again.
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Minimum accumulated safety for the check, in (0, 1].
    #[arg(long, default_value = "0.9")]
    pub threshold: Threshold,
    /// Print {"missions": [{"items", "cells", "safety", "violations",
    /// "replanned_length", "recorded_length", "recorded_m", "replanned_m", "flight": {"airborne_points",
    /// "cells", "safety", "outside_route", "off_map_points"}}], "track_points"}.
    #[arg(long)]
    pub json: bool,
    /// Draw the map, the last mission's legs (through its items) and, as a
    /// blue tint, the cells the vehicle's track passed.
    #[arg(long, value_name = "FILE", requires = "map")]
    pub png: Option<PathBuf>,
    /// The picture's risk colours: absolute (white at 0, orange at 1, the
    /// same on every map) or relative (orange at this map's highest risk).
    #[arg(long, value_enum, default_value = "absolute")]
    pub png_scale: Scale,
}

/// `riskplan dataset`.
#[derive(Debug, Args)]
pub struct DatasetArgs {
    /// Which dataset.
    #[command(subcommand)]
    pub kind: DatasetKind,
}

/// Dataset kinds.
#[derive(Debug, Subcommand)]
pub enum DatasetKind {
    /// Riskmap2.0: a heuristic class for every cell of (map, start, goal).
    Riskmap2(Riskmap2Args),
    /// Riskmap-state: the exact cost-to-go of labels (x, y, safety).
    State(StateArgs),
}

/// Options shared by the datasets.
#[derive(Debug, Clone, Args)]
pub struct DatasetCommon {
    /// Map kind: random (the paper's thirds) or city.
    #[arg(long, value_enum, default_value = "random")]
    pub kind: MapKind,
    /// Seed; map seeds are derived from (seed, split, index).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// train, val or test: their maps never share a seed.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Safety threshold epsilon, in (0, 1].
    #[arg(long, default_value = "0.9")]
    pub threshold: Threshold,
    /// Low-risk cells draw r from U(0, LOW_MAX) (random maps).
    #[arg(long, default_value_t = 0.01)]
    pub low_max: f64,
    /// City maps: draw wind speed, building count and sides per map (see gen-maps --vary).
    #[arg(long)]
    pub vary: bool,
    /// Worker threads (default: all cores); the output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output .npz file.
    #[arg(long, value_name = "FILE.npz")]
    pub out: PathBuf,
}

/// `riskplan dataset riskmap2`.
#[derive(Debug, Args)]
pub struct Riskmap2Args {
    #[command(flatten)]
    pub common: DatasetCommon,
    /// Map side.
    #[arg(long, default_value_t = 16)]
    pub size: usize,
    /// Number of maps.
    #[arg(long, default_value_t = 1000)]
    pub maps: usize,
    /// Tasks (feasible start-goal pairs) per map.
    #[arg(long, default_value_t = 128)]
    pub tasks_per_map: usize,
    /// Added to the Manhattan distance of cells off the optimal route.
    #[arg(long, default_value_t = 4)]
    pub penalty: u32,
}

/// `riskplan dataset state`.
#[derive(Debug, Args)]
pub struct StateArgs {
    #[command(flatten)]
    pub common: DatasetCommon,
    /// Map sides, comma-separated; maps are padded with blocked cells to the largest.
    #[arg(long, value_delimiter = ',', default_value = "16,64")]
    pub sizes: Vec<usize>,
    /// Maps per size.
    #[arg(long, default_value_t = 1000)]
    pub maps: usize,
    /// Labels per map (one goal per map).
    #[arg(long, default_value_t = 128)]
    pub labels_per_map: usize,
}
