//! A geofence for the autopilot, from the map, sized to fit the autopilot.
//!
//! The inclusion polygon is the map's own, or else the grid's boundary.
//! Exclusion polygons are the map's own plus rectangles covering every
//! blocked cell: the blocked cells of each row are cut into runs, and runs
//! with the same columns in consecutive rows are merged into one
//! rectangle. On the wire a polygon is one item per vertex
//! (`NAV_FENCE_POLYGON_VERTEX_INCLUSION` 5001 / `_EXCLUSION` 5002) with
//! param1 = the polygon's vertex count, in mission type fence.
//!
//! Autopilots store few vertices ([`FenceCapacity`]). When the exact
//! rectangles do not fit, they are merged conservatively: two rectangles
//! become their bounding box (which covers more than the blocked cells,
//! never less), choosing each time the merge that covers the fewest free
//! cells, and never covering a protected cell (the route's). When no merge
//! is left and the fence still does not fit, it is refused before anything
//! is sent.

use super::{
    renumber, Flavour, MissionError, MissionItem, MissionType, CMD_FENCE_POLYGON_EXCLUSION,
    CMD_FENCE_POLYGON_INCLUSION, FRAME_GLOBAL,
};
use crate::grid::{Cell, LatLon, RiskMap};

/// How much fence an autopilot can store.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FenceCapacity {
    /// At most this many fence items (vertices and circles): PX4 keeps 64.
    Items(usize),
    /// ArduPilot's fence storage: each polygon takes 2 bytes plus 8 per
    /// vertex, each circle 14, and all of them at most this many bytes
    /// (554 measured on the ArduCopter SITL: one 69-vertex polygon fits,
    /// one of 70 does not; 21 triangles fit, 22 do not; 16 quadrilaterals
    /// fit, 17 do not).
    Bytes(usize),
}

impl FenceCapacity {
    /// What `flavour`'s SITL was measured to hold.
    pub fn of(flavour: Flavour) -> FenceCapacity {
        match flavour {
            Flavour::Px4 => FenceCapacity::Items(64),
            Flavour::ArduPilot => FenceCapacity::Bytes(554),
        }
    }

    /// The space polygons of these vertex counts take, in this capacity's unit.
    pub fn used(&self, polygons: impl IntoIterator<Item = usize>) -> usize {
        match self {
            FenceCapacity::Items(_) => polygons.into_iter().sum(),
            FenceCapacity::Bytes(_) => polygons.into_iter().map(|n| 2 + 8 * n).sum(),
        }
    }

    /// The space a fence list as sent takes: polygons are runs of vertices
    /// whose param1 is the run's length, circles one item each.
    pub fn used_by(&self, fence: &[MissionItem]) -> usize {
        let mut used = 0;
        let mut k = 0;
        while k < fence.len() {
            let polygon = matches!(fence[k].command, CMD_FENCE_POLYGON_INCLUSION | CMD_FENCE_POLYGON_EXCLUSION);
            let n = if polygon { (fence[k].params[0].max(1.0) as usize).min(fence.len() - k) } else { 1 };
            used += match (self, polygon) {
                (FenceCapacity::Items(_), _) => n,
                (FenceCapacity::Bytes(_), true) => 2 + 8 * n,
                (FenceCapacity::Bytes(_), false) => 14,
            };
            k += n;
        }
        used
    }

    /// The limit, in this capacity's unit.
    pub fn limit(&self) -> usize {
        match *self {
            FenceCapacity::Items(n) | FenceCapacity::Bytes(n) => n,
        }
    }

    /// The unit, for messages.
    pub fn unit(&self) -> &'static str {
        match self {
            FenceCapacity::Items(_) => "fence items",
            FenceCapacity::Bytes(_) => "bytes of fence storage",
        }
    }
}

/// Fence settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FenceOptions {
    /// Most vertices the fence may have, whatever the autopilot holds (`--fence-max-vertices`).
    pub max_vertices: usize,
    /// What the autopilot can store.
    pub capacity: FenceCapacity,
    /// Cells no merged rectangle may cover (the route's).
    pub protect: Vec<Cell>,
}

