//! Sets of policy files: the one simulator settings a set runs with, composing files into one
//! with its provenance, and the names of the ways to combine policies.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use compose::{ComposeOptions, Method, Resolution, Shares};
use knaf::{Knaf, PolicyFile, Provenance, SimSettings};

use crate::crossval::Combine;
use crate::error::{Error, Result};

/// The simulator settings a set of policies runs with (a composite, a run-time controller, the
/// shield of a set): the first policy's, which every other policy of the set must share.
/// `labels[i]` names policy `i` in the error.
///
/// # Errors
/// [`Error::Invalid`] if the set is empty, or [`Error::SimMismatch`] naming the first policy
/// whose settings differ from the first's and the fields that differ.
pub fn set_sim<'a>(files: &'a [PolicyFile], labels: &[String]) -> Result<&'a SimSettings> {
    let first = files.first().ok_or_else(|| Error::Invalid {
        what: "policies",
        message: "a policy set needs at least one policy".into(),
    })?;
    let sim = first.sim_settings();
    for (i, f) in files.iter().enumerate().skip(1) {
        if f.sim_settings() != sim {
            let label = |i: usize| {
                labels
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("policy {i}"))
            };
            return Err(Error::SimMismatch {
                first: label(0),
                other: label(i),
                fields: sim_differences(sim, f.sim_settings()),
            });
        }
    }
    Ok(sim)
}

