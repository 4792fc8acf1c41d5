//! SVG line charts (hand-written SVG, no dependency): the pieces every chart of the workspace
//! is drawn with (`Plot`: a plot area on linear or logarithmic axes, its frame, grid lines and
//! tick labels, lines, markers and a legend; escaped text), the panels of the training curves
//! and the curves themselves. The KOMP scaling figure ([`crate::perf`]) uses the same pieces.

use std::fmt::Write;

use knaf::{EpisodeRecord, TestRecord};
/// One series of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    /// The points, in drawing order.
    pub points: Vec<(f64, f64)>,
    /// An SVG colour.
    pub color: &'a str,
    /// Line width in pixels.
    pub width: f64,
    /// Line opacity in [0, 1].
    pub opacity: f64,
}

/// One panel: a title, axis labels and series.
#[derive(Debug, Clone)]
pub struct Panel<'a> {
    /// The title above the panel.
    pub title: &'a str,
    /// The label of the x axis.
    pub x_label: &'a str,
    /// The series drawn.
    pub series: Vec<Series<'a>>,
    /// A logarithmic y axis.
    pub log_y: bool,
}

/// Panels stacked side by side in one SVG.
pub fn panels_svg(panels: &[Panel<'_>]) -> String {
    let (w, h) = (420.0, 300.0);
    let total_w = w * panels.len() as f64;
    let mut s = String::new();
    open_svg(&mut s, total_w, h, 11.0);
    for (i, p) in panels.iter().enumerate() {
        let ox = i as f64 * w;
        draw_panel(&mut s, p, ox, w, h);
    }
    close_svg(&mut s);
    s
}

/// Starts an SVG of `width` x `height` pixels on a white background; [`close_svg`] ends it.
pub(crate) fn open_svg(s: &mut String, width: f64, height: f64, font_size: f64) {
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="{font_size}">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
}

/// Ends an SVG that [`open_svg`] started.
pub(crate) fn close_svg(s: &mut String) {
    s.push_str("</svg>\n");
}

/// `text` with `&`, `<` and `>` escaped, for SVG text content and attribute values.
pub(crate) fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A text element at (`x`, `y`); `attrs` (each with a leading space) are written as they are,
/// `content` escaped.
pub(crate) fn text(s: &mut String, x: f64, y: f64, attrs: &str, content: &str) {
    let _ = writeln!(
        s,
        r#"<text x="{x}" y="{y}"{attrs}>{}</text>"#,
        escape(content)
    );
}

/// One axis of a plot area: the span it shows, in data units or, on a logarithmic axis, in
/// decades (log10 of data units).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Axis {
    /// The span's low end (at the left or bottom).
    pub lo: f64,
    /// The span's high end.
    pub hi: f64,
    /// Logarithmic: `lo` and `hi` are decades.
    pub log: bool,
}

impl Axis {
    /// A data value in the axis' units: log10 of it (of at least 1e-12) on a logarithmic axis.
    pub(crate) fn unit(self, v: f64) -> f64 {
        if self.log { v.max(1e-12).log10() } else { v }
    }

    /// Where a data value falls along the axis: 0 at `lo`, 1 at `hi`.
    fn fraction(self, v: f64) -> f64 {
        (self.unit(v) - self.lo) / (self.hi - self.lo)
    }
}

/// The values `m 10^d` for every mantissa `m` and decade `d` that fall within a logarithmic
/// axis' span (to 1e-9 of a decade), in increasing order for increasing mantissas.
pub(crate) fn decade_ticks(axis: Axis, mantissas: &[f64]) -> Vec<f64> {
    let mut out = Vec::new();
    for d in (axis.lo.floor() as i32)..=(axis.hi.ceil() as i32) {
        for m in mantissas {
            let v = m * 10f64.powi(d);
            if (axis.lo - 1e-9..=axis.hi + 1e-9).contains(&v.log10()) {
                out.push(v);
            }
        }
    }
    out
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stroke<'a> {
    /// An SVG colour.
    pub color: &'a str,
    /// Width in pixels.
    pub width: f64,
    /// Opacity in [0, 1].
    pub opacity: f64,
    /// Dashed (6 pixels on, 4 off) rather than solid.
    pub dashed: bool,
}

impl Stroke<'_> {
    /// The stroke's attributes, each with a leading space.
    fn attrs(&self) -> String {
        format!(
            r#" stroke="{}" stroke-width="{}" stroke-opacity="{}"{}"#,
            self.color,
            self.width,
            self.opacity,
            if self.dashed {
                r#" stroke-dasharray="6 4""#
            } else {
                ""
            }
        )
    }
}

