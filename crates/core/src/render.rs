//! Pictures of maps and routes as PNG that explain themselves: risk shaded
//! from white (0) to orange (1) on an absolute scale by default (a map of
//! risks near 0.0002 stays nearly white; [`Scale::Relative`] stretches the
//! map's own highest risk to orange), blocked cells black, geofenced cells
//! slate, start green, goal red, the grid route as a wide purple line, the
//! straight legs flown as a thin teal line on top, and the labels the
//! search expanded per cell as a blue tint with the count written in the
//! cell when it is large enough. Cell coordinates run along the top and
//! left edges; below the map a legend gives the colours in numbers, a scale
//! bar the metres and an arrow north (up).

use crate::grid::RiskGrid;
use std::path::Path;

/// What to draw.
#[derive(Debug, Clone, Copy)]
pub struct Picture<'a> {
    /// The grid.
    pub grid: &'a RiskGrid,
    /// Cells blocked by the geofence.
    pub fenced: Option<&'a [bool]>,
    /// Start cell index.
    pub start: Option<usize>,
    /// Goal cell index.
    pub goal: Option<usize>,
    /// Route cell indices.
    pub route: Option<&'a [usize]>,
    /// The points the route is flown through in straight legs (cell indices).
    pub legs: Option<&'a [usize]>,
    /// Labels expanded per cell (or any count per cell, drawn as a blue tint).
    pub expansions: Option<&'a [u32]>,
    /// What the blue tint counts, for the legend (`LABELS`, `TRACK`).
    pub tint: &'a str,
    /// The side of a cell in metres, for the scale bar (none without it).
    pub cell_m: Option<f64>,
    /// How risk maps to colour.
    pub scale: Scale,
}

impl<'a> Picture<'a> {
    /// `map` alone: its grid, its geofence and (when it is georeferenced)
    /// its cell size for the scale bar; add a route, markers or a tint with
    /// `Picture { route: ..., ..Picture::of(map, scale) }`.
    pub fn of(map: &'a crate::grid::RiskMap, scale: Scale) -> Picture<'a> {
        Picture {
            grid: &map.grid,
            fenced: Some(&map.fenced),
            start: None,
            goal: None,
            route: None,
            legs: None,
            expansions: None,
            tint: "LABELS",
            cell_m: map.georeferenced.then_some(map.georef.cell_size_m),
            scale,
        }
    }
}

/// How a cell's risk becomes its shade.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Scale {
    /// The same for every map: white at 0, orange at 1 (by the square root, so small risks show).
    #[default]
    Absolute,
    /// Orange at the map's highest risk below 1 (small differences show; compare maps with care).
    Relative,
}

/// Errors writing a picture.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Could not create or write the file.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// PNG encoding failed.
    #[error("cannot encode {path} as PNG: {source}")]
    Png {
        /// The file.
        path: String,
        /// Why.
        source: png::EncodingError,
    },
}

/// 3 x 5 glyphs, rows top to bottom, 3 bits per row (uppercase letters,
/// digits and a little punctuation; lowercase is drawn as uppercase).
fn glyph(ch: char) -> [u8; 5] {
    match ch.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        ',' => [0, 0, 0, 2, 4],
        '-' => [0, 0, 7, 0, 0],
        ':' => [0, 2, 0, 2, 0],
        '/' => [1, 1, 2, 4, 4],
        '%' => [5, 1, 2, 4, 5],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '=' => [0, 7, 0, 7, 0],
        _ => [0; 5],
    }
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.w && y < self.h {
            let i = (y * self.w + x) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }

    fn rect(&mut self, x0: usize, y0: usize, w: usize, h: usize, c: [u8; 3]) {
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                self.set(x, y, c);
            }
        }
    }

    /// Writes `s` with its top-left corner at (x0, y0), `scale` pixels per font dot.
    fn text(&mut self, x0: usize, y0: usize, s: &str, scale: usize, c: [u8; 3]) {
        for (k, ch) in s.chars().enumerate() {
            for (row, bits) in glyph(ch).iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        self.rect(x0 + (k * 4 + col) * scale, y0 + row * scale, scale, scale, c);
                    }
                }
            }
        }
    }

    /// A line of width `lw` from (ax, ay) to (bx, by).
    fn line(&mut self, (ax, ay): (usize, usize), (bx, by): (usize, usize), lw: usize, c: [u8; 3]) {
        let steps = ax.abs_diff(bx).max(ay.abs_diff(by)).max(1);
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let x = (ax as f64 + t * (bx as f64 - ax as f64)).round() as usize;
            let y = (ay as f64 + t * (by as f64 - ay as f64)).round() as usize;
            self.rect(x.saturating_sub(lw / 2), y.saturating_sub(lw / 2), lw, lw, c);
        }
    }
}

