//! The planar lidar: ray layouts (`paper`, `gym-gazebo`, custom), the published scan with
//! optional interpolation and range noise, and the observation the learner sees.

use std::f64::consts::PI;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::{ParamProblem, ParseProblem, Result, finite, non_negative, or_list, positive};
use crate::pose::Pose;
use crate::world::World;

/// The two sensor layouts the paper's task can be run with.
///
/// In serde formats (config files): `"paper"`, `"gym-gazebo"` or `"sector-min"`, as
/// [`SensorProfile::name`] spells them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorProfile {
    /// The paper's text: 5 beams at -68, -34, 0, 34, 68 degrees; the scan is those 5 ranges
    /// and the observation is all of them. The default.
    #[default]
    Paper,
    /// Upstream gym-gazebo's Turtlebot laser: 40 rays evenly over +-135 degrees, published as
    /// 20 ranges each linearly interpolated between its two nearest rays (Gazebo 7's
    /// `RaySensor`), observation = ranges 0, 4, 8, 12, 16 (-135, -78.16, -21.32, +35.53,
    /// +92.37 degrees).
    #[serde(alias = "gym_gazebo", alias = "gymgazebo")]
    GymGazebo,
    /// The paper's 5 sectors seen densely: 41 rays every 4.25 degrees over +-85 degrees, and
    /// each of the 5 observations is the minimum of the 9 rays of its 34-degree sector, centred
    /// on the paper's beam (-68, -34, 0, 34, 68 degrees). A thin obstacle between two of the
    /// paper's beams is seen.
    #[serde(alias = "sector_min")]
    SectorMin,
}

impl SensorProfile {
    /// Every profile, in a fixed order (the order error messages list their names in).
    pub const ALL: [SensorProfile; 3] = [Self::Paper, Self::GymGazebo, Self::SectorMin];

    /// The profile's name as the command line spells it: `paper`, `gym-gazebo` or
    /// `sector-min`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::GymGazebo => "gym-gazebo",
            Self::SectorMin => "sector-min",
        }
    }

    /// Parses a profile's [`name`](Self::name) or one of its serde aliases (`gym_gazebo`,
    /// `gymgazebo`, `sector_min`); `None` for anything else. [`str::parse`] says why instead.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::Paper),
            "gym-gazebo" | "gym_gazebo" | "gymgazebo" => Some(Self::GymGazebo),
            "sector-min" | "sector_min" => Some(Self::SectorMin),
            _ => None,
        }
    }
}

impl std::str::FromStr for SensorProfile {
    type Err = ParseProblem;

    /// [`SensorProfile::from_name`], with an error that lists every profile's name.
    fn from_str(s: &str) -> std::result::Result<Self, ParseProblem> {
        Self::from_name(s).ok_or_else(|| ParseProblem::UnknownName {
            what: "profile",
            name: s.to_owned(),
            known: or_list(&Self::ALL.map(Self::name)),
        })
    }
}

/// What a ray that hits nothing within `max_range` reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum MissReading {
    /// `max_range` (the default).
    #[default]
    MaxRange,
    /// `+inf`, as Gazebo 7 publishes it; the observation then maps it to
    /// [`LidarParams::inf_value`] (6 m upstream).
    Infinity,
}

/// Lidar parameters, unvalidated; [`Lidar::new`] checks them once. Start from
/// [`LidarParams::paper`], [`LidarParams::gym_gazebo`] or [`LidarParams::uniform`] and adjust
/// with the builder methods.
///
/// Angles are radians relative to the robot's heading, positive to the left; the laser sits at
/// the robot's centre.
#[derive(Clone, Debug, PartialEq)]
pub struct LidarParams {
    /// The physical rays' angles. Must be strictly increasing when `interpolate_to` is set.
    pub ray_angles: Vec<f64>,
    /// `None`: the scan is the rays. `Some(n)`: the scan is `n` ranges spread evenly over the
    /// rays' index range, range `j` linearly interpolated between the two rays nearest to
    /// position `j (rays - 1) / (n - 1)` (Gazebo's publish step).
    pub interpolate_to: Option<usize>,
    /// Indices into the scan that make up the observation, in order.
    pub observation: Vec<usize>,
    /// 0: each observation is its scan range. `k > 0`: each is the minimum of the `2k + 1`
    /// scan ranges centred on its index (a sector minimum); the window must lie in the scan.
    pub sector_half_width: usize,
    /// Longest range, metres (20 by default).
    pub max_range: f64,
    /// What a ray that hits nothing reads.
    pub miss: MissReading,
    /// Standard deviation of zero-mean Gaussian noise added to each scan range, metres
    /// (0 = no noise, the default). Noisy ranges are clamped to `[0, max_range]`.
    pub noise_std: f64,
    /// Seed of the noise generator (mixed with the reset seed, see `Env::reset`).
    pub noise_seed: u64,
    /// What an infinite range becomes in the observation (6 upstream).
    pub inf_value: f64,
    /// What a NaN range becomes in the observation (0 upstream).
    pub nan_value: f64,
}