/// A plot area in a picture and the map from data to its pixels (y grows upwards).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Plot {
    /// The area's left edge in pixels.
    pub left: f64,
    /// Its top edge.
    pub top: f64,
    /// Its width in pixels.
    pub width: f64,
    /// Its height in pixels.
    pub height: f64,
    /// The horizontal axis.
    pub x: Axis,
    /// The vertical axis.
    pub y: Axis,
}

impl Plot {
    /// The pixel column of data value `x`.
    pub(crate) fn px(&self, x: f64) -> f64 {
        self.left + self.x.fraction(x) * self.width
    }

    /// The pixel row of data value `y`.
    pub(crate) fn py(&self, y: f64) -> f64 {
        self.top + self.height - self.y.fraction(y) * self.height
    }

    /// The frame around the area.
    pub(crate) fn frame(&self, s: &mut String, stroke: &str) {
        let _ = writeln!(
            s,
            r#"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="{stroke}"/>"#,
            self.left, self.top, self.width, self.height
        );
    }

    /// A vertical grid line at data value `x` and its label `gap` pixels below the area.
    pub(crate) fn x_grid(&self, s: &mut String, x: f64, label: &str, stroke: &str, gap: f64) {
        let (x, bottom) = (self.px(x), self.top + self.height);
        let _ = writeln!(
            s,
            r#"<line x1="{x}" y1="{}" x2="{x}" y2="{bottom}" stroke="{stroke}"/><text x="{x}" y="{}" text-anchor="middle">{}</text>"#,
            self.top,
            bottom + gap,
            escape(label)
        );
    }

    /// A horizontal grid line at data value `y` and its label `gap` pixels left of the area.
    pub(crate) fn y_grid(&self, s: &mut String, y: f64, label: &str, stroke: &str, gap: f64) {
        let y = self.py(y);
        let _ = writeln!(
            s,
            r#"<line x1="{}" y1="{y}" x2="{}" y2="{y}" stroke="{stroke}"/><text x="{}" y="{}" text-anchor="end">{}</text>"#,
            self.left,
            self.left + self.width,
            self.left - gap,
            y + 4.0,
            escape(label)
        );
    }

    /// A line through the finite points, in their order.
    pub(crate) fn line(&self, s: &mut String, points: &[(f64, f64)], stroke: &Stroke<'_>) {
        let mut d = String::new();
        for (k, &(x, y)) in points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .enumerate()
        {
            let _ = write!(
                d,
                "{}{:.1},{:.1} ",
                if k == 0 { "M" } else { "L" },
                self.px(x),
                self.py(y)
            );
        }
        let _ = writeln!(s, r#"<path d="{d}" fill="none"{}/>"#, stroke.attrs());
    }

    /// A dot of `radius` pixels at each finite point.
    pub(crate) fn markers(&self, s: &mut String, points: &[(f64, f64)], radius: f64, color: &str) {
        for &(x, y) in points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
        {
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="{radius}" fill="{color}"/>"#,
                self.px(x),
                self.py(y)
            );
        }
    }

    /// A legend in the area's upper left corner: for each entry a short stretch of its line and
    /// its label, one entry under the other.
    pub(crate) fn legend(&self, s: &mut String, entries: &[(&str, Stroke<'_>)]) {
        for (k, (label, stroke)) in entries.iter().enumerate() {
            let (x, y) = (self.left + 10.0, self.top + 16.0 + 18.0 * k as f64);
            let _ = writeln!(
                s,
                r#"<line x1="{x}" y1="{y}" x2="{}" y2="{y}" fill="none"{}/>"#,
                x + 26.0,
                stroke.attrs()
            );
            text(s, x + 32.0, y + 4.0, "", label);
        }
    }
}

fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return vec![lo];
    }
    let raw = (hi - lo) / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * step {
        out.push(t);
        t += step;
    }
    out
}

fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a < 1e-12 {
        return "0".into();
    }
    if a >= 1e4 {
        format!("{:.0}K", v / 1e3)
    } else if a >= 10.0 || v == 0.0 {
        format!("{v:.0}")
    } else if a >= 0.1 {
        format!("{v:.1}")
    } else {
        format!("{v:.0e}")
    }
}

