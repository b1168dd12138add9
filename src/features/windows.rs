//! The window grid: where each window lies, and the cells (pieces between window edges) that let
//! every window sum be added up from a few cell sums.

use super::FeatureSpec;

/// One window: a half-open pixel rectangle and the half-open range of cells it covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// First column.
    pub x0: usize,
    /// One past the last column.
    pub x1: usize,
    /// First row.
    pub y0: usize,
    /// One past the last row.
    pub y1: usize,
    /// First cell column.
    pub cx0: usize,
    /// One past the last cell column.
    pub cx1: usize,
    /// First cell row.
    pub cy0: usize,
    /// One past the last cell row.
    pub cy1: usize,
}

impl Window {
    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.x1 - self.x0
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.y1 - self.y0
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.width() * self.height()
    }
}

/// The window grid of a spec, with the cell grid shared by all windows.
#[derive(Clone, Debug)]
pub struct Windows {
    /// Windows in row-major order (`w = grid * r + c`).
    pub windows: Vec<Window>,
    /// Column edges of the cells (ascending, first 0, last the frame width).
    pub cell_x: Vec<usize>,
    /// Row edges of the cells (ascending, first 0, last the frame height).
    pub cell_y: Vec<usize>,
    /// For each frame column, its cell column.
    pub col_cell: Vec<usize>,
    /// For each frame row, its cell row.
    pub row_cell: Vec<usize>,
}

/// Start and end of the `n` windows along an axis of `len` pixels with the given overlap.
///
/// Window size `s = len / (1 + (n - 1)(1 - overlap))`, window `i` covers
/// `floor(i s (1 - overlap)) .. floor(i s (1 - overlap) + s)`; for 50 % overlap this is
/// `floor(i len / (n + 1)) .. floor((i + 2) len / (n + 1))` (80 x 60 windows at stride 40 x 30 for
/// the default 7 x 7 grid over 320 x 240).
pub fn axis_spans(len: usize, n: usize, overlap: f64) -> Vec<(usize, usize)> {
    let size = len as f64 / (1.0 + (n as f64 - 1.0) * (1.0 - overlap));
    let stride = size * (1.0 - overlap);
    (0..n)
        .map(|i| {
            let start = (i as f64 * stride + 1e-9).floor() as usize;
            let end = ((i as f64 * stride + size + 1e-9).floor() as usize).min(len);
            (start.min(len), end)
        })
        .collect()
}

fn edges(spans: &[(usize, usize)], len: usize) -> Vec<usize> {
    let mut e: Vec<usize> = spans.iter().flat_map(|&(a, b)| [a, b]).collect();
    e.push(0);
    e.push(len);
    e.sort_unstable();
    e.dedup();
    e
}

fn lookup(edges: &[usize], len: usize) -> Vec<usize> {
    let mut out = vec![0; len];
    for (i, pair) in edges.windows(2).enumerate() {
        out[pair[0]..pair[1]].fill(i);
    }
    out
}

impl Windows {
    /// The windows of a (validated) spec.
    pub fn new(spec: &FeatureSpec) -> Self {
        let xs = axis_spans(spec.width, spec.grid, spec.overlap);
        let ys = axis_spans(spec.height, spec.grid, spec.overlap);
        let cell_x = edges(&xs, spec.width);
        let cell_y = edges(&ys, spec.height);
        let find = |e: &[usize], v: usize| e.iter().position(|&x| x == v).unwrap_or(0);
        let mut windows = Vec::with_capacity(spec.grid * spec.grid);
        for &(y0, y1) in &ys {
            for &(x0, x1) in &xs {
                windows.push(Window {
                    x0,
                    x1,
                    y0,
                    y1,
                    cx0: find(&cell_x, x0),
                    cx1: find(&cell_x, x1),
                    cy0: find(&cell_y, y0),
                    cy1: find(&cell_y, y1),
                });
            }
        }
        Windows {
            windows,
            col_cell: lookup(&cell_x, spec.width),
            row_cell: lookup(&cell_y, spec.height),
            cell_x,
            cell_y,
        }
    }

    /// Cells per row of the cell grid.
    pub fn cells_x(&self) -> usize {
        self.cell_x.len() - 1
    }

    /// Cells per column of the cell grid.
    pub fn cells_y(&self) -> usize {
        self.cell_y.len() - 1
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.cells_x() * self.cells_y()
    }

    /// Sum over window `w` of per-cell values `cells[cell * stride + k]`, for one channel `k`.
    pub fn window_sum(&self, w: &Window, cells: &[f64], stride: usize, k: usize) -> f64 {
        let ncx = self.cells_x();
        let mut s = 0.0;
        for cy in w.cy0..w.cy1 {
            for cx in w.cx0..w.cx1 {
                s += cells[(cy * ncx + cx) * stride + k];
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_grid_matches_the_spec() {
        let w = Windows::new(&FeatureSpec::default());
        assert_eq!(w.windows.len(), 49);
        for r in 0..7 {
            for c in 0..7 {
                let win = w.windows[7 * r + c];
                assert_eq!(
                    (win.x0, win.x1, win.y0, win.y1),
                    (40 * c, 40 * c + 80, 30 * r, 30 * r + 60)
                );
                assert_eq!((win.cx0, win.cx1, win.cy0, win.cy1), (c, c + 2, r, r + 2));
            }
        }
        assert_eq!(w.cells(), 64);
    }

    #[test]
    fn five_by_five_covers_the_frame() {
        let spec = FeatureSpec {
            grid: 5,
            ..FeatureSpec::default()
        };
        let w = Windows::new(&spec);
        assert_eq!(w.windows[0].x0, 0);
        assert_eq!(w.windows[4].x1, 320);
        assert_eq!(w.windows[24].y1, 240);
        assert_eq!(w.windows[1].x0, 53);
    }
}
