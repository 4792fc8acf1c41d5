//! A picture of policies' atoms: the pooled dictionary in the plane of its two principal
//! components, coloured by the policy each atom came from, with the composite's atoms circled.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use knaf::Knaf;

const COLORS: [&str; 4] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"];
const NAMES: [&str; 4] = ["1 Round", "2 Maze", "3 Circuit 2", "4 Circuit 1"];

pub fn write_atoms_svg(path: &Path, policies: &[&Knaf], composite: &Knaf) -> Result<()> {
    let d = policies[0].state_dim();
    let all: Vec<(usize, Vec<f64>)> = policies
        .iter()
        .enumerate()
        .flat_map(|(i, p)| p.expansion().iter().map(move |(a, _)| (i, a.to_vec())))
        .collect();
    let n = all.len().max(1) as f64;
    let mean: Vec<f64> = (0..d)
        .map(|j| all.iter().map(|(_, a)| a[j]).sum::<f64>() / n)
        .collect();
    let cov = faer::Mat::from_fn(d, d, |i, j| {
        all.iter()
            .map(|(_, a)| (a[i] - mean[i]) * (a[j] - mean[j]))
            .sum::<f64>()
            / n
    });
    let eig = cov
        .as_ref()
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|e| anyhow::anyhow!("eigen-decomposition failed: {e:?}"))?;
    let u = eig.U();
    // Eigenvalues come in ascending order: the last two columns are the principal axes.
    let axes: Vec<Vec<f64>> = [d - 1, d.saturating_sub(2)]
        .iter()
        .map(|&c| (0..d).map(|r| u[(r, c)]).collect())
        .collect();
    let project = |a: &[f64]| -> (f64, f64) {
        let c: Vec<f64> = a.iter().zip(&mean).map(|(x, m)| x - m).collect();
        (
            c.iter().zip(&axes[0]).map(|(x, y)| x * y).sum(),
            c.iter().zip(&axes[1]).map(|(x, y)| x * y).sum(),
        )
    };
    let pts: Vec<(usize, (f64, f64))> = all.iter().map(|(i, a)| (*i, project(a))).collect();
    let comp: Vec<(f64, f64)> = composite
        .expansion()
        .iter()
        .map(|(a, _)| project(a))
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(_, (x, y)) in &pts {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    let (w, h, m) = (820.0, 600.0, 40.0);
    let sx = |x: f64| m + (x - x0) / (x1 - x0).max(1e-9) * (w - 2.0 * m);
    let sy = |y: f64| h - m - (y - y0) / (y1 - y0).max(1e-9) * (h - 2.0 * m - 30.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#
    );
    let _ = writeln!(
        s,
        r##"<text x="{}" y="18" text-anchor="middle" font-size="14">Atoms of the four policies, first two principal components of the laser state</text><text x="{}" y="36" text-anchor="middle" fill="#555">circled: the atoms of the 1/2/3/4 composite</text>"##,
        w / 2.0,
        w / 2.0
    );
    for &(i, (x, y)) in &pts {
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{}" fill-opacity="0.7"/>"#,
            sx(x),
            sy(y),
            COLORS[i % 4]
        );
    }
    for &(x, y) in &comp {
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="5.5" fill="none" stroke="black" stroke-width="0.8"/>"#,
            sx(x),
            sy(y)
        );
    }
    for (i, name) in NAMES.iter().enumerate().take(policies.len()) {
        let y = 60.0 + 16.0 * i as f64;
        let _ = writeln!(
            s,
            r#"<circle cx="{}" cy="{y}" r="4" fill="{}"/><text x="{}" y="{}">{name} ({} atoms)</text>"#,
            w - 150.0,
            COLORS[i],
            w - 140.0,
            y + 4.0,
            policies[i].model_order()
        );
    }
    s.push_str("</svg>\n");
    sim2d::write_atomic(path, s.as_bytes())?;
    Ok(())
}
