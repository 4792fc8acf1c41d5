//! [`Family::Furnished`](super::Family::Furnished): a room with walls of random thickness, an
//! optional partition with a door, and furniture.

use std::f64::consts::PI;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Candidate;
use super::params::FurnishedParams;
use super::shapes::{
    P, Shape, gap, rect_poly, region_spec, room_walls, roomy_spawn, spawn_spec, spec_box,
};
use crate::world::{WorldSpec, rect_corners};

pub(super) fn furnished(p: &FurnishedParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let (w, h) = (p.width, p.height);
    let mut thick = || {
        if p.wall_max > p.wall_min {
            rng.random_range(p.wall_min..p.wall_max)
        } else {
            p.wall_min
        }
    };
    let t = [thick(), thick(), thick(), thick()];
    let (mut boxes, walls) = room_walls(w, h, t);
    let mut shapes = walls.clone();
    if p.partition == 1 {
        let pt = if p.wall_max > p.wall_min {
            rng.random_range(p.wall_min..p.wall_max)
        } else {
            p.wall_min
        };
        let x = rng.random_range(0.35..0.65) * w;
        let dc = rng.random_range(0.3 + 0.5 * p.door..h - 0.3 - 0.5 * p.door);
        let (d0, d1) = (dc - 0.5 * p.door, dc + 0.5 * p.door);
        for (k, (y0, y1)) in [(0.0, d0), (d1, h)].into_iter().enumerate() {
            let r = [x - 0.5 * pt, y0, x + 0.5 * pt, y1];
            boxes.push(spec_box(
                format!("partition_{}", k + 1),
                [x, 0.5 * (y0 + y1)],
                pt,
                y1 - y0,
                0.0,
            ));
            shapes.push(Shape::Poly(rect_poly(r)));
        }
    }
    // Furniture: against a wall (flush, touching only it) or free-standing at any heading.
    let piece_max = p.piece_max;
    let mut pieces: Vec<(P, f64, f64, f64)> = Vec::new();
    for _ in 0..p.pieces {
        for _ in 0..400 {
            let length = rng.random_range(0.5_f64.min(piece_max)..=piece_max);
            let depth = rng.random_range(0.3..1.0_f64).min(length);
            let (c, yaw, flush) = if rng.random_bool(0.6) {
                let side = rng.random_range(0..4);
                let along = |span: f64, rng: &mut ChaCha8Rng| {
                    rng.random_range(0.5 * length..(span - 0.5 * length).max(0.5 * length + 1e-6))
                };
                match side {
                    0 => ([along(w, rng), 0.5 * depth], 0.0, Some(0)),
                    1 => ([w - 0.5 * depth, along(h, rng)], 0.5 * PI, Some(1)),
                    2 => ([along(w, rng), h - 0.5 * depth], 0.0, Some(2)),
                    _ => ([0.5 * depth, along(h, rng)], 0.5 * PI, Some(3)),
                }
            } else {
                (
                    [rng.random_range(0.0..w), rng.random_range(0.0..h)],
                    rng.random_range(0.0..PI),
                    None,
                )
            };
            let poly = rect_corners(c[0], c[1], 0.5 * length, 0.5 * depth, yaw);
            if poly
                .iter()
                .any(|q| q[0] < -1e-9 || q[1] < -1e-9 || q[0] > w + 1e-9 || q[1] > h + 1e-9)
            {
                continue;
            }
            let s = Shape::Poly(poly);
            let clear = shapes
                .iter()
                .enumerate()
                .all(|(k, o)| Some(k) == flush || gap(&s, o) >= p.gap);
            if clear {
                shapes.push(s);
                pieces.push((c, length, depth, yaw));
                break;
            }
        }
    }
    for (i, &(c, length, depth, yaw)) in pieces.iter().enumerate() {
        boxes.push(spec_box(
            format!("furniture_{}", i + 1),
            c,
            length,
            depth,
            yaw,
        ));
    }
    let spawn =
        roomy_spawn([0.0, 0.0, w, h], &shapes, |_| true, 96, rng).ok_or("no spawn point found")?;
    Ok(Candidate {
        spec: WorldSpec {
            spawn: Some(spawn_spec(spawn)),
            spawn_region: Some(region_spec([0.2, 0.2, w - 0.2, h - 0.2])),
            boxes,
            ..WorldSpec::default()
        },
        lane: None,
    })
}
