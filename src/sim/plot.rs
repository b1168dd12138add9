//! A top-down plot of a flight ([`TopDown`]: the forest's bounds, trunks to scale, the flown
//! path, the expert's path beside it, start and the point of failure, with a title, a legend
//! and a scale bar), as SVG ([`top_down_svg`]) and as PNG ([`top_down_image`], the text in
//! OpenCV's built-in Hershey font, so no font file is needed). [`draw`] is the bare forest and
//! path. `x` runs to the right and `y` downwards, so a right turn (positive yaw) curves
//! clockwise on the plot.

use std::path::Path;

use image::{Rgb, RgbImage};

use super::forest::Forest;
use crate::{Error, Result};

/// Pixels per metre of the plot.
pub const PX_PER_M: f64 = 5.0;
/// Border around the forest, pixels.
const BORDER: f64 = 12.0;

/// Writes [`top_down_image`] of `plot` as a PNG at `path_png` (atomically, [`crate::atomic`]).
pub fn write_png(path_png: &Path, plot: &TopDown<'_>) -> Result<()> {
    let img = top_down_image(plot)?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| Error::Image {
            path: path_png.to_path_buf(),
            reason: e.to_string(),
        })?;
    crate::atomic::write(path_png, &png)
}

/// The bare plot as an image: the forest, `path` (metres) and, if the flight failed, a cross
/// at `failure`; no text ([`top_down_image`] adds the title, legend and scale bar).
pub fn draw(forest: &Forest, path: &[(f64, f64)], failure: Option<(f64, f64)>) -> RgbImage {
    draw_with(forest, path, failure, None)
}

/// The expert's path colour (orange, dashed), as in the SVG.
const EXPERT_RGB: Rgb<u8> = Rgb([242, 142, 43]);
/// The flown path's colour (blue), as in the SVG.
const FLOWN_RGB: Rgb<u8> = Rgb([30, 90, 220]);
/// The trunks' colour.
const TRUNK_RGB: Rgb<u8> = Rgb([110, 78, 48]);
/// The failure cross's colour.
const FAILURE_RGB: Rgb<u8> = Rgb([220, 30, 30]);
/// The background colour.
const BACKGROUND_RGB: Rgb<u8> = Rgb([250, 250, 245]);

/// The top-down plot as an image of the size of [`top_down_svg`]'s, showing the same: the
/// title above the forest, the expert's path dashed under the flown one, and below them the
/// legend on the left and the scale bar (`scale_bar_m` metres, labelled) on the right.
pub fn top_down_image(p: &TopDown<'_>) -> Result<RgbImage> {
    let f = p.forest;
    let plot = draw_with(f, p.path, p.failure, p.expert_path);
    let w = (f.length_m * PX_PER_M + 2.0 * BORDER)
        .max(MIN_WIDTH_PX)
        .round() as u32;
    let forest_h = plot.height();
    let top = TITLE_PX as u32;
    let h = top + forest_h + FOOTER_PX as u32;
    let mut img = RgbImage::from_pixel(w.max(plot.width()), h, BACKGROUND_RGB);
    image::imageops::replace(&mut img, &plot, 0, i64::from(top));
    // A title wider than the picture is drawn smaller, down to the legend's size.
    let room = f64::from(img.width()) - 2.0 * BORDER;
    let wide = text_width(p.title, TITLE_SCALE);
    let title_scale = if wide > room {
        (TITLE_SCALE * room / wide).max(TEXT_SCALE * 0.8)
    } else {
        TITLE_SCALE
    };
    let mut texts: Vec<(String, f64, f64, f64)> =
        vec![(p.title.to_string(), BORDER, 19.0, title_scale)];
    // The footer: the legend on the left, the scale bar on the right.
    let fy = f64::from(top + forest_h) + 18.0;
    let mut x = BORDER;
    let mut entry = |img: &mut RgbImage, label: String, mark: &dyn Fn(&mut RgbImage, f64)| {
        mark(img, x);
        let advance = text_width(&label, TEXT_SCALE);
        texts.push((label, x + 23.0, fy, TEXT_SCALE));
        x += 30.0 + advance;
    };
    let line_mark = |colour: Rgb<u8>, dashed: bool| {
        move |img: &mut RgbImage, x: f64| {
            let segments: &[(f64, f64)] = if dashed {
                &[(0.0, 5.0), (8.0, 13.0), (16.0, 18.0)]
            } else {
                &[(0.0, 18.0)]
            };
            for &(a, b) in segments {
                line(img, (x + a, fy - 4.0), (x + b, fy - 4.0), 2.0, colour);
            }
        }
    };
    entry(
        &mut img,
        format!("{} path", p.pilot),
        &line_mark(FLOWN_RGB, false),
    );
    if p.expert_path.is_some() {
        entry(&mut img, "expert path".into(), &line_mark(EXPERT_RGB, true));
    }
    entry(&mut img, "trunk".into(), &|img: &mut RgbImage, x: f64| {
        disc(img, x + 9.0, fy - 4.0, 3.0, TRUNK_RGB)
    });
    if p.failure.is_some() {
        entry(&mut img, "failure".into(), &|img: &mut RgbImage, x: f64| {
            line(
                img,
                (x + 4.0, fy - 9.0),
                (x + 14.0, fy + 1.0),
                2.0,
                FAILURE_RGB,
            );
            line(
                img,
                (x + 4.0, fy + 1.0),
                (x + 14.0, fy - 9.0),
                2.0,
                FAILURE_RGB,
            );
        });
    }
    let bar_m = scale_bar_m(f.length_m);
    let bx1 = f64::from(img.width()) - BORDER;
    let bx0 = bx1 - bar_m * PX_PER_M;
    // One pixel row per line of the bar's 2-pixel width, exactly its length.
    for row in [fy as u32 - 1, fy as u32] {
        for px in bx0.round() as u32..bx1.round() as u32 {
            img.put_pixel(px, row, Rgb([0, 0, 0]));
        }
    }
    let label = format!("{bar_m} m");
    let lw = text_width(&label, TEXT_SCALE);
    texts.push((label, (bx0 + bx1 - lw) / 2.0, fy - 6.0, TEXT_SCALE));
    put_texts(&mut img, &texts)?;
    Ok(img)
}