impl Default for FenceOptions {
    fn default() -> Self {
        FenceOptions { max_vertices: 256, capacity: FenceCapacity::Items(usize::MAX), protect: Vec::new() }
    }
}

/// A fence and how it was made to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Fence {
    /// The fence items, numbered from 0.
    pub items: Vec<MissionItem>,
    /// Rectangles over the blocked cells before merging.
    pub exact_rectangles: usize,
    /// Rectangles after merging (equal when nothing was merged).
    pub rectangles: usize,
    /// Free cells the merged rectangles cover (no-fly in the fence, off the route).
    pub free_cells_covered: usize,
    /// When the whole map's fence did not fit: the cells (x0, y0, x1, y1,
    /// inclusive) around the route that this fence covers instead.
    pub window: Option<Rect>,
}

impl Fence {
    /// One line on what merging did, if anything.
    pub fn merge_note(&self) -> Option<String> {
        let merged = (self.rectangles < self.exact_rectangles).then(|| {
            format!(
                "fence simplified to fit the autopilot: {} blocked-cell rectangles merged into {}, \
                 which also cover {} free cells off the route",
                self.exact_rectangles, self.rectangles, self.free_cells_covered
            )
        });
        match (self.window, merged) {
            (None, m) => m,
            (Some((x0, y0, x1, y1)), m) => Some(format!(
                "the whole map's fence does not fit the autopilot, so the fence is the route's neighbourhood, \
                 cells {x0},{y0} to {x1},{y1}, with every blocked cell in it excluded{}",
                m.map_or(String::new(), |m| format!("; {m}"))
            )),
        }
    }
}

/// Rectangles (x0, y0, x1, y1), inclusive cell bounds, covering exactly the
/// cells where `blocked` is true.
pub fn blocked_rectangles(blocked: &[bool], width: usize, height: usize) -> Vec<(usize, usize, usize, usize)> {
    let mut done = Vec::new();
    // Open rectangles: (x0, x1, y0).
    let mut open: Vec<(usize, usize, usize)> = Vec::new();
    for y in 0..height {
        let mut runs = Vec::new();
        let mut x = 0;
        while x < width {
            if blocked[y * width + x] {
                let x0 = x;
                while x < width && blocked[y * width + x] {
                    x += 1;
                }
                runs.push((x0, x - 1));
            } else {
                x += 1;
            }
        }
        let mut next = Vec::new();
        for &(x0, x1, y0) in &open {
            if runs.contains(&(x0, x1)) {
                next.push((x0, x1, y0));
            } else {
                done.push((x0, y0, x1, y - 1));
            }
        }
        for &(x0, x1) in &runs {
            if !next.iter().any(|&(a, b, _)| (a, b) == (x0, x1)) {
                next.push((x0, x1, y));
            }
        }
        open = next;
    }
    done.extend(open.into_iter().map(|(x0, x1, y0)| (x0, y0, x1, height - 1)));
    done.sort();
    done
}

/// Summed-area table: `count(x0, y0, x1, y1)` of true cells, O(1).
struct Counts {
    w: usize,
    sum: Vec<usize>,
}

impl Counts {
    fn new(mask: impl Fn(usize) -> bool, w: usize, h: usize) -> Counts {
        let mut sum = vec![0; (w + 1) * (h + 1)];
        for y in 0..h {
            for x in 0..w {
                let v = usize::from(mask(y * w + x));
                sum[(y + 1) * (w + 1) + x + 1] =
                    v + sum[y * (w + 1) + x + 1] + sum[(y + 1) * (w + 1) + x] - sum[y * (w + 1) + x];
            }
        }
        Counts { w, sum }
    }

    fn count(&self, (x0, y0, x1, y1): Rect) -> usize {
        let s = |x: usize, y: usize| self.sum[y * (self.w + 1) + x];
        s(x1 + 1, y1 + 1) + s(x0, y0) - s(x0, y1 + 1) - s(x1 + 1, y0)
    }
}

