//! Dependency-free SVG figures for reports: a box plot of goal deviations per method (the
//! paper's Fig. 5) and line plots of training losses.

use std::fmt::Write as _;

const W: f64 = 900.0;
const H: f64 = 420.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 90.0;
/// Width kept for the line plot's legend.
const LEGEND: f64 = 270.0;
const COLORS: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
    "#17becf",
];

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The q-quantile of sorted values (linear interpolation).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

fn header(s: &mut String, title: &str) {
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/><text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
        W / 2.0,
        escape(title)
    );
}

/// Draws the y axis through `y(v)`, a grid line and label per `(value, label)` tick.
fn axis(s: &mut String, ticks: impl Iterator<Item = (f64, String)>, label: &str, y: &dyn Fn(f64) -> f64) {
    let _ = write!(s, r#"<line x1="{LEFT}" y1="{TOP}" x2="{LEFT}" y2="{}" stroke="black"/>"#, H - BOTTOM);
    for (v, text) in ticks {
        let yy = y(v);
        let _ = write!(
            s,
            r##"<line x1="{}" y1="{yy:.1}" x2="{}" y2="{yy:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{text}</text>"##,
            LEFT,
            W - RIGHT,
            LEFT - 6.0,
            yy + 4.0,
        );
    }
    let _ = write!(
        s,
        r#"<text transform="translate(16 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
        (TOP + H - BOTTOM) / 2.0,
        escape(label)
    );
}

/// The step between about `n` ticks over `span`: 1, 2 or 5 times a power of ten.
fn nice_step(span: f64, n: f64) -> f64 {
    let raw = (span / n).max(f64::MIN_POSITIVE);
    let decade = 10f64.powf(raw.log10().floor());
    let m = raw / decade;
    decade
        * if m <= 1.0 {
            1.0
        } else if m <= 2.0 {
            2.0
        } else if m <= 5.0 {
            5.0
        } else {
            10.0
        }
}

/// The multiples of `step` within `[lo, hi]`, each with `decimals` digits after the point.
fn round_ticks(lo: f64, hi: f64, step: f64) -> Vec<(f64, String)> {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last)
        .map(|k| {
            let v = k as f64 * step;
            // `-0.00` reads as 0.
            let v = if v.abs() < step * 1e-9 { 0.0 } else { v };
            (v, format!("{v:.decimals$}"))
        })
        .collect()
}

/// Draws the y axis from `lo` to `hi` through `y(v)`, with ticks at round values (1, 2 or 5 times
/// a power of ten apart, about five of them).
fn y_axis(s: &mut String, lo: f64, hi: f64, label: &str, y: &dyn Fn(f64) -> f64) {
    axis(s, round_ticks(lo, hi, nice_step(hi - lo, 5.0)).into_iter(), label, y);
}

/// A value on a log axis as people write it: `0.02`, `5`, `300`, or `2e-5` and `1e6` outside
/// `[0.001, 10000)`.
fn log_label(v: f64) -> String {
    if (1e-3..1e4).contains(&v) {
        let decimals = (-v.log10().floor()).max(0.0) as usize;
        format!("{v:.decimals$}")
    } else {
        let e = v.log10().floor();
        let m = (v / 10f64.powf(e)).round();
        format!("{m}e{e}")
    }
}

