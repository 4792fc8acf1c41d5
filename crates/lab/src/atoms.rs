//! Pictures of policies' atoms in the plane of the pooled dictionary's two principal
//! components: coloured by the policy each atom came from, with the composite's atoms circled;
//! and coloured by the blend's shares.

use std::fmt::Write as _;

use crate::error::{Error, Result};
use compose::Shares;
use knaf::Knaf;

const COLORS: [&str; 4] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"];
const NAMES: [&str; 4] = ["1 Round", "2 Maze", "3 Circuit 2", "4 Circuit 1"];

/// The pooled atoms of `policies` in the plane of their two principal components, and the
/// picture's frame.
struct Plane {
    all: Vec<(usize, Vec<f64>)>,
    mean: Vec<f64>,
    axes: [Vec<f64>; 2],
    bounds: (f64, f64, f64, f64),
}

const W: f64 = 820.0;
const H: f64 = 600.0;
const M: f64 = 40.0;

impl Plane {
    fn new(policies: &[&Knaf]) -> Result<Plane> {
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
            .map_err(|e| Error::Invalid {
                what: "atoms picture",
                message: format!("eigen-decomposition of the atoms' covariance failed: {e:?}"),
            })?;
        let u = eig.U();
        // Eigenvalues come in ascending order: the last two columns are the principal axes.
        let axis = |c: usize| (0..d).map(|r| u[(r, c)]).collect::<Vec<f64>>();
        let mut plane = Plane {
            axes: [axis(d - 1), axis(d.saturating_sub(2))],
            all,
            mean,
            bounds: (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ),
        };
        for (_, a) in &plane.all {
            let (x, y) = plane.project(a);
            let (x0, x1, y0, y1) = plane.bounds;
            plane.bounds = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        Ok(plane)
    }

    fn project(&self, a: &[f64]) -> (f64, f64) {
        let c: Vec<f64> = a.iter().zip(&self.mean).map(|(x, m)| x - m).collect();
        let dot = |axis: &[f64]| c.iter().zip(axis).map(|(x, y)| x * y).sum::<f64>();
        (dot(&self.axes[0]), dot(&self.axes[1]))
    }

    /// Picture coordinates of atom `a`.
    fn xy(&self, a: &[f64]) -> (f64, f64) {
        let (x, y) = self.project(a);
        let (x0, x1, y0, y1) = self.bounds;
        (
            M + (x - x0) / (x1 - x0).max(1e-9) * (W - 2.0 * M),
            H - M - (y - y0) / (y1 - y0).max(1e-9) * (H - 2.0 * M - 30.0),
        )
    }

    fn header(title: &str, subtitle: &str) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#
        );
        let _ = writeln!(
            s,
            r##"<text x="{}" y="18" text-anchor="middle" font-size="14">{title}</text><text x="{}" y="36" text-anchor="middle" fill="#555">{subtitle}</text>"##,
            W / 2.0,
            W / 2.0
        );
        s
    }

    fn legend(s: &mut String, policies: &[&Knaf]) {
        for (i, name) in NAMES.iter().enumerate().take(policies.len()) {
            let y = 60.0 + 16.0 * i as f64;
            let _ = writeln!(
                s,
                r#"<circle cx="{}" cy="{y}" r="4" fill="{}"/><text x="{}" y="{}">{name} ({} atoms)</text>"#,
                W - 175.0,
                COLORS[i],
                W - 165.0,
                y + 4.0,
                policies[i].model_order()
            );
        }
    }
}

/// The pooled atoms coloured by the policy they came from, the composite's atoms circled.
pub fn atoms_svg(policies: &[&Knaf], composite: &Knaf) -> Result<String> {
    let plane = Plane::new(policies)?;
    let mut s = Plane::header(
        "Atoms of the four policies, first two principal components of the laser state",
        "circled: the atoms of the 1/2/3/4 composite",
    );
    for (i, a) in &plane.all {
        let (x, y) = plane.xy(a);
        let _ = writeln!(
            s,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="3" fill="{}" fill-opacity="0.7"/>"#,
            COLORS[i % 4]
        );
    }
    for (a, _) in composite.expansion().iter() {
        let (x, y) = plane.xy(a);
        let _ = writeln!(
            s,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="5.5" fill="none" stroke="black" stroke-width="0.8"/>"#
        );
    }
    Plane::legend(&mut s, policies);
    s.push_str("</svg>\n");
    Ok(s)
}

/// Who speaks where in the blend: every pooled atom in the colour of the policy with the
/// largest share there, as opaque as that share (faded atoms are shared between policies).
pub fn shares_svg(policies: &[&Knaf], shares: &Shares) -> Result<String> {
    let plane = Plane::new(policies)?;
    let mut s = Plane::header(
        "Shares of the 1/2/3/4 blend at the pooled atoms, first two principal components",
        "colour: the policy with the largest share at the atom; opacity: that share (faded: shared)",
    );
    let mut contested = 0;
    for (_, a) in &plane.all {
        let g = shares.at(policies, a);
        let (best, share) =
            g.iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |b, (i, v)| if v > b.1 { (i, v) } else { b },
                );
        contested += usize::from(share < 0.9);
        let (x, y) = plane.xy(a);
        let _ = writeln!(
            s,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{}" fill-opacity="{share:.2}"/>"#,
            COLORS[best % 4]
        );
    }
    Plane::legend(&mut s, policies);
    let _ = writeln!(
        s,
        r##"<text x="{}" y="{}" text-anchor="end" fill="#555">{contested} of {} atoms have no policy with 90% of the share</text>"##,
        W - 12.0,
        H - 12.0,
        plane.all.len()
    );
    s.push_str("</svg>\n");
    Ok(s)
}
