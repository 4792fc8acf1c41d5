//! Shared test helpers: hand-built worlds with known answers.
#![allow(dead_code)]

use sim2d::World;

/// The message `toml` refuses `text` as a `T` with (a panic if it parses).
pub fn parse_error<T: serde::de::DeserializeOwned + std::fmt::Debug>(text: &str) -> String {
    toml::from_str::<T>(text).unwrap_err().to_string()
}

/// A square room whose inner faces are at x = +-2 and y = +-2 (walls 0.2 thick, overlapping at
/// the corners), plus `extra` TOML appended.
pub fn square_room(extra: &str) -> World {
    let text = format!(
        r#"
name = "square"
[[box]]
name = "east"
cx = 2.1
cy = 0.0
length = 4.4
thickness = 0.2
yaw = 1.5707963267948966
[[box]]
name = "west"
cx = -2.1
cy = 0.0
length = 4.4
thickness = 0.2
yaw = 1.5707963267948966
[[box]]
name = "north"
cx = 0.0
cy = 2.1
length = 4.4
thickness = 0.2
[[box]]
name = "south"
cx = 0.0
cy = -2.1
length = 4.4
thickness = 0.2
{extra}
"#
    );
    World::from_toml_str(&text, "square.toml").unwrap()
}

/// The naive answer for the empty square room: distance from (x, y) along angle `a` to the
/// first inner face.
pub fn square_room_distance(x: f64, y: f64, a: f64) -> f64 {
    let (s, c) = a.sin_cos();
    let mut t = f64::INFINITY;
    if c > 1e-12 {
        t = t.min((2.0 - x) / c);
    }
    if c < -1e-12 {
        t = t.min((-2.0 - x) / c);
    }
    if s > 1e-12 {
        t = t.min((2.0 - y) / s);
    }
    if s < -1e-12 {
        t = t.min((-2.0 - y) / s);
    }
    t
}

pub fn repo_path(rel: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}
