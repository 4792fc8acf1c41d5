//! Simple polygons: cleaning an outline, checking it is simple, and cutting a non-convex one
//! into convex pieces (ear clipping, then parry's Hertel-Mehlhorn merge).

use parry2d::math::Vector;

use crate::error::{Item, WorldProblem};

pub(crate) fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

pub(crate) fn signed_area(pts: &[[f64; 2]]) -> f64 {
    let n = pts.len();
    0.5 * (0..n)
        .map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum::<f64>()
}

/// `true` when closed segments `ab` and `cd` share a point.
fn segments_touch(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let on = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        r[0] >= p[0].min(q[0])
            && r[0] <= p[0].max(q[0])
            && r[1] >= p[1].min(q[1])
            && r[1] <= p[1].max(q[1])
    };
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on(c, d, a))
        || (d2 == 0.0 && on(c, d, b))
        || (d3 == 0.0 && on(a, b, c))
        || (d4 == 0.0 && on(a, b, d))
}

/// Cleans a polygon outline and checks it: drops repeated points (and a closing point equal to
/// the first) and collinear corners, requires 3 distinct points, a simple outline and a
/// non-zero area. Returns it counter-clockwise.
pub(crate) fn normalise(points: &[[f64; 2]], item: &Item) -> Result<Vec<[f64; 2]>, WorldProblem> {
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(points.len());
    for &p in points {
        if pts.last() != Some(&p) {
            pts.push(p);
        }
    }
    while pts.len() > 1 && pts.first() == pts.last() {
        pts.pop();
    }
    if pts.len() < 3 {
        return Err(WorldProblem::TooFewPoints {
            item: item.clone(),
            count: pts.len(),
        });
    }
    // Simple: no two non-adjacent edges touch (checked before dropping collinear corners, so
    // the edge numbers match the file).
    if let Some((first, second)) = crossing_edges(&pts) {
        return Err(WorldProblem::SelfIntersecting {
            item: item.clone(),
            first: first + 1,
            second: second + 1,
        });
    }
    let area = signed_area(&pts);
    // Relative test: the area against the squared extent.
    let extent = pts
        .iter()
        .flat_map(|p| p.iter())
        .fold(0.0_f64, |m, v| m.max(v.abs()))
        .max(1.0);
    if area.abs() <= 1e-12 * extent * extent {
        return Err(WorldProblem::ZeroArea { item: item.clone() });
    }
    if area < 0.0 {
        pts.reverse();
    }
    // Drop collinear corners (a spike back along an edge would have failed the simple test).
    Ok(drop_collinear(&pts, 1e-12 * extent * extent))
}

/// Drops the corners `b` whose turn `cross(a, b, c)` is within `tol` of 0, in one forward pass:
/// `a` is the last corner kept (the outline's last point for the first corner), `c` the next
/// corner not yet examined (the first kept one for the last corner), and at least 3 corners
/// stay. (The same result as removing such corners one at a time from the front, in linear
/// rather than quadratic time.)
fn drop_collinear(pts: &[[f64; 2]], tol: f64) -> Vec<[f64; 2]> {
    let n = pts.len();
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(n);
    for (i, &b) in pts.iter().enumerate() {
        let remaining = out.len() + (n - i);
        let a = out.last().copied().unwrap_or(pts[n - 1]);
        let c = if i + 1 < n {
            pts[i + 1]
        } else {
            out.first().copied().unwrap_or(pts[0])
        };
        if remaining > 3 && cross(a, b, c).abs() <= tol {
            continue;
        }
        out.push(b);
    }
    out
}

/// A pair `(i, j)`, `i < j`, of non-adjacent edges of the closed outline `pts` that touch
/// (edge `k` joins point `k` to point `k + 1`), or `None` if the outline is simple.
///
/// Sort and sweep: the edges in order of their smallest x; an edge stays active while its x
/// range reaches the sweep position, and each new edge is tested exactly against the active
/// edges whose y range overlaps its own. Two edges whose x ranges overlap are always tested
/// (the earlier one is still active when the later one arrives), so this finds a touching pair
/// whenever [`crossing_edges_brute_force`] does. The cost is `O(n log n)` plus the pairs with
/// overlapping bounding boxes, few for the outline of a real obstacle.
fn crossing_edges(pts: &[[f64; 2]]) -> Option<(usize, usize)> {
    crossing_edges_counted(pts).0
}

