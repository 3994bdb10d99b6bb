//! Completion estimators: the trait the loop reads c_i through, the simulator's oracle, and
//! decorators that wrap any estimator without changing what it says ([`Agreement`]; the
//! binary's recording is another).

use crate::session::Observation;

/// Why an estimator produced no estimate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EstimatorError {
    /// The observation lacks what the estimator reads.
    #[error("the estimator needs {0}, which this platform does not provide")]
    Missing(&'static str),
    /// The newest estimate is older than the loop accepts (perception off the loop's thread,
    /// [`crate::session::AsyncEstimator`]).
    #[error("the newest estimate is {age_s:.2} s old, over the {limit_s:.2} s limit{}", cause.as_deref().map(|c| format!(" (perception's last failure: {c})")).unwrap_or_default())]
    Stale {
        /// Its frame's age, seconds (infinite: none yet).
        age_s: f64,
        /// The limit, seconds.
        limit_s: f64,
        /// The worker's latest failure, if it failed.
        cause: Option<String>,
    },
    /// Anything else.
    #[error("{0}")]
    Other(String),
}

/// What an estimator that reads camera images saw in its last frame, for viewers.
#[derive(Debug, Clone, PartialEq)]
pub struct Inspection {
    /// The best box of the drilling area, normalised image coordinates `[x0, y0, x1, y1]`.
    pub bbox: [f32; 4],
    /// Its confidence.
    pub score: f32,
    /// Side of the crops.
    pub side: usize,
    /// Completion crop, `side`² row-major, in [0, 1].
    pub completion: Vec<f32>,
    /// Drill mask crop, `side`².
    pub drill: Vec<f32>,
    /// The progress bar: completion by angle, bins counter-clockwise from the drilling
    /// frame's +x.
    pub bar: Vec<f64>,
    /// c_i read from the bar.
    pub points: Vec<f64>,
    /// Whether the box scored high enough for the estimator to use the reading.
    pub accepted: bool,
}

pub use crate::estimate::Estimate;

/// Turns an observation into a completion estimate c_i ∈ [0, 1], one per planner point.
///
/// # Implementation
/// - Return exactly one value per point of the circle it was built for, each in [0, 1], with
///   their standard deviations where the estimator knows them; values may go down between
///   calls (the planner keeps the running maximum).
/// - `inspection` is for viewers only: what the last `estimate` looked at, if the estimator
///   reads images. A decorator passes its inner estimator's through.
/// - `see_truth` is for evaluation only (the oracle, [`Agreement`], a calibration's pairs): a
///   method's estimator keeps the default, which ignores the truth, so that it reads only what
///   a real sensor gives. A decorator passes it through.
pub trait CompletionEstimator {
    /// The estimate for this observation.
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError>;

    /// Shown the platform's truth ([`Platform::truth`](crate::session::Platform::truth)) just
    /// before each [`estimate`](Self::estimate), where the platform knows it.
    fn see_truth(&mut self, _true_completion: &[f64]) {}

    /// What the last [`estimate`](Self::estimate) saw, if the estimator reads images.
    fn inspection(&self) -> Option<&Inspection> {
        None
    }
}

impl<E: CompletionEstimator + ?Sized> CompletionEstimator for &mut E {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        (**self).estimate(observation)
    }

    fn see_truth(&mut self, true_completion: &[f64]) {
        (**self).see_truth(true_completion);
    }

    fn inspection(&self) -> Option<&Inspection> {
        (**self).inspection()
    }
}

impl<E: CompletionEstimator + ?Sized> CompletionEstimator for Box<E> {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        (**self).estimate(observation)
    }

    fn see_truth(&mut self, true_completion: &[f64]) {
        (**self).see_truth(true_completion);
    }

    fn inspection(&self) -> Option<&Inspection> {
        (**self).inspection()
    }
}

pub use crate::force::ForceEstimate;

/// Turns one pass's force window into the completion of its point.
///
/// # Implementation
/// - Return a completion in [0, 1] and a finite standard deviation > 0 for every window, or
///   an error. The window holds what the sensor saw and nothing of the simulator's truth.
pub trait ForceEstimator {
    /// The estimate for this window.
    fn estimate(
        &mut self,
        window: &crate::force_window::PassWindow,
    ) -> Result<ForceEstimate, EstimatorError>;
}

/// The estimator that reads the simulator's exact completion: an upper bound for evaluation,
/// not a method. It answers with the truth it was last shown, once.
#[derive(Debug, Clone, Default)]
pub struct OracleEstimator {
    truth: Option<Vec<f64>>,
}

impl OracleEstimator {
    /// An oracle that has seen nothing yet.
    pub fn new() -> Self {
        Self::default()
    }
}

impl CompletionEstimator for OracleEstimator {
    fn estimate(&mut self, _observation: &Observation) -> Result<Estimate, EstimatorError> {
        self.truth
            .take()
            .map(Estimate::new)
            .ok_or(EstimatorError::Missing("the simulator's ground truth"))
    }

    fn see_truth(&mut self, true_completion: &[f64]) {
        self.truth = Some(true_completion.to_vec());
    }
}

