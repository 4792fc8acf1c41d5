//! `cargo xtask perf-figure`: the KOMP scaling figure of docs/PERFORMANCE.md, time per step
//! against model order on log axes, drawn from criterion's saved estimates.
//!
//! Reads every `<criterion>/**/new/benchmark.json` (the id and throughput of a bench) with its
//! `estimates.json` (the median), keeps the series below, fits the exponent of
//! `append_and_prune` (least squares of log time on log order) and writes an SVG:
//! - `append_and_prune/n=N/d=5/m=3` (benches/benches/rkhs.rs): one POLK step at order N;
//! - `knaf_step/nosim/order=N` and `knaf_step/maze/order=N/beams=5` (benches/benches/knaf.rs);
//! - the floors: `floor/triangle_pass/n=N` (one read of the triangle of V),
//!   `floor/triangle_rw_pass/n=N` (one read-modify-write pass), and the FMA floor N^2 / peak
//!   with the peak of `floor/fma_peak/f64x8` (or `f64x4`): u = V k needs N^2 fused
//!   multiply-adds.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;

/// Arguments of `cargo xtask perf-figure`.
#[derive(Debug, Args)]
pub struct PerfFigureArgs {
    /// criterion's output directory (holding `<group>/<bench>/new/estimates.json`).
    #[arg(long, default_value = "target/criterion")]
    pub criterion: PathBuf,
    /// The SVG to write.
    #[arg(long, default_value = "docs/img/komp-scaling.svg")]
    pub out: PathBuf,
    /// A line under the title (the machine, the load).
    #[arg(long, default_value = "")]
    pub note: String,
    /// `ID=ORDER`: plot bench ID at the model order it actually ran at (the benches print it;
    /// a budget holds the order only near its nominal value). Repeatable.
    #[arg(long = "at", value_name = "ID=ORDER")]
    pub at: Vec<String>,
}

/// One bench: its median time per iteration (ns) and its throughput in elements, if any.
struct Estimate {
    median_ns: f64,
    elements: Option<f64>,
}

/// A series of the figure: (order, seconds per step).
struct Series {
    label: String,
    colour: &'static str,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

pub fn perf_figure(args: PerfFigureArgs) -> Result<()> {
    let estimates = read_estimates(&args.criterion)?;
    let mut at = BTreeMap::new();
    for a in &args.at {
        let (id, order) = a
            .rsplit_once('=')
            .with_context(|| format!("--at {a:?}: expected ID=ORDER"))?;
        let order: f64 = order
            .parse()
            .with_context(|| format!("--at {a:?}: the order is not a number"))?;
        at.insert(id.to_string(), order);
    }
    if estimates.is_empty() {
        bail!(
            "no criterion estimates under {} (run the rkhs and knaf benches first)",
            args.criterion.display()
        );
    }
    let by_order = |prefix: &str, suffix: &str| -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = estimates
            .iter()
            .filter_map(|(id, e)| {
                let rest = id.strip_prefix(prefix)?.strip_suffix(suffix)?;
                let order = at.get(id).copied().or_else(|| rest.parse::<f64>().ok())?;
                Some((order, e.median_ns * 1e-9))
            })
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    };
    let step = by_order("append_and_prune/n=", "/d=5/m=3");
    if step.len() < 2 {
        bail!(
            "need append_and_prune at two orders or more in {}, found {}",
            args.criterion.display(),
            step.len()
        );
    }
    let (slope, intercept) = fit_log_log(&step);
    let mut series = vec![Series {
        label: format!("append_and_prune (POLK step), fit ~ N^{slope:.2}"),
        colour: "#1f77b4",
        dashed: false,
        points: step.clone(),
    }];
    for (prefix, suffix, label, colour) in [
        (
            "knaf_step/nosim/order=",
            "",
            "KNAF step, no simulator",
            "#d62728",
        ),
        (
            "knaf_step/maze/order=",
            "/beams=5",
            "KNAF step, Maze simulator",
            "#ff7f0e",
        ),
    ] {
        let points = by_order(prefix, suffix);
        if !points.is_empty() {
            series.push(Series {
                label: label.into(),
                colour,
                dashed: false,
                points,
            });
        }
    }
    let read = by_order("floor/triangle_pass/n=", "");
    if !read.is_empty() {
        series.push(Series {
            label: "floor: one read of the triangle".into(),
            colour: "#2ca02c",
            dashed: true,
            points: read,
        });
    }
    let rw = by_order("floor/triangle_rw_pass/n=", "");
    if !rw.is_empty() {
        series.push(Series {
            label: "floor: one read-modify-write pass".into(),
            colour: "#9467bd",
            dashed: true,
            points: rw,
        });
    }
    let peak = ["floor/fma_peak/f64x8", "floor/fma_peak/f64x4"]
        .iter()
        .find_map(|id| {
            let e = estimates.get(*id)?;
            Some((id.rsplit('/').next()?, e.elements? / (e.median_ns * 1e-9)))
        });
    if let Some((width, rate)) = peak {
        let (lo, hi) = (step[0].0, step[step.len() - 1].0);
        let points = (0..=16)
            .map(|i| {
                let n = lo * (hi / lo).powf(f64::from(i) / 16.0);
                (n, n * n / rate)
            })
            .collect();
        series.push(Series {
            label: format!(
                "floor: N^2 FMAs at the {width} peak ({:.1} G/s)",
                rate * 1e-9
            ),
            colour: "#7f7f7f",
            dashed: true,
            points,
        });
    }
    let svg = draw(&series, &args.note);
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&args.out, svg).with_context(|| format!("writing {}", args.out.display()))?;
    for s in &series {
        let pts: Vec<String> = s
            .points
            .iter()
            .map(|(n, t)| format!("{n:.0}: {}", human(*t)))
            .collect();
        println!("{}: {}", s.label, pts.join(", "));
    }
    println!(
        "append_and_prune: time ~ {:.3e} s * N^{slope:.3}; wrote {}",
        intercept.exp(),
        args.out.display()
    );
    Ok(())
}