/// The font scale of the legend and the scale bar's label (about the SVG's 12 px text).
const TEXT_SCALE: f64 = 0.4;
/// The font scale of the title (about the SVG's 14 px).
const TITLE_SCALE: f64 = 0.5;

/// The width in pixels of `text` in the Hershey simplex font at `scale`.
fn text_width(text: &str, scale: f64) -> f64 {
    let mut baseline = 0;
    opencv::imgproc::get_text_size(
        text,
        opencv::imgproc::FONT_HERSHEY_SIMPLEX,
        scale,
        1,
        &mut baseline,
    )
    .map_or(7.0 * text.chars().count() as f64, |s| f64::from(s.width))
}

/// Draws each `(text, x, baseline y, scale)` onto `img` in OpenCV's Hershey simplex font, dark
/// gray, anti-aliased.
fn put_texts(img: &mut RgbImage, texts: &[(String, f64, f64, f64)]) -> Result<()> {
    use opencv::core::{Mat, Point, Scalar, CV_8UC3};
    use opencv::prelude::*;
    let cv = |e: opencv::Error| Error::invalid("plot text", e.to_string());
    let (w, h) = (img.width() as i32, img.height() as i32);
    let mut mat = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(0.0)).map_err(cv)?;
    mat.data_bytes_mut()
        .map_err(cv)?
        .copy_from_slice(img.as_raw());
    for (text, x, y, scale) in texts {
        // The Hershey fonts have ASCII glyphs only; others would show as `?`.
        let ascii: String = text
            .chars()
            .map(|c| if c.is_ascii() { c } else { '?' })
            .collect();
        opencv::imgproc::put_text(
            &mut mat,
            &ascii,
            Point::new(*x as i32, *y as i32),
            opencv::imgproc::FONT_HERSHEY_SIMPLEX,
            *scale,
            Scalar::new(30.0, 30.0, 30.0, 0.0),
            1,
            opencv::imgproc::LINE_AA,
            false,
        )
        .map_err(cv)?;
    }
    let bytes: &mut [u8] = &mut *img;
    bytes.copy_from_slice(mat.data_bytes().map_err(cv)?);
    Ok(())
}

