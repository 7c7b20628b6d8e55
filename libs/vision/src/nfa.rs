//! The a-contrario validation of LSD (Grompone von Gioi et al., "LSD: a fast line segment
//! detector with a false detection control", PAMI 2010): a rectangle of `n` pixels of which `k`
//! have their gradient aligned with it, within a tolerance of probability `p`, is meaningful
//! when its number of false alarms `NFA = N_tests * P[Binomial(n, p) >= k]` is small.

use std::f64::consts::{LN_10, PI};

/// `ln Gamma(x)` for `x > 0`: shifted to `x >= 8` by the recurrence, then Stirling's series
/// (absolute error below 1e-10 there).
pub(crate) fn ln_gamma(x: f64) -> f64 {
    let mut x = x;
    let mut shift = 0.0;
    while x < 8.0 {
        shift -= x.ln();
        x += 1.0;
    }
    let inv = 1.0 / x;
    let inv2 = inv * inv;
    let series = inv * (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 * (1.0 / 1260.0 - inv2 / 1680.0)));
    shift + (x - 0.5) * x.ln() - x + 0.5 * (2.0 * PI).ln() + series
}

/// `log10 P[Binomial(n, p) >= k]`.
pub(crate) fn log10_binomial_tail(n: u32, k: u32, p: f64) -> f64 {
    if k == 0 || n == 0 {
        return 0.0;
    }
    if k > n {
        return f64::NEG_INFINITY;
    }
    let (nf, kf) = (n as f64, k as f64);
    // The tail is not small: its value does not matter for a detection, 1 is a safe bound.
    if kf <= nf * p {
        return 0.0;
    }
    let ln_first = ln_gamma(nf + 1.0) - ln_gamma(kf + 1.0) - ln_gamma(nf - kf + 1.0)
        + kf * p.ln()
        + (nf - kf) * (1.0 - p).ln();
    // Terms decrease geometrically beyond the mean: sum their ratios to the first.
    let odds = p / (1.0 - p);
    let (mut term, mut sum) = (1.0f64, 1.0f64);
    for i in k..n {
        term *= (nf - i as f64) / (i as f64 + 1.0) * odds;
        sum += term;
        if term < 1e-12 * sum {
            break;
        }
    }
    ((ln_first + sum.ln()) / LN_10).min(0.0)
}

/// `log10` of the number of tests of an image `width x height`: LSD's
/// `(N M)^(5/2) * 11` (rectangles of every position, orientation and 11 widths).
pub(crate) fn log10_tests(width: usize, height: usize) -> f64 {
    2.5 * ((width.max(1) as f64).log10() + (height.max(1) as f64).log10()) + 11f64.log10()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_factorials() {
        let mut fact = 1.0f64;
        for n in 1..30 {
            // Gamma(n) = (n-1)!
            assert!((ln_gamma(n as f64) - fact.ln()).abs() < 1e-9, "n = {n}");
            fact *= n as f64;
        }
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-9);
    }

    #[test]
    fn tail_matches_a_direct_sum() {
        let (n, p) = (40u32, 0.125f64);
        for k in [6u32, 10, 20, 40] {
            let direct: f64 = (k..=n)
                .map(|i| {
                    let c = (ln_gamma(n as f64 + 1.0)
                        - ln_gamma(i as f64 + 1.0)
                        - ln_gamma((n - i) as f64 + 1.0))
                    .exp();
                    c * p.powi(i as i32) * (1.0 - p).powi((n - i) as i32)
                })
                .sum();
            let got = log10_binomial_tail(n, k, p);
            assert!(
                (got - direct.log10()).abs() < 1e-8,
                "k {k}: {got} vs {}",
                direct.log10()
            );
        }
        assert_eq!(log10_binomial_tail(40, 3, p), 0.0);
    }
}