/// The `[sim]` keys whose values differ between `a` and `b`, as `key = A vs B`.
fn sim_differences(a: &SimSettings, b: &SimSettings) -> String {
    let table = |s: &SimSettings| match toml::Value::try_from(s) {
        Ok(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    };
    let (ta, tb) = (table(a), table(b));
    let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
    keys.sort();
    keys.dedup();
    let show = |v: Option<&toml::Value>| v.map_or("(none)".to_string(), ToString::to_string);
    keys.into_iter()
        .filter(|k| ta.get(*k) != tb.get(*k))
        .map(|k| format!("{k} = {} vs {}", show(ta.get(k)), show(tb.get(k))))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Policy files loaded from `paths`, each labelled by its path.
///
/// # Errors
/// The first file that does not load, named.
pub fn load_all(paths: &[PathBuf]) -> Result<(Vec<PolicyFile>, Vec<String>)> {
    let files = paths
        .iter()
        .map(|p| PolicyFile::load(p))
        .collect::<knaf::Result<Vec<_>>>()?;
    let labels = paths.iter().map(|p| p.display().to_string()).collect();
    Ok((files, labels))
}

/// Policy files loaded from `paths` ([`load_all`]) for a result to be written to `out`, which
/// must not be one of them (writing it would replace an input).
///
/// # Errors
/// [`Error::Invalid`] naming `out` and the input it would replace; as [`load_all`].
pub fn load_inputs(paths: &[PathBuf], out: &Path) -> Result<(Vec<PolicyFile>, Vec<String>)> {
    let inputs: Vec<&Path> = paths.iter().map(PathBuf::as_path).collect();
    crate::layout::refuse_overwrite(out, &inputs, "policy")?;
    load_all(paths)
}

/// The provenance of a composite of `label` made from `policies` (its seed: Algorithm 2's
/// visiting order, 0 for the methods that visit none; its simulator settings: the set's).
///
/// # Errors
/// As [`set_sim`].
pub fn composite_provenance(
    label: &str,
    policies: &[PolicyFile],
    opts: &ComposeOptions,
) -> Result<Provenance> {
    let labels: Vec<String> = (0..policies.len()).map(|i| format!("policy {i}")).collect();
    Ok(Provenance::composite(
        format!("composite {label}"),
        match opts.method {
            Method::Sequential { seed, .. } => seed,
            Method::Blend(_) | Method::LeastSquares => 0,
        },
        set_sim(policies, &labels)?.clone(),
    ))
}

/// Composes `policies` (labelled `labels`, which make the composite's provenance source,
/// joined by ` + `) by `opts`: what `cargo xtask compose` and Python's `compose` do.
///
/// # Errors
/// As [`set_sim`] when the policies disagree on simulator settings, or the composition's.
pub fn compose_policies(
    policies: &[PolicyFile],
    labels: &[String],
    opts: &ComposeOptions,
) -> Result<PolicyFile> {
    compose_policies_observed(policies, labels, opts, &mut |_| true)
}

/// [`compose_policies`] reporting its progress to `observe`, which stops it by returning
/// false ([`compose::compose_observed`]).
///
/// # Errors
/// As [`compose_policies`], and [`compose::Error::Cancelled`] when `observe` stopped it.
pub fn compose_policies_observed(
    policies: &[PolicyFile],
    labels: &[String],
    opts: &ComposeOptions,
    observe: &mut (dyn FnMut(&compose::Progress) -> bool + Send),
) -> Result<PolicyFile> {
    set_sim(policies, labels)?;
    let models: Vec<&Knaf> = policies.iter().map(|f| &f.model).collect();
    let weights = vec![1.0; models.len()];
    let model = compose::compose_observed(&models, opts, &weights, observe)?;
    let provenance = Provenance {
        source: labels.join(" + "),
        ..composite_provenance("", policies, opts)?
    };
    Ok(PolicyFile { model, provenance })
}

/// Loads the policy files at `paths` and composes them by `opts` ([`compose_policies`]).
///
/// # Errors
/// A file that does not load, or as [`compose_policies`].
pub fn compose_files(paths: &[PathBuf], opts: &ComposeOptions) -> Result<PolicyFile> {
    let (files, labels) = load_all(paths)?;
    compose_policies(&files, &labels, opts)
}

/// The ways to combine policies, by the names the CLI and Python take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum MethodName {
    /// The policies mixed by density (tilted by value) at every pooled atom, then
    /// interpolated (the default).
    Blend,
    /// Algorithm 2, refined to the exact interpolant of its winning atoms.
    Sequential,
    /// Algorithm 2 exactly as the paper's loop (one pass, no refinement).
    SinglePass,
    /// Least squares over all pooled atoms (the authors' first approach).
    LeastSquares,
    /// No merging: act with the densest policy.
    Switching,
    /// No merging: the blend's mixture of the policies' actions, evaluated at run time.
    Mixture,
}

/// How policies' claims on a state are resolved, by the names the CLI and Python take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ResolutionName {
    /// The learned density rho as a count of visits.
    Learned,
    /// Sum of kernels over each policy's dictionary.
    Dictionary,
    /// The learned density divided by its mass (a probability density).
    Normalized,
    /// The policy with the nearest atom.
    Nearest,
}

macro_rules! names {
    ($ty:ident, $what:literal, $label:literal, $($variant:ident = $name:literal),+) => {
        impl $ty {
            /// Every value, in the order of the documentation.
            pub const ALL: &'static [$ty] = &[$($ty::$variant),+];
            /// The name the CLI and Python take.
            pub fn name(self) -> &'static str {
                match self { $($ty::$variant => $name),+ }
            }
        }
        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }
        impl FromStr for $ty {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self> {
                Self::ALL.iter().copied().find(|v| v.name() == s).ok_or_else(|| Error::Invalid {
                    what: $what,
                    message: format!(
                        "unknown {} {s:?}; expected one of {}",
                        $label,
                        Self::ALL.iter().map(|v| v.name()).collect::<Vec<_>>().join(", ")
                    ),
                })
            }
        }
    };
}

names!(
    MethodName,
    "method",
    "compose method",
    Blend = "blend",
    Sequential = "sequential",
    SinglePass = "single-pass",
    LeastSquares = "least-squares",
    Switching = "switching",
    Mixture = "mixture"
);
names!(
    ResolutionName,
    "resolution",
    "resolution",
    Learned = "learned",
    Dictionary = "dictionary",
    Normalized = "normalized",
    Nearest = "nearest"
);

