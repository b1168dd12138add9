//! Terminal views as text: a gray frame as ANSI true-colour half-blocks, yaw bars, status lines.
//!
//! Everything here renders into strings (reusable buffers); nothing prints. `cli/term.rs` owns
//! the terminal (raw mode, alternate screen) and writes these lines to it.

use crate::drone::client::Glance;
use crate::drone::safety::HoverReason;
use crate::image::GrayFrame;
use std::fmt::Write as _;

/// The upper half block: its foreground colour paints the top pixel, its background the bottom.
const UPPER_HALF: char = '\u{2580}';

/// The largest `(columns, rows)` of half-block cells that shows a `w x h` frame inside a
/// `max_cols x max_rows` area with the frame's aspect ratio (a cell is one pixel wide and two
/// tall, terminal cells being about twice as tall as wide), never enlarging the frame.
pub fn fit_size(w: usize, h: usize, max_cols: usize, max_rows: usize) -> (usize, usize) {
    if w == 0 || h == 0 || max_cols == 0 || max_rows == 0 {
        return (0, 0);
    }
    let max_cols = max_cols.min(w);
    let max_rows = max_rows.min(h.div_ceil(2));
    // rows = cols * h / (2 w)
    let cols_for_rows = max_rows * 2 * w / h;
    let cols = max_cols.min(cols_for_rows.max(1));
    let rows = ((cols * h) as f64 / (2 * w) as f64).round().max(1.0) as usize;
    (cols, rows.min(max_rows))
}

/// Renders gray frames as half-block lines; keeps its buffers between frames.
#[derive(Default)]
pub struct HalfBlocks {
    lines: Vec<String>,
    col_x: Vec<(usize, usize)>,
}

impl HalfBlocks {
    /// A renderer with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Renders `frame` into `rows` lines of `cols` cells (box-filtered); returns the lines, each
    /// ending with a colour reset. Colour codes are only emitted where they change.
    pub fn render(&mut self, frame: &GrayFrame, cols: usize, rows: usize) -> &[String] {
        self.lines.resize_with(rows, String::new);
        if cols == 0 || rows == 0 || frame.width == 0 || frame.height == 0 {
            for l in &mut self.lines {
                l.clear();
            }
            return &self.lines;
        }
        self.col_x.clear();
        for c in 0..cols {
            let x0 = c * frame.width / cols;
            let x1 = ((c + 1) * frame.width / cols).max(x0 + 1);
            self.col_x.push((x0, x1));
        }
        let sub_rows = rows * 2;
        for (r, line) in self.lines.iter_mut().enumerate() {
            line.clear();
            let (mut fg_prev, mut bg_prev) = (u16::MAX, u16::MAX);
            for &(x0, x1) in &self.col_x {
                let top = box_mean(frame, x0, x1, 2 * r, sub_rows);
                let bottom = box_mean(frame, x0, x1, 2 * r + 1, sub_rows);
                if u16::from(top) != fg_prev {
                    let _ = write!(line, "\x1b[38;2;{top};{top};{top}m");
                    fg_prev = u16::from(top);
                }
                if u16::from(bottom) != bg_prev {
                    let _ = write!(line, "\x1b[48;2;{bottom};{bottom};{bottom}m");
                    bg_prev = u16::from(bottom);
                }
                line.push(UPPER_HALF);
            }
            line.push_str("\x1b[0m");
        }
        &self.lines
    }
}

/// The mean of the pixels of columns `x0..x1` in the `sub`-th of `subs` horizontal bands.
fn box_mean(frame: &GrayFrame, x0: usize, x1: usize, sub: usize, subs: usize) -> u8 {
    let y0 = sub * frame.height / subs;
    let y1 = ((sub + 1) * frame.height / subs)
        .max(y0 + 1)
        .min(frame.height);
    let mut sum = 0u32;
    let mut n = 0u32;
    for y in y0..y1 {
        let row = &frame.data[y * frame.width..(y + 1) * frame.width];
        for &p in &row[x0..x1.min(frame.width)] {
            sum += u32::from(p);
            n += 1;
        }
    }
    (sum + n / 2).checked_div(n).map_or(0, |v| v as u8)
}

