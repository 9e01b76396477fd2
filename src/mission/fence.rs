//! A geofence for the autopilot, from the map.
//!
//! The inclusion polygon is the map's own, or else the grid's boundary.
//! Exclusion polygons are the map's own plus rectangles covering every
//! blocked cell: the blocked cells of each row are cut into runs, and runs
//! with the same columns in consecutive rows are merged into one
//! rectangle. On the wire a polygon is one item per vertex
//! (`NAV_FENCE_POLYGON_VERTEX_INCLUSION` 5001 / `_EXCLUSION` 5002) with
//! param1 = the polygon's vertex count, in mission type fence.

use super::{
    renumber, MissionError, MissionItem, MissionType, CMD_FENCE_POLYGON_EXCLUSION, CMD_FENCE_POLYGON_INCLUSION,
    FRAME_GLOBAL,
};
use crate::grid::{LatLon, RiskMap};

/// Fence settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FenceOptions {
    /// Most vertices the fence may have (autopilots keep a few hundred).
    pub max_vertices: usize,
}

impl Default for FenceOptions {
    fn default() -> Self {
        FenceOptions { max_vertices: 256 }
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

/// The fence items for `map`.
pub fn fence_items(map: &RiskMap, opts: &FenceOptions) -> Result<Vec<MissionItem>, MissionError> {
    let g = &map.grid;
    let (w, h) = (g.width(), g.height());
    let corner = |x: usize, y: usize| map.georef.grid_to_latlon(x as f64, y as f64);
    let inclusion: Vec<LatLon> = match map.geofence.as_ref().and_then(|f| f.inclusion.clone()) {
        Some(p) => p,
        None => vec![corner(0, 0), corner(w, 0), corner(w, h), corner(0, h)],
    };
    let mut exclusions: Vec<Vec<LatLon>> = map.geofence.as_ref().map(|f| f.exclusions.clone()).unwrap_or_default();
    // Cells blocked by their own risk (fenced cells are covered by the map's polygons).
    let blocked: Vec<bool> = (0..g.len()).map(|i| g.is_blocked(i) && !map.fenced[i]).collect();
    for (x0, y0, x1, y1) in blocked_rectangles(&blocked, w, h) {
        exclusions.push(vec![corner(x0, y0), corner(x1 + 1, y0), corner(x1 + 1, y1 + 1), corner(x0, y1 + 1)]);
    }
    let needed = inclusion.len() + exclusions.iter().map(Vec::len).sum::<usize>();
    if needed > opts.max_vertices {
        return Err(MissionError::FenceTooLarge { needed, limit: opts.max_vertices });
    }
    let mut items = Vec::with_capacity(needed);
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
    Ok(items)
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
}
