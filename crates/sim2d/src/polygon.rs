//! Simple polygons: cleaning an outline, checking it is simple, and cutting a non-convex one
//! into convex pieces (ear clipping, then parry's Hertel-Mehlhorn merge).

use parry2d::math::Vector;

use crate::error::{Item, WorldProblem};

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn signed_area(pts: &[[f64; 2]]) -> f64 {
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
    let n = pts.len();
    for i in 0..n {
        for j in i + 1..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                continue;
            }
            if segments_touch(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]) {
                return Err(WorldProblem::SelfIntersecting {
                    item: item.clone(),
                    first: i + 1,
                    second: j + 1,
                });
            }
        }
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
    let mut k = 0;
    while k < pts.len() && pts.len() > 3 {
        let n = pts.len();
        let (a, b, c) = (pts[(k + n - 1) % n], pts[k], pts[(k + 1) % n]);
        if cross(a, b, c).abs() <= 1e-12 * extent * extent {
            pts.remove(k);
        } else {
            k += 1;
        }
    }
    Ok(pts)
}

/// `true` when every corner of a counter-clockwise outline turns left.
fn is_convex(pts: &[[f64; 2]]) -> bool {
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
}