/// A yaw bar: `label  +0.35 [----------|###-------]`, filled from the centre towards the value
/// (left of the centre for negative yaw). `None` shows `  n/a` and an empty bar. `width` is the
/// bar's inner width in cells (made odd so there is a centre mark).
pub fn yaw_bar(label: &str, yaw: Option<f32>, width: usize) -> String {
    let width = (width.max(3) | 1).min(201);
    let half = width / 2;
    let mut cells = vec!['-'; width];
    cells[half] = '|';
    let value = match yaw {
        Some(y) if y.is_finite() => {
            let y = y.clamp(-1.0, 1.0);
            let n = (y.abs() * half as f32).round() as usize;
            for k in 1..=n {
                let i = if y < 0.0 { half - k } else { half + k };
                cells[i] = '#';
            }
            format!("{y:+.2}")
        }
        _ => "  n/a".to_string(),
    };
    let bar: String = cells.into_iter().collect();
    format!("{label} {value} [{bar}]")
}

/// [`yaw_bar`] with the ends marked `L` (full left, -1) and `R` (full right, +1) inside the
/// brackets: `model  +0.20 [L----|##---R]`.
pub fn yaw_bar_lr(label: &str, yaw: Option<f32>, width: usize) -> String {
    let bar = yaw_bar(label, yaw, width);
    match (bar.rfind('['), bar.ends_with(']')) {
        (Some(open), true) => {
            let inner = &bar[open + 1..bar.len() - 1];
            format!("{}[L{inner}R]", &bar[..open])
        }
        _ => bar,
    }
}

/// A strip of `width` cells over `n` frames showing which carry a label: `#` every frame of
/// the cell, `+` some, `.` none; the cell of `pos` is `|`, of `crash` `X`, of `mark` `m`
/// (in that order of precedence). Cells cover `n / width` frames each (one frame each when
/// `n <= width`).
pub fn label_strip(
    n: usize,
    width: usize,
    labelled: impl Fn(usize) -> bool,
    pos: usize,
    mark: Option<usize>,
    crash: Option<usize>,
) -> String {
    let width = width.min(n).max(1);
    if n == 0 {
        return String::new();
    }
    let cell_of = |i: usize| i * width / n;
    (0..width)
        .map(|c| {
            let (a, b) = (c * n / width, ((c + 1) * n / width).max(c * n / width + 1));
            if cell_of(pos) == c {
                '|'
            } else if crash.is_some_and(|x| cell_of(x) == c) {
                'X'
            } else if mark.is_some_and(|m| cell_of(m) == c) {
                'm'
            } else {
                match (a..b).filter(|&i| labelled(i)).count() {
                    0 => '.',
                    k if k == b - a => '#',
                    _ => '+',
                }
            }
        })
        .collect()
}

/// The drone's line in the flight views: `FLYING  battery 80 %  altitude 1.02 m  14.8 fps
/// navdata 0.03 s  video 0.07 s` (the navdata control state, the frame rate of the control
/// loop, the time since the last navdata packet and the last decoded frame; `--` for what is
/// not known yet), then `  HOVER: navdata silent` or `  HOVER: video silent` while the client
/// holds the drone in a hover because a stream stalled.
pub fn drone_status_line(g: &Glance, fps: Option<f64>) -> String {
    let mut s = String::with_capacity(96);
    s.push_str(g.ctrl_state.unwrap_or("--"));
    match g.battery_percent {
        Some(b) => {
            let _ = write!(s, "  battery {b} %");
        }
        None => s.push_str("  battery -- %"),
    }
    match g.altitude_m {
        Some(a) if a.is_finite() => {
            let _ = write!(s, "  altitude {a:.2} m");
        }
        _ => s.push_str("  altitude -- m"),
    }
    match fps {
        Some(f) if f.is_finite() => {
            let _ = write!(s, "  {f:.1} fps");
        }
        _ => s.push_str("  -- fps"),
    }
    for (name, age) in [("navdata", g.navdata_age), ("video", g.video_age)] {
        match age {
            Some(a) => {
                let _ = write!(s, "  {name} {:.2} s", a.as_secs_f64());
            }
            None => {
                let _ = write!(s, "  {name} -- s");
            }
        }
    }
    match g.hover {
        Some(HoverReason::NavdataSilent) => s.push_str("  HOVER: navdata silent"),
        Some(HoverReason::VideoSilent) => s.push_str("  HOVER: video silent"),
        _ => {}
    }
    s
}

