//! City wind-risk maps: rectangular buildings and the turbulence of their
//! wakes, from a Röckle-type diagnostic model (the empirical zones used by
//! QUIC-URB and URock), simulated on a fine grid and block-averaged.
//!
//! ## Model
//! Wind blows *from* `wind_dir_deg` (meteorological: 0 = north, 90 = east)
//! with speed `U_ref` at 10 m; the urban power-law profile gives the speed
//! at roof height `U_H = U_ref (H / 10)^0.25`. Each building is a box of
//! footprint `a x b` m and height `H`; seen along the wind its effective
//! cross-wind width `W` and along-wind length `L` are the projections of
//! the footprint onto the cross-wind and wind axes. With `s` the along-wind
//! coordinate from the building centre and `t` the cross-wind one:
//!
//! - Upwind displacement zone (front eddy), Röckle (1990) with the length
//!   of Kaplan & Dinar (1996): `L_F = 2W / (1 + 0.8 W/H)`, an ellipse
//!   ahead of the windward face, `-(s + L/2) <= L_F f_z sqrt(1 - (2t/W)^2)`.
//! - Recirculation cavity behind the leeward face, length from Fackrell
//!   (1984) as used in QUIC-URB (Pardyjak & Brown; Singh et al. 2008):
//!   `L_R = 1.8 W / ((L/H)^0.3 (1 + 0.24 W/H))`, ellipsoidal:
//!   `d = s - L/2 <= L_R f_z sqrt(1 - (2t/W)^2)`.
//! - Far wake up to `3 L_R` behind the leeward face, with QUIC-URB's
//!   velocity deficit `(d_N / d)^1.5`, `d_N` the cavity length; it spreads
//!   sideways with a Gaussian edge of width `sigma = 0.1 d` beyond `|t| = W/2`.
//! - Height: both ellipsoids shrink with `f_z = sqrt(1 - (z/H)^2)` at
//!   flight altitude `z < H` and vanish above the roof; the far wake is
//!   weakened above the roof by `exp(-(z - H) / (0.5 R))`, with Wilson's
//!   length scale `R = B_s^(2/3) B_l^(1/3)` (`B_s`, `B_l` the smaller and
//!   larger of `H` and `W`), the scale of the roof-top shear layer.
//!
//! Turbulent kinetic energy per zone, in units of `U_H^2` (turbulence
//! intensities of about 0.4 in cavities, as measured in wind-tunnel wakes):
//! cavity `0.25`, front eddy `0.06`, far wake `0.25 (d_N / d)^1.5`. Risk is
//! `r = 1 - exp(-k / k_crit)` (Gault et al. 2023, the simulator the paper
//! used), with `k_crit` (default 300 m^2/s^2) chosen so that a cavity at
//! 8 m/s costs about 10 % safety, and overlapping wakes combine as
//! `1 - prod(1 - r_i)`. Buildings taller than the flight altitude are
//! blocked (r = 1); lower ones only cast their weakened wake.
//!
//! ## A second wake model
//! [`Wake::Gaussian`] replaces the zones by the self-similar Gaussian wake
//! of Bastankhah & Porté-Agel (2014), written for wind turbines and used
//! here for buildings as a model of a different family (no front eddy, no
//! cavity, a smooth wake that widens linearly): behind the leeward face at
//! distance `d`, `sigma = 0.36 W + 0.12 d`, the centre-line velocity
//! deficit `C = 1 - sqrt(1 - C_T W^2 / (8 sigma^2))` with `C_T = 0.9`, and
//! turbulent kinetic energy `k = 1.5 (C U_H)^2 exp(-t^2 / (2 sigma^2))
//! exp(-(z - H/2)^2 / (2 sigma^2))` (a wake centred at mid-height) up to
//! `d = 12 H` (the 1.5 makes the wake behind a 30 m building at 8 m/s
//! cost about what the first model's cavity costs). It exists to test whether a model trained on the first
//! simulator's maps helps on another's.
//!
//! The fine grid (default 128 x 128) is averaged in blocks down to the
//! output size (default 16 x 16) as in the paper. Because an average would
//! let a route graze a building, a coarse cell containing any blocked fine
//! cell stays blocked unless `pure_mean` is set. Risks are rounded to 1e-6
//! so that maps are the same bytes on every platform's `exp` and `powf`.

