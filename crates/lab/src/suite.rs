//! Suites of worlds for the held-out benchmark and for training specialists: a manifest of
//! generated worlds (`worlds/heldout/manifest.toml`), the paper's worlds as a control, and the
//! start poses each world is tested from; [`generate_suite`] generates a manifest's worlds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde::Deserialize;
use sim2d::svg::contact_sheet;
use sim2d::{Drivability, Family, FamilyParams, Generated, LatticeParams, Picture, Pose, World};

use crate::error::{Error, Result};
use crate::heldout::SuiteWorld;
use crate::paper;

/// One `[[world]]` of a manifest: a generated world's name, family, seed and parameters.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestEntry {
    /// The world's name; its file is `<name>.toml` beside the manifest.
    pub name: String,
    /// The generator family.
    pub family: String,
    /// The generator seed.
    pub seed: u64,
    /// Family parameters that differ from the defaults.
    #[serde(default)]
    pub params: BTreeMap<String, toml::Value>,
}

impl ManifestEntry {
    /// The generator parameters: the family's defaults with this entry's overrides.
    pub fn family_params(&self) -> Result<FamilyParams> {
        let bad = |message: String| Error::Invalid {
            what: "manifest",
            message: format!("world {:?}: {message}", self.name),
        };
        let family: Family = self.family.parse().map_err(|e| bad(format!("{e}")))?;
        let mut params = FamilyParams::defaults(family);
        for (k, v) in &self.params {
            let value = match v {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                other => return Err(bad(format!("parameter {k} must be a number, got {other}"))),
            };
            params.set(k, value).map_err(|e| bad(format!("{e}")))?;
        }
        Ok(params)
    }
}

/// The parameters of `family`: its defaults with `assignments` applied in order, each
/// `name=value` as `--param` spells it (`lane_width=1.5`).
///
/// # Errors
/// An assignment without `=` (the message lists the family's parameters), a name or value
/// the family does not take, or a name set twice.
pub fn family_params(family: Family, assignments: &[String]) -> Result<FamilyParams> {
    let mut params = FamilyParams::defaults(family);
    let mut seen = std::collections::HashSet::new();
    for kv in assignments {
        let bad = |message: String| Error::Invalid {
            what: "--param",
            message,
        };
        let Some((k, v)) = kv.split_once('=') else {
            let help = family.params_help();
            return Err(bad(format!("{kv:?}: expected name=value\n{help}")));
        };
        if !seen.insert(k.trim()) {
            return Err(bad(format!("{kv}: {} is set twice", k.trim())));
        }
        params
            .set_str(k.trim(), v)
            .map_err(|e| bad(format!("{kv}: {e}")))?;
    }
    Ok(params)
}

/// A manifest file: the worlds, and the seed of the random start poses.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Seed of the start poses drawn in each world (mixed with the world's name).
    #[serde(default)]
    pub start_seed: u64,
    /// The worlds.
    pub world: Vec<ManifestEntry>,
}

impl Manifest {
    /// Reads a manifest; names must be unique plain file names, none of whose world file
    /// (`NAME.toml` beside the manifest) would be the manifest itself.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
        let m: Manifest = toml::from_str(&text).map_err(|e| Error::Invalid {
            what: "manifest",
            message: format!("{}: {e}", path.display()),
        })?;
        let mut seen = std::collections::HashSet::new();
        for e in &m.world {
            if e.name.is_empty() || e.name.contains(['/', '\\']) || e.name.starts_with('.') {
                return Err(Error::Invalid {
                    what: "manifest",
                    message: format!(
                        "{}: world name {:?} is not a plain file name",
                        path.display(),
                        e.name
                    ),
                });
            }
            if !seen.insert(e.name.clone()) {
                return Err(Error::Invalid {
                    what: "manifest",
                    message: format!("{}: world {:?} is listed twice", path.display(), e.name),
                });
            }
            // Compared without case: on a case-insensitive file system `Manifest.toml` is
            // the manifest too.
            let own = path.file_name().map(|f| f.to_string_lossy().to_lowercase());
            if own == Some(format!("{}.toml", e.name).to_lowercase()) {
                return Err(Error::Invalid {
                    what: "manifest",
                    message: format!(
                        "{}: world {:?} would be written over the manifest itself; rename it",
                        path.display(),
                        e.name
                    ),
                });
            }
        }
        Ok(m)
    }
}

