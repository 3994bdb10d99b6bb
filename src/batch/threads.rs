//! One thread budget for a batch: the trials' own threads fill the cores, so the software
//! rasteriser draws on each trial's thread instead of adding threads of its own.
//!
//! Mesa's llvmpipe (the renderer where there is no GPU) starts rasterising threads, one per
//! core, for every device it opens, and a trial's thread waits on them at each readback. With
//! one trial per core those threads only compete with the other trials for the same cores;
//! with `LP_NUM_THREADS=0` llvmpipe rasterises on the thread that submits, and the frames are
//! the same bytes (its tiles are drawn the same whatever thread draws them). The measurement is
//! in docs/batch.md, "Throughput".

/// The environment variable Mesa's llvmpipe reads for its rasterising threads.
pub const RASTER_THREADS: &str = "LP_NUM_THREADS";

/// What [`RASTER_THREADS`] should be for `jobs` concurrent trials on `cores` cores, unless
/// the user set it: `Some("0")` (draw on the trial's thread) once the trials fill the cores,
/// `None` (llvmpipe's own default) while cores are left over.
pub fn raster_threads(jobs: usize, cores: usize, user_set: bool) -> Option<&'static str> {
    (!user_set && jobs >= cores).then_some("0")
}

/// Sets [`RASTER_THREADS`] for a batch of `jobs` trials on this machine's cores, where
/// [`raster_threads`] says so. Must run before the first renderer opens and before any
/// other thread starts (the batch command calls it first thing after reading its arguments).
#[allow(unsafe_code)]
pub fn budget_for(jobs: usize) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let user_set = std::env::var_os(RASTER_THREADS).is_some();
    if let Some(value) = raster_threads(jobs, cores, user_set) {
        // SAFETY: called from the main thread before the batch starts any thread (the Ctrl-C
        // handler, the trials' pool, the renderers' drivers), so nothing reads the
        // environment concurrently.
        unsafe { std::env::set_var(RASTER_THREADS, value) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trials_that_fill_the_cores_draw_on_their_own_threads() {
        assert_eq!(raster_threads(2, 2, false), Some("0"));
        assert_eq!(raster_threads(16, 2, false), Some("0"));
        // Cores to spare: llvmpipe's own threads use them.
        assert_eq!(raster_threads(1, 2, false), None);
        assert_eq!(raster_threads(4, 16, false), None);
        // The user's choice stands.
        assert_eq!(raster_threads(2, 2, true), None);
    }
}
