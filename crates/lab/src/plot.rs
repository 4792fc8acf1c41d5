//! SVG line charts (hand-written SVG, no dependency) and the training curves drawn with them.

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
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{total_w}" height="{h}" viewBox="0 0 {total_w} {h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for (i, p) in panels.iter().enumerate() {
        let ox = i as f64 * w;
        draw_panel(&mut s, p, ox, w, h);
    }
    s.push_str("</svg>\n");
    s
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
    let tr = |v: f64| if p.log_y { v.max(1e-12).log10() } else { v };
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
        y0 = y0.min(tr(y));
        y1 = y1.max(tr(y));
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
    let (y0, y1) = (y0 - pad, y1 + pad);
    let sx = |x: f64| ox + ml + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| mt + ph - (tr(y) - y0) / (y1 - y0) * ph;
    let _ = writeln!(
        s,
        r#"<text x="{}" y="16" text-anchor="middle" font-size="13">{}</text>"#,
        ox + ml + pw / 2.0,
        p.title
    );
    let _ = writeln!(
        s,
        r##"<rect x="{}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>"##,
        ox + ml
    );
    for t in nice_ticks(x0, x1, 5) {
        let x = sx(t);
        let _ = writeln!(
            s,
            r##"<line x1="{x}" y1="{}" x2="{x}" y2="{}" stroke="#ddd"/><text x="{x}" y="{}" text-anchor="middle">{}</text>"##,
            mt,
            mt + ph,
            mt + ph + 14.0,
            fmt_tick(t)
        );
    }
    for t in nice_ticks(y0, y1, 5) {
        let yv = if p.log_y { 10f64.powf(t) } else { t };
        let y = sy(yv);
        let _ = writeln!(
            s,
            r##"<line x1="{}" y1="{y}" x2="{}" y2="{y}" stroke="#ddd"/><text x="{}" y="{}" text-anchor="end">{}</text>"##,
            ox + ml,
            ox + ml + pw,
            ox + ml - 4.0,
            y + 4.0,
            fmt_tick(yv)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        ox + ml + pw / 2.0,
        h - 5.0,
        p.x_label
    );
    for ser in &p.series {
        let mut d = String::new();
        for (k, &(x, y)) in ser
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .enumerate()
        {
            let _ = write!(
                d,
                "{}{:.1},{:.1} ",
                if k == 0 { "M" } else { "L" },
                sx(x),
                sy(y)
            );
        }
        let _ = writeln!(
            s,
            r#"<path d="{d}" fill="none" stroke="{}" stroke-width="{}" stroke-opacity="{}"/>"#,
            ser.color, ser.width, ser.opacity
        );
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
        assert_eq!((fnv(&one), one.len()), (0xea89_5347_adc9_0170, 4163), "{one}");
        assert_eq!((fnv(&two), two.len()), (0x141d_5932_addc_fa0d, 8065), "{two}");
    }
}
