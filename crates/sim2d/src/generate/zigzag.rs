//! [`Family::Zigzag`](super::Family::Zigzag): a loop whose long sides zig-zag.

use std::f64::consts::PI;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Candidate;
use super::params::ZigzagParams;
use super::shapes::{P, dist, lane_loop, lane_shape_ok};
use crate::polygon::cross;

/// The smallest zig amplitude whose segments outlast the lane's corner offsets.
pub(super) fn zigzag_min_amplitude(p: &ZigzagParams) -> f64 {
    // The shortest tooth's run is about 0.75 of the amplitude. With 90-degree bends a zig
    // segment of run `a` is `a sqrt 2` long and must exceed its two corners' miters (half the
    // lane each) plus 0.2 m of straight; with 45-degree bends the shortest segment is a flat of
    // length `a`, and the miters are `lane/2 tan(22.5 deg)` each.
    // Below 1.4 m, the S-bends of 90-degree teeth in a 1 m lane are too quick for the robot's
    // 0.5 m turning radius (found with the drivability check: 0 of 6 seeds at 1.3 m, 6 of 6 at
    // 1.4 m).
    if p.bend_deg == 45 {
        (p.lane_width * (PI / 8.0).tan() + 0.2) / 0.75
    } else {
        ((p.lane_width + 0.2) / (0.75 * std::f64::consts::SQRT_2)).max(1.4)
    }
}

/// The straight run at each end of a zig-zag side, so the loop's corners are 90 degrees and
/// the first bend 45.
pub(super) fn zig_lead(p: &ZigzagParams) -> f64 {
    0.75 * p.lane_width + 0.3
}

/// The run of one zig-zag tooth in units of its height: a 90-degree tooth rises and falls;
/// a 45-degree tooth also has a flat top and a flat gap.
pub(super) fn zig_per_tooth(p: &ZigzagParams) -> f64 {
    if p.bend_deg == 90 { 2.0 } else { 4.0 }
}

/// One zig-zag side from `(0, 0)` to `(length, 0)`: a straight lead, teeth toward +y when
/// `up`, a straight lead.
fn zig_side(p: &ZigzagParams, up: bool, rng: &mut ChaCha8Rng) -> Vec<P> {
    let sign = if up { 1.0 } else { -1.0 };
    let lead = zig_lead(p);
    let per_tooth = zig_per_tooth(p);
    let span = p.length - 2.0 * lead;
    let teeth = ((span / (per_tooth * p.amplitude)).floor() as usize).max(1);
    let weights: Vec<f64> = (0..teeth).map(|_| rng.random_range(0.85..1.15)).collect();
    let total: f64 = weights.iter().sum();
    let mut pts = vec![[0.0, 0.0], [lead, 0.0]];
    let mut x = lead;
    for w in weights {
        let a = span * w / total / per_tooth;
        if p.bend_deg == 90 {
            pts.push([x + a, sign * a]);
            pts.push([x + 2.0 * a, 0.0]);
        } else {
            pts.push([x + a, sign * a]);
            pts.push([x + 2.0 * a, sign * a]);
            pts.push([x + 3.0 * a, 0.0]);
            pts.push([x + 4.0 * a, 0.0]);
        }
        x += per_tooth * a;
    }
    pts.push([p.length, 0.0]);
    pts
}

pub(super) fn zigzag(p: &ZigzagParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let bottom = zig_side(p, rng.random_bool(0.5), rng);
    let top = zig_side(p, rng.random_bool(0.5), rng);
    // Bottom side left to right at y = 0; top side right to left at y = width.
    let mut centre: Vec<P> = bottom;
    let top_pts: Vec<P> = top
        .iter()
        .map(|q| [p.length - q[0], p.width - q[1]])
        .collect();
    centre.extend(top_pts);
    // Drop the duplicated closing point and any collinear corner.
    centre.dedup_by(|a, b| dist(*a, *b) < 1e-9);
    if dist(centre[0], centre[centre.len() - 1]) < 1e-9 {
        centre.pop();
    }
    let mut k = 0;
    while k < centre.len() {
        let n = centre.len();
        let (a, b, c) = (centre[(k + n - 1) % n], centre[k], centre[(k + 1) % n]);
        if cross(a, b, c).abs() < 1e-9 {
            centre.remove(k);
        } else {
            k += 1;
        }
    }
    let centre: Vec<P> = centre
        .iter()
        .map(|q| [q[0] - 0.5 * p.length, q[1] - 0.5 * p.width])
        .collect();
    if !lane_shape_ok(&centre, p.lane_width, 0.7, 2.4, 0.2) {
        return Err("a zig segment is shorter than its corners need".to_owned());
    }
    lane_loop(&centre, p.lane_width, p.wall)
}
