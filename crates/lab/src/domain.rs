//! The domains of numeric flags and fields given as text: one parser per domain (the CLI uses
//! each as a `clap` value parser), so every flag states its domain once and a value outside it
//! is reported as such (not replaced, and not mistaken for a flag: each numeric flag of the CLI
//! also sets `allow_hyphen_values`, so `--scale -80` reaches the parser and gets "must be >
//! 0").

/// A finite number > 0 (`--scale`).
pub fn positive_f64(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a finite number > 0, got {s}"))
    }
}

/// A finite number >= 0 (`--eps`, `--ridge`).
pub fn non_negative_f64(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a finite number >= 0, got {s}"))
    }
}

/// A number > 0, `inf` allowed (`--temperature`).
pub fn positive_or_inf_f64(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a number > 0 (or inf), got {s}"))
    }
}

/// A whole number >= 1 (`--seeds`, `--steps`, `--max-steps`).
pub fn at_least_one(s: &str) -> Result<u64, String> {
    match whole(s)? {
        0 => Err("must be >= 1, got 0".into()),
        v => Ok(v),
    }
}

/// Any whole number from 0 to 2^64 - 1 (`--seed`).
pub fn any_u64(s: &str) -> Result<u64, String> {
    whole(s)
}

fn number(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| format!("{s:?} is not a number"))
}

fn whole(s: &str) -> Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|_| format!("must be a whole number from 0 to 2^64 - 1, got {s:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parsers_keep_to_their_domains() {
        for bad in ["0", "-80", "nan", "inf", "-inf", "x", ""] {
            assert!(positive_f64(bad).is_err(), "{bad}");
        }
        assert_eq!(positive_f64("80"), Ok(80.0));
        assert_eq!(positive_f64("1e-3"), Ok(1e-3));
        assert!(non_negative_f64("-1e-9").is_err());
        assert!(non_negative_f64("inf").is_err());
        assert_eq!(non_negative_f64("0"), Ok(0.0));
        assert!(positive_or_inf_f64("0").is_err());
        assert!(positive_or_inf_f64("nan").is_err());
        assert_eq!(positive_or_inf_f64("inf"), Ok(f64::INFINITY));
        assert!(at_least_one("0").is_err());
        assert!(at_least_one("-1").is_err());
        assert!(at_least_one("1.5").is_err());
        assert_eq!(at_least_one("3"), Ok(3));
        assert!(any_u64("-1").is_err());
        assert_eq!(any_u64("0"), Ok(0));
    }
}
