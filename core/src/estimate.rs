//! What a completion estimator says of one observation ([`Estimate`]).

/// One estimate: a completion per point and, where the estimator knows it, each value's
/// standard deviation. The uncertainty travels with the values it belongs to, so no caller
/// depends on asking for it at the right moment.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Estimate {
    /// c_i ∈ [0, 1], one per point.
    pub completion: Vec<f64>,
    /// The standard deviation of each value (one per point, each finite and ≥ 0), if known.
    pub std: Option<Vec<f64>>,
}

impl Estimate {
    /// Values without a stated uncertainty.
    pub fn new(completion: Vec<f64>) -> Self {
        Self {
            completion,
            std: None,
        }
    }

    /// Values with each one's standard deviation.
    pub fn with_std(completion: Vec<f64>, std: Vec<f64>) -> Self {
        Self {
            completion,
            std: Some(std),
        }
    }
}