/// Width in pixels of `s` written at `scale`.
fn text_w(s: &str, scale: usize) -> usize {
    (s.chars().count() * 4).saturating_sub(1) * scale
}

fn mix(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    let m = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * t).round() as u8;
    [m(a[0], b[0]), m(a[1], b[1]), m(a[2], b[2])]
}

const WHITE: [u8; 3] = [255, 255, 255];
const ORANGE: [u8; 3] = [245, 120, 20];
const INK: [u8; 3] = [30, 30, 30];
const FENCE: [u8; 3] = [70, 76, 96];
const LABELS: [u8; 3] = [60, 120, 255];
const ROUTE: [u8; 3] = [150, 0, 150];
const LEGS: [u8; 3] = [0, 150, 140];
const START: [u8; 3] = [20, 170, 60];
const GOAL: [u8; 3] = [220, 30, 30];

/// A risk as the legend writes it: `.05`, `1`, `2E-4`.
fn risk_label(r: f64) -> String {
    if r == 0.0 {
        "0".into()
    } else if r >= 0.01 {
        let s = format!("{r:.2}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.strip_prefix("0").unwrap_or(s).to_string()
    } else {
        let e = r.log10().floor();
        format!("{:.0}E{e}", r / 10f64.powf(e))
    }
}

/// The smallest of 1, 2, 5, 10, 20, ... cells whose labels stay `min_px` apart.
fn tick_step(cell_px: usize, min_px: usize) -> usize {
    let mut step = 1;
    loop {
        for m in [1, 2, 5] {
            if step * m * cell_px >= min_px {
                return step * m;
            }
        }
        step *= 10;
    }
}

/// Draws the picture to `path` as PNG.
pub fn render_png(pic: &Picture, path: &Path) -> Result<(), RenderError> {
    let g = pic.grid;
    let (gw, gh) = (g.width(), g.height());
    let s = (768 / gw.max(gh)).clamp(2, 40);
    let ts = if gw * s >= 400 { 2 } else { 1 }; // font dot size
    let digits = (gw.max(gh).saturating_sub(1)).to_string().len();
    let (left, top) = (text_w(&"0".repeat(digits), ts) + 3 * ts, 8 * ts);
    let panel = 34 * ts;
    let (mw, mh) = (gw * s, gh * s);
    let width = (left + mw + 4 * ts).max(left + 200 * ts);
    let mut cv = Canvas { w: width, h: top + mh + panel, px: vec![255; width * (top + mh + panel) * 3] };
    let max_risk = g.risks().iter().copied().filter(|&r| r < 1.0).fold(0.0, f64::max);
    let top_of_scale = match pic.scale {
        Scale::Absolute => 1.0,
        Scale::Relative => max_risk.max(1e-12),
    };
    let shade = |r: f64| mix(WHITE, ORANGE, (r / top_of_scale).max(0.0).sqrt().min(1.0));
    let max_exp = pic.expansions.map(|e| e.iter().copied().max().unwrap_or(0)).unwrap_or(0).max(1);
    for i in 0..g.len() {
        let c = g.cell(i);
        let (x0, y0) = (left + c.x as usize * s, top + c.y as usize * s);
        let fenced = pic.fenced.is_some_and(|f| f[i]);
        let mut col = if fenced {
            FENCE
        } else if g.is_blocked(i) {
            [0, 0, 0]
        } else {
            shade(g.risk(i))
        };
        let count = pic.expansions.map_or(0, |e| e[i]);
        if count > 0 {
            col = mix(col, LABELS, 0.25 + 0.45 * count as f64 / max_exp as f64);
        }
        cv.rect(x0, y0, s, s, col);
        if s >= 8 {
            // Faint grid lines.
            for k in 0..s {
                cv.set(x0 + k, y0, mix(col, [128, 128, 128], 0.3));
                cv.set(x0, y0 + k, mix(col, [128, 128, 128], 0.3));
            }
        }
        if count > 0 && s >= 14 {
            let text = count.to_string();
            let scale = (s / 14).max(1);
            if text.len() * 4 * scale <= s - 2 {
                cv.text(x0 + 2, y0 + 2, &text, scale, [10, 30, 120]);
            }
        }
    }
    // Cell coordinates along the top (x) and the left (y).
    let step = tick_step(s, text_w(&"0".repeat(digits), ts) + 4 * ts);
    for k in (0..gw).step_by(step) {
        let label = k.to_string();
        let x = (left + k * s + s / 2).saturating_sub(text_w(&label, ts) / 2);
        cv.text(x, ts, &label, ts, INK);
    }
    for k in (0..gh).step_by(step) {
        let label = k.to_string();
        let y = (top + k * s + s / 2).saturating_sub(5 * ts / 2);
        cv.text(left - 2 * ts - text_w(&label, ts), y, &label, ts, INK);
    }
    let centre = |i: usize| {
        let c = g.cell(i);
        (left + c.x as usize * s + s / 2, top + c.y as usize * s + s / 2)
    };
    if let Some(route) = pic.route {
        let lw = (s / 4).max(3);
        for pair in route.windows(2) {
            cv.line(centre(pair[0]), centre(pair[1]), lw, ROUTE);
        }
    }
    if let Some(points) = pic.legs {
        let lw = (s / 8).max(2);
        for pair in points.windows(2) {
            cv.line(centre(pair[0]), centre(pair[1]), lw, LEGS);
        }
        for &i in points {
            let (x, y) = centre(i);
            let d = (s / 4).max(3);
            cv.rect(x.saturating_sub(d / 2), y.saturating_sub(d / 2), d, d, [0, 110, 100]);
        }
    }
    // Start and goal: at least 7 pixels across, whatever the cell size.
    let marker = |cv: &mut Canvas, i: usize, col: [u8; 3]| {
        let (x, y) = centre(i);
        let d = (s - 2 * (s / 5)).max(7);
        cv.rect(x.saturating_sub(d / 2), y.saturating_sub(d / 2), d, d, col);
    };
    if let Some(i) = pic.start {
        marker(&mut cv, i, START);
    }
    if let Some(i) = pic.goal {
        marker(&mut cv, i, GOAL);
    }
    legend(&mut cv, pic, top + mh + 4 * ts, left, ts, s, top_of_scale, &shade);
    let name = path.display().to_string();
    let file = std::fs::File::create(path).map_err(|source| RenderError::Io { path: name.clone(), source })?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), cv.w as u32, cv.h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let png_err = |source| RenderError::Png { path: name.clone(), source };
    let mut w = enc.write_header().map_err(png_err)?;
    w.write_image_data(&cv.px).map_err(png_err)?;
    w.finish().map_err(png_err)
}

