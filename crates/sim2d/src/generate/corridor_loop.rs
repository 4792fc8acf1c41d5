//! [`Family::CorridorLoop`](super::Family::CorridorLoop): a single-lane loop around an island,
//! its centre line a random star-shaped polygon.

use std::f64::consts::TAU;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Candidate;
use super::params::CorridorLoopParams;
use super::shapes::{P, lane_loop, lane_shape_ok};
use crate::polygon::signed_area;

pub(super) fn corridor_loop(
    p: &CorridorLoopParams,
    rng: &mut ChaCha8Rng,
) -> Result<Candidate, String> {
    let n = p.corners as usize;
    let (lo, hi) = (p.min_turn_deg.to_radians(), p.max_turn_deg.to_radians());
    let radius = 0.5 * p.size;
    for _ in 0..20_000 {
        let phase = rng.random_range(0.0..TAU);
        let pts: Vec<P> = (0..n)
            .map(|i| {
                let a = phase + (i as f64 + rng.random_range(-0.35..0.35)) * TAU / n as f64;
                let r = radius * rng.random_range(0.45..1.0);
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        if signed_area(&pts) > 0.0 && lane_shape_ok(&pts, p.lane_width, lo, hi, 0.4) {
            return lane_loop(&pts, p.lane_width, p.wall);
        }
    }
    Err("no centre line met the turn limits in 20000 draws".to_owned())
}
