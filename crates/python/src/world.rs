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

/// A validated world (walls, cylinders, polygons, a spawn pose).
#[pyclass(module = "kernelnav._native", name = "World", frozen)]
#[derive(Debug, Clone)]
pub struct PyWorld {
    pub(crate) world: Arc<sim2d::World>,
}

#[pymethods]
impl PyWorld {
    /// Reads and validates a world file (the TOML format of docs/worlds.md).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        Ok(Self {
            world: Arc::new(sim2d::World::load(&path).py()?),
        })
    }

    /// Parses world TOML text; `origin` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_toml(text: &str, origin: &str) -> PyResult<Self> {
        Ok(Self {
            world: Arc::new(sim2d::World::from_toml_str(text, origin).py()?),
        })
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
