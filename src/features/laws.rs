//! Laws' texture energy: nine separable 3 x 3 masks, absolute response, mean per window.

use super::windows::Windows;

/// Number of Laws' masks.
pub const MASKS: usize = 9;

/// Mask names in feature order (`AB`: A down the rows, B along the columns).
pub const MASK_NAMES: [&str; MASKS] = [
    "L3L3", "L3E3", "L3S3", "E3L3", "E3E3", "E3S3", "S3L3", "S3E3", "S3S3",
];

/// Buffers of the Laws family.
#[derive(Clone, Debug)]
pub struct LawsStage {
    width: usize,
    height: usize,
    /// Horizontal L3, E3, S3 responses of the last three padded rows (a ring), `3 * width` each.
    hrow: [Vec<f32>; 3],
    /// Per-column sums of `|response|` over the current cell row, one per mask.
    colacc: Vec<Vec<f32>>,
    /// Per-cell sums, `cells * 9`.
    cells: Vec<f64>,
}

impl LawsStage {
    /// Buffers for `width x height` frames with `cells` cells.
    pub fn new(width: usize, height: usize, cells: usize) -> Self {
        let plane = || vec![0.0f32; width * 3];
        LawsStage {
            width,
            height,
            hrow: [plane(), plane(), plane()],
            colacc: vec![vec![0.0; width]; MASKS],
            cells: vec![0.0; cells * MASKS],
        }
    }

    fn flush(&mut self, windows: &Windows, cell_row: usize) {
        let ncx = windows.cells_x();
        for (m, acc) in self.colacc.iter_mut().enumerate() {
            for cx in 0..ncx {
                let s: f32 = acc[windows.cell_x[cx]..windows.cell_x[cx + 1]].iter().sum();
                self.cells[(cell_row * ncx + cx) * MASKS + m] += s as f64;
            }
            acc.fill(0.0);
        }
    }

    /// Horizontal L3, E3, S3 responses of padded row `py`, into ring slot `py % 3`.
    #[inline(always)]
    fn hrow_at(&mut self, pad: &[f32], py: usize) {
        let w = self.width;
        let pw = w + 2;
        let slot = py % 3;
        let src = &pad[py * pw..(py + 1) * pw];
        let [hl, he, hs] = &mut self.hrow;
        let (hl, he, hs) = (
            &mut hl[slot * w..(slot + 1) * w],
            &mut he[slot * w..(slot + 1) * w],
            &mut hs[slot * w..(slot + 1) * w],
        );
        let (s0, s1, s2) = (&src[..w], &src[1..w + 1], &src[2..w + 2]);
        for x in 0..w {
            let (a, b, c) = (s0[x], s1[x], s2[x]);
            let ac = a + c;
            let b2 = b + b;
            hl[x] = ac + b2;
            he[x] = c - a;
            hs[x] = b2 - ac;
        }
    }

    /// Computes the family from the reflect-101 padded (by 1) image `pad` into
    /// `out[w * stride + offset + m]`.
    #[inline(always)]
    pub fn run(
        &mut self,
        pad: &[f32],
        windows: &Windows,
        out: &mut [f32],
        stride: usize,
        offset: usize,
    ) {
        let (w, h) = (self.width, self.height);
        for py in 0..2 {
            self.hrow_at(pad, py);
        }
        self.cells.fill(0.0);
        for acc in &mut self.colacc {
            acc.fill(0.0);
        }
        for y in 0..h {
            self.hrow_at(pad, y + 2);
            let (su, sm, sd) = (y % 3, (y + 1) % 3, (y + 2) % 3);
            for (hi, plane) in self.hrow.iter().enumerate() {
                let up = &plane[su * w..(su + 1) * w];
                let mid = &plane[sm * w..(sm + 1) * w];
                let down = &plane[sd * w..(sd + 1) * w];
                let [al, ae, as_] = [hi, 3 + hi, 6 + hi];
                let (head, tail) = self.colacc.split_at_mut(ae);
                let accl = &mut head[al];
                let (acce, rest) = tail.split_at_mut(as_ - ae);
                let acce = &mut acce[0];
                let accs = &mut rest[0];
                let (accl, acce, accs) = (&mut accl[..w], &mut acce[..w], &mut accs[..w]);
                for x in 0..w {
                    let (u, m, d) = (up[x], mid[x], down[x]);
                    let ud = u + d;
                    let m2 = m + m;
                    accl[x] += (ud + m2).abs();
                    acce[x] += (d - u).abs();
                    accs[x] += (m2 - ud).abs();
                }
            }
            if y + 1 == h || windows.row_cell[y + 1] != windows.row_cell[y] {
                self.flush(windows, windows.row_cell[y]);
            }
        }
        for (wi, win) in windows.windows.iter().enumerate() {
            let n = win.pixels() as f64;
            for m in 0..MASKS {
                out[wi * stride + offset + m] =
                    (windows.window_sum(win, &self.cells, MASKS, m) / n) as f32;
            }
        }
    }
}