pub type Rect = (usize, usize, usize, usize);

fn bbox(a: Rect, b: Rect) -> Rect {
    (a.0.min(b.0), a.1.min(b.1), a.2.max(b.2), a.3.max(b.3))
}

fn area(r: Rect) -> usize {
    (r.2 - r.0 + 1) * (r.3 - r.1 + 1)
}

fn inside(a: Rect, b: Rect) -> bool {
    a.0 >= b.0 && a.1 >= b.1 && a.2 <= b.2 && a.3 <= b.3
}

/// Merges rectangles into bounding boxes until `fits` holds: each time the
/// pair whose box covers the fewest cells that are neither blocked nor
/// already covered, never a box with a protected cell; rectangles inside a
/// new box are absorbed. None when no merge is left.
fn merge_until(
    mut rects: Vec<Rect>,
    blocked: &Counts,
    protected: &Counts,
    fits: impl Fn(usize) -> bool,
) -> Option<Vec<Rect>> {
    while !fits(rects.len()) {
        let mut best: Option<(usize, usize, usize)> = None;
        for i in 0..rects.len() {
            for j in i + 1..rects.len() {
                let b = bbox(rects[i], rects[j]);
                if protected.count(b) > 0 {
                    continue;
                }
                let extra = area(b) - blocked.count(b);
                if best.is_none_or(|(e, _, _)| extra < e) {
                    best = Some((extra, i, j));
                }
            }
        }
        let (_, i, j) = best?;
        let b = bbox(rects[i], rects[j]);
        rects.retain(|&r| !inside(r, b));
        rects.push(b);
    }
    Some(rects)
}

/// More exact rectangles than this are not merged (see [`fence_items`]).
const MAX_MERGE_RECTANGLES: usize = 2000;

/// The fence for `map`, within the vertex limit and the autopilot's capacity.
pub fn fence_items(map: &RiskMap, opts: &FenceOptions) -> Result<Fence, MissionError> {
    match fence_in(map, opts, None) {
        // The whole map's fence does not fit (a large map): fence the
        // route's neighbourhood instead, if there is a route to fence.
        Err(MissionError::FenceTooLarge { .. }) if !opts.protect.is_empty() => {
            let g = &map.grid;
            let (xs, ys) = (opts.protect.iter().map(|c| c.x as usize), opts.protect.iter().map(|c| c.y as usize));
            let (x0, x1) = (xs.clone().min().unwrap_or(0), xs.max().unwrap_or(0));
            let (y0, y1) = (ys.clone().min().unwrap_or(0), ys.max().unwrap_or(0));
            let window = (
                x0.saturating_sub(WINDOW_MARGIN),
                y0.saturating_sub(WINDOW_MARGIN),
                (x1 + WINDOW_MARGIN).min(g.width() - 1),
                (y1 + WINDOW_MARGIN).min(g.height() - 1),
            );
            fence_in(map, opts, Some(window))
        }
        r => r,
    }
}

/// Cells around the route's bounding box that a route-local fence keeps.
pub const WINDOW_MARGIN: usize = 2;