/// Wraps an estimator and measures how far what the planner would keep from it (the running
/// maximum per point) is from the simulator's truth, observation by observation. It passes
/// every estimate through unchanged.
pub struct Agreement<E> {
    inner: E,
    /// The truth shown for the next estimate.
    truth: Option<Vec<f64>>,
    running: Vec<f64>,
    sum_abs: f64,
    values: usize,
    observations: usize,
}

impl<E: CompletionEstimator> Agreement<E> {
    /// Measures `inner`.
    pub fn new(inner: E) -> Self {
        Self {
            inner,
            truth: None,
            running: Vec::new(),
            sum_abs: 0.0,
            values: 0,
            observations: 0,
        }
    }

    /// Mean |c_i − truth_i| over every point of every observation that had a truth, and the
    /// number of those observations; `None` before the first.
    pub fn mean_abs_error(&self) -> Option<(f64, usize)> {
        (self.values > 0).then(|| (self.sum_abs / self.values as f64, self.observations))
    }
}

impl<E: CompletionEstimator> CompletionEstimator for Agreement<E> {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        let estimate = self.inner.estimate(observation)?;
        let c = &estimate.completion;
        if self.running.len() != c.len() {
            self.running = vec![0.0; c.len()];
        }
        for (r, v) in self.running.iter_mut().zip(c) {
            *r = r.max(*v);
        }
        if let Some(truth) = self.truth.take() {
            for (r, t) in self.running.iter().zip(&truth) {
                self.sum_abs += (r - t).abs();
                self.values += 1;
            }
            self.observations += 1;
        }
        Ok(estimate)
    }

    fn see_truth(&mut self, true_completion: &[f64]) {
        self.truth = Some(true_completion.to_vec());
        self.inner.see_truth(true_completion);
    }

    fn inspection(&self) -> Option<&Inspection> {
        self.inner.inspection()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    fn observation() -> Observation {
        Observation {
            time_s: 0.0,
            frame: None,
            drilling_frame: Isometry3::identity(),
            force: Vec::new(),
        }
    }

    /// Shows `estimator` the truth, where there is one, and asks for its estimate.
    fn estimate_with(
        estimator: &mut impl CompletionEstimator,
        truth: Option<&[f64]>,
    ) -> Result<Estimate, EstimatorError> {
        if let Some(truth) = truth {
            estimator.see_truth(truth);
        }
        estimator.estimate(&observation())
    }

    #[test]
    fn oracle_without_ground_truth_is_an_error() {
        let err = OracleEstimator::new().estimate(&observation()).unwrap_err();
        assert!(matches!(err, EstimatorError::Missing(_)), "{err:?}");
        assert!(err.to_string().contains("ground truth"), "{err}");
    }

    #[test]
    fn the_oracle_answers_each_truth_once() {
        let mut oracle = OracleEstimator::new();
        let read = estimate_with(&mut oracle, Some(&[0.25, 0.5])).unwrap();
        assert_eq!(read, Estimate::new(vec![0.25, 0.5]));
        // No truth shown since: no stale answer.
        assert!(oracle.estimate(&observation()).is_err());
    }

    /// Says a fixed sequence of estimates.
    struct Scripted(Vec<Vec<f64>>);

    impl CompletionEstimator for Scripted {
        fn estimate(&mut self, _: &Observation) -> Result<Estimate, EstimatorError> {
            Ok(Estimate::with_std(self.0.remove(0), vec![0.1, 0.2]))
        }
    }

    #[test]
    fn agreement_measures_the_running_maximum_and_passes_estimates_through() {
        let mut a = Agreement::new(Scripted(vec![vec![0.5, 0.2], vec![0.1, 0.4]]));
        assert_eq!(a.mean_abs_error(), None);
        let truth = Some(&[0.5, 0.5][..]);
        let first = estimate_with(&mut a, truth).unwrap();
        assert_eq!(first, Estimate::with_std(vec![0.5, 0.2], vec![0.1, 0.2]));
        // The second estimate goes down at point 0: the planner keeps 0.5 there.
        assert_eq!(estimate_with(&mut a, truth).unwrap().completion, [0.1, 0.4]);
        // |0.5 − 0.5| + |0.2 − 0.5| + |0.5 − 0.5| + |0.4 − 0.5| over 4 values.
        let (mean, observations) = a.mean_abs_error().unwrap();
        assert!((mean - 0.1).abs() < 1e-12, "{mean}");
        assert_eq!(observations, 2);
    }

    #[test]
    fn decorators_compose_through_references_and_boxes() {
        let mut oracle = OracleEstimator::new();
        let boxed: Box<dyn CompletionEstimator + '_> = Box::new(&mut oracle);
        let mut chain = Agreement::new(Agreement::new(boxed));
        assert_eq!(
            estimate_with(&mut chain, Some(&[0.25, 1.0, 0.0])).unwrap(),
            Estimate::new(vec![0.25, 1.0, 0.0])
        );
        assert_eq!(chain.mean_abs_error(), Some((0.0, 1)));
        assert!(chain.inspection().is_none());
    }
}
