//! [`Family::OpenRoom`](super::Family::OpenRoom): a rectangular room with cylinders and boxes.

use std::f64::consts::PI;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Candidate;
use super::params::OpenRoomParams;
use super::shapes::{
    Shape, region_spec, room_walls, roomy_spawn, scatter, spawn_spec, spec_circle, spec_polygon,
};
use crate::world::{WorldSpec, rect_corners};

pub(super) fn open_room(p: &OpenRoomParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let (w, h) = (p.width, p.height);
    let (boxes, mut shapes) = room_walls(w, h, [p.wall; 4]);
    let mut spec = WorldSpec {
        boxes,
        ..WorldSpec::default()
    };
    let (rmin, rmax) = (p.radius_min, p.radius_max);
    let rnd = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| {
        if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        }
    };
    let cylinders = scatter(p.cylinders, p.gap, &mut shapes, rng, |rng| {
        let r = rnd(rng, rmin, rmax);
        Shape::Circle([rnd(rng, r, w - r), rnd(rng, r, h - r)], r)
    });
    let obstacles = scatter(p.boxes, p.gap, &mut shapes, rng, |rng| {
        let (a, b) = (2.0 * rnd(rng, rmin, rmax), 2.0 * rnd(rng, rmin, rmax));
        let c = [rnd(rng, 0.0, w), rnd(rng, 0.0, h)];
        Shape::Poly(rect_corners(
            c[0],
            c[1],
            0.5 * a,
            0.5 * b,
            rng.random_range(0.0..PI),
        ))
    });
    for (i, s) in cylinders.iter().enumerate() {
        if let Shape::Circle(c, r) = s {
            spec.circles
                .push(spec_circle(format!("cylinder_{}", i + 1), *c, *r));
        }
    }
    for (i, s) in obstacles.iter().enumerate() {
        if let Shape::Poly(q) = s {
            spec.polygons
                .push(spec_polygon(format!("box_{}", i + 1), q));
        }
    }
    let spawn =
        roomy_spawn([0.0, 0.0, w, h], &shapes, |_| true, 64, rng).ok_or("no spawn point found")?;
    spec.spawn = Some(spawn_spec(spawn));
    spec.spawn_region = Some(region_spec([0.2, 0.2, w - 0.2, h - 0.2]));
    Ok(Candidate { spec, lane: None })
}