impl From<ResolutionName> for Resolution {
    fn from(r: ResolutionName) -> Resolution {
        match r {
            ResolutionName::Learned => Resolution::Learned,
            ResolutionName::Dictionary => Resolution::Dictionary,
            ResolutionName::Normalized => Resolution::Normalized,
            ResolutionName::Nearest => Resolution::Nearest,
        }
    }
}

/// A way to combine policies as the CLI's and Python's options say it: a method by name and
/// its settings. With the `clap` feature, these are the flags `cargo xtask compose` and
/// `crossval` share.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct CombineSpec {
    /// The method.
    #[cfg_attr(feature = "clap", arg(long, value_enum, default_value_t = MethodName::Blend))]
    pub method: MethodName,
    /// Conflict resolution [default: nearest for switching, dictionary otherwise].
    #[cfg_attr(feature = "clap", arg(long, value_enum))]
    pub resolution: Option<ResolutionName>,
    /// Seed of the visiting order (sequential and single-pass only).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0,
        value_parser = crate::domain::any_u64, allow_hyphen_values = true))]
    pub seed: u64,
    /// KOMP budget of the final compression (a finite number >= 0).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = ComposeOptions::default().eps,
        value_parser = crate::domain::non_negative_f64, allow_hyphen_values = true))]
    pub eps: f64,
    /// Ridge of the interpolation solve (1e-2 smooths conflicting neighbours; see
    /// `ComposeOptions::ridge`; a finite number >= 0).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = ComposeOptions::default().ridge,
        value_parser = crate::domain::non_negative_f64, allow_hyphen_values = true))]
    pub ridge: f64,
    /// Temperature T > 0 of the blend's shares rho exp(V / T) (`inf`: by density alone).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = Shares::default().temperature,
        value_parser = crate::domain::positive_or_inf_f64, allow_hyphen_values = true))]
    pub temperature: f64,
}

impl Default for CombineSpec {
    fn default() -> Self {
        let o = ComposeOptions::default();
        CombineSpec {
            method: MethodName::Blend,
            resolution: None,
            seed: 0,
            eps: o.eps,
            ridge: o.ridge,
            temperature: Shares::default().temperature,
        }
    }
}

impl CombineSpec {
    /// What the spec says.
    pub fn combine(&self) -> Combine {
        let resolution: Resolution = self
            .resolution
            .unwrap_or(if self.method == MethodName::Switching {
                ResolutionName::Nearest
            } else {
                ResolutionName::Dictionary
            })
            .into();
        let shares = Shares {
            resolution,
            temperature: self.temperature,
        };
        let sequential = |refine| Method::Sequential {
            resolution,
            seed: self.seed,
            refine,
        };
        let method = match self.method {
            MethodName::Switching => return Combine::Switching(resolution),
            MethodName::Mixture => return Combine::Mixture(shares),
            MethodName::Blend => Method::Blend(shares),
            MethodName::Sequential => sequential(true),
            MethodName::SinglePass => sequential(false),
            MethodName::LeastSquares => Method::LeastSquares,
        };
        Combine::Merge(
            ComposeOptions::default()
                .method(method)
                .eps(self.eps)
                .ridge(self.ridge),
        )
    }

    /// The composition options of a method that merges policies into one file.
    ///
    /// # Errors
    /// [`Error::Invalid`] for switching and mixture, which do not.
    pub fn merge(&self) -> Result<ComposeOptions> {
        match self.combine() {
            Combine::Merge(opts) => Ok(opts),
            c => Err(Error::Invalid {
                what: "method",
                message: format!(
                    "{} does not merge policies into one file; test it with crossval or \
                     heldout --runtime instead",
                    c.name()
                ),
            }),
        }
    }
}

/// The file stem of `path` (`policy` when it has none): a policy's default name in tables.
pub fn stem(path: &Path) -> String {
    path.file_stem()
        .map_or("policy".into(), |s| s.to_string_lossy().into_owned())
}