use crate::grid::RiskGrid;
use crate::rng::Rng;

/// Recipe for a city map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CityParams {
    /// Output side, cells.
    pub size: usize,
    /// Fine simulation side, cells (a multiple of `size`).
    pub fine: usize,
    /// Output cell side, metres.
    pub cell_size_m: f64,
    /// Wind speed at 10 m, m/s.
    pub wind_speed: f64,
    /// Direction the wind blows from, degrees; `None`: drawn per map.
    pub wind_dir_deg: Option<f64>,
    /// Flight altitude, metres.
    pub flight_alt_m: f64,
    /// Critical turbulent kinetic energy, m^2/s^2.
    pub k_crit: f64,
    /// Number of buildings, inclusive range.
    pub buildings: (u32, u32),
    /// Building height range, metres.
    pub height_m: (f64, f64),
    /// Footprint side range, metres.
    pub side_m: (f64, f64),
    /// Plain block means (the paper), even where a building is inside.
    pub pure_mean: bool,
    /// The wake model.
    pub wake: Wake,
    /// Draw the wind speed from U(4, 14) m/s, the building count from 3 to
    /// 16 and the footprint sides from U(10, 50) m per map, instead of the
    /// fields above (domain randomisation for training data).
    pub vary: bool,
}

/// Which wake model turns buildings into turbulence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Wake {
    /// Röckle-type zones (front eddy, cavity, far wake), as QUIC-URB.
    #[default]
    Rockle,
    /// Bastankhah & Porté-Agel's Gaussian wake.
    Gaussian,
}

impl Default for CityParams {
    fn default() -> Self {
        CityParams {
            size: 16,
            fine: 128,
            cell_size_m: 20.0,
            wind_speed: 8.0,
            wind_dir_deg: None,
            flight_alt_m: 30.0,
            k_crit: 300.0,
            buildings: (5, 10),
            height_m: (15.0, 60.0),
            side_m: (12.0, 40.0),
            pure_mean: false,
            wake: Wake::Rockle,
            vary: false,
        }
    }
}

/// A building in metres: centre east/north of the domain's NW corner
/// (north negative, as rows grow south), half sides, height.
#[derive(Debug, Clone, Copy)]
struct Building {
    cx: f64,
    cy: f64,
    half_x: f64,
    half_y: f64,
    height: f64,
}

/// Result of city generation: the grid and the wind used.
#[derive(Debug, Clone)]
pub struct CityMap {
    /// The coarse risk grid.
    pub grid: RiskGrid,
    /// Wind direction used (from), degrees.
    pub wind_dir_deg: f64,
    /// Wind speed used at 10 m, m/s.
    pub wind_speed: f64,
    /// Number of buildings placed.
    pub buildings: usize,
}

/// One city map from `seed`.
pub fn city_map(p: &CityParams, seed: u64) -> CityMap {
    assert!(p.fine.is_multiple_of(p.size), "fine grid must be a multiple of the output size");
    let mut rng = Rng::new(seed);
    let domain = p.size as f64 * p.cell_size_m;
    let wind_dir = p.wind_dir_deg.unwrap_or_else(|| (rng.below(72) * 5) as f64);
    let mut p = *p;
    if p.vary {
        p.wind_speed = (rng.uniform(4.0, 14.0) * 10.0).round() / 10.0;
        let n = rng.range_inclusive(3, 16) as u32;
        p.buildings = (n, n);
        p.side_m = (10.0, 50.0);
    }
    let buildings = place_buildings(&p, domain, &mut rng);
    let (survive, blocked) = match p.wake {
        Wake::Rockle => simulate(&p, &buildings, wind_dir),
        Wake::Gaussian => simulate_gaussian(&p, &buildings, wind_dir),
    };
    let grid = downsample(&p, &survive, &blocked);
    CityMap { grid, wind_dir_deg: wind_dir, wind_speed: p.wind_speed, buildings: buildings.len() }
}