/// Below the map: the risk colours with their numbers, the other colours
/// by name, a scale bar in metres and an arrow north.
#[allow(clippy::too_many_arguments)]
fn legend(
    cv: &mut Canvas,
    pic: &Picture,
    y0: usize,
    x0: usize,
    ts: usize,
    cell_px: usize,
    top_of_scale: f64,
    shade: &dyn Fn(f64) -> [u8; 3],
) {
    // Row 1: "RISK" and the colour bar, ticks labelled below it.
    cv.text(x0, y0 + ts, "RISK", ts, INK);
    let bar_x = x0 + text_w("RISK", ts) + 3 * ts;
    let bar_w = 100 * ts;
    for k in 0..bar_w {
        let t = k as f64 / (bar_w - 1) as f64;
        cv.rect(bar_x + k, y0, 1, 7 * ts, shade(t * t * top_of_scale));
    }
    let ticks: &[f64] = match pic.scale {
        Scale::Absolute => &[0.0, 0.01, 0.05, 0.1, 0.25, 0.5, 1.0],
        Scale::Relative => &[0.0, 0.1, 0.25, 0.5, 1.0],
    };
    let mut free_from = 0; // labels never overlap: one that would is left out
    for &f in ticks {
        let r = match pic.scale {
            Scale::Absolute => f,
            Scale::Relative => f * top_of_scale,
        };
        let x = bar_x + ((r / top_of_scale).sqrt() * (bar_w - 1) as f64).round() as usize;
        let label = risk_label(r);
        let lx = x.saturating_sub(text_w(&label, ts) / 2);
        if lx < free_from {
            continue;
        }
        cv.rect(x, y0 + 7 * ts, ts.max(1), 2 * ts, INK);
        cv.text(lx, y0 + 10 * ts, &label, ts, INK);
        free_from = lx + text_w(&label, ts) + 3 * ts;
    }
    // Row 2: the other colours by name.
    let mut x = x0;
    let y = y0 + 18 * ts;
    let mut swatch = |cv: &mut Canvas, col: [u8; 3], name: &str| {
        cv.rect(x, y, 5 * ts, 5 * ts, col);
        cv.text(x + 7 * ts, y, name, ts, INK);
        x += 7 * ts + text_w(name, ts) + 6 * ts;
    };
    swatch(cv, [0, 0, 0], "BLOCKED");
    if pic.fenced.is_some_and(|f| f.iter().any(|&b| b)) {
        swatch(cv, FENCE, "FENCE");
    }
    if pic.route.is_some() {
        swatch(cv, ROUTE, "GRID ROUTE");
    }
    if pic.legs.is_some() {
        swatch(cv, LEGS, "FLOWN");
    }
    if pic.expansions.is_some_and(|e| e.iter().any(|&n| n > 0)) {
        swatch(cv, LABELS, pic.tint);
    }
    if pic.start.is_some() {
        swatch(cv, START, "START");
    }
    if pic.goal.is_some() {
        swatch(cv, GOAL, "GOAL");
    }
    // Right of row 1: the scale bar, then north.
    let right = cv.w - 4 * ts;
    let north_x = right - 3 * ts;
    cv.text(north_x - ts, y0 + 8 * ts, "N", ts, INK);
    cv.rect(north_x, y0, ts, 7 * ts, INK);
    for k in 0..3 * ts {
        cv.rect(north_x.saturating_sub(k / 2), y0 + k, ts + k, 1, INK);
    }
    if let Some(cell_m) = pic.cell_m.filter(|c| *c > 0.0 && c.is_finite()) {
        let most_px = 60 * ts;
        let mut len_m = 1.0;
        for m in (-1..7).flat_map(|e| [1.0, 2.0, 5.0].map(|f| f * 10f64.powi(e))) {
            if m / cell_m * cell_px as f64 <= most_px as f64 {
                len_m = m;
            }
        }
        let px = ((len_m / cell_m) * cell_px as f64).round().max(1.0) as usize;
        let label = if len_m >= 1000.0 { format!("{} KM", len_m / 1000.0) } else { format!("{len_m} M") };
        let bx = north_x.saturating_sub(8 * ts + px.max(text_w(&label, ts)));
        cv.rect(bx, y0 + 3 * ts, px, ts, INK);
        cv.rect(bx, y0, ts, 4 * ts, INK);
        cv.rect(bx + px - ts.min(px), y0, ts, 4 * ts, INK);
        cv.text(bx, y0 + 6 * ts, &label, ts, INK);
    }
}

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Failure: RenderError);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_writes_risks_short_and_ticks_stay_apart() {
        assert_eq!(risk_label(0.0), "0");
        assert_eq!(risk_label(0.05), ".05");
        assert_eq!(risk_label(0.5), ".5");
        assert_eq!(risk_label(1.0), "1");
        assert_eq!(risk_label(0.0002), "2E-4");
        assert_eq!(tick_step(40, 20), 1);
        assert_eq!(tick_step(8, 20), 5);
        assert_eq!(tick_step(2, 20), 10);
    }

    #[test]
    fn small_risks_stay_nearly_white_on_the_absolute_scale_and_show_on_the_relative_one() {
        let g = RiskGrid::new(2, 1, vec![0.0, 0.0002], "t").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let shade_of_cell_1 = |scale: Scale| {
            let path = dir.path().join("p.png");
            let pic = Picture {
                grid: &g,
                fenced: None,
                start: None,
                goal: None,
                route: None,
                legs: None,
                expansions: None,
                tint: "LABELS",
                cell_m: Some(10.0),
                scale,
            };
            render_png(&pic, &path).unwrap();
            let mut reader =
                png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap())).read_info().unwrap();
            let mut buf = vec![0; reader.output_buffer_size()];
            let info = reader.next_frame(&mut buf).unwrap();
            // The middle of cell 1,0: left margin + 1.5 cells, top margin + half a cell.
            let s = 768 / 2usize.clamp(1, 384);
            let s = s.clamp(2, 40);
            let ts = if 2 * s >= 400 { 2 } else { 1 };
            let (x, y) = (text_w("0", ts) + 3 * ts + s + s / 2, 8 * ts + s / 2);
            let i = (y * info.width as usize + x) * 3;
            [buf[i], buf[i + 1], buf[i + 2]]
        };
        let abs = shade_of_cell_1(Scale::Absolute);
        assert!(abs[2] > 240, "nearly white: {abs:?}");
        assert_eq!(shade_of_cell_1(Scale::Relative), ORANGE);
    }
}
