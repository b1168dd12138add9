//! The statistics of `sudav bench`'s figures over its runs, as hyperfine reports them: mean,
//! sample standard deviation, minimum and maximum.

/// One figure over the counted runs.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (divisor `runs - 1`, as hyperfine's σ); 0 for a single run.
    pub stddev: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// How many runs.
    pub runs: usize,
}

impl Summary {
    /// The summary of `values`; `None` if there are none or one is not finite.
    pub fn of(values: &[f64]) -> Option<Summary> {
        if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(Summary {
            mean: mean(values),
            stddev: sample_stddev(values),
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            runs: values.len(),
        })
    }
}

/// Arithmetic mean (NaN for no values).
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// Sample standard deviation, divisor `n - 1`; 0 for fewer than two values.
pub fn sample_stddev(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    let m = mean(values);
    let ss: f64 = values.iter().map(|v| (v - m) * (v - m)).sum();
    (ss / (values.len() - 1) as f64).sqrt()
}

/// The median as the bench's inner timings take it: the upper one of an even count; 0 for none.
pub fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    if values.is_empty() {
        0.0
    } else {
        values[values.len() / 2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_a_hand_computed_set() {
        // 2 4 4 4 5 5 7 9: mean 40 / 8 = 5, squared deviations 9+1+1+1+0+0+4+16 = 32,
        // sample variance 32 / 7.
        let s = Summary::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!(s.mean, 5.0);
        assert!(
            (s.stddev - (32.0f64 / 7.0).sqrt()).abs() < 1e-12,
            "{}",
            s.stddev
        );
        assert_eq!((s.min, s.max, s.runs), (2.0, 9.0, 8));
    }

    #[test]
    fn summary_of_two_values() {
        // 1.5 and 2.5: mean 2, deviations +-0.5, sample variance 0.5 / 1.
        let s = Summary::of(&[2.5, 1.5]).unwrap();
        assert_eq!(s.mean, 2.0);
        assert!((s.stddev - 0.5f64.sqrt()).abs() < 1e-12);
        assert_eq!((s.min, s.max), (1.5, 2.5));
    }

    #[test]
    fn one_run_has_no_spread() {
        let s = Summary::of(&[0.74]).unwrap();
        assert_eq!(
            (s.mean, s.stddev, s.min, s.max, s.runs),
            (0.74, 0.0, 0.74, 0.74, 1)
        );
    }

    #[test]
    fn no_values_or_a_non_finite_one_give_no_summary() {
        assert_eq!(Summary::of(&[]), None);
        assert_eq!(Summary::of(&[1.0, f64::NAN]), None);
        assert_eq!(Summary::of(&[f64::INFINITY]), None);
    }

    #[test]
    fn median_takes_the_upper_middle() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 3.0);
        assert_eq!(median(Vec::new()), 0.0);
    }
}