/// A building as the wind sees it: cross-wind width `w`, along-wind length
/// `l`, height `h` and the wind speed at roof height `u_h`.
struct Seen {
    w: f64,
    l: f64,
    h: f64,
    u_h: f64,
}

/// Survival probability (1 - r) and building mask on the fine grid, for
/// either wake model: `wake` turns one building into the reach of its wake
/// (metres from its centre, along and across the wind) and the turbulent
/// kinetic energy (m^2/s^2) at along-wind `s`, cross-wind `t` from it.
fn rasterise<K: Fn(f64, f64) -> f64>(
    p: &CityParams,
    buildings: &[Building],
    wind_dir: f64,
    wake: impl Fn(&Seen) -> (f64, K),
) -> (Vec<f64>, Vec<bool>) {
    let domain = p.size as f64 * p.cell_size_m;
    let fine_m = domain / p.fine as f64;
    // Unit vector the wind blows towards, in (x = east, y = south).
    let th = wind_dir.to_radians();
    let (dx, dy) = (-th.sin(), th.cos());
    let (px, py) = (-dy, dx);
    let nf = p.fine;
    let mut survive = vec![1.0f64; nf * nf];
    let mut blocked = vec![false; nf * nf];
    for b in buildings {
        let w = 2.0 * (px.abs() * b.half_x + py.abs() * b.half_y);
        let l = 2.0 * (dx.abs() * b.half_x + dy.abs() * b.half_y);
        let h = b.height;
        let seen = Seen { w, l, h, u_h: p.wind_speed * (h / 10.0).powf(0.25) };
        let (reach, k_at) = wake(&seen);
        for fy in 0..nf {
            for fx in 0..nf {
                let (x, y) = ((fx as f64 + 0.5) * fine_m, (fy as f64 + 0.5) * fine_m);
                let (rx, ry) = (x - b.cx, y - b.cy);
                if rx.abs() <= b.half_x && ry.abs() <= b.half_y {
                    if h > p.flight_alt_m {
                        blocked[fy * nf + fx] = true;
                    }
                    continue;
                }
                let s = rx * dx + ry * dy;
                let t = rx * px + ry * py;
                if s.abs() > reach || t.abs() > reach {
                    continue;
                }
                let k = k_at(s, t);
                if k > 0.0 {
                    let r = 1.0 - (-k / p.k_crit).exp();
                    survive[fy * nf + fx] *= 1.0 - r;
                }
            }
        }
    }
    (survive, blocked)
}

/// The Gaussian wake ([`Wake::Gaussian`]).
fn simulate_gaussian(p: &CityParams, buildings: &[Building], wind_dir: f64) -> (Vec<f64>, Vec<bool>) {
    const CT: f64 = 0.9;
    let z = p.flight_alt_m;
    rasterise(p, buildings, wind_dir, |b: &Seen| {
        let (w, l, h, u_h) = (b.w, b.l, b.h, b.u_h);
        let k_at = move |s: f64, t: f64| {
            let d = s - l / 2.0;
            if d <= 0.0 {
                return 0.0;
            }
            let sigma = 0.36 * w + 0.12 * d;
            let c = 1.0 - (1.0 - CT * w * w / (8.0 * sigma * sigma)).max(0.0).sqrt();
            let spread = (-(t * t + (z - h / 2.0).powi(2)) / (2.0 * sigma * sigma)).exp();
            let k = 1.5 * (c * u_h).powi(2) * spread;
            if k > 1e-9 {
                k
            } else {
                0.0
            }
        };
        (l / 2.0 + 12.0 * h, k_at)
    })
}

