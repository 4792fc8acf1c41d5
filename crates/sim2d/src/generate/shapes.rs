//! The pieces the families build worlds from: rounding, world-file items, distances between
//! placed obstacles, lanes around a centre line, rooms, walls around free rectangles.

use std::f64::consts::PI;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Candidate;
use crate::polygon::cross;
use crate::pose::Pose;
use crate::world::{
    BoxSpec, CircleSpec, PolygonSpec, PoseSpec, RectSpec, SpawnRegionSpec, WorldSpec,
};

/// A point `[x, y]`, metres.
pub(super) type P = [f64; 2];

/// Rounds to 0.1 mm so files are short and exact.
pub(super) fn r4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

pub(super) fn dist(a: P, b: P) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Signed turn at each corner of a closed polyline, radians (left positive).
pub(super) fn turns(pts: &[P]) -> Vec<f64> {
    let n = pts.len();
    (0..n)
        .map(|i| {
            let (a, b, c) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
            let h0 = (b[1] - a[1]).atan2(b[0] - a[0]);
            let h1 = (c[1] - b[1]).atan2(c[0] - b[0]);
            crate::pose::wrap_angle(h1 - h0)
        })
        .collect()
}

/// The miter offset of a closed counter-clockwise polygon by `d` (outward when positive), or
/// `None` when an offset edge would reverse or vanish.
pub(super) fn offset(pts: &[P], d: f64) -> Option<Vec<P>> {
    let n = pts.len();
    let normal = |a: P, b: P| {
        let l = dist(a, b);
        [(b[1] - a[1]) / l, -(b[0] - a[0]) / l]
    };
    let out: Vec<P> = (0..n)
        .map(|i| {
            let (a, b, c) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
            let (n1, n2) = (normal(a, b), normal(b, c));
            let k = d / (1.0 + n1[0] * n2[0] + n1[1] * n2[1]);
            [b[0] + k * (n1[0] + n2[0]), b[1] + k * (n1[1] + n2[1])]
        })
        .collect();
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        let (p, q) = (out[i], out[(i + 1) % n]);
        let dot = (b[0] - a[0]) * (q[0] - p[0]) + (b[1] - a[1]) * (q[1] - p[1]);
        if dot <= 0.0 || dist(p, q) < 0.05 {
            return None;
        }
    }
    Some(out)
}

pub(super) fn point_segment_distance(p: P, a: P, b: P) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * dx, a[1] + t * dy])
}

/// Whether `p` is inside the polygon (even-odd rule).
pub(super) fn inside(p: P, poly: &[P]) -> bool {
    let n = poly.len();
    let mut c = false;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
        {
            c = !c;
        }
    }
    c
}

