//! Occupancy maps as worlds: a ROS `map_server` map (a YAML file naming an image, PGM in P5 or
//! P2, or PNG, with its resolution, origin and thresholds) turned into a [`WorldSpec`] whose
//! obstacles are boxes, the occupied cells merged into rectangles (a run of occupied cells in
//! a row, extended over the following rows while they have the same run), so that an office
//! floor of a million cells becomes thousands of boxes.
//!
//! Cells are classified as `map_server`'s trinary mode does: with `p` the pixel's darkness
//! (`(255 - v) / 255`, or `v / 255` with `negate: 1`), a cell is occupied when `p >
//! occupied_thresh`, free when `p < free_thresh`, and unknown otherwise; unknown cells are
//! obstacles unless [`Unknown::Free`] says otherwise (a robot must not drive into the unmapped).
//! Image row 0 is the map's top (largest y); cell (i, j) spans `origin + R(yaw) [i, i + 1] x [j,
//! j + 1] * resolution`.

use std::path::{Path, PathBuf};

use yaml_rust2::{Yaml, YamlLoader};

use crate::error::{Error, Result};
use crate::world::{BoxSpec, PoseSpec, WorldSpec};

/// The most cells a map may have (its image is decoded whole).
pub const MAX_CELLS: u64 = 100_000_000;

/// What unknown cells become.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Unknown {
    /// Obstacles (the default).
    #[default]
    Obstacle,
    /// Free space.
    Free,
}

impl std::str::FromStr for Unknown {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "obstacle" => Ok(Unknown::Obstacle),
            "free" => Ok(Unknown::Free),
            _ => Err(format!(
                "unknown cells: expected obstacle or free, got {s:?}"
            )),
        }
    }
}

/// How a map becomes a world.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MapOptions {
    /// Multiplies the map's resolution (metres per cell): 2 makes the world twice as large.
    /// `None` keeps it.
    pub scale: Option<f64>,
    /// The spawn pose (x, y, yaw) in the world's metres; `None` puts it at the free cell
    /// farthest from any obstacle cell, facing +x.
    pub spawn: Option<(f64, f64, f64)>,
    /// What unknown cells become.
    pub unknown: Unknown,
}

/// A map turned into a world, with what it counted.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportedMap {
    /// The world (not validated: [`crate::World::from_spec`] does that).
    pub spec: WorldSpec,
    /// The image's width and height, cells.
    pub cells: (u32, u32),
    /// Cells that became obstacles (occupied, and unknown ones as obstacles).
    pub obstacle_cells: u64,
    /// The metres per cell used (the map's resolution times the scale).
    pub resolution: f64,
}

/// The map's YAML fields.
struct MapYaml {
    image: PathBuf,
    resolution: f64,
    origin: (f64, f64, f64),
    negate: bool,
    occupied: f64,
    free: f64,
}

fn bad(path: &Path, message: String) -> Error {
    Error::Parse {
        path: path.display().to_string(),
        message,
    }
}

fn number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Real(s) => s.parse().ok(),
        Yaml::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn read_yaml(path: &Path) -> Result<MapYaml> {
    let text = std::fs::read(path).map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })?;
    let text = crate::world::world_text(text, &path.display().to_string())?;
    let docs = YamlLoader::load_from_str(&text).map_err(|e| bad(path, format!("YAML: {e}")))?;
    let doc = docs
        .first()
        .filter(|d| d.as_hash().is_some())
        .ok_or_else(|| bad(path, "expected a YAML mapping of the map's fields".into()))?;
    let field = |name: &str| -> Result<&Yaml> {
        match &doc[name] {
            Yaml::BadValue => Err(bad(path, format!("{name}: missing"))),
            v => Ok(v),
        }
    };
    let num = |name: &str| -> Result<f64> {
        number(field(name)?)
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(path, format!("{name}: expected a finite number")))
    };
    let image = field("image")?
        .as_str()
        .ok_or_else(|| bad(path, "image: expected a file name".into()))?;
    let image = path.parent().unwrap_or(Path::new("")).join(image);
    let resolution = num("resolution")?;
    if resolution <= 0.0 {
        return Err(bad(
            path,
            format!("resolution: must be > 0 (metres per cell), got {resolution}"),
        ));
    }
    let origin = match field("origin")?.as_vec().map(|v| v.as_slice()) {
        Some([x, y, yaw]) => match (number(x), number(y), number(yaw)) {
            (Some(x), Some(y), Some(yaw)) if x.is_finite() && y.is_finite() && yaw.is_finite() => {
                (x, y, yaw)
            }
            _ => return Err(bad(path, "origin: expected three finite numbers".into())),
        },
        _ => return Err(bad(path, "origin: expected [x, y, yaw]".into())),
    };
    let negate = match &doc["negate"] {
        Yaml::BadValue => false,
        Yaml::Integer(0) | Yaml::Boolean(false) => false,
        Yaml::Integer(1) | Yaml::Boolean(true) => true,
        _ => return Err(bad(path, "negate: expected 0 or 1".into())),
    };
    let occupied = num("occupied_thresh")?;
    let free = num("free_thresh")?;
    if !(0.0..=1.0).contains(&occupied) || !(0.0..=1.0).contains(&free) || free > occupied {
        return Err(bad(
            path,
            format!(
                "free_thresh and occupied_thresh: need 0 <= free_thresh <= occupied_thresh <= \
                 1, got {free} and {occupied}"
            ),
        ));
    }
    match &doc["mode"] {
        Yaml::BadValue => {}
        Yaml::String(m) if m == "trinary" => {}
        other => {
            return Err(bad(
                path,
                format!("mode: only trinary maps are read, got {other:?}"),
            ));
        }
    }
    Ok(MapYaml {
        image,
        resolution,
        origin,
        negate,
        occupied,
        free,
    })
}