/// The Röckle-type zones ([`Wake::Rockle`]).
fn simulate(p: &CityParams, buildings: &[Building], wind_dir: f64) -> (Vec<f64>, Vec<bool>) {
    let z = p.flight_alt_m;
    let fine_m = p.size as f64 * p.cell_size_m / p.fine as f64;
    rasterise(p, buildings, wind_dir, |b: &Seen| {
        let (w, l, h, u_h) = (b.w, b.l, b.h, b.u_h);
        let lf = 2.0 * w / (1.0 + 0.8 * w / h);
        let lr = 1.8 * w / ((l / h).powf(0.3) * (1.0 + 0.24 * w / h));
        let fz = if z < h { (1.0 - (z / h).powi(2)).sqrt() } else { 0.0 };
        let (bs, bl) = (h.min(w), h.max(w));
        let r_scale = bs.powf(2.0 / 3.0) * bl.powf(1.0 / 3.0);
        let above = if z > h { (-(z - h) / (0.5 * r_scale)).exp() } else { 1.0 };
        let k_at = move |s: f64, t: f64| {
            let lateral = (1.0 - (2.0 * t / w).powi(2)).max(0.0).sqrt();
            let mut k = 0.0; // in units of U_H^2
            let front = -(s + l / 2.0);
            if front >= 0.0 && front <= lf * fz * lateral {
                k += 0.06;
            }
            let d = s - l / 2.0;
            let cavity = lr * fz * lateral;
            if d >= 0.0 && d <= cavity && fz > 0.0 {
                k += 0.25;
            } else if d > 0.0 && d <= 3.0 * lr {
                let dn = cavity.max(0.5 * lr * fz.max(0.5));
                let deficit = (dn / d.max(dn)).powf(1.5);
                let edge = (t.abs() - w / 2.0).max(0.0);
                let sigma = 0.1 * d + fine_m;
                k += 0.25 * deficit * (-(edge * edge) / (2.0 * sigma * sigma)).exp() * above;
            }
            k * u_h * u_h
        };
        (l / 2.0 + 3.0 * lr + w, k_at)
    })
}

/// Block means of the fine risk (coarse cells with a building stay blocked).
fn downsample(p: &CityParams, survive: &[f64], blocked: &[bool]) -> RiskGrid {
    let nf = p.fine;
    let f = nf / p.size;
    let mut risk = vec![0.0; p.size * p.size];
    for cy in 0..p.size {
        for cx in 0..p.size {
            let (mut sum, mut any_blocked) = (0.0, false);
            for fy in cy * f..(cy + 1) * f {
                for fx in cx * f..(cx + 1) * f {
                    let i = fy * nf + fx;
                    if blocked[i] {
                        any_blocked = true;
                        sum += 1.0;
                    } else {
                        sum += 1.0 - survive[i];
                    }
                }
            }
            let mean = sum / (f * f) as f64;
            risk[cy * p.size + cx] = if any_blocked && !p.pure_mean { 1.0 } else { (mean * 1e6).round() / 1e6 };
        }
    }
    RiskGrid::new(p.size, p.size, risk, "generated").expect("generated risks are valid").with_kind(Some("city"))
}

