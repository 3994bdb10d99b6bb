//! Real-time scheduling for the real loop's threads: the control loop and the slave-mode
//! cycle run under `SCHED_FIFO`, so that a busy CPU (a build, a batch, the perception worker)
//! does not make them late. Best effort: without the privilege (root, `CAP_SYS_NICE`, or an
//! `rtprio` limit in /etc/security/limits.conf) the thread keeps its normal policy.

use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};

/// The control loop's `SCHED_FIFO` priority (1–99): above every normal thread, below the
/// kernel's own real-time threads (watchdogs, migration at 99).
pub const LOOP_PRIORITY: u8 = 50;
/// The slave-mode cycle's, above the loop's: it must send a target every 8 ms.
pub const CYCLE_PRIORITY: u8 = 60;

/// Puts the calling thread under `SCHED_FIFO` at `priority`; the reason when it cannot.
pub fn raise_current_thread(priority: u8) -> Result<(), String> {
    let value = ThreadPriorityValue::try_from(priority)
        .map_err(|e| format!("real-time priority {priority}: {e}"))?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| {
        format!(
            "SCHED_FIFO refused ({e:?}): run as root, with CAP_SYS_NICE, or with an rtprio limit"
        )
    })
}
