//! Worlds: loaded from a file, parsed from TOML text, or one of the paper's four worlds,
//! embedded in the package so that an installed wheel needs no repository checkout.

use std::path::PathBuf;
use std::sync::Arc;

use pyo3::prelude::*;

use crate::error::{IntoPy, value_error};

/// The paper's worlds, by name, as shipped in `worlds/`.
const PAPER: [(&str, &str); 4] = [
    ("round", include_str!("../../../worlds/round.toml")),
    ("maze", include_str!("../../../worlds/maze.toml")),
    ("circuit2", include_str!("../../../worlds/circuit2.toml")),
    ("circuit1", include_str!("../../../worlds/circuit1.toml")),
];

/// The names of the paper's four worlds.
#[pyfunction]
pub fn paper_worlds() -> Vec<&'static str> {
    PAPER.iter().map(|(n, _)| *n).collect()
}

/// The TOML text of one of the paper's worlds (to write it out, e.g. for `train`).
#[pyfunction]
pub fn paper_world_toml(name: &str) -> PyResult<&'static str> {
    PAPER
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .ok_or_else(|| {
            value_error(format!(
                "unknown paper world {name:?}; expected one of {:?}",
                paper_worlds()
            ))
        })
}

/// A world as `train` and `Policy.evaluate` take it: a path to a world file, the name of one of
/// the paper's worlds ("maze"; when no such file exists), or a `World`. Returns the file to
/// read, written into `tmp` for a name or a `World`.
pub fn world_file(arg: &Bound<'_, PyAny>, tmp: &std::path::Path) -> PyResult<PathBuf> {
    let write = |name: &str, text: &str| -> PyResult<PathBuf> {
        let stem: String = name
            .chars()
            .map(|c| {
                if c.is_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let path = tmp.join(format!(
            "{}.toml",
            if stem.is_empty() { "world" } else { &stem }
        ));
        std::fs::write(&path, text)
            .map_err(|source| sim2d::Error::Io {
                path: path.display().to_string(),
                source,
            })
            .py()?;
        Ok(path)
    };
    if let Ok(w) = arg.cast::<PyWorld>() {
        let w = w.get();
        return write(w.world.name(), &w.text);
    }
    let path: PathBuf = arg.extract().map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err(
            "world: expected a path, the name of one of the paper's worlds or a World",
        )
    })?;
    if !path.exists()
        && let Some(name) = path.to_str()
        && let Ok(text) = paper_world_toml(name)
    {
        return write(name, text);
    }
    Ok(path)
}

/// A validated world (walls, cylinders, polygons, a spawn pose), with the TOML text it was
/// read from (what pickling and `copy.deepcopy` carry).
#[pyclass(module = "kernelnav._native", name = "World", frozen)]
#[derive(Debug, Clone)]
pub struct PyWorld {
    pub(crate) world: Arc<sim2d::World>,
    pub(crate) text: Arc<str>,
}

impl PyWorld {
    /// The world of `text`, named `origin` in errors.
    pub(crate) fn parse(text: &str, origin: &str) -> PyResult<Self> {
        Ok(Self {
            world: Arc::new(sim2d::World::from_toml_str(text, origin).py()?),
            text: text.into(),
        })
    }
}

#[pymethods]
impl PyWorld {
    /// Reads and validates a world file (the TOML format of docs/worlds.md).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let label = path.display().to_string();
        let bytes = std::fs::read(&path)
            .map_err(|source| sim2d::Error::Io {
                path: label.clone(),
                source,
            })
            .py()?;
        let text = sim2d::world_text(bytes, &label).py()?;
        Self::parse(&text, &label)
    }

    /// Parses world TOML text; `origin` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_toml(text: &str, origin: &str) -> PyResult<Self> {
        Self::parse(text, origin)
    }

    /// The TOML text the world was read from.
    #[getter]
    fn toml(&self) -> &str {
        &self.text
    }

    /// Pickling (and `copy.deepcopy`): the world's text and origin.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String, String))> {
        let me = slf.get();
        let from_toml = slf.get_type().getattr("from_toml")?;
        Ok((
            from_toml,
            (me.text.to_string(), me.world.origin().to_string()),
        ))
    }

    /// Worlds are equal when their text and origin are.
    fn __eq__(&self, other: &Self) -> bool {
        self.text == other.text && self.world.origin() == other.world.origin()
    }

    fn __hash__(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.text.hash(&mut h);
        self.world.origin().hash(&mut h);
        h.finish()
    }

    /// A ROS map_server occupancy map as a world (as `cargo xtask import-map`): `yaml` names
    /// the map's YAML file (image, resolution, origin, negate, occupied_thresh, free_thresh;
    /// PGM or PNG image); `scale` multiplies its resolution; `spawn` (x, y, yaw) defaults to
    /// the free cell farthest from any obstacle; `unknown` cells are "obstacle" (default) or
    /// "free". Occupied cells are merged into rectangles.
    #[staticmethod]
    #[pyo3(signature = (yaml, scale = None, spawn = None, unknown = "obstacle"))]
    fn from_ros_map(
        yaml: PathBuf,
        scale: Option<f64>,
        spawn: Option<(f64, f64, f64)>,
        unknown: &str,
    ) -> PyResult<Self> {
        let opts = sim2d::import::MapOptions {
            scale,
            spawn,
            unknown: unknown.parse().map_err(value_error)?,
        };
        let map = sim2d::import::import_ros_map(&yaml, &opts).py()?;
        let text = toml::to_string(&map.spec)
            .map_err(|e| value_error(format!("{}: {e}", yaml.display())))?;
        Self::parse(&text, &yaml.display().to_string())
    }

    /// One of the paper's worlds ("round", "maze", "circuit2", "circuit1"), embedded.
    #[staticmethod]
    fn paper(name: &str) -> PyResult<Self> {
        Self::from_toml(paper_world_toml(name)?, &format!("{name}.toml"))
    }

    /// The world's name.
    #[getter]
    fn name(&self) -> &str {
        self.world.name()
    }

    /// Where it came from (a file path or the origin given).
    #[getter]
    fn origin(&self) -> &str {
        self.world.origin()
    }

    /// Bounding box of the obstacles: (xmin, ymin, xmax, ymax), metres.
    #[getter]
    fn bounds(&self) -> (f64, f64, f64, f64) {
        let [a, b, c, d] = self.world.bounds();
        (a, b, c, d)
    }

    /// The spawn pose (x, y, yaw).
    #[getter]
    fn spawn(&self) -> (f64, f64, f64) {
        let p = self.world.spawn();
        (p.x, p.y, p.yaw)
    }

    /// Distance from (x, y) to the nearest obstacle surface, metres.
    fn clearance(&self, x: f64, y: f64) -> f64 {
        self.world.clearance(x, y)
    }

    /// An SVG drawing of the world.
    fn to_svg(&self) -> String {
        sim2d::Picture::new(&self.world).to_svg()
    }

    fn __repr__(&self) -> String {
        format!(
            "World({:?}, origin={:?})",
            self.world.name(),
            self.world.origin()
        )
    }
}