impl Default for LidarParams {
    fn default() -> Self {
        Self::paper()
    }
}

const DEG: f64 = PI / 180.0;

impl LidarParams {
    /// The parameters of a [`SensorProfile`].
    #[must_use]
    pub fn profile(profile: SensorProfile) -> Self {
        match profile {
            SensorProfile::Paper => Self::paper(),
            SensorProfile::GymGazebo => Self::gym_gazebo(),
            SensorProfile::SectorMin => Self::sector_min(),
        }
    }

    /// [`SensorProfile::SectorMin`]: 41 rays every 4.25 degrees over +-85 degrees; observation
    /// `j` is the minimum of rays `8j .. 8j + 8`, the 34-degree sector centred on the paper's
    /// beam `j`.
    #[must_use]
    pub fn sector_min() -> Self {
        let angles = (0..41)
            .map(|i| (-85.0 + 4.25 * f64::from(i)) * DEG)
            .collect();
        Self {
            observation: vec![4, 12, 20, 28, 36],
            sector_half_width: 4,
            ..Self::with_angles(angles)
        }
    }

    /// [`SensorProfile::Paper`]: 5 rays at -68, -34, 0, 34, 68 degrees, all observed.
    #[must_use]
    pub fn paper() -> Self {
        Self::with_angles([-68.0, -34.0, 0.0, 34.0, 68.0].map(|d| d * DEG).to_vec())
    }

    /// [`SensorProfile::GymGazebo`]: 40 rays over +-135 degrees, 20 interpolated ranges,
    /// observation = ranges 0, 4, 8, 12, 16.
    #[must_use]
    pub fn gym_gazebo() -> Self {
        let rays = 40;
        let angles = (0..rays)
            .map(|i| (-135.0 + 270.0 * f64::from(i) / f64::from(rays - 1)) * DEG)
            .collect();
        Self {
            interpolate_to: Some(20),
            observation: vec![0, 4, 8, 12, 16],
            ..Self::with_angles(angles)
        }
    }

    /// `count` rays evenly over `[-fov/2, fov/2]` (one ray straight ahead if `count == 1`),
    /// all observed.
    #[must_use]
    pub fn uniform(count: usize, fov: f64) -> Self {
        let angles = if count == 1 {
            vec![0.0]
        } else {
            (0..count)
                .map(|i| -0.5 * fov + fov * i as f64 / (count - 1) as f64)
                .collect()
        };
        Self::with_angles(angles)
    }

    /// Rays at the given angles (radians), all observed, no interpolation.
    #[must_use]
    pub fn with_angles(ray_angles: Vec<f64>) -> Self {
        let observation = (0..ray_angles.len()).collect();
        Self {
            ray_angles,
            interpolate_to: None,
            observation,
            sector_half_width: 0,
            max_range: 20.0,
            miss: MissReading::MaxRange,
            noise_std: 0.0,
            noise_seed: 0,
            inf_value: 6.0,
            nan_value: 0.0,
        }
    }

    /// Sets the maximum range, metres.
    #[must_use]
    pub fn max_range(mut self, max_range: f64) -> Self {
        self.max_range = max_range;
        self
    }

    /// Sets Gaussian range noise: standard deviation (metres) and seed.
    #[must_use]
    pub fn noise(mut self, std: f64, seed: u64) -> Self {
        self.noise_std = std;
        self.noise_seed = seed;
        self
    }

    /// Sets the observed scan indices.
    #[must_use]
    pub fn observation(mut self, indices: Vec<usize>) -> Self {
        self.observation = indices;
        self
    }

    /// Sets what a miss reads.
    #[must_use]
    pub fn miss(mut self, miss: MissReading) -> Self {
        self.miss = miss;
        self
    }
}