/// The ticks of a log10 axis from `lo` to `hi` (in log10 units): at 1, 2 and 5 times each power
/// of ten when the axis spans few decades, at the powers of ten alone when it spans many, at
/// round values in between when it spans less than one; each labelled with its value.
fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let tick = |v: f64| (v.log10(), log_label(v));
    let within = |v: &f64| (lo - 1e-9..=hi + 1e-9).contains(&v.log10());
    let decades = (lo.floor() as i32..=hi.ceil() as i32).map(|d| 10f64.powi(d));
    let mantissas: &[f64] = if hi - lo > 4.0 { &[1.0] } else { &[1.0, 2.0, 5.0] };
    let ticks: Vec<(f64, String)> =
        decades.flat_map(|d| mantissas.iter().map(move |m| m * d)).filter(within).map(tick).collect();
    if ticks.len() >= 3 {
        return ticks;
    }
    // Less than a decade: round values of the linear scale, which the log axis spreads unevenly.
    let (a, b) = (10f64.powf(lo), 10f64.powf(hi));
    round_ticks(a, b, nice_step(b - a, 4.0))
        .into_iter()
        .filter(|&(v, _)| v > 0.0)
        .map(|(v, t)| (v.log10(), t))
        .collect()
}

/// The y axis of a log10 plot from decade `lo` to decade `hi`, a tick labelled `1e<d>` per decade.
fn decade_axis(s: &mut String, lo: f64, hi: f64, label: &str, y: &dyn Fn(f64) -> f64) {
    let decades = (lo as i32..=hi as i32).map(|d| (f64::from(d), format!("1e{d}")));
    axis(s, decades, &format!("{label} (log scale)"), y);
}

/// A box plot, one box per `(name, values)`: quartile box, median line, whiskers to the most
/// extreme values within 1.5 IQR, and the values beyond them as dots.
pub fn box_plot_svg(series: &[(String, Vec<f64>)], title: &str, y_label: &str) -> String {
    box_plot(series, title, y_label, false)
}

/// As [`box_plot_svg`] on a log10 axis with a tick per decade (values below 1e-6 drawn at 1e-6),
/// for deviations that span decades.
pub fn box_plot_log_svg(series: &[(String, Vec<f64>)], title: &str, y_label: &str) -> String {
    box_plot(series, title, y_label, true)
}

