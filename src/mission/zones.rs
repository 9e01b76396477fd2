//! A fence list as the autopilot will hold it (inclusion and exclusion
//! polygons and circles), and whether a flown leg stays where the fence
//! lets it: inside every inclusion zone and out of every exclusion zone,
//! with the leg's whole band (its radius and margin), so that the vehicle
//! never breaches its own fence while flying the mission it was given.
//!
//! Geometry in grid coordinates (cells); pure.

use super::{MissionItem, CMD_FENCE_POLYGON_EXCLUSION, CMD_FENCE_POLYGON_INCLUSION};
use super::{CMD_FENCE_CIRCLE_EXCLUSION, CMD_FENCE_CIRCLE_INCLUSION};
use crate::grid::{GeoRef, LatLon};

type P = (f64, f64);

/// One zone of a fence, in grid coordinates.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A polygon's vertices.
    Polygon(Vec<P>),
    /// A circle's centre and radius (cells).
    Circle(P, f64),
}

/// A zone with what it means and the seq of its first item.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// The vehicle must stay inside (true) or out (false).
    pub inclusion: bool,
    /// Its shape.
    pub shape: Shape,
    /// Its first item's seq.
    pub seq: u16,
}

/// The zones of a fence list the gate has already found well formed.
pub fn zones(fence: &[MissionItem], georef: &GeoRef) -> Vec<Zone> {
    let grid = |it: &MissionItem| georef.latlon_to_grid(LatLon { lat: it.lat(), lon: it.lon() });
    let mut out = Vec::new();
    let mut k = 0;
    while k < fence.len() {
        let it = &fence[k];
        match it.command {
            CMD_FENCE_POLYGON_INCLUSION | CMD_FENCE_POLYGON_EXCLUSION => {
                let n = (it.params[0] as usize).max(1).min(fence.len() - k);
                out.push(Zone {
                    inclusion: it.command == CMD_FENCE_POLYGON_INCLUSION,
                    shape: Shape::Polygon(fence[k..k + n].iter().map(grid).collect()),
                    seq: it.seq,
                });
                k += n;
            }
            CMD_FENCE_CIRCLE_INCLUSION | CMD_FENCE_CIRCLE_EXCLUSION => {
                out.push(Zone {
                    inclusion: it.command == CMD_FENCE_CIRCLE_INCLUSION,
                    shape: Shape::Circle(grid(it), it.params[0] as f64 / georef.cell_size_m),
                    seq: it.seq,
                });
                k += 1;
            }
            _ => k += 1,
        }
    }
    out
}

fn sub(a: P, b: P) -> P {
    (a.0 - b.0, a.1 - b.1)
}

fn cross(a: P, b: P) -> f64 {
    a.0 * b.1 - a.1 * b.0
}