/// Reads the map at `yaml` (a ROS `map_server` YAML file) and turns it into a world named
/// after the file's stem.
///
/// # Errors
/// [`Error::Io`] for a file that cannot be read; [`Error::Parse`] naming the YAML file and the
/// field (missing, wrong type, a resolution that is not > 0, thresholds out of order, a mode
/// other than trinary) or the image and its problem (not PGM or PNG, truncated, more than
/// [`MAX_CELLS`] cells, no free cell for the spawn).
pub fn import_ros_map(yaml: &Path, opts: &MapOptions) -> Result<ImportedMap> {
    let map = read_yaml(yaml)?;
    let scale = opts.scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(bad(
            yaml,
            format!("scale: must be finite and > 0, got {scale}"),
        ));
    }
    let bytes = std::fs::read(&map.image).map_err(|source| Error::Io {
        path: map.image.display().to_string(),
        source,
    })?;
    let bad_image = |message: String| bad(&map.image, message);
    let reader = || -> Result<image::ImageReader<std::io::Cursor<&[u8]>>> {
        let mut r = image::ImageReader::new(std::io::Cursor::new(bytes.as_slice()))
            .with_guessed_format()
            .map_err(|e| bad_image(e.to_string()))?;
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(4 * MAX_CELLS);
        r.limits(limits);
        Ok(r)
    };
    let (w, h) = reader()?
        .into_dimensions()
        .map_err(|e| bad_image(format!("not a readable PGM or PNG image: {e}")))?;
    if u64::from(w) * u64::from(h) > MAX_CELLS {
        return Err(bad_image(format!(
            "{w} x {h} cells is more than {MAX_CELLS}"
        )));
    }
    let img = reader()?
        .decode()
        .map_err(|e| bad_image(format!("not a readable PGM or PNG image: {e}")))?
        .into_luma8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w == 0 || h == 0 {
        return Err(bad_image("the image has no cells".into()));
    }
    // blocked[row * w + col], row 0 at the map's bottom (smallest y).
    let mut blocked = vec![false; w * h];
    let mut free_cells = 0u64;
    for (col, r, px) in img.enumerate_pixels() {
        let v = f64::from(px.0[0]) / 255.0;
        let p = if map.negate { v } else { 1.0 - v };
        let state = if p > map.occupied {
            true
        } else if p < map.free {
            false
        } else {
            opts.unknown == Unknown::Obstacle
        };
        let row = h - 1 - r as usize;
        blocked[row * w + col as usize] = state;
        free_cells += u64::from(!state);
    }
    if free_cells == 0 {
        return Err(bad_image("no free cell: nowhere to drive".into()));
    }
    let res = map.resolution * scale;
    let (ox, oy, oyaw) = (map.origin.0 * scale, map.origin.1 * scale, map.origin.2);
    let (c, s) = (oyaw.cos(), oyaw.sin());
    let to_world = |u: f64, v: f64| (ox + c * u - s * v, oy + s * u + c * v);
    let boxes: Vec<BoxSpec> = rectangles(&blocked, w, h)
        .into_iter()
        .map(|(x0, x1, y0, y1)| {
            let (u, v) = ((x0 + x1) as f64 / 2.0 * res, (y0 + y1) as f64 / 2.0 * res);
            let (cx, cy) = to_world(u, v);
            BoxSpec {
                name: None,
                cx,
                cy,
                length: (x1 - x0) as f64 * res,
                thickness: (y1 - y0) as f64 * res,
                yaw: oyaw,
            }
        })
        .collect();
    let spawn = match opts.spawn {
        Some((x, y, yaw)) => PoseSpec { x, y, yaw },
        None => {
            let (col, row) = farthest_free(&blocked, w, h);
            let (x, y) = to_world((col as f64 + 0.5) * res, (row as f64 + 0.5) * res);
            PoseSpec { x, y, yaw: oyaw }
        }
    };
    let name = yaml
        .file_stem()
        .map_or_else(|| "map".into(), |s| s.to_string_lossy().into_owned());
    let obstacle_cells = blocked.iter().filter(|&&b| b).count() as u64;
    Ok(ImportedMap {
        spec: WorldSpec {
            name,
            source: Some(format!(
                "ROS map {} ({w} x {h} cells of {} m{}; unknown cells {})",
                yaml.display(),
                map.resolution,
                if scale == 1.0 {
                    String::new()
                } else {
                    format!(", scaled by {scale}")
                },
                match opts.unknown {
                    Unknown::Obstacle => "are obstacles",
                    Unknown::Free => "are free",
                }
            )),
            spawn: Some(spawn),
            spawn_region: None,
            boxes,
            segments: Vec::new(),
            circles: Vec::new(),
            polygons: Vec::new(),
        },
        cells: (w as u32, h as u32),
        obstacle_cells,
        resolution: res,
    })
}