/// FNV-1a of a name, to give each world its own stream of start poses.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The start poses of `world`: its spawn, then `random` poses drawn from its viability kernel
/// (poses from which this robot can drive forever without a crash) with `seed`.
pub fn starts(world: &World, random: usize, seed: u64) -> Result<Vec<Pose>> {
    let kernel = Drivability::check(world, &LatticeParams::default())?;
    let mut poses = vec![world.spawn()];
    let drawn = kernel.viable_poses(random, seed ^ name_hash(world.name()));
    if drawn.len() < random {
        return Err(Error::Invalid {
            what: "starts",
            message: format!(
                "{}: only {} viable start poses, {random} wanted",
                world.origin(),
                drawn.len()
            ),
        });
    }
    poses.extend(drawn);
    Ok(poses)
}

/// The worlds of the manifest at `path` (files beside it, family as listed), each with its
/// spawn and `random` start poses.
pub fn load(path: &Path, random: usize) -> Result<Vec<SuiteWorld>> {
    let m = Manifest::load(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    m.world
        .iter()
        .map(|e| {
            let file = dir.join(format!("{}.toml", e.name));
            let w = World::load(&file)?;
            Ok(SuiteWorld {
                name: e.name.clone(),
                family: e.family.clone(),
                starts: starts(&w, random, m.start_seed)?,
                path: file,
            })
        })
        .collect()
}

/// The manifest at `path`, the directory its world files lie in, and each world's parameters.
fn open_manifest(path: &Path) -> Result<(Manifest, PathBuf, Vec<FamilyParams>)> {
    let m = Manifest::load(path)?;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let params = m
        .world
        .iter()
        .map(ManifestEntry::family_params)
        .collect::<Result<_>>()?;
    Ok((m, dir, params))
}

/// Checks that every world file of the manifest at `path` is what the manifest generates: each
/// world is generated again (in parallel) and its file text compared, so that a stale file
/// (from an edited manifest, or edited by hand) is never scored as the suite's world.
///
/// # Errors
/// [`Error::BadFile`] naming the first file that differs, or one that cannot be read; as
/// [`generate_suite`] for a manifest that does not load or a world that cannot be generated.
pub fn verify(path: &Path) -> Result<()> {
    let (m, dir, params) = open_manifest(path)?;
    let regenerate = format!(
        "regenerate it with `cargo xtask gen-suite --manifest {}`",
        path.display()
    );
    m.world
        .par_iter()
        .zip(&params)
        .map(|(e, p)| {
            let file = dir.join(format!("{}.toml", e.name));
            let text = std::fs::read_to_string(&file).map_err(|err| Error::BadFile {
                path: file.clone(),
                message: format!("{err}; {regenerate}"),
            })?;
            let want = GeneratedWorld::generate(&file, Some(&e.name), p, e.seed)?;
            if want.generated.to_toml() == text {
                Ok(())
            } else {
                Err(Error::BadFile {
                    path: file,
                    message: format!(
                        "is not the world the manifest generates (world {:?}, family {}, seed \
                         {}): {regenerate}",
                        e.name, e.family, e.seed
                    ),
                })
            }
        })
        .collect::<Result<Vec<()>>>()?;
    Ok(())
}

/// Any world files as a suite (family `file`, named by their stems): each with its spawn and
/// `random` start poses of its viability kernel, drawn with `seed` (as [`load`] draws a
/// manifest's with its `start_seed`), so that the held-out protocol runs on a user's own maps.
///
/// # Errors
/// A world that does not load or validate, or whose viability kernel has too few poses;
/// [`Error::Invalid`] for two files of one stem (their rows would be mixed up) or no files.
pub fn from_files(paths: &[PathBuf], random: usize, seed: u64) -> Result<Vec<SuiteWorld>> {
    if paths.is_empty() {
        return Err(Error::Invalid {
            what: "worlds",
            message: "no world files given".into(),
        });
    }
    let names: Vec<String> = paths.iter().map(|p| crate::policies::stem(p)).collect();
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(Error::Invalid {
                what: "worlds",
                message: format!(
                    "two world files named {n:?} ({} and another): rename one",
                    paths[i].display()
                ),
            });
        }
    }
    paths
        .par_iter()
        .zip(names)
        .map(|(file, name)| {
            let w = World::load(file)?;
            Ok(SuiteWorld {
                name,
                family: "file".into(),
                starts: starts(&w, random, seed)?,
                path: file.clone(),
            })
        })
        .collect()
}