fn draw_panel(s: &mut String, p: &Panel<'_>, ox: f64, w: f64, h: f64) {
    let (ml, mr, mt, mb) = (55.0, 15.0, 25.0, 35.0);
    let (pw, ph) = (w - ml - mr, h - mt - mb);
    let y_axis = Axis {
        lo: 0.0,
        hi: 1.0,
        log: p.log_y,
    };
    let pts = p
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y_axis.unit(y));
        y1 = y1.max(y_axis.unit(y));
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    let plot = Plot {
        left: ox + ml,
        top: mt,
        width: pw,
        height: ph,
        x: Axis {
            lo: x0,
            hi: x1,
            log: false,
        },
        y: Axis {
            lo: y0 - pad,
            hi: y1 + pad,
            ..y_axis
        },
    };
    let middle = plot.left + pw / 2.0;
    text(
        s,
        middle,
        16.0,
        r#" text-anchor="middle" font-size="13""#,
        p.title,
    );
    plot.frame(s, "#444");
    for t in nice_ticks(x0, x1, 5) {
        plot.x_grid(s, t, &fmt_tick(t), "#ddd", 14.0);
    }
    for t in nice_ticks(plot.y.lo, plot.y.hi, 5) {
        let yv = if p.log_y { 10f64.powf(t) } else { t };
        plot.y_grid(s, yv, &fmt_tick(yv), "#ddd", 4.0);
    }
    text(s, middle, h - 5.0, r#" text-anchor="middle""#, p.x_label);
    for ser in &p.series {
        let stroke = Stroke {
            color: ser.color,
            width: ser.width,
            opacity: ser.opacity,
            dashed: false,
        };
        plot.line(s, &ser.points, &stroke);
    }
}

const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// Reward, Bellman error and model order against steps, one line per run (and their mean when
/// there are several), as one SVG of three panels.
pub fn curves_svg(title: &str, runs: &[(&[EpisodeRecord], &[TestRecord])]) -> String {
    let many = runs.len() > 1;
    let metrics: [fn(&EpisodeRecord) -> f64; 3] =
        [|e| e.reward, |e| e.bellman_error, |e| e.model_order as f64];
    let mut series: [Vec<Series<'_>>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for (i, (eps, _)) in runs.iter().enumerate() {
        let color = if many {
            "#888"
        } else {
            PALETTE[i % PALETTE.len()]
        };
        let (width, opacity) = if many { (1.0, 0.5) } else { (1.5, 1.0) };
        for (out, f) in series.iter_mut().zip(metrics) {
            out.push(Series {
                points: eps.iter().map(|e| (e.step as f64, f(e))).collect(),
                color,
                width,
                opacity,
            });
        }
    }
    if many {
        // Means on a common grid of steps (last value of each run at or before the grid point).
        let max_step = runs
            .iter()
            .filter_map(|(e, _)| e.last().map(|r| r.step))
            .max()
            .unwrap_or(1);
        let grid: Vec<u64> = (1..=100).map(|k| max_step * k / 100).collect();
        let mean_of = |f: fn(&EpisodeRecord) -> f64| -> Vec<(f64, f64)> {
            grid.iter()
                .filter_map(|&g| {
                    let vals: Vec<f64> = runs
                        .iter()
                        .filter_map(|(e, _)| e.iter().rev().find(|r| r.step <= g).map(f))
                        .collect();
                    (!vals.is_empty())
                        .then(|| (g as f64, vals.iter().sum::<f64>() / vals.len() as f64))
                })
                .collect()
        };
        for (out, f) in series.iter_mut().zip(metrics) {
            out.push(Series {
                points: mean_of(f),
                color: "black",
                width: 2.5,
                opacity: 1.0,
            });
        }
    }
    let t1 = format!("{title}: episode reward");
    let [rew, bel, ord] = series;
    panels_svg(&[
        Panel {
            title: &t1,
            x_label: "training steps",
            series: rew,
            log_y: false,
        },
        Panel {
            title: "Bellman error (windowed)",
            x_label: "training steps",
            series: bel,
            log_y: true,
        },
        Panel {
            title: "model order",
            x_label: "training steps",
            series: ord,
            log_y: false,
        },
    ])
}

#[cfg(test)]
mod tests {
    use knaf::EpisodeRecord;

    use super::curves_svg;

    /// FNV-1a 64 of a text, to pin a picture's bytes.
    fn fnv(s: &str) -> u64 {
        s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
    }

    fn episodes(scale: f64) -> Vec<EpisodeRecord> {
        (1..=4)
            .map(|k| EpisodeRecord {
                step: 700 * k,
                episode: k - 1,
                reward: scale * (k as f64).sqrt() - 2.0,
                length: 700,
                bellman_error: 0.3 / (scale * k as f64),
                model_order: 40 * k as usize + 3,
                density_order: 10,
                interventions: 0,
            })
            .collect()
    }

    /// The bytes of Fig. 3 and the per-run curves, one run and several (with their mean), as
    /// the hand-written drawing made them before it shared its pieces with the perf figure.
    #[test]
    fn curves_keep_their_bytes() {
        let (a, b) = (episodes(1.0), episodes(2.5));
        let one = curves_svg("maze", &[(&a, &[])]);
        let two = curves_svg("Round, 2 seeds", &[(&a, &[]), (&b, &[])]);
        assert_eq!(
            (fnv(&one), one.len()),
            (0xea89_5347_adc9_0170, 4163),
            "{one}"
        );
        assert_eq!(
            (fnv(&two), two.len()),
            (0x141d_5932_addc_fa0d, 8065),
            "{two}"
        );
    }
}
