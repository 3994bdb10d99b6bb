//! The real loop's clock: when the next control tick is due, re-anchored after an overrun
//! (as the driver's cycle thread is), and the statistics of the periods the loop ran at.

use std::time::{Duration, Instant};

/// A fixed-period schedule that restarts from the late tick after an overrun instead of
/// firing the missed ticks back to back (which would make the path's target jump).
#[derive(Debug, Clone)]
pub struct TickSchedule {
    period: Duration,
    next_due: Instant,
    last_tick: Instant,
    overruns: u64,
    periods_s: Vec<f64>,
}

/// The periods a loop ran at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodStats {
    /// The configured period, seconds.
    pub period_s: f64,
    /// Ticks measured.
    pub ticks: u64,
    /// Median period, seconds.
    pub p50_s: f64,
    /// 99th percentile, seconds.
    pub p99_s: f64,
    /// Longest, seconds.
    pub max_s: f64,
    /// Ticks whose work outlasted their period (the schedule then restarted from them).
    pub overruns: u64,
}

impl TickSchedule {
    /// A schedule of `period` whose first tick is due one period after `start`.
    pub fn new(start: Instant, period: Duration) -> Self {
        Self {
            period,
            next_due: start + period,
            last_tick: start,
            overruns: 0,
            periods_s: Vec::new(),
        }
    }

    /// The configured period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// How long to wait at `now` (the tick's work done) before the next tick is due. A tick
    /// already late is an overrun: it is due at once, and the ticks after it are scheduled
    /// from `now`.
    pub fn wait_at(&mut self, now: Instant) -> Duration {
        if now < self.next_due {
            let wait = self.next_due - now;
            self.next_due += self.period;
            wait
        } else {
            self.overruns += 1;
            self.next_due = now + self.period;
            Duration::ZERO
        }
    }

    /// The tick began at `now` (after the wait): records the period since the last one.
    pub fn ticked(&mut self, now: Instant) {
        self.periods_s
            .push(now.saturating_duration_since(self.last_tick).as_secs_f64());
        self.last_tick = now;
    }

    /// The statistics so far (zeros before the first tick).
    pub fn stats(&self) -> PeriodStats {
        let mut sorted = self.periods_s.clone();
        sorted.sort_by(f64::total_cmp);
        let quantile = |q: f64| {
            if sorted.is_empty() {
                return 0.0;
            }
            let rank = (q * sorted.len() as f64).ceil() as usize;
            sorted[rank.clamp(1, sorted.len()) - 1]
        };
        PeriodStats {
            period_s: self.period.as_secs_f64(),
            ticks: sorted.len() as u64,
            p50_s: quantile(0.5),
            p99_s: quantile(0.99),
            max_s: sorted.last().copied().unwrap_or(0.0),
            overruns: self.overruns,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn on_time_ticks_keep_the_schedule_from_the_start() {
        let t0 = Instant::now();
        let mut s = TickSchedule::new(t0, 10 * MS);
        // Work of 3 ms each tick: wait the rest of the period.
        assert_eq!(s.wait_at(t0 + 3 * MS), 7 * MS);
        s.ticked(t0 + 10 * MS);
        assert_eq!(s.wait_at(t0 + 14 * MS), 6 * MS);
        s.ticked(t0 + 20 * MS);
        let st = s.stats();
        assert_eq!((st.ticks, st.overruns), (2, 0));
        assert!((st.p50_s - 0.010).abs() < 1e-9 && (st.max_s - 0.010).abs() < 1e-9);
    }

    #[test]
    fn an_overrun_restarts_the_schedule_instead_of_firing_late_ticks_back_to_back() {
        let t0 = Instant::now();
        let mut s = TickSchedule::new(t0, 10 * MS);
        s.ticked(t0 + 10 * MS);
        // The tick's work took 35 ms: due at once, and counted.
        assert_eq!(s.wait_at(t0 + 45 * MS), Duration::ZERO);
        s.ticked(t0 + 45 * MS);
        // The next is due a period after the late one, not at 30 ms (which would be now).
        assert_eq!(s.wait_at(t0 + 46 * MS), 9 * MS);
        s.ticked(t0 + 55 * MS);
        let st = s.stats();
        assert_eq!(st.overruns, 1);
        assert!((st.max_s - 0.035).abs() < 1e-9, "{st:?}");
        assert!((st.p50_s - 0.010).abs() < 1e-9, "{st:?}");
    }

    #[test]
    fn the_quantiles_are_read_off_the_sorted_periods() {
        let t0 = Instant::now();
        let mut s = TickSchedule::new(t0, MS);
        let mut t = t0;
        // 99 periods of 1 ms and one of 5 ms: p99 is still 1 ms, the maximum 5 ms.
        for k in 0..100 {
            t += if k == 50 { 5 * MS } else { MS };
            s.ticked(t);
        }
        let st = s.stats();
        assert_eq!(st.ticks, 100);
        assert!((st.p99_s - 0.001).abs() < 1e-9, "{st:?}");
        assert!((st.max_s - 0.005).abs() < 1e-9, "{st:?}");
        assert_eq!(TickSchedule::new(t0, MS).stats().p99_s, 0.0);
    }
}
