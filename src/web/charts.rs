//! Small server-drawn SVG charts for the dashboard: bars with 95% confidence whiskers and
//! line plots. Presentation attributes only (no style attributes: the CSP forbids them).

use std::fmt::Write;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Colour-blind-safe (Okabe-Ito) series colours.
pub const PALETTE: [&str; 6] = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00"];

pub struct Bar {
    pub label: String,
    pub mean: Option<f64>,
    /// The 95% confidence interval of the mean, drawn as a whisker.
    pub ci: Option<(f64, f64)>,
    pub n: usize,
}

/// A bar chart of means with 95% confidence whiskers on a fixed y range.
pub fn bars(title: &str, y_label: &str, bars: &[Bar], y_min: f64, y_max: f64) -> String {
    let (w, h, left, bottom, top) = (420.0, 260.0, 52.0, 44.0, 28.0);
    let plot_h = h - bottom - top;
    let plot_w = w - left - 12.0;
    let y = |v: f64| top + plot_h * (1.0 - ((v - y_min) / (y_max - y_min)).clamp(0.0, 1.0));
    let mut s = String::new();
    let _ = write!(s, r#"<svg class="chart" viewBox="0 0 {w} {h}" role="img" aria-label="{}"><title>{}</title>"#, esc(title), esc(title));
    let _ = write!(s, r##"<text x="{}" y="16" text-anchor="middle" font-size="13" font-weight="600" fill="#222">{}</text>"##, w / 2.0, esc(title));
    for i in 0..=4 {
        let v = y_min + (y_max - y_min) * i as f64 / 4.0;
        let yy = y(v);
        let _ = write!(
            s,
            r##"<line x1="{left}" x2="{}" y1="{yy:.1}" y2="{yy:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end" font-size="10" fill="#555">{}</text>"##,
            w - 12.0,
            left - 4.0,
            yy + 3.0,
            trim(v)
        );
    }
    let _ = write!(
        s,
        r##"<text x="12" y="{}" font-size="10" fill="#555" transform="rotate(-90 12 {})" text-anchor="middle">{}</text>"##,
        top + plot_h / 2.0,
        top + plot_h / 2.0,
        esc(y_label)
    );
    let slot = plot_w / bars.len().max(1) as f64;
    for (i, b) in bars.iter().enumerate() {
        let cx = left + slot * (i as f64 + 0.5);
        let bw = slot * 0.55;
        if let Some(m) = b.mean {
            let _ = write!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="{bw:.1}" height="{:.1}" fill="{}"><title>{}: {:.3} (n = {})</title></rect>"#,
                cx - bw / 2.0,
                y(m),
                (y(y_min) - y(m)).max(0.0),
                PALETTE[i % PALETTE.len()],
                esc(&b.label),
                m,
                b.n
            );
            if let Some((low, high)) = b.ci {
                let (a, z) = (y(low), y(high));
                let _ = write!(
                    s,
                    r##"<line x1="{cx:.1}" x2="{cx:.1}" y1="{a:.1}" y2="{z:.1}" stroke="#222" stroke-width="1.5"/><line x1="{:.1}" x2="{:.1}" y1="{a:.1}" y2="{a:.1}" stroke="#222"/><line x1="{:.1}" x2="{:.1}" y1="{z:.1}" y2="{z:.1}" stroke="#222"/>"##,
                    cx - 6.0,
                    cx + 6.0,
                    cx - 6.0,
                    cx + 6.0
                );
            }
        } else {
            let _ = write!(s, r##"<text x="{cx:.1}" y="{:.1}" text-anchor="middle" font-size="10" fill="#777">no data</text>"##, y(y_min) - 6.0);
        }
        let _ = write!(
            s,
            r##"<text x="{cx:.1}" y="{:.1}" text-anchor="middle" font-size="11" fill="#222">{}</text><text x="{cx:.1}" y="{:.1}" text-anchor="middle" font-size="9" fill="#666">n = {}</text>"##,
            h - bottom + 16.0,
            esc(&b.label),
            h - bottom + 29.0,
            b.n
        );
    }
    s.push_str("</svg>");
    s
}

pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// A line plot with markers; one y axis, integer x ticks.
pub fn lines(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let (w, h, left, bottom, top) = (420.0, 260.0, 52.0, 58.0, 28.0);
    let plot_h = h - bottom - top;
    let plot_w = w - left - 16.0;
    let xs: Vec<f64> = series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).collect();
    let ys: Vec<f64> = series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).collect();
    let (x0, x1) = (xs.iter().cloned().fold(f64::INFINITY, f64::min), xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
    let y1 = ys.iter().cloned().fold(1.0, f64::max).ceil();
    let (x0, x1) = if x0.is_finite() && x1 > x0 { (x0, x1) } else { (0.0, 1.0) };
    let x = |v: f64| left + plot_w * (v - x0) / (x1 - x0);
    let y = |v: f64| top + plot_h * (1.0 - v / y1);
    let mut s = String::new();
    let _ = write!(s, r#"<svg class="chart" viewBox="0 0 {w} {h}" role="img" aria-label="{}"><title>{}</title>"#, esc(title), esc(title));
    let _ = write!(s, r##"<text x="{}" y="16" text-anchor="middle" font-size="13" font-weight="600" fill="#222">{}</text>"##, w / 2.0, esc(title));
    for i in 0..=4 {
        let v = y1 * i as f64 / 4.0;
        let _ = write!(
            s,
            r##"<line x1="{left}" x2="{}" y1="{:.1}" y2="{:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end" font-size="10" fill="#555">{}</text>"##,
            w - 16.0,
            y(v),
            y(v),
            left - 4.0,
            y(v) + 3.0,
            trim(v)
        );
    }
    let mut xv = x0;
    while xv <= x1 + 1e-9 {
        let _ = write!(s, r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="10" fill="#555">{}</text>"##, x(xv), top + plot_h + 14.0, trim(xv));
        xv += 1.0;
    }
    let _ = write!(s, r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="10" fill="#555">{}</text>"##, left + plot_w / 2.0, top + plot_h + 28.0, esc(x_label));
    let _ = write!(
        s,
        r##"<text x="12" y="{}" font-size="10" fill="#555" transform="rotate(-90 12 {})" text-anchor="middle">{}</text>"##,
        top + plot_h / 2.0,
        top + plot_h / 2.0,
        esc(y_label)
    );
    for (i, se) in series.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        let pts: Vec<String> = se.points.iter().map(|p| format!("{:.1},{:.1}", x(p.0), y(p.1))).collect();
        let dash = if i % 2 == 1 { r#" stroke-dasharray="5 3""# } else { "" };
        let _ = write!(s, r#"<polyline points="{}" fill="none" stroke="{c}" stroke-width="2"{dash}/>"#, pts.join(" "));
        for p in &se.points {
            if i % 2 == 0 {
                let _ =
                    write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="3.5" fill="{c}"><title>{}: k = {}, {}</title></circle>"#, x(p.0), y(p.1), esc(&se.label), trim(p.0), trim(p.1));
            } else {
                let _ = write!(
                    s,
                    r#"<rect x="{:.1}" y="{:.1}" width="7" height="7" fill="{c}"><title>{}: k = {}, {}</title></rect>"#,
                    x(p.0) - 3.5,
                    y(p.1) - 3.5,
                    esc(&se.label),
                    trim(p.0),
                    trim(p.1)
                );
            }
        }
        let lx = left + 8.0 + i as f64 * 150.0;
        let _ = write!(
            s,
            r##"<line x1="{lx}" x2="{}" y1="{}" y2="{}" stroke="{c}" stroke-width="2"{dash}/><text x="{}" y="{}" font-size="10" fill="#222">{}</text>"##,
            lx + 18.0,
            h - 10.0,
            h - 10.0,
            lx + 22.0,
            h - 6.0,
            esc(&se.label)
        );
    }
    s.push_str("</svg>");
    s
}

/// A box of the participant flow: its label and how many participants it holds.
pub struct FlowBox {
    pub label: String,
    pub n: usize,
    /// A box beside the main column: those who left it at this point.
    pub aside: bool,
}

/// The participant flow as a CONSORT-style diagram: the main column of boxes top to bottom
/// with arrows, and those who left (screened out, dropped out, excluded) in boxes to the
/// right of the step they left at.
pub fn flow(title: &str, boxes: &[FlowBox]) -> String {
    let (w, bw, aw, bh, gap, top) = (620.0, 300.0, 280.0, 34.0, 14.0, 30.0);
    let main_rows = boxes.iter().filter(|b| !b.aside).count();
    let asides = boxes.iter().filter(|b| b.aside).count();
    let h = top + (main_rows + asides) as f64 * (bh + gap) + 8.0;
    let mut s = String::new();
    let _ = write!(s, r#"<svg class="chart flow" viewBox="0 0 {w} {h:.0}" role="img" aria-label="{}"><title>{}</title>"#, esc(title), esc(title));
    let _ = write!(s, r##"<text x="{}" y="16" text-anchor="middle" font-size="13" font-weight="600" fill="#222">{}</text>"##, w / 2.0, esc(title));
    let mut y = top;
    let mut last_main: Option<f64> = None;
    for b in boxes {
        let text = format!("{}: {}", b.label, b.n);
        if b.aside {
            let x = 8.0 + bw + 24.0;
            let _ = write!(s, r##"<rect x="{x}" y="{y:.1}" width="{aw}" height="{bh}" rx="4" fill="#fff4e5" stroke="#E69F00"/>"##);
            let _ = write!(s, r##"<text x="{:.1}" y="{:.1}" font-size="10" fill="#222" text-anchor="middle">{}</text>"##, x + aw / 2.0, y + bh / 2.0 + 3.5, esc(&text));
            if let Some(my) = last_main {
                let _ =
                    write!(s, r##"<path d="M{:.1} {:.1} H{:.1} V{:.1} H{x:.1}" fill="none" stroke="#999"/>"##, 8.0 + bw / 2.0, my + bh + gap / 2.0, 8.0 + bw + 12.0, y + bh / 2.0);
            }
        } else {
            let x = 8.0;
            if let Some(my) = last_main {
                let _ = write!(s, r##"<line x1="{:.1}" x2="{:.1}" y1="{:.1}" y2="{:.1}" stroke="#999"/>"##, x + bw / 2.0, x + bw / 2.0, my + bh, y);
            }
            let _ = write!(s, r##"<rect x="{x}" y="{y:.1}" width="{bw}" height="{bh}" rx="4" fill="#e8f1f8" stroke="#0072B2"/>"##);
            let _ = write!(s, r##"<text x="{:.1}" y="{:.1}" font-size="11" fill="#222" text-anchor="middle">{}</text>"##, x + bw / 2.0, y + bh / 2.0 + 4.0, esc(&text));
            last_main = Some(y);
        }
        y += bh + gap;
    }
    s.push_str("</svg>");
    s
}

/// A scatter plot of residuals against fitted values with the zero line: the y range is
/// symmetric about 0 so that a skew or a funnel shows as such; a point per observation,
/// half transparent, as a ceiling stacks many on one line.
pub fn residuals(title: &str, x_label: &str, y_label: &str, points: &[(f64, f64)]) -> String {
    let (w, h, left, bottom, top, right) = (420.0, 260.0, 52.0, 44.0, 28.0, 12.0);
    let plot_h = h - bottom - top;
    let plot_w = w - left - right;
    let finite: Vec<(f64, f64)> = points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
    let (mut x0, mut x1) = finite.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.0), hi.max(p.0)));
    if !(x0.is_finite() && x1 > x0) {
        (x0, x1) = if x0.is_finite() { (x0 - 0.5, x0 + 0.5) } else { (0.0, 1.0) };
    }
    let pad = (x1 - x0) * 0.04;
    let (x0, x1) = (x0 - pad, x1 + pad);
    let reach = finite.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
    let y1 = if reach > 0.0 { reach * 1.1 } else { 1.0 };
    let x = |v: f64| left + plot_w * (v - x0) / (x1 - x0);
    let y = |v: f64| top + plot_h * (1.0 - (v + y1) / (2.0 * y1));
    let mut s = String::new();
    let _ = write!(s, r#"<svg class="chart residuals" viewBox="0 0 {w} {h}" role="img" aria-label="{}"><title>{}</title>"#, esc(title), esc(title));
    let _ = write!(s, r##"<text x="{}" y="16" text-anchor="middle" font-size="13" font-weight="600" fill="#222">{}</text>"##, w / 2.0, esc(title));
    for i in 0..=4 {
        let v = -y1 + 2.0 * y1 * i as f64 / 4.0;
        let _ = write!(
            s,
            r##"<line x1="{left}" x2="{}" y1="{:.1}" y2="{:.1}" stroke="#eee"/><text x="{}" y="{:.1}" text-anchor="end" font-size="10" fill="#555">{}</text>"##,
            w - right,
            y(v),
            y(v),
            left - 4.0,
            y(v) + 3.0,
            tick(v, y1)
        );
    }
    for i in 0..=4 {
        let v = x0 + (x1 - x0) * i as f64 / 4.0;
        let _ = write!(s, r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="10" fill="#555">{}</text>"##, x(v), top + plot_h + 14.0, tick(v, x1 - x0));
    }
    let _ = write!(s, r##"<line class="zero" x1="{left}" x2="{}" y1="{:.1}" y2="{:.1}" stroke="#222" stroke-dasharray="4 3"/>"##, w - right, y(0.0), y(0.0));
    let _ = write!(s, r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="10" fill="#555">{}</text>"##, left + plot_w / 2.0, top + plot_h + 30.0, esc(x_label));
    let _ = write!(
        s,
        r##"<text x="12" y="{}" font-size="10" fill="#555" transform="rotate(-90 12 {})" text-anchor="middle">{}</text>"##,
        top + plot_h / 2.0,
        top + plot_h / 2.0,
        esc(y_label)
    );
    for &(px, py) in &finite {
        let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{}" fill-opacity="0.45"/>"#, x(px), y(py), PALETTE[0]);
    }
    if finite.is_empty() {
        let _ = write!(s, r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="10" fill="#777">no data</text>"##, left + plot_w / 2.0, top + plot_h / 2.0 - 6.0);
    }
    s.push_str("</svg>");
    s
}

/// A tick label with as many decimals as a range of `span` needs.
fn tick(v: f64, span: f64) -> String {
    let digits = if span >= 4.0 { 0 } else { (1.0 - span.log10().floor()).clamp(1.0, 6.0) as usize };
    let t = format!("{v:.digits$}");
    if t.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') { format!("{:.digits$}", 0.0) } else { t }
}

fn trim(v: f64) -> String {
    let r = (v * 100.0).round() / 100.0;
    if r.fract() == 0.0 { format!("{}", r as i64) } else { format!("{r}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_residual_figure_has_a_point_per_observation_a_zero_line_and_labelled_axes() {
        let svg = residuals("Residuals", "fitted performance ratio", "residual", &[(0.8, 0.05), (0.9, -0.1), (1.0, 0.0), (f64::NAN, 0.0)]);
        assert_eq!(svg.matches("<circle").count(), 3, "{svg}");
        assert!(svg.contains(r#"class="zero""#) && svg.contains(">fitted performance ratio</text>") && svg.contains(">residual</text>"), "{svg}");
        // The zero line is in the middle of the plot: the y range is symmetric.
        assert!(svg.contains(r#"y1="122.0" y2="122.0""#), "{svg}");
        assert!(residuals("Residuals", "x", "y", &[]).contains("no data"));
        assert_eq!((tick(0.25, 0.5), tick(-0.0000001, 0.2), tick(1.234, 0.05)), ("0.25".to_string(), "0.00".to_string(), "1.234".to_string()));
    }
}