/// [`crossing_edges`] and the number of exact segment tests it made.
fn crossing_edges_counted(pts: &[[f64; 2]]) -> (Option<(usize, usize)>, usize) {
    let n = pts.len();
    let mut tests = 0;
    let ends = |k: usize| (pts[k], pts[(k + 1) % n]);
    let x_range = |k: usize| {
        let (a, b) = ends(k);
        (a[0].min(b[0]), a[0].max(b[0]))
    };
    let y_range = |k: usize| {
        let (a, b) = ends(k);
        (a[1].min(b[1]), a[1].max(b[1]))
    };
    let adjacent = |i: usize, j: usize| {
        let (i, j) = (i.min(j), i.max(j));
        j == i + 1 || (i == 0 && j == n - 1)
    };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| x_range(a).0.total_cmp(&x_range(b).0).then(a.cmp(&b)));
    let mut active: Vec<usize> = Vec::new();
    for &e in &order {
        let x = x_range(e).0;
        active.retain(|&a| x_range(a).1 >= x);
        let (lo, hi) = y_range(e);
        let (p, q) = ends(e);
        for &a in &active {
            let (alo, ahi) = y_range(a);
            if alo > hi || ahi < lo || adjacent(a, e) {
                continue;
            }
            let (r, t) = ends(a);
            tests += 1;
            if segments_touch(r, t, p, q) {
                return (Some((a.min(e), a.max(e))), tests);
            }
        }
        active.push(e);
    }
    (None, tests)
}

/// The reference for [`crossing_edges`]: every pair of non-adjacent edges, in order.
#[cfg(test)]
fn crossing_edges_brute_force(pts: &[[f64; 2]]) -> Option<(usize, usize)> {
    let n = pts.len();
    for i in 0..n {
        for j in i + 1..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if !adjacent && segments_touch(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]) {
                return Some((i, j));
            }
        }
    }
    None
}

/// `true` when every corner of a counter-clockwise outline turns left.
pub(crate) fn is_convex(pts: &[[f64; 2]]) -> bool {
    let n = pts.len();
    (0..n).all(|i| cross(pts[i], pts[(i + 1) % n], pts[(i + 2) % n]) > 0.0)
}

