//! Pictures of maps and routes as PNG, like the paper's figures: risk
//! shaded from white (safe) to orange (the riskiest free cell), blocked
//! cells black, geofenced cells slate, start green, goal red, the route as
//! a purple line, the straight legs flown (when they differ from it) as a
//! teal line over it, and the labels the search expanded per cell as a blue
//! tint with the count written in the cell when it is large enough.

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
    /// Labels expanded per cell.
    pub expansions: Option<&'a [u32]>,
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

/// 3 x 5 bitmaps of the digits 0-9, rows top to bottom, 3 bits per row.
const DIGITS: [[u8; 5]; 10] = [
    [7, 5, 5, 5, 7],
    [2, 6, 2, 2, 7],
    [7, 1, 7, 4, 7],
    [7, 1, 7, 1, 7],
    [5, 5, 7, 1, 1],
    [7, 4, 7, 1, 7],
    [7, 4, 7, 5, 7],
    [7, 1, 1, 1, 1],
    [7, 5, 7, 5, 7],
    [7, 5, 7, 1, 7],
];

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

    fn text(&mut self, x0: usize, y0: usize, s: &str, scale: usize, c: [u8; 3]) {
        for (k, ch) in s.bytes().enumerate() {
            let d = (ch - b'0') as usize;
            for (row, bits) in DIGITS[d].iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        self.rect(x0 + (k * 4 + col) * scale, y0 + row * scale, scale, scale, c);
                    }
                }
            }
        }
    }
}

fn mix(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    let m = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * t).round() as u8;
    [m(a[0], b[0]), m(a[1], b[1]), m(a[2], b[2])]
}

/// Draws the picture to `path` as PNG.
pub fn render_png(pic: &Picture, path: &Path) -> Result<(), RenderError> {
    let g = pic.grid;
    let (gw, gh) = (g.width(), g.height());
    let s = (768 / gw.max(gh)).clamp(2, 40);
    let mut cv = Canvas { w: gw * s, h: gh * s, px: vec![255; gw * s * gh * s * 3] };
    let max_risk = g.risks().iter().copied().filter(|&r| r < 1.0).fold(1e-3, f64::max);
    let max_exp = pic.expansions.map(|e| e.iter().copied().max().unwrap_or(0)).unwrap_or(0).max(1);
    for i in 0..g.len() {
        let c = g.cell(i);
        let (x0, y0) = (c.x as usize * s, c.y as usize * s);
        let fenced = pic.fenced.is_some_and(|f| f[i]);
        let mut col = if fenced {
            [70, 76, 96]
        } else if g.is_blocked(i) {
            [0, 0, 0]
        } else {
            mix([255, 255, 255], [245, 120, 20], (g.risk(i) / max_risk).sqrt().min(1.0))
        };
        let count = pic.expansions.map_or(0, |e| e[i]);
        if count > 0 {
            col = mix(col, [60, 120, 255], 0.25 + 0.45 * count as f64 / max_exp as f64);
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
    let centre = |i: usize| {
        let c = g.cell(i);
        (c.x as usize * s + s / 2, c.y as usize * s + s / 2)
    };
    if let Some(route) = pic.route {
        let lw = (s / 6).max(1);
        for pair in route.windows(2) {
            let ((ax, ay), (bx, by)) = (centre(pair[0]), centre(pair[1]));
            let (x0, x1, y0, y1) = (ax.min(bx), ax.max(bx), ay.min(by), ay.max(by));
            cv.rect(x0.saturating_sub(lw / 2), y0.saturating_sub(lw / 2), x1 - x0 + lw, y1 - y0 + lw, [150, 0, 150]);
        }
    }
    if let Some(points) = pic.legs {
        let lw = (s / 8).max(1);
        for pair in points.windows(2) {
            let ((ax, ay), (bx, by)) = (centre(pair[0]), centre(pair[1]));
            let steps = ax.abs_diff(bx).max(ay.abs_diff(by)).max(1);
            for k in 0..=steps {
                let t = k as f64 / steps as f64;
                let x = (ax as f64 + t * (bx as f64 - ax as f64)).round() as usize;
                let y = (ay as f64 + t * (by as f64 - ay as f64)).round() as usize;
                cv.rect(x.saturating_sub(lw / 2), y.saturating_sub(lw / 2), lw, lw, [0, 150, 140]);
            }
        }
        for &i in points {
            let (x, y) = centre(i);
            let d = (s / 4).max(2);
            cv.rect(x.saturating_sub(d / 2), y.saturating_sub(d / 2), d, d, [0, 110, 100]);
        }
    }
    let marker = |cv: &mut Canvas, i: usize, col: [u8; 3]| {
        let c = g.cell(i);
        let m = s / 5;
        cv.rect(c.x as usize * s + m, c.y as usize * s + m, s - 2 * m, s - 2 * m, col);
    };
    if let Some(i) = pic.start {
        marker(&mut cv, i, [20, 170, 60]);
    }
    if let Some(i) = pic.goal {
        marker(&mut cv, i, [220, 30, 30]);
    }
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

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Failure: RenderError);
