//! The robot's pose and its unicycle motion: the exact arc of constant (v, w) over one step.

use std::f64::consts::{PI, TAU};
use std::str::FromStr;

use crate::error::ParseProblem;

/// A planar pose: position in metres and heading in radians, counter-clockwise from +x.
///
/// The frame is the world file's (Gazebo's): x forward at spawn, y to the left.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// x position, metres.
    pub x: f64,
    /// y position, metres.
    pub y: f64,
    /// Heading, radians, counter-clockwise from +x.
    pub yaw: f64,
}

impl Pose {
    /// A pose from its three coordinates.
    #[must_use]
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// `true` when all three coordinates are finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite()
    }

    /// The pose after driving at forward speed `v` (m/s) and turn rate `w` (rad/s) for `dt`
    /// seconds, both held constant: the exact unicycle arc, not an Euler step.
    ///
    /// With `h = w dt / 2` the closed form is
    ///
    /// ```text
    /// x'   = x + v dt sinc(h) cos(yaw + h)
    /// y'   = y + v dt sinc(h) sin(yaw + h)
    /// yaw' = yaw + w dt            (wrapped into (-pi, pi])
    /// ```
    ///
    /// which equals `x + v/w (sin(yaw + w dt) - sin yaw)` etc. but stays accurate as `w -> 0`
    /// (`sinc` uses its Taylor series near 0, so a straight line is exact).
    #[must_use]
    #[inline]
    pub fn advance(self, v: f64, w: f64, dt: f64) -> Self {
        let h = 0.5 * w * dt;
        let chord = v * dt * sinc(h);
        let (s, c) = (self.yaw + h).sin_cos();
        Self {
            x: self.x + chord * c,
            y: self.y + chord * s,
            yaw: wrap_angle(self.yaw + w * dt),
        }
    }
}

impl FromStr for Pose {
    type Err = ParseProblem;

    /// Parses `X,Y,YAW`: three finite numbers (metres, metres, radians), comma-separated,
    /// spaces around each allowed. The command line's `--pose` spelling.
    fn from_str(s: &str) -> Result<Self, ParseProblem> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let &[x, y, yaw] = parts.as_slice() else {
            return Err(ParseProblem::PoseArity {
                input: s.to_owned(),
            });
        };
        let number = |part: &str| match part.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(ParseProblem::PoseNotFinite {
                part: part.to_owned(),
                input: s.to_owned(),
            }),
            Err(e) => Err(ParseProblem::PoseNotANumber {
                part: part.to_owned(),
                input: s.to_owned(),
                reason: e.to_string(),
            }),
        };
        Ok(Self::new(number(x)?, number(y)?, number(yaw)?))
    }
}

/// `sin(h) / h`, with its Taylor series `1 - h^2/3! + h^4/5! - h^6/7! + h^8/9!` for
/// `|h| < 0.05` (truncation error below `h^10/11! < 3e-21` there), so it is smooth and exact
/// at 0, and the default step (`|h| <= 0.015`) needs no `sin` call.
#[inline]
#[must_use]
pub fn sinc(h: f64) -> f64 {
    if h.abs() < 0.05 {
        let h2 = h * h;
        1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0 * (1.0 - h2 / 72.0)))
    } else {
        h.sin() / h
    }
}

/// An angle wrapped into `(-pi, pi]`.
#[inline]
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let r = a.rem_euclid(TAU); // [0, 2pi)
    if r > PI { r - TAU } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        for k in -5..=5 {
            let base = 0.3 + f64::from(k) * TAU;
            assert!((wrap_angle(base) - 0.3).abs() < 1e-12);
        }
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
    }

    #[test]
    fn pose_parses_three_finite_numbers() {
        assert_eq!("1, -2.5,0.5".parse::<Pose>(), Ok(Pose::new(1.0, -2.5, 0.5)));
        let p = Pose::new(-0.1, 3.0, -2.0);
        let text = format!("{},{},{}", p.x, p.y, p.yaw);
        assert_eq!(text.parse::<Pose>(), Ok(p));
    }

    #[test]
    fn bad_poses_name_the_value() {
        let msg = |s: &str| s.parse::<Pose>().unwrap_err().to_string();
        assert_eq!(msg("0,0"), r#"expected X,Y,YAW (three numbers), got "0,0""#);
        assert_eq!(
            msg("1,2,3,4"),
            r#"expected X,Y,YAW (three numbers), got "1,2,3,4""#
        );
        assert_eq!(
            msg("0,x,0"),
            r#""x" in "0,x,0" is not a number: invalid float literal"#
        );
        assert_eq!(msg("0, inf,0"), r#""inf" in "0, inf,0" is not finite"#);
        assert_eq!(msg("NaN,0,0"), r#""NaN" in "NaN,0,0" is not finite"#);
    }

    #[test]
    fn sinc_series_meets_direct_formula() {
        for h in [0.05_f64, 0.0499999, 0.050001, 0.03, 0.01, 1e-3, -0.04] {
            assert!((sinc(h) - h.sin() / h).abs() < 2e-16, "h = {h}");
        }
        assert_eq!(sinc(0.0), 1.0);
    }
}
