//! The KOMP scaling figure of docs/PERFORMANCE.md: time per step against model order on log
//! axes, drawn from criterion's saved estimates.
//!
//! [`read_estimates`] reads every `<criterion>/**/new/benchmark.json` (the id and throughput of
//! a bench) with its `estimates.json` (the median); [`scaling_figure`] keeps the series below,
//! fits the exponent of `append_and_prune` (least squares of log time on log order,
//! [`fit_log_log`]) and draws the SVG with [`crate::plot`]'s pieces:
//! - `append_and_prune/n=N/d=5/m=3` (benches/benches/rkhs.rs): one POLK step at order N;
//! - `knaf_step/nosim/order=N` and `knaf_step/maze/order=N/beams=5` (benches/benches/knaf.rs);
//! - the floors: `floor/triangle_pass/n=N` (one read of the triangle of V),
//!   `floor/triangle_rw_pass/n=N` (one read-modify-write pass), and the FMA floor N^2 / peak
//!   with the peak of `floor/fma_peak/f64x8` (or `f64x4`): u = V k needs N^2 fused
//!   multiply-adds.

use std::collections::BTreeMap;
use std::path::Path;

use crate::plot::{Axis, Plot, Stroke, close_svg, decade_ticks, open_svg, text};
use crate::{Error, Result};

/// One bench: its median time per iteration and its throughput.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// criterion's median time per iteration, in nanoseconds.
    pub median_ns: f64,
    /// Elements per iteration, if the bench declares a throughput in elements.
    pub elements: Option<f64>,
}

/// A series of the figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The legend's text.
    pub label: String,
    /// An SVG colour.
    pub colour: &'static str,
    /// A floor (dashed) rather than a measured step (solid).
    pub dashed: bool,
    /// (model order, seconds per step), by increasing order.
    pub points: Vec<(f64, f64)>,
}

/// `append_and_prune`'s power law, time = `intercept.exp()` s * N^`slope`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The exponent.
    pub slope: f64,
    /// ln of the time at N = 1, in seconds.
    pub intercept: f64,
}

/// The figure: the picture, its series and the fit.
#[derive(Debug, Clone)]
pub struct Figure {
    /// The SVG text.
    pub svg: String,
    /// The series drawn, the first `append_and_prune`'s.
    pub series: Vec<Series>,
    /// One line per series: its label and each point's order and time.
    pub lines: Vec<String>,
    /// `append_and_prune`'s fit.
    pub fit: Fit,
}

impl Figure {
    /// The fit as one line: `append_and_prune: time ~ 3.000e-9 s * N^1.950`.
    pub fn fit_line(&self) -> String {
        format!(
            "append_and_prune: time ~ {:.3e} s * N^{:.3}",
            self.fit.intercept.exp(),
            self.fit.slope
        )
    }
}

