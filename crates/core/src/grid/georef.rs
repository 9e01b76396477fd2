//! Georeference: where a grid lies on Earth.
//!
//! The grid is laid on the local tangent plane (east-north-up) at `origin`,
//! the north-west corner of cell (0, 0), with square cells of
//! `cell_size_m`. Cell (x, y) spans east [x, x+1] * size and north
//! [-(y+1), -y] * size. Conversions go through WGS84 Earth-centred
//! coordinates exactly (no flat-Earth approximation): a point of the plane
//! maps to the point of the ellipsoid straight below it and back (PROJ's
//! ellipsoidal orthographic projection), so round trips are exact to well
//! under a millimetre on the largest maps (4096 cells of 1000 m).

use super::Cell;

const WGS84_A: f64 = 6_378_137.0;

/// The highest latitude a map may reach, north or south: nearer the poles
/// meridians converge so fast that a cell's lat/lon box and the autopilots'
/// own lat/lon geometry (fences, Web Mercator tiles) no longer agree with
/// the tangent plane the grid lies on.
pub const MAX_ABS_LAT: f64 = 85.0;
const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A geodetic position in degrees.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatLon {
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
}

impl LatLon {
    /// A position from degrees, checked once for every input that gives one
    /// (flags, goal files, plan and waypoint files, geofences): finite, the
    /// latitude in [-90, 90] and the longitude in [-180, 180]. The reason
    /// names the values; the caller names the field.
    pub fn new(lat: f64, lon: f64) -> Result<LatLon, String> {
        if (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon) {
            Ok(LatLon { lat, lon })
        } else {
            Err(format!("({lat}, {lon}) is not a latitude in [-90, 90] and a longitude in [-180, 180]"))
        }
    }
}

/// The grid's placement: origin (north-west corner of cell (0, 0)) and cell size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoRef {
    /// North-west corner of cell (0, 0).
    pub origin: LatLon,
    /// Side of a square cell, metres.
    pub cell_size_m: f64,
}

impl Default for GeoRef {
    /// The default for maps without georeference (`.npy` files): 10 m cells
    /// with the origin at 0 N, 0 E. Override with `--origin` and `--cell-size`.
    fn default() -> Self {
        GeoRef { origin: LatLon { lat: 0.0, lon: 0.0 }, cell_size_m: 10.0 }
    }
}

fn e2() -> f64 {
    WGS84_F * (2.0 - WGS84_F)
}

fn to_ecef(p: LatLon, h: f64) -> [f64; 3] {
    let (lat, lon) = (p.lat.to_radians(), p.lon.to_radians());
    let n = WGS84_A / (1.0 - e2() * lat.sin().powi(2)).sqrt();
    [(n + h) * lat.cos() * lon.cos(), (n + h) * lat.cos() * lon.sin(), (n * (1.0 - e2()) + h) * lat.sin()]
}

fn from_ecef(p: [f64; 3]) -> LatLon {
    let [x, y, z] = p;
    let lon = y.atan2(x);
    let r = (x * x + y * y).sqrt();
    // Iterate latitude (converges to < 1e-12 rad in a few steps near the surface).
    let mut lat = z.atan2(r * (1.0 - e2()));
    for _ in 0..6 {
        let n = WGS84_A / (1.0 - e2() * lat.sin().powi(2)).sqrt();
        let h = r / lat.cos() - n;
        lat = z.atan2(r * (1.0 - e2() * n / (n + h)));
    }
    LatLon { lat: lat.to_degrees(), lon: lon.to_degrees() }
}