/// The paper's four worlds as a control (family `paper`), each with its spawn and `random`
/// start poses drawn with `seed`.
pub fn paper_worlds(worlds_dir: &Path, random: usize, seed: u64) -> Result<Vec<SuiteWorld>> {
    paper::WORLDS
        .iter()
        .map(|name| {
            let file: PathBuf = paper::world_file(worlds_dir, name);
            let w = World::load(&file)?;
            Ok(SuiteWorld {
                name: (*name).to_string(),
                family: "paper".into(),
                starts: starts(&w, random, seed)?,
                path: file,
            })
        })
        .collect()
}

/// One generated world, the file it belongs in and how long generating it took.
#[derive(Clone, Debug)]
pub struct GeneratedWorld {
    /// Where the world file goes.
    pub path: PathBuf,
    /// The world and its validation.
    pub generated: Generated,
    /// Seconds spent generating (and validating) it.
    pub secs: f64,
}

impl GeneratedWorld {
    /// Generates the world of `params` and `seed` for the file `path`, named `name` (default:
    /// the file's stem, else `<family>-<seed>`), and times it.
    ///
    /// # Errors
    /// The generator's: parameters impossible together, or no valid world in its attempts.
    pub fn generate(
        path: &Path,
        name: Option<&str>,
        params: &FamilyParams,
        seed: u64,
    ) -> Result<Self> {
        let name = name.map_or_else(
            || {
                path.file_stem().map_or_else(
                    || format!("{}-{seed}", params.family()),
                    |s| s.to_string_lossy().into_owned(),
                )
            },
            str::to_owned,
        );
        let t = Instant::now();
        let generated = sim2d::generate(&name, params, seed)?;
        Ok(Self {
            path: path.to_path_buf(),
            generated,
            secs: t.elapsed().as_secs_f64(),
        })
    }

    /// One line about it: its file, obstacles, attempt, viable states and time.
    #[must_use]
    pub fn summary(&self) -> String {
        let g = &self.generated;
        let r = g.report();
        format!(
            "{}: {} obstacles, attempt {}, {} of {} free states viable ({:.3}), {:.2} s",
            self.path.display(),
            g.world.obstacles().len(),
            g.attempt,
            r.viable_states,
            r.free_states,
            r.viable_fraction,
            self.secs
        )
    }
}

/// Every world of a manifest, generated, and its contact sheet.
#[derive(Clone, Debug)]
pub struct GeneratedSuite {
    /// The worlds in the manifest's order, each with its file beside the manifest.
    pub worlds: Vec<GeneratedWorld>,
    /// Where the contact sheet goes: `contact-sheet.svg` beside the manifest.
    pub sheet_path: PathBuf,
    /// The contact sheet's SVG text: every world in a grid of 6 columns of 320 px.
    pub contact_sheet: String,
}

/// The manifest entry `e`'s world (parameters `p`), for its file `<name>.toml` in `dir`; an
/// error names the world.
fn generate_entry(dir: &Path, e: &ManifestEntry, p: &FamilyParams) -> Result<GeneratedWorld> {
    let path = dir.join(format!("{}.toml", e.name));
    GeneratedWorld::generate(&path, Some(&e.name), p, e.seed).map_err(|err| Error::Invalid {
        what: "manifest",
        message: format!("world {:?}: {err}", e.name),
    })
}