/// [`draw`], with the expert's path dashed under the flown one when given.
fn draw_with(
    forest: &Forest,
    path: &[(f64, f64)],
    failure: Option<(f64, f64)>,
    expert_path: Option<&[(f64, f64)]>,
) -> RgbImage {
    let w = (forest.length_m * PX_PER_M + 2.0 * BORDER).ceil() as u32;
    let h = (forest.width_m * PX_PER_M + 2.0 * BORDER).ceil() as u32;
    let mut img = RgbImage::from_pixel(w, h, BACKGROUND_RGB);
    let to_px = |x: f64, y: f64| (BORDER + x * PX_PER_M, BORDER + y * PX_PER_M);
    // Forest floor and bounds.
    let (x0, y0) = to_px(0.0, 0.0);
    let (x1, y1) = to_px(forest.length_m, forest.width_m);
    for py in y0 as u32..(y1 as u32).min(h) {
        for px in x0 as u32..(x1 as u32).min(w) {
            img.put_pixel(px, py, Rgb([226, 236, 214]));
        }
    }
    let frame = Rgb([60, 60, 60]);
    line(&mut img, (x0, y0), (x1, y0), 1.0, frame);
    line(&mut img, (x0, y1), (x1, y1), 1.0, frame);
    line(&mut img, (x0, y0), (x0, y1), 1.0, frame);
    line(&mut img, (x1, y0), (x1, y1), 2.0, Rgb([40, 160, 60]));
    for t in &forest.trunks {
        let (cx, cy) = to_px(t.x, t.y);
        disc(&mut img, cx, cy, (t.r * PX_PER_M).max(1.2), TRUNK_RGB);
    }
    if let Some(expert) = expert_path {
        // Dashes of 5 px with 3 px gaps along the path, as the SVG's stroke-dasharray.
        let mut along = 0.0;
        for pair in expert.windows(2) {
            let a = to_px(pair[0].0, pair[0].1);
            let b = to_px(pair[1].0, pair[1].1);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            if along % 8.0 < 5.0 {
                line(&mut img, a, b, 1.6, EXPERT_RGB);
            }
            along += len;
        }
    }
    for pair in path.windows(2) {
        let a = to_px(pair[0].0, pair[0].1);
        let b = to_px(pair[1].0, pair[1].1);
        line(&mut img, a, b, 1.6, FLOWN_RGB);
    }
    if let Some(&(sx, sy)) = path.first() {
        let (cx, cy) = to_px(sx, sy);
        disc(&mut img, cx, cy, 3.5, Rgb([40, 160, 60]));
    }
    if let Some((fx, fy)) = failure {
        let (cx, cy) = to_px(fx, fy);
        let red = FAILURE_RGB;
        line(
            &mut img,
            (cx - 6.0, cy - 6.0),
            (cx + 6.0, cy + 6.0),
            2.0,
            red,
        );
        line(
            &mut img,
            (cx - 6.0, cy + 6.0),
            (cx + 6.0, cy - 6.0),
            2.0,
            red,
        );
    }
    img
}

/// A filled disc of radius `r` pixels at `(cx, cy)`.
fn disc(img: &mut RgbImage, cx: f64, cy: f64, r: f64, color: Rgb<u8>) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (xa, xb) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
    let (ya, yb) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
    for py in ya.max(0)..=yb.min(h - 1) {
        for px in xa.max(0)..=xb.min(w - 1) {
            let (dx, dy) = (px as f64 + 0.5 - cx, py as f64 + 0.5 - cy);
            if dx * dx + dy * dy <= r * r {
                img.put_pixel(px as u32, py as u32, color);
            }
        }
    }
}

/// A line of width `width` pixels from `a` to `b` (stamped discs).
fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, color: Rgb<u8>) {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let n = (len * 2.0).ceil().max(1.0) as usize;
    for i in 0..=n {
        let s = i as f64 / n as f64;
        disc(
            img,
            a.0 + (b.0 - a.0) * s,
            a.1 + (b.1 - a.1) * s,
            width / 2.0 + 0.3,
            color,
        );
    }
}

/// What a top-down SVG shows.
pub struct TopDown<'a> {
    /// The forest.
    pub forest: &'a Forest,
    /// The title above the plot.
    pub title: &'a str,
    /// The flown path, metres.
    pub path: &'a [(f64, f64)],
    /// Who flew it, for the legend (`model`, `expert`).
    pub pilot: &'a str,
    /// Where the flight failed, if it did.
    pub failure: Option<(f64, f64)>,
    /// The oracle expert's path through the same forest from the same start, drawn beside the
    /// flown one when the caller has it.
    pub expert_path: Option<&'a [(f64, f64)]>,
}