impl GeoRef {
    /// Geodetic position of a point given in metres east and north of the
    /// origin: the point of the ellipsoid straight below it (along the
    /// origin's vertical), the inverse of [`GeoRef::latlon_to_enu`], as
    /// PROJ's ellipsoidal orthographic projection centred on the origin
    /// does. A point beyond the Earth's limb (over 6,000 km out) has none: NaN.
    pub fn enu_to_latlon(&self, east: f64, north: f64) -> LatLon {
        let (lat0, lon0) = (self.origin.lat.to_radians(), self.origin.lon.to_radians());
        let o = to_ecef(self.origin, 0.0);
        let (sl, cl, so, co) = (lat0.sin(), lat0.cos(), lon0.sin(), lon0.cos());
        // ENU basis vectors in ECEF.
        let p = [o[0] - so * east - sl * co * north, o[1] + co * east - sl * so * north, o[2] + cl * north];
        let up = [cl * co, cl * so, sl];
        // p + t * up on the ellipsoid (x² + y²)/a² + z²/b² = 1: the root nearest the plane.
        let b2 = (WGS84_A * (1.0 - WGS84_F)).powi(2);
        let a2 = WGS84_A * WGS84_A;
        let qa = (up[0] * up[0] + up[1] * up[1]) / a2 + up[2] * up[2] / b2;
        let qb = 2.0 * ((p[0] * up[0] + p[1] * up[1]) / a2 + p[2] * up[2] / b2);
        let qc = (p[0] * p[0] + p[1] * p[1]) / a2 + p[2] * p[2] / b2 - 1.0;
        let disc = qb * qb - 4.0 * qa * qc;
        if disc.is_nan() || disc < 0.0 {
            return LatLon { lat: f64::NAN, lon: f64::NAN };
        }
        let t = -2.0 * qc / (qb + disc.sqrt());
        from_ecef([p[0] + t * up[0], p[1] + t * up[1], p[2] + t * up[2]])
    }

    /// Metres east and north of the origin of a geodetic position (on the
    /// ellipsoid), projected straight onto the tangent plane (PROJ's
    /// ellipsoidal orthographic projection). A position on the far side of
    /// the Earth has no place there: it lies infinitely far east and south,
    /// off every map (its projection would fall back onto the map).
    pub fn latlon_to_enu(&self, p: LatLon) -> (f64, f64) {
        let (lat0, lon0) = (self.origin.lat.to_radians(), self.origin.lon.to_radians());
        let o = to_ecef(self.origin, 0.0);
        let q = to_ecef(p, 0.0);
        let (sl, cl, so, co) = (lat0.sin(), lat0.cos(), lon0.sin(), lon0.cos());
        let (lat, lon) = (p.lat.to_radians(), p.lon.to_radians());
        let facing = lat.cos() * lon.cos() * cl * co + lat.cos() * lon.sin() * cl * so + lat.sin() * sl;
        if facing.is_nan() || facing <= 0.0 {
            return (f64::INFINITY, f64::NEG_INFINITY);
        }
        let d = [q[0] - o[0], q[1] - o[1], q[2] - o[2]];
        let east = -so * d[0] + co * d[1];
        let north = -sl * co * d[0] - sl * so * d[1] + cl * d[2];
        (east, north)
    }

    /// Continuous grid coordinates (x to the east, y to the south, in cells)
    /// of a geodetic position: cell (x, y) covers [x, x+1] x [y, y+1].
    pub fn latlon_to_grid(&self, p: LatLon) -> (f64, f64) {
        let (e, n) = self.latlon_to_enu(p);
        (e / self.cell_size_m, -n / self.cell_size_m)
    }

    /// Geodetic position of continuous grid coordinates.
    pub fn grid_to_latlon(&self, gx: f64, gy: f64) -> LatLon {
        self.enu_to_latlon(gx * self.cell_size_m, -gy * self.cell_size_m)
    }

    /// Geodetic position of the centre of `cell`.
    pub fn cell_center(&self, cell: Cell) -> LatLon {
        self.grid_to_latlon(cell.x as f64 + 0.5, cell.y as f64 + 0.5)
    }

    /// Distance between two positions over the map's plane, metres.
    pub fn distance_m(&self, a: LatLon, b: LatLon) -> f64 {
        let (ae, an) = self.latlon_to_enu(a);
        let (be, bn) = self.latlon_to_enu(b);
        (ae - be).hypot(an - bn)
    }

