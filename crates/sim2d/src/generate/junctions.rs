//! [`Family::Junctions`](super::Family::Junctions): a network of corridors on a grid (a random
//! spanning tree plus extra links), with a turning pocket at each dead end.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Candidate;
use super::params::JunctionsParams;
use super::shapes::{Rect, bounds_of, rect_poly, region_spec, spawn_spec, walls_around};
use crate::pose::Pose;
use crate::world::WorldSpec;

pub(super) fn junctions(p: &JunctionsParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let (cols, rows) = (p.cols as usize, p.rows as usize);
    let node = |c: usize, r: usize| r * cols + c;
    // All grid links, then a random spanning tree (randomised Kruskal) plus extra links.
    let mut links: Vec<(usize, usize)> = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            if c + 1 < cols {
                links.push((node(c, r), node(c + 1, r)));
            }
            if r + 1 < rows {
                links.push((node(c, r), node(c, r + 1)));
            }
        }
    }
    for i in (1..links.len()).rev() {
        let j = rng.random_range(0..=i);
        links.swap(i, j);
    }
    let mut parent: Vec<usize> = (0..cols * rows).collect();
    fn find(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    let mut chosen = Vec::new();
    let mut spare = Vec::new();
    for &(a, b) in &links {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra == rb {
            spare.push((a, b));
        } else {
            parent[ra] = rb;
            chosen.push((a, b));
        }
    }
    // At least one extra link, so the network has a loop to drive around (the lattice finds
    // no viable circling in a pocket below about 2.6 m).
    let before = chosen.len();
    for &l in &spare {
        if rng.random_bool(p.extra_links) {
            chosen.push(l);
        }
    }
    if chosen.len() == before && !spare.is_empty() {
        chosen.push(spare[0]);
    }
    let mut degree = vec![0_usize; cols * rows];
    for &(a, b) in &chosen {
        degree[a] += 1;
        degree[b] += 1;
    }
    let pos = |v: usize| [(v % cols) as f64 * p.pitch, (v / cols) as f64 * p.pitch];
    let hl = 0.5 * p.lane_width;
    let mut free: Vec<Rect> = Vec::new();
    for &(a, b) in &chosen {
        let (pa, pb) = (pos(a), pos(b));
        free.push([
            pa[0].min(pb[0]) - hl,
            pa[1].min(pb[1]) - hl,
            pa[0].max(pb[0]) + hl,
            pa[1].max(pb[1]) + hl,
        ]);
    }
    for (v, &d) in degree.iter().enumerate() {
        if d == 1 {
            let c = pos(v);
            let h = 0.5 * p.pocket;
            free.push([c[0] - h, c[1] - h, c[0] + h, c[1] + h]);
        }
    }
    let boxes = walls_around(&free, p.wall);
    // Spawn: the middle of a random link, heading along it.
    let (a, b) = chosen[rng.random_range(0..chosen.len())];
    let (pa, pb) = (pos(a), pos(b));
    let spawn = Pose::new(
        0.5 * (pa[0] + pb[0]),
        0.5 * (pa[1] + pb[1]),
        (pb[1] - pa[1]).atan2(pb[0] - pa[0]),
    );
    let [x0, y0, x1, y1] = bounds_of(&free.iter().flat_map(|&r| rect_poly(r)).collect::<Vec<_>>());
    Ok(Candidate {
        spec: WorldSpec {
            spawn: Some(spawn_spec(spawn)),
            spawn_region: Some(region_spec([x0, y0, x1, y1])),
            boxes,
            ..WorldSpec::default()
        },
        lane: None,
    })
}
