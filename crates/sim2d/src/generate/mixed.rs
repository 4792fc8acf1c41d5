//! [`Family::Mixed`](super::Family::Mixed): a room with a corridor loop leaving and re-entering
//! it, and a dead-end branch.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Candidate;
use super::params::MixedParams;
use super::shapes::{
    Rect, Shape, rect_poly, region_spec, roomy_spawn, scatter, spawn_spec, spec_circle,
    walls_around,
};
use crate::world::WorldSpec;

pub(super) fn mixed(p: &MixedParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let (rw, rh, l) = (p.room_width, p.room_height, p.lane_width);
    let hl = 0.5 * l;
    let e = 0.05; // corridors reach this far into the room so the union has no seam
    let a = rng.random_range(hl + 0.3..(0.5 * rw).max(hl + 0.31));
    let yc = rh + 0.3 + hl + rng.random_range(0.0..p.reach);
    let xr = rw + 0.3 + hl + rng.random_range(0.0..p.reach);
    let b = rng.random_range(hl + 0.3..rh - hl - 0.3);
    let mut free: Vec<Rect> = vec![
        [0.0, 0.0, rw, rh],
        [a - hl, rh - e, a + hl, yc + hl],
        [a - hl, yc - hl, xr + hl, yc + hl],
        [xr - hl, b - hl, xr + hl, yc + hl],
        [rw - e, b - hl, xr + hl, b + hl],
    ];
    if p.dead_end == 1 {
        let c = rng.random_range(hl + 0.3..rh - hl - 0.3);
        let len = rng.random_range(1.0..1.0 + p.reach);
        let ph = 0.5 * p.pocket;
        free.push([-len, c - hl, e, c + hl]);
        free.push([-len - ph, c - ph, -len + ph, c + ph]);
    }
    let boxes = walls_around(&free, p.wall);
    let mut shapes: Vec<Shape> = boxes
        .iter()
        .map(|bx| {
            Shape::Poly(rect_poly([
                bx.cx - 0.5 * bx.length,
                bx.cy - 0.5 * bx.thickness,
                bx.cx + 0.5 * bx.length,
                bx.cy + 0.5 * bx.thickness,
            ]))
        })
        .collect();
    let cylinders = scatter(p.cylinders, p.gap, &mut shapes, rng, |rng| {
        let r = rng.random_range(0.15..0.45);
        Shape::Circle(
            [rng.random_range(r..rw - r), rng.random_range(r..rh - r)],
            r,
        )
    });
    let mut spec = WorldSpec {
        boxes,
        ..WorldSpec::default()
    };
    for (i, s) in cylinders.iter().enumerate() {
        if let Shape::Circle(c, r) = s {
            spec.circles
                .push(spec_circle(format!("cylinder_{}", i + 1), *c, *r));
        }
    }
    let spawn = roomy_spawn([0.0, 0.0, rw, rh], &shapes, |_| true, 96, rng)
        .ok_or("no spawn point found")?;
    spec.spawn = Some(spawn_spec(spawn));
    spec.spawn_region = Some(region_spec([0.2, 0.2, rw - 0.2, rh - 0.2]));
    Ok(Candidate { spec, lane: None })
}