    /// Whether a `width` x `height` grid placed here is somewhere riskplan
    /// flies: a finite origin with longitude in [-180, 180], every corner of
    /// the grid within [`MAX_ABS_LAT`] of the equator. One policy for every
    /// map format; the reason names what is wrong.
    pub fn check_place(&self, width: usize, height: usize) -> Result<(), String> {
        let LatLon { lat, lon } = self.origin;
        if !(lat.is_finite() && lon.is_finite() && lat.abs() < MAX_ABS_LAT && lon.abs() <= 180.0) {
            return Err(format!(
                "the origin {lat}, {lon} is not a place riskplan flies (latitude within ±{MAX_ABS_LAT}°, longitude within ±180°)"
            ));
        }
        for (x, y) in [(width, 0), (0, height), (width, height)] {
            let c = self.grid_to_latlon(x as f64, y as f64);
            if c.lat.is_nan() || c.lat.abs() >= MAX_ABS_LAT {
                return Err(format!(
                    "the map reaches latitude {:.4} at its corner ({x}, {y}); riskplan flies within ±{MAX_ABS_LAT}°",
                    c.lat
                ));
            }
        }
        Ok(())
    }

    /// The cell a position lies in, if it lies on a `width` x `height` grid.
    pub fn cell_of(&self, p: LatLon, width: usize, height: usize) -> Option<Cell> {
        let (gx, gy) = self.latlon_to_grid(p);
        let on = gx >= 0.0 && gy >= 0.0 && gx < width as f64 && gy < height as f64;
        on.then(|| Cell::new(gx as u32, gy as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_cell_centre_and_corner_converts_back_to_itself_on_the_largest_maps() {
        for (lat, cell) in [(32.7, 10.0), (32.7, 1000.0), (-60.0, 1000.0), (0.0, 250.0)] {
            let g = GeoRef { origin: LatLon { lat, lon: 179.0 }, cell_size_m: cell };
            for (x, y) in [(0, 0), (4095, 0), (0, 4095), (4095, 4095), (2048, 1000)] {
                let c = Cell::new(x, y);
                assert_eq!(g.cell_of(g.cell_center(c), 4096, 4096), Some(c), "{lat} {cell} {c}");
                let (gx, gy) = g.latlon_to_grid(g.grid_to_latlon(x as f64, y as f64));
                assert!((gx - x as f64).abs() < 1e-6 && (gy - y as f64).abs() < 1e-6, "{gx} {gy}");
            }
        }
        // The far side of the Earth is on no map.
        let g = GeoRef { origin: LatLon { lat: 10.0, lon: 10.0 }, cell_size_m: 10.0 };
        assert_eq!(g.cell_of(LatLon { lat: -10.0, lon: -170.0 }, 4096, 4096), None);
    }

    #[test]
    fn one_kilometre_north_and_east_matches_known_values() {
        // At 45 N the meridian radius of curvature is M = 6367381.8 m and the
        // prime-vertical radius N = 6388838.3 m: 1 km north is 1000/M rad,
        // 1 km east is 1000/(N cos 45) rad (to first order; the tangent
        // plane's curvature adds < 1 mm at 1 km).
        let g = GeoRef { origin: LatLon { lat: 45.0, lon: 7.0 }, cell_size_m: 10.0 };
        let p = g.enu_to_latlon(0.0, 1000.0);
        let expect_dlat = (1000.0f64 / 6_367_381.8).to_degrees();
        assert!((p.lat - 45.0 - expect_dlat).abs() * 111_000.0 < 0.01, "{p:?}");
        let p = g.enu_to_latlon(1000.0, 0.0);
        let expect_dlon = (1000.0f64 / (6_388_838.3 * 45f64.to_radians().cos())).to_degrees();
        assert!((p.lon - 7.0 - expect_dlon).abs() * 78_700.0 < 0.01, "{p:?}");
    }

    #[test]
    fn round_trip_is_exact_at_city_scale() {
        let g = GeoRef { origin: LatLon { lat: 52.52, lon: 13.405 }, cell_size_m: 20.0 };
        for &(e, n) in &[(0.0, 0.0), (3000.0, -2500.0), (-100.0, 50.0)] {
            let (e2, n2) = g.latlon_to_enu(g.enu_to_latlon(e, n));
            assert!((e - e2).abs() < 0.005 && (n - n2).abs() < 0.005, "{e},{n} -> {e2},{n2}");
        }
        let c = g.cell_center(Cell::new(0, 0));
        let (x, y) = g.latlon_to_grid(c);
        assert!((x - 0.5).abs() < 1e-6 && (y - 0.5).abs() < 1e-6);
        assert!(c.lat < 52.52 && c.lon > 13.405, "cell (0,0) lies south-east of the origin");
    }
}