/// The fence of the whole map, or of `window` (inclusive cell bounds): its
/// rectangle is the inclusion polygon and every blocked or fenced cell in it
/// is covered by exclusion rectangles, so it is never less safe than the map
/// there, and everything outside it is outside the fence.
fn fence_in(map: &RiskMap, opts: &FenceOptions, window: Option<Rect>) -> Result<Fence, MissionError> {
    let g = &map.grid;
    let (w, h) = (g.width(), g.height());
    let corner = |x: usize, y: usize| map.georef.grid_to_latlon(x as f64, y as f64);
    // The map's own polygons, as an autopilot holds them; every blocked cell
    // they do not cover (its own risk, an exclusion with holes) is covered
    // by rectangles.
    let (inclusion, own, blocked) = match window {
        None => {
            let (inclusion, own) = map.geofence.as_ref().map(|f| f.autopilot_polygons()).unwrap_or_default();
            let sent = crate::grid::Geofence {
                inclusion: inclusion.clone().map(crate::grid::geofence::Zone::ring),
                exclusions: own.iter().cloned().map(crate::grid::geofence::Zone::ring).collect(),
            };
            let sent_covers = sent.rasterize(&map.georef, w, h);
            let inclusion = inclusion.unwrap_or_else(|| vec![corner(0, 0), corner(w, 0), corner(w, h), corner(0, h)]);
            let blocked: Vec<bool> = (0..g.len()).map(|i| g.is_blocked(i) && !sent_covers[i]).collect();
            (inclusion, own, blocked)
        }
        Some((x0, y0, x1, y1)) => {
            let inside = |i: usize| (x0..=x1).contains(&(i % w)) && (y0..=y1).contains(&(i / w));
            let inclusion = vec![corner(x0, y0), corner(x1 + 1, y0), corner(x1 + 1, y1 + 1), corner(x0, y1 + 1)];
            let blocked: Vec<bool> = (0..g.len()).map(|i| inside(i) && g.is_blocked(i)).collect();
            (inclusion, Vec::new(), blocked)
        }
    };
    let exact = blocked_rectangles(&blocked, w, h);
    let fixed: Vec<usize> = std::iter::once(inclusion.len()).chain(own.iter().map(Vec::len)).collect();
    let cap = opts.capacity;
    let fits = |rects: usize| {
        let vertices = fixed.iter().sum::<usize>() + 4 * rects;
        vertices <= opts.max_vertices
            && cap.used(fixed.iter().copied().chain(std::iter::repeat_n(4, rects))) <= cap.limit()
    };
    // Any cell blocked or fenced may be covered without cost.
    let covered = Counts::new(|i| g.is_blocked(i) || map.fenced[i], w, h);
    let mut protect = vec![false; g.len()];
    for c in &opts.protect {
        if (c.x as usize) < w && (c.y as usize) < h {
            protect[g.index(*c)] = true;
        }
    }
    let protected = Counts::new(|i| protect[i], w, h);
    // Merging is quadratic in the rectangles per merge: beyond a few
    // thousand (a large map) no merge can bring them within an autopilot's
    // few dozen polygons anyway, so say so at once.
    let merged = if exact.len() > MAX_MERGE_RECTANGLES && !fits(exact.len()) {
        None
    } else {
        merge_until(exact.clone(), &covered, &protected, fits)
    };
    let Some(rects) = merged else {
        let vertices = fixed.iter().sum::<usize>() + 4 * exact.len();
        return Err(MissionError::FenceTooLarge {
            needed: vertices,
            limit: opts.max_vertices,
            capacity: format!("{} {}", cap.limit(), cap.unit()),
        });
    };
    let mut free_cells = vec![false; g.len()];
    for &(x0, y0, x1, y1) in &rects {
        for y in y0..=y1 {
            for x in x0..=x1 {
                free_cells[y * w + x] = !g.is_blocked(y * w + x) && !map.fenced[y * w + x];
            }
        }
    }
    let mut exclusions = own;
    for &(x0, y0, x1, y1) in &rects {
        exclusions.push(vec![corner(x0, y0), corner(x1 + 1, y0), corner(x1 + 1, y1 + 1), corner(x0, y1 + 1)]);
    }
    let mut items = Vec::new();
    let mut polygon = |cmd: u16, ring: &[LatLon]| {
        for p in ring {
            let mut it = MissionItem::at(cmd, FRAME_GLOBAL, p.lat, p.lon, 0.0, MissionType::Fence);
            it.params[0] = ring.len() as f32;
            items.push(it);
        }
    };
    polygon(CMD_FENCE_POLYGON_INCLUSION, &inclusion);
    for ring in &exclusions {
        polygon(CMD_FENCE_POLYGON_EXCLUSION, ring);
    }
    renumber(&mut items);
    Ok(Fence {
        items,
        exact_rectangles: exact.len(),
        rectangles: rects.len(),
        free_cells_covered: free_cells.iter().filter(|&&f| f).count(),
        window,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangles_cover_exactly_the_blocked_cells() {
        #[rustfmt::skip]
        let b = [
            1, 1, 0, 1,
            1, 1, 0, 1,
            0, 0, 0, 1,
            1, 0, 0, 0,
        ].map(|v| v == 1);
        let r = blocked_rectangles(&b, 4, 4);
        assert_eq!(r, vec![(0, 0, 1, 1), (0, 3, 0, 3), (3, 0, 3, 2)]);
        let mut cover = [false; 16];
        for (x0, y0, x1, y1) in r {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    assert!(!cover[y * 4 + x], "overlap");
                    cover[y * 4 + x] = true;
                }
            }
        }
        assert_eq!(cover, b);
    }

    use crate::grid::{GeoRef, LatLon, RiskGrid};

    /// A map with a blocked cell at every (x, y) where both are even: many
    /// rectangles that no exact fence of a few items can hold.
    fn speckled(n: usize) -> RiskMap {
        let risk: Vec<f64> = (0..n * n)
            .map(|i| if (i % n).is_multiple_of(2) && (i / n).is_multiple_of(2) { 1.0 } else { 0.0 })
            .collect();
        let grid = RiskGrid::new(n, n, risk, "speckled").unwrap();
        RiskMap::new(grid, GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 }, 30.0, "speckled")
    }

    /// The cells the exclusion rectangles after the inclusion polygon (4 items) cover.
    fn covered_cells(map: &RiskMap, items: &[MissionItem]) -> Vec<bool> {
        let w = map.grid.width();
        let mut covered = vec![false; map.grid.len()];
        for rect in items[4..].chunks(4) {
            let (x0, y0) = map.georef.latlon_to_grid(LatLon { lat: rect[0].lat(), lon: rect[0].lon() });
            let (x1, y1) = map.georef.latlon_to_grid(LatLon { lat: rect[2].lat(), lon: rect[2].lon() });
            for y in y0.round() as usize..y1.round() as usize {
                for x in x0.round() as usize..x1.round() as usize {
                    covered[y * w + x] = true;
                }
            }
        }
        covered
    }

    #[test]
    fn a_merged_fence_fits_covers_every_blocked_cell_and_no_route_cell() {
        let map = speckled(12);
        // A route along row 1 (all free), then down column 11.
        let mut route: Vec<Cell> = (0..12).map(|x| Cell::new(x, 1)).collect();
        route.extend((2..12).map(|y| Cell::new(11, y)));
        for capacity in [FenceCapacity::Items(64), FenceCapacity::Bytes(554)] {
            let opts = FenceOptions { max_vertices: 256, capacity, protect: route.clone() };
            let f = fence_items(&map, &opts).unwrap();
            assert_eq!(f.exact_rectangles, 36);
            assert!(f.rectangles < 36 && f.merge_note().is_some(), "{capacity:?}");
            assert!(f.items.iter().all(|it| it.params[0] == 4.0), "quadrilaterals only");
            let polygons = vec![4; f.items.len() / 4];
            assert_eq!(capacity.used(polygons), capacity.used_by(&f.items));
            assert!(capacity.used_by(&f.items) <= capacity.limit(), "{capacity:?}: {} items", f.items.len());
            let covered = covered_cells(&map, &f.items);
            for (i, &c) in covered.iter().enumerate() {
                assert!(c || !map.grid.is_blocked(i), "{capacity:?}: blocked cell {i} left flyable");
            }
            for c in &route {
                assert!(!covered[map.grid.index(*c)], "{capacity:?}: route cell {c} fenced off");
            }
        }
    }

    #[test]
    fn a_fence_that_cannot_fit_is_refused() {
        let map = speckled(12);
        // A route through every free row separates the blocked cells: nothing can merge far enough.
        let mut route = Vec::new();
        for y in (1..12).step_by(2) {
            route.extend((0..12).map(|x| Cell::new(x, y)));
        }
        let opts = FenceOptions { max_vertices: 256, capacity: FenceCapacity::Items(16), protect: route };
        match fence_items(&map, &opts) {
            Err(MissionError::FenceTooLarge { needed, .. }) => assert_eq!(needed, 4 + 36 * 4),
            other => panic!("{other:?}"),
        }
        // Without a limit it is the exact fence.
        let exact = fence_items(&map, &FenceOptions::default()).unwrap();
        assert_eq!((exact.rectangles, exact.free_cells_covered), (36, 0));
    }

    #[test]
    fn an_exclusion_with_a_hole_goes_up_as_rectangles_that_leave_the_hole_flyable() {
        use crate::grid::geofence::{Geofence, Zone};
        let grid = RiskGrid::new(10, 10, vec![0.0; 100], "holed").unwrap();
        let g = GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 };
        let mut map = RiskMap::new(grid, g, 30.0, "holed");
        let sq = |x0: f64, y0: f64, x1: f64, y1: f64| {
            vec![g.grid_to_latlon(x0, y0), g.grid_to_latlon(x1, y0), g.grid_to_latlon(x1, y1), g.grid_to_latlon(x0, y1)]
        };
        let zone = Zone { outer: sq(1.5, 1.5, 8.5, 8.5), holes: vec![sq(3.5, 3.5, 6.5, 6.5)] };
        map.apply_geofence(Geofence { inclusion: None, exclusions: vec![zone] }).unwrap();
        let opts = FenceOptions { max_vertices: 256, capacity: FenceCapacity::Items(64), protect: vec![] };
        let f = fence_items(&map, &opts).unwrap();
        assert!(f.items[4..].iter().all(|it| it.params[0] == 4.0), "rectangles only: the holed polygon is not sent");
        let covered = covered_cells(&map, &f.items);
        for (i, &c) in covered.iter().enumerate() {
            assert_eq!(c, map.grid.is_blocked(i), "cell {i}");
        }
        assert!(!covered[4 * 10 + 4] && !covered[5 * 10 + 5], "the hole stays flyable");
    }

    #[test]
    fn when_the_map_does_not_fit_the_fence_is_the_routes_neighbourhood_with_every_blocked_cell_excluded() {
        // 2500 single-cell rectangles: more than are ever merged (a large map).
        let map = speckled(100);
        let route: Vec<Cell> = (0..7).map(|x| Cell::new(x, 1)).collect();
        let opts = FenceOptions { max_vertices: 256, capacity: FenceCapacity::Items(64), protect: route.clone() };
        let f = fence_items(&map, &opts).unwrap();
        let (x0, y0, x1, y1) = f.window.expect("a route-local fence");
        assert_eq!((x0, y0, x1, y1), (0, 0, 8, 3));
        assert!(f.merge_note().unwrap().contains("route's neighbourhood"));
        // The inclusion polygon is the window's rectangle.
        let inc: Vec<(f64, f64)> =
            f.items[..4].iter().map(|it| map.georef.latlon_to_grid(LatLon { lat: it.lat(), lon: it.lon() })).collect();
        let (xs, ys): (Vec<f64>, Vec<f64>) = inc.iter().copied().unzip();
        let span = |v: &[f64]| {
            (
                v.iter().copied().fold(f64::INFINITY, f64::min).round(),
                v.iter().copied().fold(f64::NEG_INFINITY, f64::max).round(),
            )
        };
        assert_eq!(span(&xs), (0.0, 9.0));
        assert_eq!(span(&ys), (0.0, 4.0));
        // Every blocked cell inside it is excluded, no route cell is.
        let covered = covered_cells(&map, &f.items);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let i = y * 100 + x;
                assert!(covered[i] || !map.grid.is_blocked(i), "blocked cell {x},{y} left flyable");
            }
        }
        assert!(route.iter().all(|c| !covered[map.grid.index(*c)]));
        assert!(capacity_ok(&f, FenceCapacity::Items(64)));
    }

    fn capacity_ok(f: &Fence, cap: FenceCapacity) -> bool {
        cap.used_by(&f.items) <= cap.limit()
    }
}