/// The blocked cells as rectangles `[x0, x1) x [y0, y1)`: each row's runs, a run extended over
/// the next rows while they have the same run. Every blocked cell is in exactly one rectangle.
pub fn rectangles(blocked: &[bool], w: usize, h: usize) -> Vec<(usize, usize, usize, usize)> {
    let mut done = Vec::new();
    // Open rectangles by their run: (x0, x1) -> y0.
    let mut open: std::collections::BTreeMap<(usize, usize), usize> = Default::default();
    for y in 0..=h {
        let mut runs = Vec::new();
        if y < h {
            let row = &blocked[y * w..(y + 1) * w];
            let mut x = 0;
            while x < w {
                if row[x] {
                    let start = x;
                    while x < w && row[x] {
                        x += 1;
                    }
                    runs.push((start, x));
                } else {
                    x += 1;
                }
            }
        }
        let mut next = std::collections::BTreeMap::new();
        for run in runs {
            let y0 = open.remove(&run).unwrap_or(y);
            next.insert(run, y0);
        }
        for ((x0, x1), y0) in std::mem::replace(&mut open, next) {
            done.push((x0, x1, y0, y));
        }
    }
    done.sort_by_key(|&(x0, _, y0, _)| (y0, x0));
    done
}

/// The free cell (column, row) farthest from every blocked cell and from the map's edge (a
/// two-pass chamfer distance transform); the first in row order on ties.
fn farthest_free(blocked: &[bool], w: usize, h: usize) -> (usize, usize) {
    const BIG: u32 = u32::MAX / 4;
    let mut d: Vec<u32> = blocked.iter().map(|&b| if b { 0 } else { BIG }).collect();
    let at = |x: usize, y: usize| y * w + x;
    // The edge counts as an obstacle: a cell's distance is at most its distance to the edge.
    for y in 0..h {
        for x in 0..w {
            let edge = (x.min(w - 1 - x).min(y).min(h - 1 - y) as u32 + 1) * 5;
            let i = at(x, y);
            d[i] = d[i].min(edge);
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut v = d[at(x, y)];
            if x > 0 {
                v = v.min(d[at(x - 1, y)] + 5);
            }
            if y > 0 {
                v = v.min(d[at(x, y - 1)] + 5);
                if x > 0 {
                    v = v.min(d[at(x - 1, y - 1)] + 7);
                }
                if x + 1 < w {
                    v = v.min(d[at(x + 1, y - 1)] + 7);
                }
            }
            d[at(x, y)] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let mut v = d[at(x, y)];
            if x + 1 < w {
                v = v.min(d[at(x + 1, y)] + 5);
            }
            if y + 1 < h {
                v = v.min(d[at(x, y + 1)] + 5);
                if x + 1 < w {
                    v = v.min(d[at(x + 1, y + 1)] + 7);
                }
                if x > 0 {
                    v = v.min(d[at(x - 1, y + 1)] + 7);
                }
            }
            d[at(x, y)] = v;
        }
    }
    let mut best = (0, 0, 0u32);
    for y in 0..h {
        for x in 0..w {
            let v = d[at(x, y)];
            if !blocked[at(x, y)] && v > best.2 {
                best = (x, y, v);
            }
        }
    }
    (best.0, best.1)
}