/// Every bench under `dir`: full id -> estimate.
fn read_estimates(dir: &Path) -> Result<BTreeMap<String, Estimate>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries =
            std::fs::read_dir(&d).with_context(|| format!("reading directory {}", d.display()))?;
        for entry in entries {
            let path = entry?.path();
            if path.is_dir() {
                if path.file_name().is_some_and(|n| n == "new") {
                    if let Some((id, e)) = read_bench(&path)? {
                        out.insert(id, e);
                    }
                } else {
                    stack.push(path);
                }
            }
        }
    }
    Ok(out)
}

/// One `new/` directory: `benchmark.json`'s `full_id` and `throughput`, `estimates.json`'s
/// median. `None` when either file is missing (a bench that never finished).
fn read_bench(dir: &Path) -> Result<Option<(String, Estimate)>> {
    let (bench, est) = (dir.join("benchmark.json"), dir.join("estimates.json"));
    if !bench.exists() || !est.exists() {
        return Ok(None);
    }
    let parse = |p: &Path| -> Result<serde_json::Value> {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {} as JSON", p.display()))
    };
    let b = parse(&bench)?;
    let e = parse(&est)?;
    let id = b["full_id"]
        .as_str()
        .with_context(|| format!("{}: no string field full_id", bench.display()))?
        .to_string();
    let median_ns = e["median"]["point_estimate"]
        .as_f64()
        .with_context(|| format!("{}: no number median.point_estimate", est.display()))?;
    let elements = b["throughput"]["Elements"].as_f64();
    Ok(Some((
        id,
        Estimate {
            median_ns,
            elements,
        },
    )))
}

/// Least squares of ln t on ln n: (slope, intercept).
fn fit_log_log(points: &[(f64, f64)]) -> (f64, f64) {
    let k = points.len() as f64;
    let (xs, ys): (Vec<f64>, Vec<f64>) = points.iter().map(|(n, t)| (n.ln(), t.ln())).unzip();
    let (mx, my) = (xs.iter().sum::<f64>() / k, ys.iter().sum::<f64>() / k);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    let slope = sxy / sxx;
    (slope, my - slope * mx)
}

fn human(t: f64) -> String {
    if t < 1e-6 {
        format!("{:.0} ns", t * 1e9)
    } else if t < 1e-3 {
        format!("{:.1} us", t * 1e6)
    } else if t < 1.0 {
        format!("{:.2} ms", t * 1e3)
    } else {
        format!("{t:.2} s")
    }
}

