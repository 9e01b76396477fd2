//! Risk grids: the map the planner searches, its georeference and geofence.
//!
//! Coordinates follow the paper's tokenisation: `x` is the column (grows
//! east), `y` the row (grows south), `(0, 0)` is the north-west cell and the
//! flattened index is `y * width + x`. A cell's risk is in `[0, 1]`; risk 1
//! means blocked. Moving into a cell with risk `r` multiplies the route's
//! safety by `1 - r`; the start cell's own risk is not counted.

mod error;
pub mod geofence;
pub mod georef;
pub mod geotiff;
pub mod ground_risk;
mod io;
pub mod line;
pub mod npy;
mod stamps;

pub use error::GridError;
pub use geofence::Geofence;
pub use georef::{GeoRef, LatLon};
pub use io::{check_cell_size, load_map, save_map_json, LoadOptions};
pub use stamps::Stamps;

/// Largest accepted side length (cells): a 16384 x 16384 map holds 17
/// bytes a cell (risk, its log cost, a byte of open neighbours), 4.6 GB.
pub const MAX_SIDE: usize = 16384;

/// Largest cell, metres: 4096 cells of 1 km span 4096 km, where the local
/// tangent plane the georeference uses is already far off the ellipsoid
/// (the conversions stay exact; distances on the plane no longer are).
pub const MAX_CELL_M: f64 = 1000.0;

/// Default flight altitude for maps that do not give one (`.npy`), metres.
pub const DEFAULT_FLIGHT_ALT_M: f64 = 30.0;

/// A grid cell by column and row.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Cell {
    /// Column, grows east.
    pub x: u32,
    /// Row, grows south.
    pub y: u32,
}

impl Cell {
    /// The cell at column `x`, row `y`.
    pub fn new(x: u32, y: u32) -> Self {
        Cell { x, y }
    }
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{},{}", self.x, self.y)
    }
}

/// A rectangular risk grid, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct RiskGrid {
    width: usize,
    height: usize,
    risk: Vec<f64>,
    /// `-ln(1 - r)` per cell, cached: every search needs it.
    cost: Vec<f64>,
    /// Which 4-neighbours of each cell are inside the grid and not blocked,
    /// one bit each (north, east, south, west): one byte a cell instead of
    /// a neighbour table, and searches still never divide by the width.
    open: Vec<u8>,
    /// The generator's kind (`random`, `city`) when known: learned
    /// heuristics pick their model by it.
    kind: Option<String>,
}

