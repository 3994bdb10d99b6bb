//! Perception off the control loop's thread, for the real arm: a worker owns the camera and
//! the inner estimator, reads the newest frame as fast as the estimator allows, and publishes
//! each estimate with its frame's time into a one-slot mailbox. The loop reads the mailbox
//! and never waits on the camera or the network; an estimate older than the staleness limit
//! is an error (the session then ends, and the arm is held and shut down).
//!
//! The simulator does not use it: its trials read synchronously, so they reproduce.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra::Isometry3;

use crate::camera::Camera;
use crate::session::{CompletionEstimator, Estimate, EstimatorError, Inspection, Observation};

/// The platform's clock, shared with the worker: seconds of platform time now.
pub type PlatformClock = Arc<dyn Fn() -> f64 + Send + Sync>;

/// After a camera error the worker waits this long before it tries again (no busy loop on a
/// camera that is gone).
const RETRY_AFTER: Duration = Duration::from_millis(20);

/// One published estimate.
#[derive(Debug, Clone)]
struct Reading {
    estimate: Estimate,
    inspection: Option<Inspection>,
    /// Platform time of the frame it was read from.
    frame_time_s: f64,
}

#[derive(Debug, Default)]
struct Slot {
    reading: Option<Reading>,
    /// Estimates published so far.
    published: u64,
    /// The worker's latest failure (camera or estimator), cleared by the next estimate.
    error: Option<String>,
}

struct Shared {
    slot: Mutex<Slot>,
    published: Condvar,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        // A worker that panicked mid-write left a whole value or none; read on.
        self.slot.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A [`CompletionEstimator`] whose estimates come from a worker thread (see the module).
///
/// `estimate` returns the newest published estimate if its frame is at most the staleness
/// limit older than the observation, else [`EstimatorError::Stale`]; it never blocks on the
/// worker beyond the mailbox's lock. The observation's own frame, if any, is not read.
/// Dropping it stops and joins the worker (after at most one capture and one estimate). It
/// shows the worker no truth ([`CompletionEstimator::see_truth`]): it serves real hardware,
/// which has none.
pub struct AsyncEstimator {
    shared: Arc<Shared>,
    worker: Option<JoinHandle<()>>,
    staleness_s: f64,
    /// The estimate `estimate` returned last and how many had been published then.
    current: Option<Reading>,
    current_published: u64,
}

impl AsyncEstimator {
    /// Starts the worker: it captures from `camera`, stamps each frame with `clock` (so frame
    /// times are platform time, whatever the camera's own clock), and reads it with `inner`
    /// in the drilling frame `drilling_frame`.
    pub fn start(
        mut camera: Box<dyn Camera + Send>,
        mut inner: Box<dyn CompletionEstimator + Send>,
        drilling_frame: Isometry3<f64>,
        clock: PlatformClock,
        staleness_s: f64,
    ) -> Self {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot::default()),
            published: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let worker_shared = Arc::clone(&shared);
        let worker = std::thread::Builder::new()
            .name("trepan-perception".into())
            .spawn(move || {
                let shared = worker_shared;
                while !shared.stop.load(Ordering::SeqCst) {
                    let outcome = camera
                        .capture()
                        .map_err(|e| format!("camera: {e}"))
                        .and_then(|mut frame| {
                            frame.time_s = clock();
                            let time_s = frame.time_s;
                            let observation = Observation {
                                time_s,
                                frame: Some(frame),
                                drilling_frame,
                                force: Vec::new(),
                            };
                            let estimate = inner
                                .estimate(&observation)
                                .map_err(|e| format!("estimator: {e}"))?;
                            Ok(Reading {
                                estimate,
                                inspection: inner.inspection().cloned(),
                                frame_time_s: time_s,
                            })
                        });
                    let failed = outcome.is_err();
                    {
                        let mut slot = shared.lock();
                        match outcome {
                            Ok(reading) => {
                                slot.reading = Some(reading);
                                slot.published += 1;
                                slot.error = None;
                            }
                            Err(e) => slot.error = Some(e),
                        }
                    }
                    shared.published.notify_all();
                    if failed {
                        std::thread::sleep(RETRY_AFTER);
                    }
                }
            })
            .expect("the OS starts a thread");
        Self {
            shared,
            worker: Some(worker),
            staleness_s,
            current: None,
            current_published: 0,
        }
    }