/// Distance from point `p` to segment `a`-`b`.
fn point_segment(p: P, a: P, b: P) -> f64 {
    let d = sub(b, a);
    let len2 = d.0 * d.0 + d.1 * d.1;
    let t = if len2 > 0.0 { (((p.0 - a.0) * d.0 + (p.1 - a.1) * d.1) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p.0 - (a.0 + t * d.0)).hypot(p.1 - (a.1 + t * d.1))
}

fn segments_cross(a: P, b: P, c: P, d: P) -> bool {
    let (d1, d2) = (cross(sub(b, a), sub(c, a)), cross(sub(b, a), sub(d, a)));
    let (d3, d4) = (cross(sub(d, c), sub(a, c)), cross(sub(d, c), sub(b, c)));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Distance between segments `a`-`b` and `c`-`d` (0 when they cross).
fn segment_segment(a: P, b: P, c: P, d: P) -> f64 {
    if segments_cross(a, b, c, d) {
        return 0.0;
    }
    point_segment(a, c, d).min(point_segment(b, c, d)).min(point_segment(c, a, b)).min(point_segment(d, a, b))
}

fn inside(p: P, poly: &[P]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < a.0 + (p.1 - a.1) * (b.0 - a.0) / (b.1 - a.1) {
            inside = !inside;
        }
    }
    inside
}

/// Whether the leg `a`-`b` crosses an edge of the polygon.
fn crosses(a: P, b: P, poly: &[P]) -> bool {
    let n = poly.len();
    (0..n).any(|i| segments_cross(a, b, poly[i], poly[(i + 1) % n]))
}

/// The distance from the leg `a`-`b` to the polygon's boundary.
fn to_boundary(a: P, b: P, poly: &[P]) -> f64 {
    let n = poly.len();
    (0..n).map(|i| segment_segment(a, b, poly[i], poly[(i + 1) % n])).fold(f64::INFINITY, f64::min)
}

/// Whether the band of half-width `r` cells round leg `a`-`b` breaks `zone`:
/// leaves an inclusion zone or enters an exclusion zone (touching its
/// boundary is allowed: a fence round a blocked cell shares the route
/// cell's edge).
pub fn breaks(zone: &Zone, a: P, b: P, r: f64) -> bool {
    match (&zone.shape, zone.inclusion) {
        (Shape::Circle(c, radius), true) => {
            (c.0 - a.0).hypot(c.1 - a.1) + r > *radius || (c.0 - b.0).hypot(c.1 - b.1) + r > *radius
        }
        (Shape::Circle(c, radius), false) => point_segment(*c, a, b) < radius + r,
        (Shape::Polygon(poly), true) => {
            !inside(a, poly) || !inside(b, poly) || crosses(a, b, poly) || to_boundary(a, b, poly) < r
        }
        (Shape::Polygon(poly), false) => {
            inside(a, poly)
                || inside(b, poly)
                || crosses(a, b, poly)
                || to_boundary(a, b, poly) < r
                || poly.iter().any(|&v| point_segment(v, a, b) < r)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, x1: f64, y1: f64, inclusion: bool) -> Zone {
        Zone { inclusion, shape: Shape::Polygon(vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)]), seq: 0 }
    }

    #[test]
    fn a_leg_beside_an_exclusion_passes_and_one_into_it_does_not() {
        let blocked = square(2.0, 1.0, 3.0, 2.0, false);
        // Along row 0 through cell centres: 0.5 cells from the square's edge.
        assert!(!breaks(&blocked, (0.5, 0.5), (5.5, 0.5), 0.1));
        assert!(breaks(&blocked, (0.5, 0.5), (5.5, 0.5), 0.6), "a band wider than the gap");
        assert!(breaks(&blocked, (0.5, 1.5), (5.5, 1.5), 0.0), "through it");
        assert!(breaks(&blocked, (2.5, 1.5), (2.5, 1.5), 0.0), "a point inside");
        let tiny = square(2.4, 0.4, 2.6, 0.6, false);
        assert!(breaks(&tiny, (0.5, 0.5), (5.5, 0.5), 0.1), "a polygon the leg passes over");
    }

    #[test]
    fn inclusion_zones_must_hold_the_whole_band() {
        let map = square(0.0, 0.0, 6.0, 6.0, true);
        assert!(!breaks(&map, (0.5, 0.5), (5.5, 0.5), 0.1));
        assert!(breaks(&map, (0.5, 0.5), (5.5, 0.5), 0.6));
        assert!(breaks(&map, (0.5, 0.5), (7.5, 0.5), 0.1));
        let far = Zone { inclusion: true, shape: Shape::Circle((100.0, 100.0), 5.0), seq: 0 };
        assert!(breaks(&far, (0.5, 0.5), (1.5, 0.5), 0.1), "an inclusion circle away from the mission");
        let huge = Zone { inclusion: false, shape: Shape::Circle((0.0, 0.0), 1e28), seq: 0 };
        assert!(breaks(&huge, (0.5, 0.5), (1.5, 0.5), 0.1), "an exclusion circle over the whole mission");
    }
}