/// Generates every world of the manifest at `manifest` in parallel; nothing is written.
///
/// # Errors
/// The manifest does not load or names bad parameters, or a world cannot be generated.
pub fn generate_suite(manifest: &Path) -> Result<GeneratedSuite> {
    let (m, dir, params) = open_manifest(manifest)?;
    let worlds: Vec<GeneratedWorld> = m
        .world
        .par_iter()
        .zip(&params)
        .map(|(e, p)| generate_entry(&dir, e, p))
        .collect::<Result<_>>()?;
    let pictures: Vec<Picture<'_>> = worlds
        .iter()
        .map(|w| Picture::new(&w.generated.world))
        .collect();
    Ok(GeneratedSuite {
        contact_sheet: contact_sheet(&pictures, 6, 320.0),
        sheet_path: dir.join("contact-sheet.svg"),
        worlds,
    })
}

/// What [`write_suite`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WrittenSuite {
    /// The world files, in the manifest's order.
    pub worlds: Vec<PathBuf>,
    /// The contact sheet, `contact-sheet.svg` beside the manifest.
    pub sheet_path: PathBuf,
}

/// Generates every world of the manifest at `manifest` and writes them beside it with their
/// contact sheet, what `cargo xtask gen-suite` does. The worlds are generated a chunk at a time
/// in parallel, each written and drawn onto the sheet and then dropped, so memory does not
/// grow with the suite. Everything is written as one result ([`crate::Staged`]): the earlier
/// world files and sheet stay as they were until every new one is written. `report` gets
/// each world's summary line ([`GeneratedWorld::summary`], with its final path), in order.
///
/// # Errors
/// As [`generate_suite`], or a file that could not be written.
pub fn write_suite(manifest: &Path, report: &mut dyn FnMut(&str)) -> Result<WrittenSuite> {
    use std::io::Write as _;
    let (m, dir, params) = open_manifest(manifest)?;
    let staged = crate::Staged::new(&dir)?;
    let sheet_path = dir.join("contact-sheet.svg");
    let sheet_file = staged.path(&sheet_path)?;
    let file = std::fs::File::create(&sheet_file).map_err(Error::io(&sheet_file))?;
    let io = |e| Error::io(&sheet_file)(e);
    let mut sheet =
        sim2d::svg::ContactSheet::new(std::io::BufWriter::new(file), m.world.len(), 6, 320.0)
            .map_err(io)?;
    let chunk = 2 * rayon::current_num_threads().max(1);
    let mut worlds = Vec::with_capacity(m.world.len());
    for (entries, params) in m.world.chunks(chunk).zip(params.chunks(chunk)) {
        let generated: Vec<GeneratedWorld> = entries
            .par_iter()
            .zip(params)
            .map(|(e, p)| generate_entry(&dir, e, p))
            .collect::<Result<_>>()?;
        for w in generated {
            w.generated.write(staged.path(&w.path)?)?;
            sheet.push(&Picture::new(&w.generated.world)).map_err(io)?;
            report(&w.summary());
            worlds.push(w.path);
        }
    }
    sheet.finish().map_err(io)?.flush().map_err(io)?;
    staged.commit(&[])?;
    Ok(WrittenSuite { worlds, sheet_path })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignments_set_parameters_and_bad_ones_name_themselves() {
        let p = family_params(
            Family::OpenRoom,
            &["width = 4".into(), "cylinders=2".into()],
        )
        .unwrap();
        let mut want = FamilyParams::defaults(Family::OpenRoom);
        want.set("width", 4.0).unwrap();
        want.set("cylinders", 2.0).unwrap();
        assert_eq!(p, want);
        let e = family_params(Family::OpenRoom, &["width".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"width\": expected name=value"), "{e}");
        assert!(e.contains(&Family::OpenRoom.params_help()), "{e}");
        let e = family_params(Family::Zigzag, &["width=99".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("width=99") && e.contains("[3, 10]"), "{e}");
        let e = family_params(Family::OpenRoom, &["width=4".into(), "width = 5".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("width is set twice"), "{e}");
    }
}