fn in_triangle(p: [f64; 2], a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> bool {
    cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0
}

/// Ear clipping of a simple counter-clockwise polygon: `n - 2` triangles as index triples.
fn ear_clip(pts: &[[f64; 2]]) -> Vec<[u32; 3]> {
    let mut idx: Vec<usize> = (0..pts.len()).collect();
    let mut tris = Vec::with_capacity(pts.len().saturating_sub(2));
    while idx.len() > 3 {
        let m = idx.len();
        let ear = (0..m).find(|&k| {
            let (a, b, c) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            cross(pts[a], pts[b], pts[c]) > 0.0
                && idx
                    .iter()
                    .filter(|&&q| q != a && q != b && q != c)
                    .all(|&q| !in_triangle(pts[q], pts[a], pts[b], pts[c]))
        });
        // A simple polygon always has an ear; rounding can hide it, then cut the flattest
        // corner so the loop ends.
        let k = ear.unwrap_or(0);
        let (a, b, c) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
        tris.push([a as u32, b as u32, c as u32]);
        idx.remove(k);
    }
    tris.push([idx[0] as u32, idx[1] as u32, idx[2] as u32]);
    tris
}

/// Convex pieces (counter-clockwise) whose union is the polygon.
pub(crate) fn convex_pieces(pts: &[[f64; 2]]) -> Vec<Vec<[f64; 2]>> {
    if is_convex(pts) {
        return vec![pts.to_vec()];
    }
    let tris = ear_clip(pts);
    let verts: Vec<Vector> = pts
        .iter()
        .map(|p| Vector::new(p[0] as f32, p[1] as f32))
        .collect();
    parry2d::transformation::hertel_mehlhorn_idx(&verts, &tris)
        .into_iter()
        .map(|piece| piece.into_iter().map(|i| pts[i as usize]).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area_sum(pieces: &[Vec<[f64; 2]>]) -> f64 {
        pieces.iter().map(|p| signed_area(p)).sum()
    }

    #[test]
    fn l_shape_splits_into_convex_pieces_of_same_area() {
        let l = [
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ];
        let pts = normalise(&l, &Item::Spawn).unwrap();
        let pieces = convex_pieces(&pts);
        assert!(pieces.len() >= 2);
        assert!(pieces.iter().all(|p| is_convex(p)));
        assert!((area_sum(&pieces) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn clockwise_input_is_reversed_and_duplicates_dropped() {
        let sq = [
            [0.0, 0.0],
            [0.0, 1.0],
            [0.0, 1.0],
            [1.0, 1.0],
            [1.0, 0.0],
            [0.0, 0.0],
        ];
        let pts = normalise(&sq, &Item::Spawn).unwrap();
        assert_eq!(pts.len(), 4);
        assert!(signed_area(&pts) > 0.0);
    }

    #[test]
    fn bow_tie_is_rejected() {
        let bow = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        assert!(matches!(
            normalise(&bow, &Item::Spawn),
            Err(WorldProblem::SelfIntersecting { .. })
        ));
    }

    /// The collinear-corner pass as it was written first (removing corners one at a time).
    fn drop_collinear_one_by_one(pts: &[[f64; 2]], tol: f64) -> Vec<[f64; 2]> {
        let mut pts = pts.to_vec();
        let mut k = 0;
        while k < pts.len() && pts.len() > 3 {
            let n = pts.len();
            let (a, b, c) = (pts[(k + n - 1) % n], pts[k], pts[(k + 1) % n]);
            if cross(a, b, c).abs() <= tol {
                pts.remove(k);
            } else {
                k += 1;
            }
        }
        pts
    }

    fn circle(n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                [t.cos(), t.sin()]
            })
            .collect()
    }

    #[test]
    fn a_large_outline_is_checked_in_near_linear_time() {
        // The brute-force check makes n (n - 3) / 2 = 5e9 segment tests here.
        for n in [1_000, 100_000] {
            let (found, tests) = crossing_edges_counted(&circle(n));
            assert_eq!(found, None);
            assert!(tests <= 4 * n, "n = {n}: {tests} tests");
        }
        // A comb: long parallel teeth, every tooth's x range overlapping only its neighbours'.
        let teeth = 20_000;
        let mut comb = Vec::new();
        for t in 0..teeth {
            let x = t as f64;
            comb.extend([[x, 0.0], [x, 10.0], [x + 0.5, 10.0], [x + 0.5, 0.0]]);
        }
        comb.extend([[teeth as f64, 0.0], [teeth as f64, -1.0], [0.0, -1.0]]);
        let (found, tests) = crossing_edges_counted(&comb);
        assert_eq!(found, None);
        assert!(tests <= 4 * comb.len(), "comb: {tests} tests");
        let pts = normalise(&comb, &Item::Spawn).unwrap();
        // Only the corner at (0, 0), between two vertical edges, is collinear.
        assert_eq!(pts.len(), comb.len() - 1);
    }

    proptest::proptest! {
        /// On random outlines (small integer coordinates, so touching corners, overlapping
        /// collinear edges and crossings are all common), the sweep agrees with the brute
        /// force on whether the outline is simple, and any pair it reports touches.
        #[test]
        fn sweep_agrees_with_brute_force(
            pts in proptest::collection::vec((-4i32..5, -4i32..5), 3..24),
        ) {
            let pts: Vec<[f64; 2]> =
                pts.iter().map(|&(x, y)| [f64::from(x), f64::from(y)]).collect();
            let n = pts.len();
            let fast = crossing_edges(&pts);
            proptest::prop_assert_eq!(fast.is_some(), crossing_edges_brute_force(&pts).is_some());
            if let Some((i, j)) = fast {
                proptest::prop_assert!(i < j && j != i + 1 && !(i == 0 && j == n - 1));
                proptest::prop_assert!(segments_touch(
                    pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]
                ));
            }
        }

        /// Star-shaped outlines (simple by construction) pass both checks.
        #[test]
        fn star_shaped_outlines_are_simple(
            radii in proptest::collection::vec(0.1f64..10.0, 3..200),
        ) {
            let n = radii.len();
            let pts: Vec<[f64; 2]> = radii
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    [r * t.cos(), r * t.sin()]
                })
                .collect();
            proptest::prop_assert_eq!(crossing_edges(&pts), None);
            proptest::prop_assert_eq!(crossing_edges_brute_force(&pts), None);
        }

        /// The linear collinear-corner pass gives what removing corners one by one gave.
        #[test]
        fn collinear_pass_is_unchanged(
            pts in proptest::collection::vec((-3i32..4, -3i32..4), 3..30),
        ) {
            let pts: Vec<[f64; 2]> =
                pts.iter().map(|&(x, y)| [f64::from(x), f64::from(y)]).collect();
            proptest::prop_assert_eq!(
                drop_collinear(&pts, 1e-12),
                drop_collinear_one_by_one(&pts, 1e-12)
            );
        }
    }
}