/// A validated lidar, ready to scan: see [`LidarParams`] for the meaning of each setting.
#[derive(Clone, Debug)]
pub struct Lidar {
    params: LidarParams,
    /// `(cos a, sin a)` of each ray angle.
    dirs: Vec<[f64; 2]>,
    /// For each published range: lower ray index and weight of the upper ray.
    interp: Vec<(usize, f64)>,
    scan_angles: Vec<f64>,
    noise: Option<Normal<f64>>,
}

impl Default for Lidar {
    fn default() -> Self {
        Self::profile(SensorProfile::Paper)
    }
}

impl Lidar {
    /// Validates `params`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidParam`] for no rays, non-finite angles, a non-positive or
    /// non-finite max range, negative noise, an observation index past the scan, or an
    /// interpolation setting that needs sorted rays.
    pub fn new(params: LidarParams) -> Result<Self> {
        Ok(Self::validated(params)?)
    }

    /// A lidar with a profile's parameters.
    #[must_use]
    pub fn profile(profile: SensorProfile) -> Self {
        Self::validated(LidarParams::profile(profile)).expect("built-in profiles are valid")
    }

    fn validated(params: LidarParams) -> Result<Self, ParamProblem> {
        if params.ray_angles.is_empty() {
            return Err(ParamProblem::Empty { name: "ray_angles" });
        }
        for &a in &params.ray_angles {
            finite("ray_angles", a)?;
        }
        positive("max_range", params.max_range)?;
        non_negative("noise_std", params.noise_std)?;
        finite("inf_value", params.inf_value)?;
        finite("nan_value", params.nan_value)?;
        if params.observation.is_empty() {
            return Err(ParamProblem::Empty {
                name: "observation",
            });
        }
        let rays = params.ray_angles.len();
        let (interp, scan_angles) = match params.interpolate_to {
            None => (Vec::new(), params.ray_angles.clone()),
            Some(n) => {
                let sorted = params.ray_angles.windows(2).all(|w| w[0] < w[1]);
                if n < 2 || rays < 2 || !sorted {
                    return Err(ParamProblem::Interpolation);
                }
                let interp: Vec<(usize, f64)> = (0..n)
                    .map(|j| {
                        let p = (j * (rays - 1)) as f64 / (n - 1) as f64;
                        let lo = (p.floor() as usize).min(rays - 2);
                        (lo, p - lo as f64)
                    })
                    .collect();
                let angles = interp
                    .iter()
                    .map(|&(lo, f)| {
                        (1.0 - f) * params.ray_angles[lo] + f * params.ray_angles[lo + 1]
                    })
                    .collect();
                (interp, angles)
            }
        };
        let len = scan_angles.len();
        if let Some(&index) = params.observation.iter().find(|&&i| i >= len) {
            return Err(ParamProblem::ObservationIndex { index, len });
        }
        let k = params.sector_half_width;
        if let Some(&index) = params.observation.iter().find(|&&i| i < k || i + k >= len) {
            return Err(ParamProblem::SectorWindow {
                index,
                half_width: k,
                len,
            });
        }
        let dirs = params
            .ray_angles
            .iter()
            .map(|a| {
                let (s, c) = a.sin_cos();
                [c, s]
            })
            .collect();
        let noise =
            (params.noise_std > 0.0).then(|| Normal::new(0.0, params.noise_std).expect("std > 0"));
        Ok(Self {
            params,
            dirs,
            interp,
            scan_angles,
            noise,
        })
    }

    /// The parameters this lidar was built from.
    #[must_use]
    pub fn params(&self) -> &LidarParams {
        &self.params
    }

    /// Number of physical rays cast per scan.
    #[must_use]
    pub fn ray_count(&self) -> usize {
        self.dirs.len()
    }

    /// Number of ranges in a scan (the rays, or the interpolated count).
    #[must_use]
    pub fn scan_len(&self) -> usize {
        self.scan_angles.len()
    }

    /// The angle (radians, relative to the heading) of each scan range.
    #[must_use]
    pub fn scan_angles(&self) -> &[f64] {
        &self.scan_angles
    }

    /// Number of observed beams.
    #[must_use]
    pub fn observation_len(&self) -> usize {
        self.params.observation.len()
    }

    /// The scan indices the observation is made of.
    #[must_use]
    pub fn observation_indices(&self) -> &[usize] {
        &self.params.observation
    }