fn box_plot(series: &[(String, Vec<f64>)], title: &str, y_label: &str, log: bool) -> String {
    let tf = |v: f64| if log { v.max(1e-6).log10() } else { v };
    let series: Vec<(&String, Vec<f64>)> = series
        .iter()
        .map(|(n, v)| (n, v.iter().copied().filter(|v| v.is_finite()).map(tf).collect()))
        .collect();
    let all: Vec<f64> = series.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    let max = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = all.iter().copied().fold(f64::INFINITY, f64::min);
    let (lo, hi) = if log {
        let lo = if min.is_finite() { min.floor() } else { -6.0 };
        (lo, if max.is_finite() { max.ceil().max(lo + 1.0) } else { lo + 1.0 })
    } else {
        (0.0, max.max(1e-9) * 1.05)
    };
    let y = |v: f64| TOP + (H - TOP - BOTTOM) * (1.0 - (v - lo) / (hi - lo));
    let mut s = String::new();
    header(&mut s, title);
    if log {
        decade_axis(&mut s, lo, hi, y_label, &y);
    } else {
        y_axis(&mut s, lo, hi, y_label, &y);
    }

    let slot = (W - LEFT - RIGHT) / series.len().max(1) as f64;
    for (i, (name, values)) in series.iter().enumerate() {
        let mut v = values.clone();
        v.sort_by(f64::total_cmp);
        let cx = LEFT + slot * (i as f64 + 0.5);
        let (q1, med, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
        let iqr = q3 - q1;
        let lo_w = v.iter().copied().find(|&x| x >= q1 - 1.5 * iqr).unwrap_or(q1);
        let hi_w = v.iter().rev().copied().find(|&x| x <= q3 + 1.5 * iqr).unwrap_or(q3);
        let bw = slot * 0.5;
        let c = COLORS[i % COLORS.len()];
        let _ = write!(
            s,
            r#"<line x1="{cx:.1}" y1="{:.1}" x2="{cx:.1}" y2="{:.1}" stroke="black"/><rect x="{:.1}" y="{:.1}" width="{bw:.1}" height="{:.1}" fill="{c}" fill-opacity="0.5" stroke="black"/><line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="black" stroke-width="2"/>"#,
            y(lo_w),
            y(hi_w),
            cx - bw / 2.0,
            y(q3),
            (y(q1) - y(q3)).max(0.5),
            cx - bw / 2.0,
            y(med),
            cx + bw / 2.0,
            y(med)
        );
        for &o in v.iter().filter(|&&x| x < lo_w || x > hi_w) {
            let _ = write!(s, r#"<circle cx="{cx:.1}" cy="{:.1}" r="2" fill="none" stroke="{c}"/>"#, y(o));
        }
        let _ = write!(
            s,
            r#"<text transform="translate({cx:.1} {:.1}) rotate(35)">{}</text>"#,
            H - BOTTOM + 14.0,
            escape(name)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// A line plot of `(name, points)` series; `log_y` plots log10 of positive values.
pub fn line_plot_svg(
    series: &[(String, Vec<(f64, f64)>)],
    title: &str,
    x_label: &str,
    y_label: &str,
    log_y: bool,
) -> String {
    let tf = |v: f64| if log_y { v.max(1e-12).log10() } else { v };
    let pts: Vec<(f64, f64)> = series.iter().flat_map(|(_, p)| p.iter().map(|&(x, y)| (x, tf(y)))).collect();
    let (x_hi, y_lo, y_hi) =
        pts.iter().fold((1.0f64, f64::INFINITY, f64::NEG_INFINITY), |(a, b, c), &(x, y)| {
            (a.max(x), b.min(y), c.max(y))
        });
    let (y_lo, y_hi) = if y_lo.is_finite() && y_hi > y_lo { (y_lo, y_hi) } else { (0.0, 1.0) };
    let y = |v: f64| TOP + (H - TOP - BOTTOM) * (1.0 - (v - y_lo) / (y_hi - y_lo));
    let x = |v: f64| LEFT + (W - LEFT - RIGHT - LEGEND) * (v / x_hi);
    let mut s = String::new();
    header(&mut s, title);
    if log_y {
        axis(&mut s, log_ticks(y_lo, y_hi).into_iter(), &format!("{y_label} (log scale)"), &y);
    } else {
        y_axis(&mut s, y_lo, y_hi, y_label, &y);
    }
    let _ = write!(
        s,
        r#"<line x1="{LEFT}" y1="{b}" x2="{}" y2="{b}" stroke="black"/><text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        W - RIGHT - LEGEND,
        (LEFT + W - RIGHT - LEGEND) / 2.0,
        H - BOTTOM + 34.0,
        escape(x_label),
        b = H - BOTTOM
    );
    for (v, text) in round_ticks(0.0, x_hi, nice_step(x_hi, 4.0).max(1.0)) {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{text}</text>"#,
            x(v),
            H - BOTTOM + 16.0
        );
    }
    for (i, (name, p)) in series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        // A curve equal to an earlier one would hide it: dashed over it, so both show, and
        // named as the same in the legend.
        let same = series[..i].iter().find(|(_, q)| q == p).map(|(n, _)| n);
        let dash = if i >= COLORS.len() || same.is_some() { r#" stroke-dasharray="6 3""# } else { "" };
        let name = match same {
            Some(other) => format!("{name} = {other}"),
            None => name.clone(),
        };
        let name = &name;
        let path: Vec<String> = p.iter().map(|&(a, b)| format!("{:.1},{:.1}", x(a), y(tf(b)))).collect();
        let _ = write!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{c}" stroke-width="1.5"{dash}/>"#,
            path.join(" ")
        );
        for &(a, b) in p {
            let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="2" fill="{c}"/>"#, x(a), y(tf(b)));
        }
        legend_entry(&mut s, i, c, dash, name);
    }
    s.push_str("</svg>\n");
    s
}

/// The `i`-th entry of a line plot's legend: a short line in colour `c` (and `dash`) and `name`.
fn legend_entry(s: &mut String, i: usize, c: &str, dash: &str, name: &str) {
    let ly = TOP + 16.0 * i as f64;
    let _ = write!(
        s,
        r#"<line x1="{:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{c}" stroke-width="3"{dash}/><text x="{:.1}" y="{:.1}" font-size="11">{}</text>"#,
        W - LEGEND + 10.0,
        W - LEGEND + 30.0,
        W - LEGEND + 36.0,
        ly + 4.0,
        escape(name)
    );
}

/// One curve of [`band_plot_svg`]: a name and `(x, mean, low, high)` points.
pub type BandSeries = (String, Vec<(f64, f64, f64, f64)>);

/// A line plot of means with a shaded band between each point's `low` and `high`, on a log10
/// x axis (a tick at each point's x); `reference` lines (a name and a y) are drawn dashed across
/// the whole plot. Points with a non-finite value or an x ≤ 0 are left out, and so are
/// non-finite references.
pub fn band_plot_svg(
    series: &[BandSeries],
    reference: &[(String, f64)],
    title: &str,
    x_label: &str,
    y_label: &str,
) -> String {
    let keep = |p: &&(f64, f64, f64, f64)| p.0 > 0.0 && [p.0, p.1, p.2, p.3].iter().all(|v| v.is_finite());
    let series: Vec<BandSeries> =
        series.iter().map(|(n, p)| (n.clone(), p.iter().filter(keep).copied().collect())).collect();
    let reference: Vec<&(String, f64)> = reference.iter().filter(|r| r.1.is_finite()).collect();
    let pts = || series.iter().flat_map(|(_, p)| p.iter());
    let xs: Vec<f64> = pts().map(|p| p.0).collect();
    let (x_lo, x_hi) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let (x_lo, x_hi) = if x_lo.is_finite() && x_hi > x_lo {
        (x_lo.log10(), x_hi.log10())
    } else if x_lo.is_finite() {
        (x_lo.log10() - 0.5, x_lo.log10() + 0.5)
    } else {
        (0.0, 1.0)
    };
    let ys =
        pts().flat_map(|p| [p.1, p.2, p.3]).chain(reference.iter().map(|r| r.1)).filter(|y| y.is_finite());
    let (y_lo, y_hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
    let (y_lo, y_hi) = if y_lo.is_finite() && y_hi > y_lo {
        let pad = 0.05 * (y_hi - y_lo);
        (y_lo - pad, y_hi + pad)
    } else if y_lo.is_finite() {
        (y_lo - 1.0, y_lo + 1.0)
    } else {
        (0.0, 1.0)
    };
    let y = |v: f64| TOP + (H - TOP - BOTTOM) * (1.0 - (v.clamp(y_lo, y_hi) - y_lo) / (y_hi - y_lo));
    let span = W - LEFT - RIGHT - LEGEND;
    let x = |v: f64| LEFT + 10.0 + (span - 20.0) * ((v.max(1e-12).log10() - x_lo) / (x_hi - x_lo));
    let mut s = String::new();
    header(&mut s, title);
    y_axis(&mut s, y_lo, y_hi, y_label, &y);
    let b = H - BOTTOM;
    let _ = write!(
        s,
        r#"<line x1="{LEFT}" y1="{b}" x2="{}" y2="{b}" stroke="black"/><text x="{}" y="{}" text-anchor="middle">{} (log scale)</text>"#,
        LEFT + span,
        LEFT + span / 2.0,
        H - BOTTOM + 34.0,
        escape(x_label),
    );
    let mut ticks = xs;
    ticks.sort_by(f64::total_cmp);
    ticks.dedup();
    for v in ticks {
        let _ = write!(
            s,
            r#"<line x1="{xx:.1}" y1="{b}" x2="{xx:.1}" y2="{}" stroke="black"/><text x="{xx:.1}" y="{:.1}" text-anchor="middle">{v}</text>"#,
            b + 4.0,
            H - BOTTOM + 16.0,
            xx = x(v),
        );
    }
    for (i, (name, p)) in series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        legend_entry(&mut s, i, c, "", name);
        if p.is_empty() {
            continue;
        }
        let mut band: Vec<String> =
            p.iter().map(|&(a, _, _, hi)| format!("{:.1},{:.1}", x(a), y(hi))).collect();
        band.extend(p.iter().rev().map(|&(a, _, lo, _)| format!("{:.1},{:.1}", x(a), y(lo))));
        let _ = write!(
            s,
            r#"<polygon points="{}" fill="{c}" fill-opacity="0.18" stroke="none"/>"#,
            band.join(" ")
        );
        let line: Vec<String> = p.iter().map(|&(a, m, _, _)| format!("{:.1},{:.1}", x(a), y(m))).collect();
        let _ = write!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{c}" stroke-width="1.8"/>"#,
            line.join(" ")
        );
        for &(a, m, _, _) in p {
            let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{c}"/>"#, x(a), y(m));
        }
    }
    for (j, (name, v)) in reference.iter().enumerate() {
        let c = COLORS[(series.len() + j) % COLORS.len()];
        let dash = r#" stroke-dasharray="6 3""#;
        let _ = write!(
            s,
            r#"<line x1="{LEFT}" y1="{yy:.1}" x2="{:.1}" y2="{yy:.1}" stroke="{c}" stroke-width="1.5"{dash}/>"#,
            LEFT + span,
            yy = y(*v)
        );
        legend_entry(&mut s, series.len() + j, c, dash, name);
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(ticks: &[(f64, String)]) -> Vec<&str> {
        ticks.iter().map(|(_, t)| t.as_str()).collect()
    }

    #[test]
    fn axis_ticks_fall_on_round_values() {
        assert_eq!(
            labels(&round_ticks(0.0, 1.05 * 4.47, nice_step(1.05 * 4.47, 5.0))),
            ["0", "1", "2", "3", "4"]
        );
        assert_eq!(
            labels(&round_ticks(0.0, 0.0336, nice_step(0.0336, 5.0))),
            ["0.00", "0.01", "0.02", "0.03"]
        );
        assert_eq!(labels(&round_ticks(0.0, 31.0, nice_step(31.0, 4.0))), ["0", "10", "20", "30"]);
        // A loss falling from 7.8 to 0.045: 1-2-5 ticks, labelled by value, not by log10.
        let t = log_ticks(0.045f64.log10(), 7.8f64.log10());
        assert_eq!(labels(&t), ["0.05", "0.1", "0.2", "0.5", "1", "2", "5"]);
        for (v, text) in &t {
            assert!((10f64.powf(*v) - text.parse::<f64>().unwrap()).abs() < 1e-9, "{text} at {v}");
        }
        // Many decades: the powers of ten alone.
        assert_eq!(labels(&log_ticks(-6.2, 0.3)), ["1e-6", "1e-5", "1e-4", "0.001", "0.01", "0.1", "1"]);
        // Less than a decade: round values between.
        let t = log_ticks(0.3f64.log10(), 0.45f64.log10());
        assert_eq!(labels(&t), ["0.30", "0.35", "0.40", "0.45"]);
    }

    #[test]
    fn a_curve_equal_to_an_earlier_one_is_dashed_and_named_in_the_legend() {
        let p = vec![(1.0, 1.0), (2.0, 0.5)];
        let series = [("latent_y".to_string(), p.clone()), ("finetune_y latent".to_string(), p)];
        let svg = line_plot_svg(&series, "t", "epoch", "loss", true);
        assert!(svg.contains("finetune_y latent = latent_y") && svg.contains("stroke-dasharray"), "{svg}");
        assert!(svg.contains("loss (log scale)") && !svg.contains("log10"));
    }

    #[test]
    fn quantiles_and_well_formed_svg() {
        assert_eq!(quantile(&[1.0, 2.0, 3.0, 4.0, 5.0], 0.5), 3.0);
        assert_eq!(quantile(&[1.0, 2.0, 3.0, 4.0], 0.25), 1.75);
        let svg = box_plot_svg(
            &[("a<b".into(), vec![0.0, 1.0, 2.0, 30.0]), ("c".into(), vec![0.5])],
            "t",
            "goal deviation",
        );
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("a&lt;b"), "names are escaped");
        assert_eq!(svg.matches("<rect").count(), 3, "background and one box per method");
        assert!(svg.contains("<circle"), "30 is an outlier");
        let svg = line_plot_svg(&[("x".into(), vec![(1.0, 1.0), (2.0, 0.1)])], "t", "epoch", "loss", true);
        assert_eq!(svg.matches("<polyline").count(), 1);
        let curve = vec![(30.0, 50.0, 40.0, 60.0), (300.0, 70.0, 65.0, 75.0), (3000.0, 90.0, 88.0, 92.0)];
        let mut with_nan = curve.clone();
        with_nan.push((10_000.0, f64::NAN, 0.0, 1.0));
        with_nan.push((0.0, 1.0, 0.0, 2.0));
        let series = [("a".into(), with_nan), ("empty".into(), vec![])];
        let svg = band_plot_svg(
            &series,
            &[("ref".into(), 95.0), ("nan".into(), f64::NAN)],
            "t",
            "demos",
            "success",
        );
        assert!(!svg.contains("NaN") && !svg.contains("inf"), "non-finite points are left out");
        assert_eq!((svg.matches("<polygon").count(), svg.matches("<polyline").count()), (1, 1));
        assert_eq!(svg.matches("<circle").count(), 3, "a marker per kept point");
        assert!(
            svg.contains(">3000</text>") && svg.contains("stroke-dasharray"),
            "x ticks and the reference"
        );
        assert!(svg.contains("(log scale)"));
    }
}

/// Renders one of our SVG figures to PNG bytes, with the Hack font shipped by the
/// `epaint_default_fonts` crate, so no system fonts are needed.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, String> {
    use resvg::{tiny_skia, usvg};
    let mut opt = usvg::Options::default();
    let db = opt.fontdb_mut();
    db.load_font_data(epaint_default_fonts::HACK_REGULAR.to_vec());
    db.set_sans_serif_family("Hack");
    let tree = usvg::Tree::from_str(svg, &opt).map_err(|e| e.to_string())?;
    let size = tree.size().to_int_size();
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height()).ok_or("empty figure")?;
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap.encode_png().map_err(|e| e.to_string())
}

#[cfg(test)]
mod png_tests {
    #[test]
    fn the_log_box_plot_has_a_tick_per_decade() {
        let svg = super::box_plot_log_svg(
            &[("a".into(), vec![2e-4, 3e-4, 1e-3, 1.7]), ("b".into(), vec![0.0, 5e-5])],
            "t",
            "goal deviation (rad)",
        );
        // From 1e-6 (the floor under the zero) up to 1e1 (above 1.7): eight decades.
        for d in -6..=1 {
            assert!(svg.contains(&format!(">1e{d}<")), "tick 1e{d}");
        }
        assert!(!svg.contains(">1e-7<") && !svg.contains(">1e2<"));
        assert!(svg.contains("(log scale)") && svg.contains("<circle"), "1.7 is an outlier");
    }

    #[test]
    fn figures_render_to_png_with_text() {
        let svg = super::box_plot_svg(&[("a".into(), vec![0.0, 1.0, 2.0])], "title", "y");
        let png = super::svg_to_png(&svg).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let no_text = super::svg_to_png(&svg.replace("title", "").replace(">y<", "><")).unwrap();
        assert_ne!(png, no_text, "text is drawn");
    }
}