/// The figure from the estimates under `criterion_dir`. `at` maps a bench id to the model
/// order it actually ran at (the benches print it; a budget holds the order only near its
/// nominal value), in place of the order in its id. `note` goes under the title (the machine,
/// the load).
///
/// # Errors
/// [`Error::Io`] or [`Error::BadFile`] naming a file or directory that cannot be read;
/// [`Error::Missing`] when `criterion_dir` holds no estimates or `append_and_prune` at fewer
/// than two orders.
pub fn scaling_figure(
    criterion_dir: &Path,
    at: &BTreeMap<String, f64>,
    note: &str,
) -> Result<Figure> {
    let estimates = read_estimates(criterion_dir)?;
    if estimates.is_empty() {
        return Err(Error::Missing {
            path: criterion_dir.to_path_buf(),
            problem: "no criterion estimates here (run the rkhs and knaf benches first)".into(),
        });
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
        return Err(Error::Missing {
            path: criterion_dir.to_path_buf(),
            problem: format!(
                "need append_and_prune at two orders or more, found {}",
                step.len()
            ),
        });
    }
    let (slope, intercept) = fit_log_log(&step);
    let mut series = vec![Series {
        label: format!("append_and_prune (POLK step), fit ~ N^{slope:.2}"),
        colour: "#1f77b4",
        dashed: false,
        points: step.clone(),
    }];
    for (prefix, suffix, label, colour, dashed) in [
        (
            "knaf_step/nosim/order=",
            "",
            "KNAF step, no simulator",
            "#d62728",
            false,
        ),
        (
            "knaf_step/maze/order=",
            "/beams=5",
            "KNAF step, Maze simulator",
            "#ff7f0e",
            false,
        ),
        (
            "floor/triangle_pass/n=",
            "",
            "floor: one read of the triangle",
            "#2ca02c",
            true,
        ),
        (
            "floor/triangle_rw_pass/n=",
            "",
            "floor: one read-modify-write pass",
            "#9467bd",
            true,
        ),
    ] {
        let points = by_order(prefix, suffix);
        if !points.is_empty() {
            series.push(Series {
                label: label.into(),
                colour,
                dashed,
                points,
            });
        }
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
    let lines = series
        .iter()
        .map(|s| {
            let pts: Vec<String> = s
                .points
                .iter()
                .map(|(n, t)| format!("{n:.0}: {}", human(*t)))
                .collect();
            format!("{}: {}", s.label, pts.join(", "))
        })
        .collect();
    Ok(Figure {
        svg: draw(&series, note),
        series,
        lines,
        fit: Fit { slope, intercept },
    })
}

/// Every bench under `dir`: full id -> estimate. A bench missing either file (one that never
/// finished) is left out.
///
/// # Errors
/// [`Error::Io`] naming a directory or file that cannot be read, [`Error::BadFile`] naming a
/// file that is not JSON or lacks `full_id` (`benchmark.json`) or `median.point_estimate`
/// (`estimates.json`).
pub fn read_estimates(dir: &Path) -> Result<BTreeMap<String, Estimate>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let io = |source| Error::Io {
            path: d.clone(),
            source,
        };
        for entry in std::fs::read_dir(&d).map_err(io)? {
            let path = entry.map_err(io)?.path();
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
/// median. `None` when either file is missing.
fn read_bench(dir: &Path) -> Result<Option<(String, Estimate)>> {
    let (bench, est) = (dir.join("benchmark.json"), dir.join("estimates.json"));
    if !bench.exists() || !est.exists() {
        return Ok(None);
    }
    let parse = |p: &Path| -> Result<serde_json::Value> {
        let text = std::fs::read_to_string(p).map_err(Error::io(p))?;
        serde_json::from_str(&text).map_err(|e| Error::BadFile {
            path: p.to_path_buf(),
            message: format!("not JSON: {e}"),
        })
    };
    let missing = |p: &Path, field: &str| Error::BadFile {
        path: p.to_path_buf(),
        message: format!("no {field}"),
    };
    let (b, e) = (parse(&bench)?, parse(&est)?);
    let id = b["full_id"]
        .as_str()
        .ok_or_else(|| missing(&bench, "string field full_id"))?
        .to_string();
    let median_ns = e["median"]["point_estimate"]
        .as_f64()
        .ok_or_else(|| missing(&est, "number median.point_estimate"))?;
    let elements = b["throughput"]["Elements"].as_f64();
    Ok(Some((
        id,
        Estimate {
            median_ns,
            elements,
        },
    )))
}

/// Least squares of ln t on ln n over (n, t) points: (slope, intercept).
pub fn fit_log_log(points: &[(f64, f64)]) -> (f64, f64) {
    let k = points.len() as f64;
    let (xs, ys): (Vec<f64>, Vec<f64>) = points.iter().map(|(n, t)| (n.ln(), t.ln())).unzip();
    let (mx, my) = (xs.iter().sum::<f64>() / k, ys.iter().sum::<f64>() / k);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    let slope = sxy / sxx;
    (slope, my - slope * mx)
}

/// A time in seconds as ns, us, ms or s.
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

/// Log-log axes over the decades the points span (the orders a little beyond), grid lines at
/// 1, 2 and 5 of each decade of orders and at each decade of time, one line per series with
/// markers when it has fewer than 10 points, the legend in the upper left.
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
    let plot = Plot {
        left: L,
        top: T,
        width: W - L - R,
        height: H - T - B,
        x: Axis {
            lo: (x0 * 0.8).log10(),
            hi: (x1 * 1.25).log10(),
            log: true,
        },
        y: Axis {
            lo: y0.log10().floor(),
            hi: y1.log10().ceil(),
            log: true,
        },
    };
    let mut s = String::new();
    open_svg(&mut s, W, H, 12.0);
    let title = "KOMP step: time per step against model order";
    text(
        &mut s,
        W / 2.0,
        22.0,
        r#" text-anchor="middle" font-size="15""#,
        title,
    );
    text(
        &mut s,
        W / 2.0,
        40.0,
        r##" text-anchor="middle" fill="#555""##,
        note,
    );
    for x in decade_ticks(plot.x, &[1.0, 2.0, 5.0]) {
        plot.x_grid(&mut s, x, &x.to_string(), "#ddd", 16.0);
    }
    for y in decade_ticks(plot.y, &[1.0]) {
        plot.y_grid(&mut s, y, &human(y), "#ccc", 6.0);
    }
    plot.frame(&mut s, "#333");
    let (mid_x, mid_y) = (L + plot.width / 2.0, T + plot.height / 2.0);
    let x_label = "model order N (atoms)";
    text(&mut s, mid_x, H - 18.0, r#" text-anchor="middle""#, x_label);
    let rotate = format!(r#" text-anchor="middle" transform="rotate(-90 18 {mid_y})""#);
    text(&mut s, 18.0, mid_y, &rotate, "time per step");
    let stroke = |ser: &Series| Stroke {
        color: ser.colour,
        width: 2.0,
        opacity: 1.0,
        dashed: ser.dashed,
    };
    for ser in series {
        plot.line(&mut s, &ser.points, &stroke(ser));
        if ser.points.len() < 10 {
            plot.markers(&mut s, &ser.points, 3.5, ser.colour);
        }
    }
    let legend: Vec<(&str, Stroke<'_>)> = series
        .iter()
        .map(|ser| (ser.label.as_str(), stroke(ser)))
        .collect();
    plot.legend(&mut s, &legend);
    close_svg(&mut s);
    s
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::{Path, PathBuf};

    use super::{fit_log_log, read_estimates, scaling_figure};
    use crate::Error;

    /// A scratch directory removed when dropped.
    struct Scratch(PathBuf);

    impl Scratch {
        fn new(name: &str) -> Self {
            let d = std::env::temp_dir().join(format!("lab-perf-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            std::fs::create_dir_all(&d).unwrap();
            Scratch(d)
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// One bench as criterion 0.8 writes it, under `dir/sub/new/`; no `estimates.json` without
    /// a median (a bench that never finished).
    /// A criterion directory for bench `id`: criterion names it by the group and the rest of
    /// the id with its slashes as underscores (`a/b/c` in `a/b_c`).
    fn bench(dir: &Path, id: &str, median: Option<f64>) {
        let sub = match id.split_once('/') {
            Some((group, rest)) => format!("{group}/{}", rest.replace('/', "_")),
            None => id.to_string(),
        };
        let d = dir.join(sub).join("new");
        std::fs::create_dir_all(&d).unwrap();
        let json = format!(r#"{{"full_id":"{id}","throughput":{{"Elements":96}}}}"#);
        std::fs::write(d.join("benchmark.json"), json).unwrap();
        if let Some(m) = median {
            let est = format!(r#"{{"median":{{"point_estimate":{m}}}}}"#);
            std::fs::write(d.join("estimates.json"), est).unwrap();
        }
    }

    /// Ids and medians come back, and a bench without estimates is skipped.
    #[test]
    fn estimates_are_read_from_a_criterion_directory() {
        let dir = Scratch::new("read");
        let d = &dir.0;
        bench(d, "append_and_prune/n=250/d=5/m=3", Some(8000.0));
        bench(d, "floor/fma_peak/f64x8", Some(10.0));
        bench(d, "floor/unfinished", None);
        let e = read_estimates(d).unwrap();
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

    /// Two `append_and_prune` benches: the lines xtask prints, the fit, and a picture with one
    /// solid line through both points (one at the order `at` gives), markers, a legend entry,
    /// the note escaped, and the axes' ticks: orders at 1, 2 and 5 per decade within 200 ..
    /// 5000 (0.8 times the lowest order to 1.25 times the highest), times at each decade.
    #[test]
    fn the_figure_of_two_benches() {
        let dir = Scratch::new("figure");
        let d = &dir.0;
        bench(d, "append_and_prune/n=250/d=5/m=3", Some(20_000.0));
        bench(d, "append_and_prune/n=1000/d=5/m=3", Some(1_280_000.0));
        let at = BTreeMap::from([("append_and_prune/n=1000/d=5/m=3".to_string(), 4000.0)]);
        let f = scaling_figure(d, &at, "a <fake> machine & load").unwrap();
        assert_eq!(
            f.lines,
            ["append_and_prune (POLK step), fit ~ N^1.50: 250: 20.0 us, 4000: 1.28 ms"]
        );
        assert_eq!(
            f.fit_line(),
            "append_and_prune: time ~ 5.060e-9 s * N^1.500"
        );
        let svg = &f.svg;
        assert!(
            svg.starts_with("<svg ") && svg.ends_with("</svg>\n"),
            "{svg}"
        );
        assert!(
            svg.contains(">a &lt;fake&gt; machine &amp; load</text>"),
            "{svg}"
        );
        assert!(svg.contains(">append_and_prune (POLK step), fit ~ N^1.50</text>"));
        let count = |what: &str| svg.matches(what).count();
        assert_eq!(count("<path "), 1, "{svg}");
        assert_eq!(count(r##"<circle "##), 2);
        assert_eq!(count("stroke-dasharray"), 0);
        let x_ticks = ["200", "500", "1000", "2000", "5000"];
        for t in x_ticks {
            assert!(
                svg.contains(&format!(r#"text-anchor="middle">{t}</text>"#)),
                "{t}"
            );
        }
        let y_ticks = ["10.0 us", "100.0 us", "1.00 ms", "10.00 ms"];
        for t in y_ticks {
            assert!(
                svg.contains(&format!(r#"text-anchor="end">{t}</text>"#)),
                "{t}"
            );
        }
        assert_eq!(count("<line "), x_ticks.len() + y_ticks.len() + 1);
        // Markers at the points' pixels: order 250 and 4000 on the log axis 200 .. 5000 over
        // 660 pixels from x = 80; 20 us and 1.28 ms on 10 us .. 10 ms over 400 pixels from
        // y = 60 (y grows downwards).
        let px = |n: f64| 80.0 + (n / 200.0).log10() / 25.0f64.log10() * 660.0;
        let py = |t: f64| 460.0 - (t / 1e-5).log10() / 3.0 * 400.0;
        for (n, t) in [(250.0, 2e-5), (4000.0, 1.28e-3)] {
            let c = format!(r#"<circle cx="{:.1}" cy="{:.1}""#, px(n), py(t));
            assert!(svg.contains(&c), "{c} in {svg}");
        }
    }

    /// What is missing is named with the directory.
    #[test]
    fn an_empty_or_thin_directory_is_refused() {
        let dir = Scratch::new("thin");
        let d = &dir.0;
        let e = scaling_figure(d, &BTreeMap::new(), "").unwrap_err();
        assert!(
            matches!(&e, Error::Missing { path, .. } if path == d),
            "{e}"
        );
        bench(d, "append_and_prune/n=250/d=5/m=3", Some(8000.0));
        let e = scaling_figure(d, &BTreeMap::new(), "")
            .unwrap_err()
            .to_string();
        assert!(e.contains("two orders or more, found 1"), "{e}");
        let e = scaling_figure(&d.join("none"), &BTreeMap::new(), "").unwrap_err();
        assert!(
            matches!(&e, Error::Io { path, .. } if path.ends_with("none")),
            "{e}"
        );
    }
}