    /// The maximum range, metres.
    #[must_use]
    pub fn max_range(&self) -> f64 {
        self.params.max_range
    }

    /// Length of the scratch buffer [`Lidar::scan_into`] needs: the ray count when the scan is
    /// interpolated, else 0.
    #[must_use]
    pub fn scratch_len(&self) -> usize {
        if self.interp.is_empty() {
            0
        } else {
            self.dirs.len()
        }
    }

    /// The noise-free range of each physical ray at `pose`, `None` for a ray that hits nothing
    /// within `max_range`.
    pub fn cast_rays(&self, world: &World, pose: Pose, out: &mut [Option<f64>]) {
        assert_eq!(out.len(), self.dirs.len(), "one output slot per ray");
        let (sy, cy) = pose.yaw.sin_cos();
        for (o, &[c, s]) in out.iter_mut().zip(&self.dirs) {
            *o = world.cast_ray(
                pose.x,
                pose.y,
                cy * c - sy * s,
                sy * c + cy * s,
                self.params.max_range,
            );
        }
    }

    #[inline]
    fn read(&self, hit: Option<f64>) -> f64 {
        match (hit, self.params.miss) {
            (Some(t), _) => t,
            (None, MissReading::MaxRange) => self.params.max_range,
            (None, MissReading::Infinity) => f64::INFINITY,
        }
    }

    /// The noise-free scan at `pose` into `scan` (length [`Lidar::scan_len`]), using `scratch`
    /// (length at least [`Lidar::scratch_len`]) for the rays when interpolating. No allocation.
    ///
    /// # Panics
    /// If a buffer has the wrong length.
    #[track_caller]
    #[inline]
    pub fn scan_into(&self, world: &World, pose: Pose, scratch: &mut [f64], scan: &mut [f64]) {
        assert_eq!(scan.len(), self.scan_len(), "scan buffer length");
        let (sy, cy) = pose.yaw.sin_cos();
        let rays: &mut [f64] = if self.interp.is_empty() {
            scan
        } else {
            assert!(scratch.len() >= self.dirs.len(), "scratch buffer too short");
            &mut scratch[..self.dirs.len()]
        };
        for (r, &[c, s]) in rays.iter_mut().zip(&self.dirs) {
            let hit = world.cast_ray(
                pose.x,
                pose.y,
                cy * c - sy * s,
                sy * c + cy * s,
                self.params.max_range,
            );
            *r = self.read(hit);
        }
        if !self.interp.is_empty() {
            let rays = &scratch[..self.dirs.len()];
            for (out, &(lo, f)) in scan.iter_mut().zip(&self.interp) {
                // Exact weights 0 and 1 pick one ray, so an infinite neighbour cannot make NaN.
                *out = if f == 0.0 {
                    rays[lo]
                } else if f == 1.0 {
                    rays[lo + 1]
                } else {
                    (1.0 - f) * rays[lo] + f * rays[lo + 1]
                };
            }
        }
    }

    /// The noise-free scan at `pose` (allocating convenience over [`Lidar::scan_into`]).
    #[must_use]
    pub fn scan(&self, world: &World, pose: Pose) -> Vec<f64> {
        let mut scratch = vec![0.0; self.scratch_len()];
        let mut scan = vec![0.0; self.scan_len()];
        self.scan_into(world, pose, &mut scratch, &mut scan);
        scan
    }

    /// Adds the configured Gaussian noise to `scan` (nothing when `noise_std == 0`), clamping
    /// finite ranges to `[0, max_range]`.
    pub fn add_noise(&self, rng: &mut impl Rng, scan: &mut [f64]) {
        if let Some(normal) = &self.noise {
            for r in scan.iter_mut().filter(|r| r.is_finite()) {
                *r = (*r + normal.sample(rng)).clamp(0.0, self.params.max_range);
            }
        }
    }

    /// `true` when noise is configured.
    #[must_use]
    pub fn is_noisy(&self) -> bool {
        self.noise.is_some()
    }