/// Height of the title band above the forest, pixels.
const TITLE_PX: f64 = 28.0;
/// Height of the legend and scale bar band below the forest, pixels.
const FOOTER_PX: f64 = 34.0;
/// Width of the narrowest plot, pixels (room for the legend and the scale bar).
const MIN_WIDTH_PX: f64 = 420.0;

/// The scale bar's length for a forest `length_m` long: the longest 1, 2 or 5 times a power of
/// ten metres that is at most a fifth of the forest (at least 1 m).
pub fn scale_bar_m(length_m: f64) -> f64 {
    let target = (length_m / 5.0).max(1.0);
    let decade = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|k| k * decade)
        .find(|&m| m <= target * (1.0 + 1e-12))
        .unwrap_or(decade)
}

/// The top-down plot as SVG text: a title, the forest (bounds, the goal line, trunks to scale),
/// the flown path, the expert's path if given, start and failure marks, a legend and a scale
/// bar (`<g class="scale-bar" data-metres="M">`, whose line is `M * PX_PER_M` pixels long).
pub fn top_down_svg(p: &TopDown<'_>) -> String {
    use std::fmt::Write;
    let f = p.forest;
    let w = (f.length_m * PX_PER_M + 2.0 * BORDER).max(MIN_WIDTH_PX);
    let forest_h = f.width_m * PX_PER_M + 2.0 * BORDER;
    let h = TITLE_PX + forest_h + FOOTER_PX;
    let to_px = |x: f64, y: f64| (BORDER + x * PX_PER_M, TITLE_PX + BORDER + y * PX_PER_M);
    let points = |path: &[(f64, f64)]| {
        path.iter()
            .map(|&(x, y)| {
                let (px, py) = to_px(x, y);
                format!("{px:.1},{py:.1}")
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    // A sans-serif character is about 0.55 em wide: a title too long for the picture gets a
    // smaller font, down to 10 px, as the PNG's does.
    let title_px = {
        let wide = 14.0 * 0.55 * p.title.chars().count() as f64;
        let room = w - 2.0 * BORDER;
        if wide > room {
            (14.0 * room / wide).max(10.0)
        } else {
            14.0
        }
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" \
         viewBox=\"0 0 {w:.0} {h:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"#fafaf5\"/>\n\
         <text class=\"title\" x=\"{BORDER}\" y=\"19\" font-size=\"{title_px:.1}\">{}</text>",
        xml_escape(p.title)
    );
    let (x0, y0) = to_px(0.0, 0.0);
    let (x1, y1) = to_px(f.length_m, f.width_m);
    let _ = writeln!(
        s,
        "<rect class=\"forest\" x=\"{x0}\" y=\"{y0}\" width=\"{:.1}\" height=\"{:.1}\" \
         fill=\"#e2ecd6\" stroke=\"#3c3c3c\"/>\n\
         <line class=\"goal\" x1=\"{x1}\" y1=\"{y0}\" x2=\"{x1}\" y2=\"{y1}\" stroke=\"#28a03c\" \
         stroke-width=\"2\"/>",
        x1 - x0,
        y1 - y0
    );
    let _ = writeln!(s, "<g class=\"trunks\" fill=\"#6e4e30\">");
    for t in &f.trunks {
        let (cx, cy) = to_px(t.x, t.y);
        let _ = writeln!(
            s,
            "<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"{:.2}\"/>",
            (t.r * PX_PER_M).max(1.2)
        );
    }
    let _ = writeln!(s, "</g>");
    let expert_colour = "#f28e2b";
    let flown_colour = "#1e5adc";
    if let Some(e) = p.expert_path.filter(|e| e.len() > 1) {
        let _ = writeln!(
            s,
            "<polyline class=\"path expert\" points=\"{}\" fill=\"none\" stroke=\"{expert_colour}\" \
             stroke-width=\"1.6\" stroke-dasharray=\"5 3\"/>",
            points(e)
        );
    }
    if p.path.len() > 1 {
        let _ = writeln!(
            s,
            "<polyline class=\"path flown\" points=\"{}\" fill=\"none\" stroke=\"{flown_colour}\" \
             stroke-width=\"1.6\"/>",
            points(p.path)
        );
    }
    if let Some(&(sx, sy)) = p.path.first() {
        let (cx, cy) = to_px(sx, sy);
        let _ = writeln!(
            s,
            "<circle class=\"start\" cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"3.5\" fill=\"#28a03c\"/>"
        );
    }
    if let Some((fx, fy)) = p.failure {
        let (cx, cy) = to_px(fx, fy);
        let _ = writeln!(
            s,
            "<path class=\"failure\" d=\"M{:.1},{:.1}L{:.1},{:.1}M{:.1},{:.1}L{:.1},{:.1}\" \
             stroke=\"#dc1e1e\" stroke-width=\"2\"/>",
            cx - 6.0,
            cy - 6.0,
            cx + 6.0,
            cy + 6.0,
            cx - 6.0,
            cy + 6.0,
            cx + 6.0,
            cy - 6.0
        );
    }
    // The footer: the legend on the left, the scale bar on the right.
    let fy = TITLE_PX + forest_h + 18.0;
    let mut entries: Vec<(String, String)> = vec![(
        format!(
            "<line x1=\"0\" y1=\"-4\" x2=\"18\" y2=\"-4\" stroke=\"{flown_colour}\" \
             stroke-width=\"2\"/>"
        ),
        format!("{} path", p.pilot),
    )];
    if p.expert_path.is_some() {
        entries.push((
            format!(
                "<line x1=\"0\" y1=\"-4\" x2=\"18\" y2=\"-4\" stroke=\"{expert_colour}\" \
                 stroke-width=\"2\" stroke-dasharray=\"5 3\"/>"
            ),
            "expert path".into(),
        ));
    }
    entries.push((
        "<circle cx=\"9\" cy=\"-4\" r=\"3\" fill=\"#6e4e30\"/>".into(),
        "trunk".into(),
    ));
    if p.failure.is_some() {
        entries.push((
            "<path d=\"M4,-9L14,1M4,1L14,-9\" stroke=\"#dc1e1e\" stroke-width=\"2\"/>".into(),
            "failure".into(),
        ));
    }
    let _ = writeln!(s, "<g class=\"legend\">");
    let mut x = BORDER;
    for (mark, label) in &entries {
        let _ = writeln!(
            s,
            "<g class=\"legend-entry\" transform=\"translate({x:.1},{fy:.1})\">{mark}\
             <text x=\"23\" y=\"0\">{}</text></g>",
            xml_escape(label)
        );
        x += 30.0 + 7.0 * label.chars().count() as f64;
    }
    let _ = writeln!(s, "</g>");
    let bar_m = scale_bar_m(f.length_m);
    let bar_px = bar_m * PX_PER_M;
    let bx1 = w - BORDER;
    let bx0 = bx1 - bar_px;
    let _ = writeln!(
        s,
        "<g class=\"scale-bar\" data-metres=\"{bar_m}\">\
         <line x1=\"{bx0:.1}\" y1=\"{fy:.1}\" x2=\"{bx1:.1}\" y2=\"{fy:.1}\" stroke=\"#000\" \
         stroke-width=\"2\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{bar_m} m</text></g>",
        (bx0 + bx1) / 2.0,
        fy - 5.0
    );
    let _ = writeln!(s, "</svg>");
    s
}

/// `text` with the characters XML gives meaning to escaped.
fn xml_escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Writes [`top_down_svg`] of `plot` at `path_svg` (atomically, [`crate::atomic`]).
pub fn write_svg(path_svg: &Path, plot: &TopDown<'_>) -> Result<()> {
    crate::atomic::write(path_svg, top_down_svg(plot).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_bar_is_a_round_fifth_or_less_of_the_forest() {
        // 200 / 5 = 40 -> 20; 20 / 5 = 4 -> 2; 30 / 5 = 6 -> 5; 3 / 5 -> at least 1.
        assert_eq!(scale_bar_m(200.0), 20.0);
        assert_eq!(scale_bar_m(20.0), 2.0);
        assert_eq!(scale_bar_m(30.0), 5.0);
        assert_eq!(scale_bar_m(50.0), 10.0);
        assert_eq!(scale_bar_m(3.0), 1.0);
    }

    /// The number in the first `attr="..."` of `text`.
    fn attr(text: &str, attr: &str) -> f64 {
        let key = format!("{attr}=\"");
        let start = text
            .find(&key)
            .unwrap_or_else(|| panic!("no {attr} in {text}"))
            + key.len();
        let end = start + text[start..].find('"').unwrap();
        text[start..end].parse().unwrap()
    }

    /// The element of class `class` (its text up to the end of its group or tag).
    fn element<'a>(svg: &'a str, class: &str) -> Option<&'a str> {
        let start = svg.find(&format!("class=\"{class}\""))?;
        let rest = &svg[start..];
        let end = rest.find("</g>").or_else(|| rest.find("/>"))?;
        Some(&rest[..end])
    }

    fn forest(length_m: f64) -> Forest {
        let mut settings = crate::sim::SimSettings::default();
        settings.forest.length_m = length_m;
        let trunks = vec![super::super::Trunk::new(length_m / 2.0, 50.0, 0.3)];
        Forest::from_trunks(trunks, &settings).unwrap()
    }

    proptest::proptest! {
        #[test]
        fn scale_bar_title_and_legend_match_the_plot(
            length_m in 12.0f64..400.0,
            with_expert: bool,
            failed: bool,
        ) {
            let f = forest(length_m);
            let path = vec![(2.0, 50.0), (length_m / 3.0, 51.0), (length_m / 2.0 - 1.0, 50.0)];
            let expert = [(2.0, 50.0), (length_m / 2.0, 48.0), (length_m, 49.0)];
            let svg = top_down_svg(&TopDown {
                forest: &f,
                title: "forest <7> & co",
                path: &path,
                pilot: "model",
                failure: failed.then_some((length_m / 2.0 - 1.0, 50.0)),
                expert_path: with_expert.then_some(&expert[..]),
            });
            proptest::prop_assert!(svg.contains(">forest &lt;7&gt; &amp; co</text>"));
            // The bar is as long in pixels as its metres at the plot's scale, the forest
            // rectangle too, and the bar is a round length within a fifth of the forest.
            let bar = element(&svg, "scale-bar").unwrap();
            let metres = attr(bar, "data-metres");
            let px = attr(bar, "x2") - attr(bar, "x1");
            proptest::prop_assert!((px - metres * PX_PER_M).abs() < 0.11, "{bar}");
            proptest::prop_assert!(bar.contains(&format!(">{metres} m</text>")), "{bar}");
            proptest::prop_assert!(metres <= (length_m / 5.0).max(1.0) && metres * 10.0 > length_m / 5.0);
            let rect = element(&svg, "forest").unwrap();
            proptest::prop_assert!((attr(rect, "width") - length_m * PX_PER_M).abs() < 0.06);
            // The bar lies inside the picture.
            proptest::prop_assert!(attr(bar, "x1") >= 0.0 && attr(bar, "x2") <= attr(&svg, "width"));
            let legend = &svg[svg.find("class=\"legend\"").unwrap()..];
            let legend = &legend[..legend.find("class=\"scale-bar\"").unwrap()];
            proptest::prop_assert!(legend.contains(">model path</text>"));
            proptest::prop_assert!(legend.contains(">trunk</text>"));
            proptest::prop_assert_eq!(legend.contains(">expert path</text>"), with_expert);
            proptest::prop_assert_eq!(legend.contains(">failure</text>"), failed);
            proptest::prop_assert_eq!(svg.contains("class=\"path expert\""), with_expert);
            proptest::prop_assert_eq!(svg.contains("class=\"failure\""), failed);
            proptest::prop_assert!(svg.contains("class=\"path flown\""));
            let trunks = element(&svg, "trunks").unwrap();
            proptest::prop_assert_eq!(trunks.matches("<circle").count(), f.trunks.len());
            proptest::prop_assert!(svg.contains("class=\"start\""));
        }
    }

    /// Pixels of `img` in the rows `rows` that are darker than `level` in every channel.
    fn dark(img: &RgbImage, rows: std::ops::Range<u32>, level: u8) -> usize {
        rows.flat_map(|y| (0..img.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < level))
            .count()
    }

    #[test]
    fn the_png_shows_what_the_svg_shows() -> Result<()> {
        let f = forest(200.0);
        let path = [(2.0, 50.0), (60.0, 52.0), (99.0, 50.0)];
        let expert = [(2.0, 50.0), (100.0, 46.0), (200.0, 49.0)];
        let plot = |title: &'static str, with_expert: bool| TopDown {
            forest: &f,
            title,
            path: &path,
            pilot: "model",
            failure: Some((99.0, 50.0)),
            expert_path: with_expert.then_some(&expert[..]),
        };
        let img = top_down_image(&plot("forest 1000007: collision at 99.0 m", true))?;
        let svg = top_down_svg(&plot("t", true));
        assert_eq!(f64::from(img.width()), attr(&svg, "width"));
        assert_eq!(f64::from(img.height()), attr(&svg, "height"));
        // A title is drawn in the band above the forest, and nothing else is.
        let title_band = 0..TITLE_PX as u32;
        assert!(dark(&img, title_band.clone(), 120) > 100);
        let untitled = top_down_image(&plot("", true))?;
        assert_eq!(dark(&untitled, title_band.clone(), 120), 0);
        // A title too long for a narrow forest is drawn smaller, inside the picture.
        let narrow = forest(30.0);
        let long = top_down_image(&TopDown {
            forest: &narrow,
            ..plot(
                "forest seed 1000000, flown by model run/model: collision, 18.9 m along x",
                true,
            )
        })?;
        let right_edge = (long.width() - 3)..long.width();
        let past = title_band
            .clone()
            .flat_map(|y| right_edge.clone().map(move |x| (x, y)))
            .filter(|&(x, y)| long.get_pixel(x, y).0.iter().all(|&c| c < 200))
            .count();
        assert_eq!(past, 0, "the title runs off the picture");
        let svg_long = top_down_svg(&TopDown {
            forest: &narrow,
            ..plot(
                "forest seed 1000000, flown by model run/model: collision, 18.9 m along x",
                true,
            )
        });
        assert!(attr(element(&svg_long, "title").unwrap_or(""), "font-size") < 14.0);
        assert_eq!(
            attr(element(&svg, "title").unwrap_or(""), "font-size"),
            14.0
        );
        assert!(dark(&long, title_band, 160) > 50);
        // The scale bar: a black run exactly as long as its metres at the plot's scale.
        let footer = img.height() - FOOTER_PX as u32..img.height();
        let bar_m = scale_bar_m(200.0);
        let longest = footer
            .clone()
            .map(|y| {
                let mut run = 0;
                let mut best = 0;
                for x in 0..img.width() {
                    run = if img.get_pixel(x, y).0 == [0, 0, 0] {
                        run + 1
                    } else {
                        0
                    };
                    best = best.max(run);
                }
                best
            })
            .max()
            .unwrap_or(0);
        assert_eq!(f64::from(longest), bar_m * PX_PER_M);
        // The legend's words are in the footer; the expert's orange only when it is given.
        assert!(dark(&img, footer, 120) > 200);
        let orange = |img: &RgbImage| img.pixels().filter(|p| **p == EXPERT_RGB).count();
        assert!(orange(&img) > 50);
        assert_eq!(orange(&top_down_image(&plot("t", false))?), 0);
        Ok(())
    }

    #[test]
    fn paths_are_drawn_at_the_plot_scale() {
        let f = forest(40.0);
        let svg = top_down_svg(&TopDown {
            forest: &f,
            title: "t",
            path: &[(0.0, 0.0), (10.0, 2.0)],
            pilot: "expert",
            failure: None,
            expert_path: None,
        });
        // (0, 0) is the forest's corner at (BORDER, TITLE_PX + BORDER); 10 m is 50 px.
        let flown = element(&svg, "path flown").unwrap();
        let (x0, y0) = (BORDER, TITLE_PX + BORDER);
        let want = format!(
            "points=\"{:.1},{:.1} {:.1},{:.1}\"",
            x0,
            y0,
            x0 + 10.0 * PX_PER_M,
            y0 + 2.0 * PX_PER_M
        );
        assert!(flown.contains(&want), "{flown} has no {want}");
        // The expert flew it: one path, labelled as the expert's, and no second one.
        assert_eq!(svg.matches(">expert path</text>").count(), 1);
        assert!(!svg.contains("class=\"path expert\""));
    }

    #[test]
    fn escapes_what_xml_reads() {
        assert_eq!(xml_escape("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
    }
}