    /// Waits up to `timeout` for the worker's first estimate (before the arm moves); the
    /// worker's latest failure if there is none by then.
    pub fn wait_first(&self, timeout: Duration) -> Result<(), EstimatorError> {
        let slot = self.shared.lock();
        let (slot, _) = self
            .shared
            .published
            .wait_timeout_while(slot, timeout, |s| s.published == 0)
            .unwrap_or_else(|e| e.into_inner());
        if slot.published > 0 {
            return Ok(());
        }
        Err(EstimatorError::Other(format!(
            "no estimate within {:.1} s{}",
            timeout.as_secs_f64(),
            slot.error
                .as_deref()
                .map(|e| format!(" (last failure: {e})"))
                .unwrap_or_default()
        )))
    }

    /// Estimates published so far.
    pub fn published(&self) -> u64 {
        self.shared.lock().published
    }
}

impl CompletionEstimator for AsyncEstimator {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        let slot = self.shared.lock();
        if slot.published != self.current_published {
            self.current = slot.reading.clone();
            self.current_published = slot.published;
        }
        let error = slot.error.clone();
        drop(slot);
        let Some(current) = &self.current else {
            return Err(EstimatorError::Stale {
                age_s: f64::INFINITY,
                limit_s: self.staleness_s,
                cause: error,
            });
        };
        let age_s = observation.time_s - current.frame_time_s;
        if age_s > self.staleness_s {
            return Err(EstimatorError::Stale {
                age_s,
                limit_s: self.staleness_s,
                cause: error,
            });
        }
        Ok(current.estimate.clone())
    }

    fn inspection(&self) -> Option<&Inspection> {
        self.current.as_ref()?.inspection.as_ref()
    }
}

impl Drop for AsyncEstimator {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{CameraError, CameraModel, Frame};
    use nalgebra::Vector3;
    use std::time::Instant;

    /// A camera whose frames carry a counter in their first byte.
    struct CountingCamera {
        next: u8,
        fail_after: Option<u8>,
    }

    impl Camera for CountingCamera {
        fn capture(&mut self) -> Result<Frame, CameraError> {
            if self.fail_after.is_some_and(|n| self.next >= n) {
                std::thread::sleep(Duration::from_millis(2));
                return Err(CameraError::Unavailable("unplugged".into()));
            }
            self.next = self.next.wrapping_add(1);
            Ok(Frame {
                width: 1,
                height: 1,
                rgb: vec![self.next, 0, 0],
                // The camera's own clock, which the worker replaces.
                time_s: 1e6,
                camera: CameraModel::looking_down(Vector3::zeros(), 0.1, 0.02, 1, 1),
            })
        }
    }

    /// Reads the counter as every point's completion, slowly.
    struct SlowEstimator {
        delay: Duration,
        gate: Arc<AtomicBool>,
    }