/// Distance from `p` to a polygon's outline (0 inside).
pub(super) fn point_polygon_distance(p: P, poly: &[P]) -> f64 {
    if inside(p, poly) {
        return 0.0;
    }
    let n = poly.len();
    (0..n)
        .map(|i| point_segment_distance(p, poly[i], poly[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

/// A placed obstacle for gap tests.
#[derive(Clone, Debug)]
pub(super) enum Shape {
    Circle(P, f64),
    /// A polygon, convex or not (distances are exact for any simple polygon).
    Poly(Vec<P>),
}

pub(super) fn segments_cross(a: P, b: P, c: P, d: P) -> bool {
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    (d1 > 0.0) != (d2 > 0.0) && (d3 > 0.0) != (d4 > 0.0)
}

/// Surface-to-surface distance (0 when they overlap).
pub(super) fn gap(a: &Shape, b: &Shape) -> f64 {
    match (a, b) {
        (Shape::Circle(c1, r1), Shape::Circle(c2, r2)) => (dist(*c1, *c2) - r1 - r2).max(0.0),
        (Shape::Circle(c, r), Shape::Poly(p)) | (Shape::Poly(p), Shape::Circle(c, r)) => {
            (point_polygon_distance(*c, p) - r).max(0.0)
        }
        (Shape::Poly(p), Shape::Poly(q)) => {
            let (n, m) = (p.len(), q.len());
            for i in 0..n {
                for j in 0..m {
                    if segments_cross(p[i], p[(i + 1) % n], q[j], q[(j + 1) % m]) {
                        return 0.0;
                    }
                }
            }
            let a = p.iter().map(|&v| point_polygon_distance(v, q));
            let b = q.iter().map(|&v| point_polygon_distance(v, p));
            a.chain(b).fold(f64::INFINITY, f64::min)
        }
    }
}

/// An axis-aligned rectangle `[x0, y0, x1, y1]`.
pub(super) type Rect = [f64; 4];

pub(super) fn rect_poly(r: Rect) -> Vec<P> {
    vec![[r[0], r[1]], [r[2], r[1]], [r[2], r[3]], [r[0], r[3]]]
}

pub(super) fn spec_box(name: String, c: P, length: f64, thickness: f64, yaw: f64) -> BoxSpec {
    BoxSpec {
        name: Some(name),
        cx: r4(c[0]),
        cy: r4(c[1]),
        length: r4(length),
        thickness: r4(thickness),
        yaw: r4(yaw),
    }
}

pub(super) fn spec_circle(name: String, c: P, r: f64) -> CircleSpec {
    CircleSpec {
        name: Some(name),
        cx: r4(c[0]),
        cy: r4(c[1]),
        r: r4(r),
    }
}

pub(super) fn spec_polygon(name: String, pts: &[P]) -> PolygonSpec {
    PolygonSpec {
        name: Some(name),
        points: pts.iter().map(|p| [r4(p[0]), r4(p[1])]).collect(),
    }
}

pub(super) fn spawn_spec(p: Pose) -> PoseSpec {
    PoseSpec {
        x: r4(p.x),
        y: r4(p.y),
        yaw: r4(crate::pose::wrap_angle(p.yaw)),
    }
}

pub(super) fn region_spec(r: Rect) -> SpawnRegionSpec {
    SpawnRegionSpec {
        rect: Some(RectSpec {
            xmin: r4(r[0]),
            ymin: r4(r[1]),
            xmax: r4(r[2]),
            ymax: r4(r[3]),
        }),
        disc: None,
        yaw_range: Some([-PI, PI]),
    }
}

pub(super) fn bounds_of(pts: &[P]) -> Rect {
    pts.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, p| {
            [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ]
        },
    )
}

/// The walls of a closed lane around `centre` (counter-clockwise): the inner island as one
/// polygon, the outer wall as one quadrilateral per edge (mitered, so they meet exactly).
/// Spawn at the middle of the longest edge, heading along it.
pub(super) fn lane_loop(centre: &[P], lane: f64, wall: f64) -> Result<Candidate, String> {
    let island = offset(centre, -0.5 * lane).ok_or("the island's outline folds")?;
    let inner = offset(centre, 0.5 * lane).ok_or("the outer wall's face folds")?;
    let outer = offset(centre, 0.5 * lane + wall).ok_or("the outer wall folds")?;
    let n = centre.len();
    let mut spec = WorldSpec {
        polygons: vec![spec_polygon("island".to_owned(), &island)],
        ..WorldSpec::default()
    };
    for i in 0..n {
        let j = (i + 1) % n;
        spec.polygons.push(spec_polygon(
            format!("wall_{}", i + 1),
            &[inner[i], inner[j], outer[j], outer[i]],
        ));
    }
    let longest = (0..n)
        .max_by(|&a, &b| {
            dist(centre[a], centre[(a + 1) % n]).total_cmp(&dist(centre[b], centre[(b + 1) % n]))
        })
        .expect("a loop has edges");
    let (a, b) = (centre[longest], centre[(longest + 1) % n]);
    let spawn = Pose::new(
        0.5 * (a[0] + b[0]),
        0.5 * (a[1] + b[1]),
        (b[1] - a[1]).atan2(b[0] - a[0]),
    );
    spec.spawn = Some(spawn_spec(spawn));
    spec.spawn_region = Some(region_spec(bounds_of(&inner)));
    Ok(Candidate {
        spec,
        lane: Some((centre.to_vec(), 0.5 * lane - 0.02)),
    })
}

/// Turn limits and edge lengths of a lane's centre line: every |turn| in `[lo, hi]`, and each
/// edge longer than the miters at its two ends plus `straight`.
pub(super) fn lane_shape_ok(centre: &[P], lane: f64, lo: f64, hi: f64, straight: f64) -> bool {
    let t = turns(centre);
    let n = centre.len();
    t.iter().all(|a| (lo..=hi).contains(&a.abs()))
        && (0..n).all(|i| {
            let j = (i + 1) % n;
            let miter = 0.5 * lane * ((0.5 * t[i].abs()).tan() + (0.5 * t[j].abs()).tan());
            dist(centre[i], centre[j]) >= miter + straight
        })
}

/// Boxes filling the complement of `free` (axis-aligned rectangles) inside their bounding
/// box grown by `wall`: a grid on every rectangle edge, blocked cells merged into row runs,
/// equal runs of consecutive rows merged into one box.
pub(super) fn walls_around(free: &[Rect], wall: f64) -> Vec<BoxSpec> {
    let corners: Vec<P> = free
        .iter()
        .flat_map(|r| [[r[0], r[1]], [r[2], r[3]]])
        .collect();
    let bb = bounds_of(&corners);
    let outer = [bb[0] - wall, bb[1] - wall, bb[2] + wall, bb[3] + wall];
    let mut xs: Vec<f64> = free.iter().flat_map(|r| [r[0], r[2]]).collect();
    let mut ys: Vec<f64> = free.iter().flat_map(|r| [r[1], r[3]]).collect();
    xs.extend([outer[0], outer[2]]);
    ys.extend([outer[1], outer[3]]);
    for v in [&mut xs, &mut ys] {
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    }
    let is_free = |x: f64, y: f64| {
        free.iter()
            .any(|r| x > r[0] && x < r[2] && y > r[1] && y < r[3])
    };
    // Row runs of blocked cells: (x0, x1) per row.
    let mut done: Vec<Rect> = Vec::new();
    let mut open: Vec<Rect> = Vec::new(); // runs still growing upward
    for j in 0..ys.len() - 1 {
        let yc = 0.5 * (ys[j] + ys[j + 1]);
        let mut runs: Vec<(f64, f64)> = Vec::new();
        for i in 0..xs.len() - 1 {
            let xc = 0.5 * (xs[i] + xs[i + 1]);
            if !is_free(xc, yc) {
                match runs.last_mut() {
                    Some(r) if (r.1 - xs[i]).abs() < 1e-9 => r.1 = xs[i + 1],
                    _ => runs.push((xs[i], xs[i + 1])),
                }
            }
        }
        let mut next: Vec<Rect> = Vec::new();
        for (x0, x1) in runs {
            if let Some(k) = open
                .iter()
                .position(|r| (r[0] - x0).abs() < 1e-9 && (r[2] - x1).abs() < 1e-9)
            {
                let mut r = open.swap_remove(k);
                r[3] = ys[j + 1];
                next.push(r);
            } else {
                next.push([x0, ys[j], x1, ys[j + 1]]);
            }
        }
        done.append(&mut open);
        open = next;
    }
    done.append(&mut open);
    done.sort_by(|a, b| a[1].total_cmp(&b[1]).then(a[0].total_cmp(&b[0])));
    done.iter()
        .enumerate()
        .map(|(i, r)| {
            spec_box(
                format!("wall_{}", i + 1),
                [0.5 * (r[0] + r[2]), 0.5 * (r[1] + r[3])],
                r[2] - r[0],
                r[3] - r[1],
                0.0,
            )
        })
        .collect()
}

/// The four walls of an axis-aligned room `[0, w] x [0, h]` (inner faces), each of its own
/// thickness (south, east, north, west), overlapping at the corners.
pub(super) fn room_walls(w: f64, h: f64, t: [f64; 4]) -> (Vec<BoxSpec>, Vec<Shape>) {
    let [s, e, n, wt] = t;
    let rects: [Rect; 4] = [
        [-wt, -s, w + e, 0.0],
        [w, -s, w + e, h + n],
        [-wt, h, w + e, h + n],
        [-wt, -s, 0.0, h + n],
    ];
    let names = ["south", "east", "north", "west"];
    let boxes = rects
        .iter()
        .zip(names)
        .map(|(r, name)| {
            spec_box(
                name.to_owned(),
                [0.5 * (r[0] + r[2]), 0.5 * (r[1] + r[3])],
                r[2] - r[0],
                r[3] - r[1],
                0.0,
            )
        })
        .collect();
    (
        boxes,
        rects.iter().map(|&r| Shape::Poly(rect_poly(r))).collect(),
    )
}

/// The pose of the largest clearance among `tries` random points of `area` accepted by
/// `accept`, with a random heading; clearance measured to `shapes`.
pub(super) fn roomy_spawn(
    area: Rect,
    shapes: &[Shape],
    accept: impl Fn(P) -> bool,
    tries: usize,
    rng: &mut ChaCha8Rng,
) -> Option<Pose> {
    let mut best: Option<(f64, P)> = None;
    for _ in 0..tries {
        let q = [
            rng.random_range(area[0]..area[2]),
            rng.random_range(area[1]..area[3]),
        ];
        if !accept(q) {
            continue;
        }
        let probe = Shape::Circle(q, 0.0);
        let c = shapes
            .iter()
            .map(|s| gap(&probe, s))
            .fold(f64::INFINITY, f64::min);
        if best.is_none_or(|(b, _)| c > b) {
            best = Some((c, q));
        }
    }
    best.map(|(_, q)| Pose::new(q[0], q[1], rng.random_range(-PI..PI)))
}

/// Places up to `count` obstacles drawn by `draw`, each at least `min_gap` from every shape
/// in `shapes` (which grows), at most 400 draws per obstacle.
pub(super) fn scatter(
    count: u32,
    min_gap: f64,
    shapes: &mut Vec<Shape>,
    rng: &mut ChaCha8Rng,
    mut draw: impl FnMut(&mut ChaCha8Rng) -> Shape,
) -> Vec<Shape> {
    let mut placed = Vec::new();
    for _ in 0..count {
        for _ in 0..400 {
            let s = draw(rng);
            if shapes.iter().all(|o| gap(&s, o) >= min_gap) {
                shapes.push(s.clone());
                placed.push(s);
                break;
            }
        }
    }
    placed
}
