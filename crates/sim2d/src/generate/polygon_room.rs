//! [`Family::PolygonRoom`](super::Family::PolygonRoom): an irregular non-convex polygon room.

use std::f64::consts::TAU;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Candidate;
use super::params::PolygonRoomParams;
use super::shapes::{
    P, Shape, bounds_of, dist, inside, offset, region_spec, roomy_spawn, scatter, spawn_spec,
    spec_circle, spec_polygon, turns,
};
use crate::world::WorldSpec;

pub(super) fn polygon_room(
    p: &PolygonRoomParams,
    rng: &mut ChaCha8Rng,
) -> Result<Candidate, String> {
    let n = p.corners as usize;
    let mut room = None;
    for _ in 0..5_000 {
        let phase = rng.random_range(0.0..TAU);
        let pts: Vec<P> = (0..n)
            .map(|i| {
                let a = phase + (i as f64 + rng.random_range(-0.3..0.3)) * TAU / n as f64;
                let r = p.radius * (1.0 - p.irregularity * rng.random::<f64>());
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let t = turns(&pts);
        // Non-convex: at least one corner turns right by 20 degrees or more.
        let reflex = t.iter().any(|&a| a < -20_f64.to_radians());
        let edges_ok = (0..n).all(|i| dist(pts[i], pts[(i + 1) % n]) >= 0.9);
        // No corner sharper than 60 degrees inside (a turn above 120 degrees).
        let corners_ok = t.iter().all(|&a| a < 120_f64.to_radians());
        if reflex && edges_ok && corners_ok {
            room = Some(pts);
            break;
        }
    }
    let room = room.ok_or("no non-convex outline met the corner limits")?;
    let outer = offset(&room, p.wall).ok_or("the wall folds")?;
    let mut spec = WorldSpec::default();
    let mut shapes = Vec::new();
    for i in 0..n {
        let j = (i + 1) % n;
        let quad = [room[i], room[j], outer[j], outer[i]];
        spec.polygons
            .push(spec_polygon(format!("wall_{}", i + 1), &quad));
        shapes.push(Shape::Poly(quad.to_vec()));
    }
    let b = bounds_of(&room);
    let cylinders = scatter(p.cylinders, p.gap, &mut shapes, rng, |rng| {
        let r = rng.random_range(0.15..0.45);
        let c = loop {
            let q = [rng.random_range(b[0]..b[2]), rng.random_range(b[1]..b[3])];
            if inside(q, &room) {
                break q;
            }
        };
        Shape::Circle(c, r)
    });
    for (i, s) in cylinders.iter().enumerate() {
        if let Shape::Circle(c, r) = s {
            spec.circles
                .push(spec_circle(format!("cylinder_{}", i + 1), *c, *r));
        }
    }
    let spawn =
        roomy_spawn(b, &shapes, |q| inside(q, &room), 128, rng).ok_or("no spawn point found")?;
    spec.spawn = Some(spawn_spec(spawn));
    spec.spawn_region = Some(region_spec(b));
    Ok(Candidate { spec, lane: None })
}