    impl CompletionEstimator for SlowEstimator {
        fn estimate(&mut self, o: &Observation) -> Result<Estimate, EstimatorError> {
            while !self.gate.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(1));
            }
            std::thread::sleep(self.delay);
            let frame = o.frame.as_ref().ok_or(EstimatorError::Missing("a frame"))?;
            Ok(Estimate::new(vec![f64::from(frame.rgb[0]) / 255.0; 3]))
        }
    }

    fn clock() -> (PlatformClock, Instant) {
        let start = Instant::now();
        (Arc::new(move || start.elapsed().as_secs_f64()), start)
    }

    fn at(time_s: f64) -> Observation {
        Observation {
            time_s,
            frame: None,
            drilling_frame: Isometry3::identity(),
            force: Vec::new(),
        }
    }

    /// An estimator over a counting camera (failing from the start with `failing`) and a
    /// reading of `delay` that waits while `gate` is closed.
    fn started(
        delay: Duration,
        failing: bool,
        gate: &Arc<AtomicBool>,
        clock: &PlatformClock,
        staleness_s: f64,
    ) -> AsyncEstimator {
        AsyncEstimator::start(
            Box::new(CountingCamera {
                next: 0,
                fail_after: failing.then_some(0),
            }),
            Box::new(SlowEstimator {
                delay,
                gate: Arc::clone(gate),
            }),
            Isometry3::identity(),
            Arc::clone(clock),
            staleness_s,
        )
    }

    #[test]
    fn the_loop_reads_the_newest_estimate_without_waiting_for_a_slow_one() {
        let (clock, start) = clock();
        let gate = Arc::new(AtomicBool::new(true));
        let mut e = started(Duration::from_millis(50), false, &gate, &clock, 1.0);
        e.wait_first(Duration::from_secs(5)).unwrap();
        // 200 calls in a row: each returns at once, though a reading takes 50 ms.
        let t = Instant::now();
        let mut seen = Vec::new();
        for _ in 0..200 {
            let c = e.estimate(&at(clock())).unwrap().completion;
            seen.push(c[0]);
        }
        let per_call = t.elapsed() / 200;
        assert!(per_call < Duration::from_millis(1), "{per_call:?}");
        // Frames are stamped in platform time, not the camera's 1e6 s.
        let r = e.current.as_ref().unwrap();
        assert!(r.frame_time_s < start.elapsed().as_secs_f64());
        std::thread::sleep(Duration::from_millis(120));
        let later = e.estimate(&at(clock())).unwrap().completion[0];
        assert!(
            later > seen[0],
            "a newer frame was read: {later} vs {}",
            seen[0]
        );
    }

    #[test]
    fn a_stalled_estimator_goes_stale_and_says_so() {
        let (clock, _) = clock();
        let gate = Arc::new(AtomicBool::new(true));
        let mut e = started(Duration::ZERO, false, &gate, &clock, 0.2);
        e.wait_first(Duration::from_secs(5)).unwrap();
        gate.store(false, Ordering::SeqCst);
        // Let the reading in progress finish; then nothing is published.
        std::thread::sleep(Duration::from_millis(20));
        assert!(e.estimate(&at(clock())).is_ok());
        std::thread::sleep(Duration::from_millis(250));
        match e.estimate(&at(clock())) {
            Err(EstimatorError::Stale { age_s, limit_s, .. }) => {
                assert!(age_s > 0.2 && limit_s == 0.2, "{age_s} {limit_s}");
            }
            other => panic!("expected a stale estimate, got {other:?}"),
        }
        gate.store(true, Ordering::SeqCst);
    }

    #[test]
    fn a_failing_camera_names_its_failure_and_the_worker_stops_on_drop() {
        let (clock, _) = clock();
        let gate = Arc::new(AtomicBool::new(true));
        let mut e = started(Duration::ZERO, true, &gate, &clock, 0.5);
        let first = e.wait_first(Duration::from_millis(200)).unwrap_err();
        assert!(first.to_string().contains("camera: "), "{first}");
        assert!(first.to_string().contains("unplugged"), "{first}");
        match e.estimate(&at(clock())) {
            Err(EstimatorError::Stale { cause, .. }) => {
                assert!(cause.unwrap().contains("unplugged"));
            }
            other => panic!("{other:?}"),
        }
        // Dropping joins the worker: its thread (and its hold on the mailbox) is gone after.
        let weak = Arc::downgrade(&e.shared);
        drop(e);
        assert!(
            weak.upgrade().is_none(),
            "the worker still holds the mailbox"
        );
    }
}
