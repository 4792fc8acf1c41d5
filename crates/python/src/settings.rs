//! Python dicts as TOML tables, so that simulator settings and training configs given from
//! Python go through exactly the parser (and error messages) of the config files.

use knaf::{SimSettings, TrainConfig};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::error::{Family, IntoPy, value_error};

/// A Python value (dict, list, str, int, float, bool) as TOML; `at` names it in errors.
fn to_toml(v: &Bound<'_, PyAny>, at: &str) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        Ok(toml::Value::Boolean(v.extract()?))
    } else if v.is_instance_of::<PyInt>() {
        Ok(toml::Value::Integer(v.extract()?))
    } else if v.is_instance_of::<PyFloat>() {
        Ok(toml::Value::Float(v.extract()?))
    } else if v.is_instance_of::<PyString>() {
        Ok(toml::Value::String(v.extract()?))
    } else if let Ok(d) = v.cast::<PyDict>() {
        Ok(toml::Value::Table(to_table(d, at)?))
    } else if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, item) in v.try_iter()?.enumerate() {
            out.push(to_toml(&item?, &format!("{at}[{i}]"))?);
        }
        Ok(toml::Value::Array(out))
    } else if let Ok(x) = v.extract::<f64>() {
        // numpy scalars and other numbers
        Ok(toml::Value::Float(x))
    } else {
        Err(PyTypeError::new_err(format!(
            "{at}: expected a dict, list, str, int, float or bool, got {}",
            v.get_type().name()?
        )))
    }
}

fn to_table(d: &Bound<'_, PyDict>, at: &str) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("{at}: keys must be strings")))?;
        let path = if at.is_empty() {
            key.clone()
        } else {
            format!("{at}.{key}")
        };
        if v.is_none() {
            continue; // None = "use the default"
        }
        t.insert(key, to_toml(&v, &path)?);
    }
    Ok(t)
}

/// A dict as TOML text.
pub fn dict_to_toml_text(d: &Bound<'_, PyDict>, what: &str) -> PyResult<String> {
    let t = to_table(d, what)?;
    toml::to_string(&t).map_err(|e| value_error(format!("{what}: {e}")))
}

/// Simulator settings from a dict with the keys of a config file's `[sim]` table (missing
/// keys take their defaults).
pub fn sim_settings(d: Option<&Bound<'_, PyDict>>) -> PyResult<SimSettings> {
    let Some(d) = d else {
        return Ok(SimSettings::default());
    };
    let text = dict_to_toml_text(d, "sim")?;
    toml::from_str(&text).map_err(|e| Family::Config.err(format!("sim settings: {}", e.message())))
}

/// A training config: `None` (the default config), a path to a TOML file, or a dict with the
/// keys of one.
pub fn train_config(config: Option<&Bound<'_, PyAny>>) -> PyResult<TrainConfig> {
    let Some(c) = config else {
        return Ok(TrainConfig::default());
    };
    if let Ok(d) = c.cast::<PyDict>() {
        let text = dict_to_toml_text(d, "config")?;
        let cfg: TrainConfig = toml::from_str(&text)
            .map_err(|e| Family::Config.err(format!("config: {}", e.message())))?;
        cfg.validate().py()?;
        return Ok(cfg);
    }
    let path: std::path::PathBuf = c.extract().map_err(|_| {
        PyTypeError::new_err("config: expected a path to a TOML file, a dict or None")
    })?;
    TrainConfig::load(&path).py()
}