impl RiskGrid {
    /// Builds a grid from row-major risks, checking sizes and values.
    /// `source` names where the data came from, for error messages.
    pub fn new(width: usize, height: usize, risk: Vec<f64>, source: &str) -> Result<Self, GridError> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(GridError::BadSize { file: source.into(), width, height });
        }
        if risk.len() != width * height {
            return Err(GridError::Field {
                file: source.into(),
                field: "risk".into(),
                reason: format!("has {} values, expected width * height = {}", risk.len(), width * height),
            });
        }
        // The place of a bad value is worked out only for the first one (NaN fails `contains` too).
        if let Some(i) = risk.iter().position(|r| !(0.0..=1.0).contains(r)) {
            check_risk(risk[i], source, i / width, i % width)?;
        }
        let cost = par_map(&risk, step_cost);
        let mut g = RiskGrid { width, height, risk, cost, open: Vec::new(), kind: None };
        g.build_adjacency();
        Ok(g)
    }

    /// The same grid, tagged with the generator's kind (`random`, `city`).
    pub fn with_kind(mut self, kind: Option<&str>) -> Self {
        self.kind = kind.map(str::to_string);
        self
    }

    /// The generator's kind, when the map says (`generator.kind` in a map
    /// file, or the generator that made it).
    pub fn kind(&self) -> Option<&str> {
        self.kind.as_deref()
    }

    fn build_adjacency(&mut self) {
        let (w, h) = (self.width, self.height);
        let free = |j: usize| self.risk[j] < 1.0;
        let mut open = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                open.push(
                    u8::from(y > 0 && free(i - w))
                        | u8::from(x + 1 < w && free(i + 1)) << 1
                        | u8::from(y + 1 < h && free(i + w)) << 2
                        | u8::from(x > 0 && free(i - 1)) << 3,
                );
            }
        }
        self.open = open;
    }

    /// Width in cells.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in cells.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.risk.len()
    }

    /// True when the grid has no cells (never, for a validated grid).
    pub fn is_empty(&self) -> bool {
        self.risk.is_empty()
    }

    /// Row-major risks.
    pub fn risks(&self) -> &[f64] {
        &self.risk
    }

    /// Risk of the cell at flattened index `i`.
    #[inline]
    pub fn risk(&self, i: usize) -> f64 {
        self.risk[i]
    }

    /// True when the cell at index `i` is blocked (risk 1).
    #[inline]
    pub fn is_blocked(&self, i: usize) -> bool {
        self.risk[i] >= 1.0
    }

    /// Flattened index of `cell` (which must be inside the grid).
    #[inline]
    pub fn index(&self, cell: Cell) -> usize {
        cell.y as usize * self.width + cell.x as usize
    }

    /// The cell at flattened index `i`.
    #[inline]
    pub fn cell(&self, i: usize) -> Cell {
        Cell::new((i % self.width) as u32, (i / self.width) as u32)
    }

    /// True when `cell` lies inside the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        (cell.x as usize) < self.width && (cell.y as usize) < self.height
    }

    /// Marks cells blocked (risk 1) where `mask` is true.
    pub fn block_where(&mut self, mask: &[bool]) {
        for ((r, c), &m) in self.risk.iter_mut().zip(self.cost.iter_mut()).zip(mask) {
            if m {
                *r = 1.0;
                *c = f64::INFINITY;
            }
        }
        self.build_adjacency();
    }

    /// The non-blocked 4-connected neighbours of index `i` (north, east,
    /// south, west order): `for &n in &grid.open_neighbors(i)`.
    #[inline]
    pub fn open_neighbors(&self, i: usize) -> OpenNeighbors {
        let bits = self.open[i];
        let mut n = OpenNeighbors { cells: [0; 4], len: 0 };
        let i = i as u32;
        let w = self.width as u32;
        for (k, j) in [i.wrapping_sub(w), i + 1, i + w, i.wrapping_sub(1)].into_iter().enumerate() {
            if bits >> k & 1 == 1 {
                n.cells[n.len as usize] = j;
                n.len += 1;
            }
        }
        n
    }

    /// Which neighbours of index `i` are open, one bit each: north (1),
    /// east (2), south (4), west (8).
    #[inline]
    pub fn open_bits(&self, i: usize) -> u8 {
        self.open[i]
    }

    /// The 4-connected neighbours of index `i` in the order north, east,
    /// south, west (blocked ones included; callers filter).
    #[inline]
    pub fn neighbors(&self, i: usize) -> Neighbors {
        let (w, h) = (self.width, self.height);
        let (x, y) = (i % w, i / w);
        let mut n = Neighbors { cells: [0; 4], len: 0 };
        if y > 0 {
            n.push(i - w);
        }
        if x + 1 < w {
            n.push(i + 1);
        }
        if y + 1 < h {
            n.push(i + w);
        }
        if x > 0 {
            n.push(i - 1);
        }
        n
    }

    /// Per-cell step costs in log space: `-ln(1 - r)`, infinite for
    /// blocked cells. A route is feasible when the sum over the cells it
    /// enters is at most `-ln(threshold)`.
    #[inline]
    pub fn costs(&self) -> &[f64] {
        &self.cost
    }

    /// Sum of `-ln(1 - r)` over the cells a route (flattened indices, start
    /// first) enters, in route order: the sum every exact component
    /// compares with the budget (`search::route_risk`).
    pub fn route_risk(&self, cells: &[usize]) -> f64 {
        cells.iter().skip(1).map(|&c| self.cost[c]).sum()
    }

    /// Validates a start or goal cell: inside the grid and not blocked.
    pub fn check_endpoint(&self, what: &'static str, cell: Cell, source: &str) -> Result<usize, GridError> {
        if !self.contains(cell) {
            return Err(GridError::CellOutside {
                file: source.into(),
                what,
                cell,
                width: self.width,
                height: self.height,
            });
        }
        let i = self.index(cell);
        if self.is_blocked(i) {
            return Err(GridError::CellBlocked { file: source.into(), what, cell });
        }
        Ok(i)
    }
}

