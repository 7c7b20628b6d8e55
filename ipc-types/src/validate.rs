use core::fmt;

/// Why a sample was rejected: the field and the reason, for the log and the bad-input counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Invalid {
    pub field: &'static str,
    pub reason: &'static str,
}

impl Invalid {
    pub const fn new(field: &'static str, reason: &'static str) -> Self {
        Invalid { field, reason }
    }
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid `{}`: {}", self.field, self.reason)
    }
}

impl core::error::Error for Invalid {}

/// Rejects NaN and infinities.
pub fn check_finite(field: &'static str, values: &[f64]) -> Result<(), Invalid> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Invalid::new(field, "not finite"))
    }
}

/// Checks a row-major 3x3 covariance: finite, symmetric and positive semi-definite.
///
/// PSD is checked through all seven principal minors (for a symmetric matrix, PSD holds exactly
/// when every principal minor is non-negative), with a tolerance relative to the matrix scale.
pub fn check_covariance(field: &'static str, c: &[f64; 9]) -> Result<(), Invalid> {
    check_finite(field, c)?;
    let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
    let tol = 1e-9 * scale;
    let at = |r: usize, k: usize| c[3 * r + k];
    for (r, k) in [(0, 1), (0, 2), (1, 2)] {
        if (at(r, k) - at(k, r)).abs() > tol {
            return Err(Invalid::new(field, "covariance not symmetric"));
        }
    }
    let minor2 = |i: usize, j: usize| at(i, i) * at(j, j) - at(i, j) * at(j, i);
    let det = at(0, 0) * minor2(1, 2) - at(0, 1) * (at(1, 0) * at(2, 2) - at(1, 2) * at(2, 0))
        + at(0, 2) * (at(1, 0) * at(2, 1) - at(1, 1) * at(2, 0));
    let psd = (0..3).all(|i| at(i, i) >= -tol)
        && minor2(0, 1) >= -tol * scale
        && minor2(0, 2) >= -tol * scale
        && minor2(1, 2) >= -tol * scale
        && det >= -tol * scale * scale;
    if psd {
        Ok(())
    } else {
        Err(Invalid::new(field, "covariance not positive semi-definite"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covariance_checks() {
        let id = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert!(check_covariance("c", &id).is_ok());
        assert!(check_covariance("c", &[0.0; 9]).is_ok());
        let asym = [1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(
            check_covariance("c", &asym).unwrap_err().reason,
            "covariance not symmetric"
        );
        let indefinite = [1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert!(check_covariance("c", &indefinite).is_err());
        let negative_diag = [1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0];
        assert!(check_covariance("c", &negative_diag).is_err());
        // Positive leading minors are not enough: this one has a negative principal minor (0,2).
        let tricky = [1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 1.0];
        assert!(check_covariance("c", &tricky).is_err());
        let mut nan = id;
        nan[4] = f64::NAN;
        assert_eq!(
            check_covariance("c", &nan).unwrap_err().reason,
            "not finite"
        );
    }
}