/// The figure: log-log axes over the decades the points span, one polyline with markers per
/// series, a legend in the upper left.
fn draw(series: &[Series], note: &str) -> String {
    const W: f64 = 760.0;
    const H: f64 = 520.0;
    const L: f64 = 80.0;
    const R: f64 = 20.0;
    const T: f64 = 60.0;
    const B: f64 = 60.0;
    let all = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let (lx0, lx1) = ((x0 * 0.8).log10(), (x1 * 1.25).log10());
    let (ly0, ly1) = (y0.log10().floor(), y1.log10().ceil());
    let px = |x: f64| L + (x.log10() - lx0) / (lx1 - lx0) * (W - L - R);
    let py = |y: f64| T + (ly1 - y.log10()) / (ly1 - ly0) * (H - T - B);
    let mut s = String::new();
    let _ = write!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">
<rect width="{W}" height="{H}" fill="white"/>
<text x="{}" y="22" text-anchor="middle" font-size="15">KOMP step: time per step against model order</text>
<text x="{}" y="40" text-anchor="middle" fill="#555">{}</text>
"##,
        W / 2.0,
        W / 2.0,
        escape(note)
    );
    // Grid: decades (and 2, 5 within them) on both axes.
    for d in (lx0.floor() as i32)..=(lx1.ceil() as i32) {
        for m in [1.0, 2.0, 5.0] {
            let x = m * 10f64.powi(d);
            if x.log10() < lx0 || x.log10() > lx1 {
                continue;
            }
            let p = px(x);
            let _ = writeln!(
                s,
                r##"<line x1="{p:.1}" y1="{T}" x2="{p:.1}" y2="{}" stroke="#ddd"/><text x="{p:.1}" y="{}" text-anchor="middle">{x}</text>"##,
                H - B,
                H - B + 16.0
            );
        }
    }
    for d in (ly0 as i32)..=(ly1 as i32) {
        let y = 10f64.powi(d);
        let p = py(y);
        let _ = writeln!(
            s,
            r##"<line x1="{L}" y1="{p:.1}" x2="{}" y2="{p:.1}" stroke="#ccc"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
            W - R,
            L - 6.0,
            p + 4.0,
            human(y)
        );
    }
    let _ = writeln!(
        s,
        r##"<rect x="{L}" y="{T}" width="{}" height="{}" fill="none" stroke="#333"/>
<text x="{}" y="{}" text-anchor="middle">model order N (atoms)</text>
<text x="18" y="{}" text-anchor="middle" transform="rotate(-90 18 {})">time per step</text>"##,
        W - L - R,
        H - T - B,
        (L + W - R) / 2.0,
        H - 18.0,
        (T + H - B) / 2.0,
        (T + H - B) / 2.0
    );
    for (k, ser) in series.iter().enumerate() {
        let pts: Vec<String> = ser
            .points
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", px(x), py(y)))
            .collect();
        let dash = if ser.dashed {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2"{dash}/>"#,
            pts.join(" "),
            ser.colour
        );
        if ser.points.len() < 10 {
            for &(x, y) in &ser.points {
                let _ = writeln!(
                    s,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="3.5" fill="{}"/>"#,
                    px(x),
                    py(y),
                    ser.colour
                );
            }
        }
        let ly = T + 16.0 + 18.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{}" y1="{ly:.1}" x2="{}" y2="{ly:.1}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{:.1}">{}</text>"#,
            L + 10.0,
            L + 36.0,
            ser.colour,
            L + 42.0,
            ly + 4.0,
            escape(&ser.label)
        );
    }
    s.push_str("</svg>\n");
    s
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::{fit_log_log, read_estimates};

    /// A criterion directory as criterion 0.8 writes it: ids and medians come back, and a bench
    /// without estimates is skipped.
    #[test]
    fn estimates_are_read_from_a_criterion_directory() {
        let dir = std::env::temp_dir().join(format!("perf-figure-test-{}", std::process::id()));
        let bench = |id: &str, sub: &str, median: Option<f64>| {
            let d = dir.join(sub).join("new");
            std::fs::create_dir_all(&d).unwrap();
            let json = format!(r#"{{"full_id":"{id}","throughput":{{"Elements":96}}}}"#);
            std::fs::write(d.join("benchmark.json"), json).unwrap();
            if let Some(m) = median {
                let est = format!(r#"{{"median":{{"point_estimate":{m}}}}}"#);
                std::fs::write(d.join("estimates.json"), est).unwrap();
            }
        };
        bench(
            "append_and_prune/n=250/d=5/m=3",
            "append_and_prune/n=250_d=5_m=3",
            Some(8000.0),
        );
        bench("floor/fma_peak/f64x8", "floor/fma_peak_f64x8", Some(10.0));
        bench("floor/unfinished", "floor/unfinished", None);
        let e = read_estimates(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e["append_and_prune/n=250/d=5/m=3"].median_ns, 8000.0);
        assert_eq!(e["floor/fma_peak/f64x8"].elements, Some(96.0));
    }

    #[test]
    fn the_fit_recovers_a_power_law() {
        let pts: Vec<(f64, f64)> = [100.0, 300.0, 1000.0, 4000.0]
            .iter()
            .map(|&n: &f64| (n, 3e-9 * n.powf(1.8)))
            .collect();
        let (slope, intercept) = fit_log_log(&pts);
        assert!((slope - 1.8).abs() < 1e-9, "slope {slope}");
        assert!((intercept.exp() - 3e-9).abs() < 1e-15);
    }
}