/// `f` over `xs`, in order, on every core when there are enough values to
/// pay for the threads (a 4096 x 4096 map's log costs take half the time).
fn par_map(xs: &[f64], f: fn(f64) -> f64) -> Vec<f64> {
    const CHUNK_MIN: usize = 1 << 20;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(xs.len() / CHUNK_MIN).max(1);
    if threads == 1 {
        return xs.iter().map(|&x| f(x)).collect();
    }
    let mut out = vec![0.0; xs.len()];
    let chunk = xs.len().div_ceil(threads);
    std::thread::scope(|s| {
        for (src, dst) in xs.chunks(chunk).zip(out.chunks_mut(chunk)) {
            s.spawn(move || src.iter().zip(dst).for_each(|(&x, y)| *y = f(x)));
        }
    });
    out
}

/// `-ln(1 - r)`: the log-space cost of entering a cell of risk `r`.
#[inline]
pub fn step_cost(r: f64) -> f64 {
    if r >= 1.0 {
        f64::INFINITY
    } else {
        -(-r).ln_1p()
    }
}

/// Checks one risk value, naming its place on failure.
pub(crate) fn check_risk(r: f64, source: &str, row: usize, column: usize) -> Result<(), GridError> {
    if r.is_nan() {
        return Err(GridError::BadRisk {
            file: source.into(),
            row,
            column,
            value: "NaN".into(),
            reason: "risk must be a number",
        });
    }
    if !(0.0..=1.0).contains(&r) {
        return Err(GridError::BadRisk {
            file: source.into(),
            row,
            column,
            value: format!("{r}"),
            reason: "risk must be in [0, 1] (1 = blocked)",
        });
    }
    Ok(())
}

/// Up to four neighbour indices, without allocation.
#[derive(Debug, Clone, Copy)]
pub struct Neighbors {
    cells: [usize; 4],
    len: u8,
}

impl Neighbors {
    #[inline]
    fn push(&mut self, i: usize) {
        self.cells[self.len as usize] = i;
        self.len += 1;
    }

    /// The neighbours as a slice.
    #[inline]
    pub fn as_slice(&self) -> &[usize] {
        &self.cells[..self.len as usize]
    }
}

/// The open neighbours of a cell, by value (see [`RiskGrid::open_neighbors`]).
#[derive(Debug, Clone, Copy)]
pub struct OpenNeighbors {
    cells: [u32; 4],
    len: u8,
}

impl std::ops::Deref for OpenNeighbors {
    type Target = [u32];

    #[inline]
    fn deref(&self) -> &[u32] {
        &self.cells[..self.len as usize]
    }
}

impl<'a> IntoIterator for &'a OpenNeighbors {
    type Item = &'a u32;
    type IntoIter = std::slice::Iter<'a, u32>;

    #[inline]
    fn into_iter(self) -> Self::IntoIter {
        self.cells[..self.len as usize].iter()
    }
}

/// A risk grid with its georeference, flight altitude and geofence: what a
/// map file holds.
#[derive(Debug, Clone)]
pub struct RiskMap {
    /// The grid searched, with geofenced cells already blocked.
    pub grid: RiskGrid,
    /// Where the grid lies on Earth.
    pub georef: GeoRef,
    /// Flight altitude above home, metres.
    pub flight_alt_m: f64,
    /// The geofence the grid was rasterised against, if any.
    pub geofence: Option<Geofence>,
    /// Cells blocked by the geofence (true) rather than by their own risk.
    pub fenced: Vec<bool>,
    /// The own risk of each fenced cell, by index (sorted).
    fenced_risk: Vec<(usize, f64)>,
    /// The file the map came from (for messages).
    pub source: String,
    /// False for a map whose georeference is only the default (a `.npy`
    /// without `--origin`): it may be planned on, never flown.
    pub georeferenced: bool,
}

impl RiskMap {
    /// The cell a position lies in, free or not, if it lies on the map: the
    /// one lat/lon-to-cell conversion every part uses (exact on any cell size).
    pub fn cell_on(&self, p: LatLon) -> Option<Cell> {
        self.georef.cell_of(p, self.grid.width(), self.grid.height())
    }