/// Places non-overlapping buildings with at least one street (8 m) between them.
fn place_buildings(p: &CityParams, domain: f64, rng: &mut Rng) -> Vec<Building> {
    let count = rng.range_inclusive(p.buildings.0 as i64, p.buildings.1 as i64) as usize;
    let street = 8.0;
    let mut out: Vec<Building> = Vec::with_capacity(count);
    let mut tries = 0;
    while out.len() < count && tries < 2000 {
        tries += 1;
        let half_x = rng.uniform(p.side_m.0, p.side_m.1) / 2.0;
        let half_y = rng.uniform(p.side_m.0, p.side_m.1) / 2.0;
        let cx = rng.uniform(half_x, domain - half_x);
        let cy = rng.uniform(half_y, domain - half_y);
        let height = rng.uniform(p.height_m.0, p.height_m.1);
        let clear = out.iter().all(|o| {
            (cx - o.cx).abs() >= half_x + o.half_x + street || (cy - o.cy).abs() >= half_y + o.half_y + street
        });
        if clear {
            out.push(Building { cx, cy, half_x, half_y, height });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn city_maps_have_buildings_wakes_and_free_air() {
        let p = CityParams { wind_dir_deg: Some(270.0), ..Default::default() };
        let m = city_map(&p, 3);
        let r = m.grid.risks();
        let blocked = r.iter().filter(|&&x| x >= 1.0).count();
        let wake = r.iter().filter(|&&x| x > 0.0 && x < 1.0).count();
        let free = r.iter().filter(|&&x| x == 0.0).count();
        assert!(blocked > 0 && wake > 0 && free > 0, "{blocked} {wake} {free}");
        assert_eq!(m.grid, city_map(&p, 3).grid);
    }

    #[test]
    fn the_wake_lies_downwind() {
        // One 30 m building in the middle of the 320 m domain, wind from the west.
        let p = CityParams { pure_mean: true, ..Default::default() };
        let b = Building { cx: 160.0, cy: 160.0, half_x: 15.0, half_y: 15.0, height: 50.0 };
        let (survive, blocked) = simulate(&p, &[b], 270.0);
        assert!(blocked[64 * 128 + 64]);
        let risk_at = |x: f64| 1.0 - survive[64 * 128 + (x / 2.5) as usize];
        assert!(risk_at(180.0) > 0.05, "cavity just east: {}", risk_at(180.0));
        assert!(risk_at(140.0) < risk_at(180.0) / 2.0, "front eddy weaker than cavity");
        assert!(risk_at(300.0) < risk_at(200.0), "far wake decays");
        assert_eq!(risk_at(20.0), 0.0, "nothing far upwind");
        // Flying above the roof: no cavity, weakened wake.
        let high = CityParams { flight_alt_m: 70.0, ..p };
        let (s2, b2) = simulate(&high, &[b], 270.0);
        assert!(!b2[64 * 128 + 64]);
        assert!(1.0 - s2[64 * 128 + 72] < risk_at(180.0));
    }

    #[test]
    fn the_gaussian_wake_is_smooth_downwind_and_absent_upwind() {
        let p = CityParams { pure_mean: true, wake: Wake::Gaussian, ..Default::default() };
        let b = Building { cx: 160.0, cy: 160.0, half_x: 15.0, half_y: 15.0, height: 50.0 };
        let (survive, blocked) = simulate_gaussian(&p, &[b], 270.0);
        assert!(blocked[64 * 128 + 64]);
        let risk_at = |x: f64, y: f64| 1.0 - survive[(y / 2.5) as usize * 128 + (x / 2.5) as usize];
        assert!(risk_at(180.0, 160.0) > 0.02, "wake just east: {}", risk_at(180.0, 160.0));
        assert!(risk_at(300.0, 160.0) < risk_at(200.0, 160.0), "decays downwind");
        assert!(risk_at(200.0, 190.0) < risk_at(200.0, 160.0), "narrower off the centre line");
        assert_eq!(risk_at(140.0, 160.0), 0.0, "no front eddy");
        // Another wake model: the same city gives different risks.
        let q = CityParams { wind_dir_deg: Some(270.0), ..Default::default() };
        assert_ne!(city_map(&q, 3).grid, city_map(&CityParams { wake: Wake::Gaussian, ..q }, 3).grid);
    }

    #[test]
    fn varied_maps_draw_their_wind_speed() {
        let p = CityParams { vary: true, ..Default::default() };
        let speeds: Vec<f64> = (0..20).map(|s| city_map(&p, s).wind_speed).collect();
        assert!(speeds.iter().all(|v| (4.0..=14.0).contains(v)), "{speeds:?}");
        assert!(speeds.iter().any(|v| (v - speeds[0]).abs() > 1.0), "{speeds:?}");
        assert_eq!(city_map(&CityParams::default(), 5).wind_speed, 8.0);
    }
}
