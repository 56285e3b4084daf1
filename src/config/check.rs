//! The checks every config section's `validate` is written with: one error shape, naming the
//! key, what it must be and what it is.

use anyhow::{bail, Result};

/// `value` within [lo, hi] (finite).
pub(super) fn within(key: &str, value: f64, lo: f64, hi: f64) -> Result<()> {
    if !(value.is_finite() && lo <= value && value <= hi) {
        bail!("{key} must lie in [{lo}, {hi}], got {value}");
    }
    Ok(())
}

/// `value` finite and ≥ `min`.
pub(super) fn at_least(key: &str, value: f64, min: f64) -> Result<()> {
    if !(value.is_finite() && value >= min) {
        bail!("{key} must be finite and at least {min}, got {value}");
    }
    Ok(())
}

/// `value` finite and > 0.
pub(super) fn positive(key: &str, value: f64) -> Result<()> {
    if !(value.is_finite() && value > 0.0) {
        bail!("{key} must be finite and positive, got {value}");
    }
    Ok(())
}

/// A count ≥ `min`.
pub(super) fn count_at_least(key: &str, value: usize, min: usize) -> Result<()> {
    if value < min {
        bail!("{key} must be at least {min}, got {value}");
    }
    Ok(())
}

/// A range [min, max] within [lo, hi].
pub(super) fn range(key: &str, r: [f64; 2], lo: f64, hi: f64) -> Result<()> {
    if !(r[0].is_finite() && r[1].is_finite() && lo <= r[0] && r[0] <= r[1] && r[1] <= hi) {
        bail!("{key} = {r:?} must be a range [min, max] within [{lo}, {hi}]");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_key_and_the_value() {
        within("a.b", 0.5, 0.0, 1.0).unwrap();
        let e = within("a.b", f64::NAN, 0.0, 1.0).unwrap_err().to_string();
        assert!(e.contains("a.b") && e.contains("NaN"), "{e}");
        assert!(range("c", [2.0, 1.0], 0.0, 4.0).unwrap_err().to_string().contains("c = [2.0, 1.0]"));
        assert!(count_at_least("n", 0, 1).unwrap_err().to_string().contains("n must be at least 1, got 0"));
        assert!(positive("p", 0.0).is_err() && at_least("q", -1.0, 0.0).is_err());
    }
}