    /// The observation picked out of `scan`: the observed indices in order, `+inf` mapped to
    /// `inf_value` and NaN to `nan_value`. No allocation.
    ///
    /// # Panics
    /// If `obs.len()` is not [`Lidar::observation_len`] or `scan` is shorter than the scan.
    #[track_caller]
    #[inline]
    pub fn observe_into(&self, scan: &[f64], obs: &mut [f64]) {
        assert_eq!(
            obs.len(),
            self.params.observation.len(),
            "observation buffer length"
        );
        let map = |r: f64| {
            if r.is_nan() {
                self.params.nan_value
            } else if r.is_infinite() {
                self.params.inf_value
            } else {
                r
            }
        };
        let k = self.params.sector_half_width;
        for (o, &i) in obs.iter_mut().zip(&self.params.observation) {
            *o = if k == 0 {
                map(scan[i])
            } else {
                scan[i - k..=i + k]
                    .iter()
                    .map(|&r| map(r))
                    .fold(f64::INFINITY, f64::min)
            };
        }
    }

    /// The largest value an observation entry can take.
    #[must_use]
    pub fn observation_high(&self) -> f64 {
        match self.params.miss {
            MissReading::MaxRange => self.params.max_range,
            MissReading::Infinity => self.params.max_range.max(self.params.inf_value),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_profile_round_trips_by_name_and_serde() {
        for p in SensorProfile::ALL {
            assert_eq!(SensorProfile::from_name(p.name()), Some(p));
            assert_eq!(p.name().parse::<SensorProfile>(), Ok(p));
            let json = serde_json::to_string(&p).unwrap();
            assert_eq!(json, format!("{:?}", p.name()));
            assert_eq!(serde_json::from_str::<SensorProfile>(&json).unwrap(), p);
        }
    }

    #[test]
    fn an_unknown_profile_names_itself_and_every_profile() {
        assert_eq!(SensorProfile::from_name("nope"), None);
        let msg = "nope".parse::<SensorProfile>().unwrap_err().to_string();
        assert_eq!(
            msg,
            r#"unknown profile "nope": paper, gym-gazebo or sector-min"#
        );
        for p in SensorProfile::ALL {
            assert!(msg.contains(p.name()), "{msg}");
        }
    }

    #[test]
    fn sector_min_sees_the_nearest_ray_of_each_sector() {
        let l = Lidar::profile(SensorProfile::SectorMin);
        assert_eq!((l.ray_count(), l.observation_len()), (41, 5));
        for (k, &i) in l.observation_indices().iter().enumerate() {
            let centre = l.scan_angles()[i] / DEG;
            assert!(
                (centre - (-68.0 + 34.0 * k as f64)).abs() < 1e-9,
                "{centre}"
            );
        }
        // Everything at 5 m but ray 15 (-21.25 degrees, sector 1) at 1 m and ray 16 (the
        // boundary of sectors 1 and 2) at 2 m.
        let mut scan = vec![5.0; 41];
        scan[15] = 1.0;
        scan[16] = 2.0;
        let mut obs = [0.0; 5];
        l.observe_into(&scan, &mut obs);
        assert_eq!(obs, [5.0, 1.0, 2.0, 5.0, 5.0]);
        let bad = LidarParams {
            sector_half_width: 5,
            ..LidarParams::sector_min()
        };
        let e = Lidar::new(bad).unwrap_err().to_string();
        assert!(e.contains("sector of observation index 4"), "{e}");
    }

    #[test]
    fn gym_gazebo_layout_matches_upstream_angles() {
        let l = Lidar::profile(SensorProfile::GymGazebo);
        assert_eq!(l.ray_count(), 40);
        assert_eq!(l.scan_len(), 20);
        let want = [-135.0, -78.16, -21.32, 35.53, 92.37];
        for (k, &i) in l.observation_indices().iter().enumerate() {
            let got = l.scan_angles()[i] / DEG;
            assert!(
                (got - want[k]).abs() < 0.01,
                "beam {k}: {got} vs {}",
                want[k]
            );
        }
        // Published ranges are 270/19 degrees apart.
        let step = (l.scan_angles()[1] - l.scan_angles()[0]) / DEG;
        assert!((step - 270.0 / 19.0).abs() < 1e-9);
    }

    #[test]
    fn bad_params_are_rejected() {
        let bad = [
            LidarParams::with_angles(vec![]),
            LidarParams::paper().max_range(0.0),
            LidarParams::paper().max_range(f64::NAN),
            LidarParams::paper().noise(-1.0, 0),
            LidarParams::paper().observation(vec![5]),
            LidarParams::paper().observation(vec![]),
            LidarParams {
                interpolate_to: Some(3),
                ..LidarParams::with_angles(vec![0.2, 0.1])
            },
        ];
        for p in bad {
            assert!(Lidar::new(p.clone()).is_err(), "{p:?} accepted");
        }
    }
}