/// Truncates `s` to at most `cols` characters (for status lines on narrow terminals).
pub fn clip(s: &str, cols: usize) -> String {
    s.chars().take(cols).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lr_marks_and_the_label_strip() {
        assert_eq!(yaw_bar("m", Some(0.5), 5), "m +0.50 [--|#-]");
        assert_eq!(yaw_bar_lr("m", Some(0.5), 5), "m +0.50 [L--|#-R]");
        assert_eq!(yaw_bar_lr("m", None, 3), "m   n/a [L-|-R]");
        // 10 frames in 5 cells of 2: labelled 0, 1, 2 and 9; at 6, marked 4, crashed at 8.
        let l = |i: usize| [0, 1, 2, 9].contains(&i);
        assert_eq!(label_strip(10, 5, l, 6, Some(4), Some(8)), "#+m|X");
        assert_eq!(label_strip(10, 5, l, 0, None, None), "|+..+");
        assert_eq!(label_strip(3, 80, |i| i == 2, 0, None, None), "|.#");
        assert_eq!(label_strip(0, 10, l, 0, None, None), "");
    }

    #[test]
    fn the_drone_status_line_shows_each_value_with_its_unit() {
        use std::time::Duration;
        let g = Glance {
            ctrl_state: Some("FLYING"),
            battery_percent: Some(73),
            altitude_m: Some(1.016),
            navdata_age: Some(Duration::from_millis(34)),
            video_age: Some(Duration::from_millis(1250)),
            hover: None,
        };
        // 1.016 m -> 1.02; 14.84 fps -> 14.8; 34 ms -> 0.03 s; 1250 ms -> 1.25 s.
        assert_eq!(
            drone_status_line(&g, Some(14.84)),
            "FLYING  battery 73 %  altitude 1.02 m  14.8 fps  navdata 0.03 s  video 1.25 s"
        );
        let stalled = Glance {
            ctrl_state: Some("HOVERING"),
            hover: Some(HoverReason::NavdataSilent),
            ..g
        };
        assert_eq!(
            drone_status_line(&stalled, None),
            "HOVERING  battery 73 %  altitude 1.02 m  -- fps  navdata 0.03 s  video 1.25 s  \
             HOVER: navdata silent"
        );
        // A hover because nothing is commanded is no stall: nothing is added.
        let idle = Glance {
            hover: Some(HoverReason::NoMotion),
            ..g
        };
        assert!(!drone_status_line(&idle, Some(15.0)).contains("HOVER"));
        assert_eq!(
            drone_status_line(&Glance::default(), None),
            "--  battery -- %  altitude -- m  -- fps  navdata -- s  video -- s"
        );
    }

    #[test]
    fn fit_keeps_aspect_and_never_enlarges() {
        assert_eq!(fit_size(320, 240, 400, 200), (320, 120));
        assert_eq!(fit_size(320, 240, 80, 100), (80, 30));
        assert_eq!(fit_size(320, 240, 200, 30), (80, 30));
        assert_eq!(fit_size(320, 240, 0, 30), (0, 0));
    }

    #[test]
    fn half_blocks_carry_top_and_bottom_pixels() {
        // 2 x 2: top row 10, 20; bottom row 30, 40.
        let f = GrayFrame {
            width: 2,
            height: 2,
            data: vec![10, 20, 30, 40],
        };
        let mut hb = HalfBlocks::new();
        let lines = hb.render(&f, 2, 1);
        assert_eq!(lines.len(), 1);
        assert_eq!(
            lines[0],
            "\x1b[38;2;10;10;10m\x1b[48;2;30;30;30m\u{2580}\x1b[38;2;20;20;20m\x1b[48;2;40;40;40m\u{2580}\x1b[0m"
        );
        // Downsampled to one cell: the box means (10+20)/2 = 15 and (30+40)/2 = 35.
        let lines = hb.render(&f, 1, 1);
        assert_eq!(
            lines[0],
            "\x1b[38;2;15;15;15m\x1b[48;2;35;35;35m\u{2580}\x1b[0m"
        );
    }

    #[test]
    fn repeated_colours_are_not_repeated() {
        let f = GrayFrame {
            width: 4,
            height: 2,
            data: vec![50; 8],
        };
        let mut hb = HalfBlocks::new();
        let l = &hb.render(&f, 4, 1)[0];
        assert_eq!(l.matches("\x1b[38;2").count(), 1);
        assert_eq!(l.matches('\u{2580}').count(), 4);
    }

    #[test]
    fn yaw_bar_fills_from_the_centre() {
        assert_eq!(yaw_bar("y", Some(0.0), 9), "y +0.00 [----|----]");
        assert_eq!(yaw_bar("y", Some(0.5), 9), "y +0.50 [----|##--]");
        assert_eq!(yaw_bar("y", Some(-1.0), 9), "y -1.00 [####|----]");
        assert_eq!(yaw_bar("y", Some(7.0), 9), "y +1.00 [----|####]");
        assert_eq!(yaw_bar("y", None, 9), "y   n/a [----|----]");
    }
}
