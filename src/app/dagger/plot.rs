//! The DAgger learning-curve plot: held-out success and distance against iteration, as SVG.

use super::report::DaggerReport;
use std::fmt::Write;

const W: f64 = 640.0;
const H: f64 = 360.0;
const LEFT: f64 = 60.0;
const RIGHT: f64 = 60.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 50.0;

/// An SVG line chart of success rate (left axis, %) and mean distance (right axis, m) per iteration.
pub fn learning_curve_svg(report: &DaggerReport, forest_length_m: f64) -> String {
    let n = report.iterations.len().max(2) - 1;
    let pw = W - LEFT - RIGHT;
    let ph = H - TOP - BOTTOM;
    let x_of = |i: usize| LEFT + pw * i as f64 / n as f64;
    let y_of = |frac: f64| TOP + ph * (1.0 - frac.clamp(0.0, 1.0));
    let mut s = String::new();
    let _ = write!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" \
         viewBox=\"0 0 {W} {H}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">DAgger on {} held-out \
         and {} validation forests (seed {}){}</text>\n",
        W / 2.0,
        report.eval_forests,
        report.validation_forests,
        report.seed,
        report.chosen.as_ref().map_or(String::new(), |c| {
            let k: Vec<String> = c.iterations().iter().map(usize::to_string).collect();
            match k.as_slice() {
                [one] => format!(": delivers iteration {one}"),
                several => format!(": delivers the mean of iterations {}", several.join(", ")),
            }
        })
    );
    for k in 0..=4 {
        let frac = k as f64 / 4.0;
        let y = y_of(frac);
        let _ = writeln!(
            s,
            "<line x1=\"{LEFT}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/>\
             <text x=\"{}\" y=\"{}\" text-anchor=\"end\" fill=\"#1f77b4\">{:.0}%</text>\
             <text x=\"{}\" y=\"{}\" fill=\"#d62728\">{:.0} m</text>",
            W - RIGHT,
            LEFT - 6.0,
            y + 4.0,
            100.0 * frac,
            W - RIGHT + 6.0,
            y + 4.0,
            frac * forest_length_m
        );
    }
    for i in 0..=n {
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{i}</text>",
            x_of(i),
            H - BOTTOM + 18.0
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">iteration (0 = behaviour cloning)</text>",
        LEFT + pw / 2.0,
        H - 12.0
    );
    type Value = fn(&super::report::IterationReport, f64) -> Option<f64>;
    let series: [(&str, &str, Value); 3] = [
        ("#1f77b4", "held-out success rate", |r, _l| {
            Some(r.success_rate)
        }),
        ("#2ca02c", "validation success rate", |r, _l| {
            r.validation_success_rate
        }),
        ("#d62728", "held-out mean distance", |r, l| {
            Some(r.mean_distance_m / l)
        }),
    ];
    let mut k = 0;
    for (colour, name, value) in series.iter() {
        let points: Vec<String> = report
            .iterations
            .iter()
            .enumerate()
            .filter_map(|(i, r)| {
                let v = value(r, forest_length_m)?;
                Some(format!("{:.1},{:.1}", x_of(i), y_of(v)))
            })
            .collect();
        if points.is_empty() {
            continue;
        }
        let _ = writeln!(
            s,
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2.5\" points=\"{}\"/>",
            points.join(" ")
        );
        for p in &points {
            let (x, y) = p.split_once(',').unwrap_or(("0", "0"));
            let _ = writeln!(
                s,
                "<circle cx=\"{x}\" cy=\"{y}\" r=\"4\" fill=\"{colour}\"/>"
            );
        }
        let ly = TOP + 14.0 + 16.0 * k as f64;
        k += 1;
        let _ = writeln!(
            s,
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{colour}\" \
             stroke-width=\"2.5\"/><text x=\"{}\" y=\"{}\">{name}</text>",
            LEFT + 10.0,
            LEFT + 30.0,
            LEFT + 36.0,
            ly + 4.0
        );
    }
    let _ = writeln!(
        s,
        "<rect x=\"{LEFT}\" y=\"{TOP}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"#444\"/>\n</svg>"
    );
    s
}