    /// The free cell a position lies in, or why it is not one (off the map,
    /// blocked, geofenced), in words that name the map.
    pub fn cell_at(&self, p: LatLon) -> Result<Cell, String> {
        let c = self.cell_on(p).ok_or_else(|| format!("({}, {}) is outside the map {}", p.lat, p.lon, self.source))?;
        let i = self.grid.index(c);
        if self.grid.is_blocked(i) || self.fenced[i] {
            return Err(format!(
                "({}, {}) is in cell {c}, which is blocked or geofenced on {}",
                p.lat, p.lon, self.source
            ));
        }
        Ok(c)
    }

    /// Whether grid coordinates lie on the map or at most a cell off it.
    pub fn within_a_cell(&self, (x, y): (f64, f64)) -> bool {
        let (w, h) = (self.grid.width() as f64, self.grid.height() as f64);
        x >= -1.0 && y >= -1.0 && x <= w + 1.0 && y <= h + 1.0
    }

    /// Refuses a map that has no georeference of its own, before anything is flown on it.
    pub fn require_georeference(&self) -> Result<(), GridError> {
        if self.georeferenced {
            return Ok(());
        }
        Err(GridError::Field {
            file: self.source.clone(),
            field: "origin".into(),
            reason: "the map has no georeference (a .npy file): give its north-west corner with --origin LAT,LON \
                     and its cell size with --cell-size M, or convert it to a .json map with an origin"
                .into(),
        })
    }

    /// A map without geofence, georeferenced by `georef`.
    pub fn new(grid: RiskGrid, georef: GeoRef, flight_alt_m: f64, source: &str) -> Self {
        let n = grid.len();
        RiskMap {
            grid,
            georef,
            flight_alt_m,
            geofence: None,
            fenced: vec![false; n],
            fenced_risk: Vec::new(),
            source: source.into(),
            georeferenced: true,
        }
    }

    /// Applies a geofence: cells not entirely inside the inclusion polygon or
    /// touching an exclusion polygon become blocked.
    /// A fence with a vertex more than a cell beyond the map is refused.
    pub fn apply_geofence(&mut self, fence: Geofence) -> Result<(), GridError> {
        fence.check_within(&self.georef, self.grid.width(), self.grid.height(), &self.source)?;
        let mask = fence.rasterize(&self.georef, self.grid.width(), self.grid.height());
        for (i, &m) in mask.iter().enumerate() {
            if m && !self.grid.is_blocked(i) {
                self.fenced[i] = true;
                self.fenced_risk.push((i, self.grid.risk(i)));
            }
        }
        self.grid.block_where(&mask);
        self.geofence = Some(fence);
        Ok(())
    }

    /// The cell's own risk, before any geofence blocked it.
    pub fn unfenced_risk(&self, i: usize) -> f64 {
        match self.fenced_risk.binary_search_by_key(&i, |&(k, _)| k) {
            Ok(k) => self.fenced_risk[k].1,
            Err(_) => self.grid.risk(i),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_and_neighbors_follow_the_paper_tokenisation() {
        let g = RiskGrid::new(16, 16, vec![0.0; 256], "t").unwrap();
        assert_eq!(g.index(Cell::new(1, 1)), 17);
        assert_eq!(g.cell(17), Cell::new(1, 1));
        assert_eq!(g.neighbors(0).as_slice(), &[1, 16]);
        assert_eq!(g.neighbors(17).as_slice(), &[1, 18, 33, 16]);
        let mut risk = vec![0.0; 256];
        risk[18] = 1.0;
        let g = RiskGrid::new(16, 16, risk, "t").unwrap();
        assert_eq!(&*g.open_neighbors(17), &[1, 33, 16]);
    }

    #[test]
    fn rejects_bad_values_with_their_place() {
        let e = RiskGrid::new(2, 2, vec![0.0, 0.0, 1.5, 0.0], "m.json").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("m.json") && msg.contains("row 1") && msg.contains("column 0"), "{msg}");
        let e = RiskGrid::new(2, 1, vec![f64::NAN, 0.0], "m.json").unwrap_err();
        assert!(e.to_string().contains("NaN"));
        assert!(RiskGrid::new(MAX_SIDE + 1, 1, vec![0.0; MAX_SIDE + 1], "m").is_err());
    }

    #[test]
    fn step_cost_is_log_of_survival() {
        assert_eq!(step_cost(0.0), 0.0);
        assert!(step_cost(1.0).is_infinite());
        assert!((step_cost(0.1) - (-(0.9f64).ln())).abs() < 1e-15);
    }
}
