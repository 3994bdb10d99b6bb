//! Ctrl-C and SIGTERM (what a cluster scheduler sends) for the commands that run long: one
//! handler for the process, which sets a flag the command looks at between steps.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use anyhow::Context;

/// What the first interruption prints and whether a second one ends the process at once.
struct Response {
    first: &'static str,
    second_exits: bool,
}

static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
static RESPONSE: OnceLock<Response> = OnceLock::new();

/// Installs the handler (once per process) and returns the flag it sets. The first
/// interruption prints `first` (nothing if it is empty); with `second_exits` a second one
/// ends the process with status 130, otherwise it is ignored (the command must get to its
/// own orderly end, such as the arm's shutdown).
pub fn flag(first: &'static str, second_exits: bool) -> anyhow::Result<Arc<AtomicBool>> {
    if RESPONSE
        .set(Response {
            first,
            second_exits,
        })
        .is_err()
    {
        anyhow::bail!("the Ctrl-C handler is installed once per process");
    }
    let flag = FLAG
        .get_or_init(|| Arc::new(AtomicBool::new(false)))
        .clone();
    let seen = flag.clone();
    ctrlc::set_handler(move || {
        let response = RESPONSE.get().expect("set before the handler");
        if seen.swap(true, Ordering::SeqCst) {
            if response.second_exits {
                eprintln!("\nstopped");
                std::process::exit(130);
            }
        } else if !response.first.is_empty() {
            eprintln!("\n{}", response.first);
        }
    })
    .context("cannot install the Ctrl-C handler")?;
    Ok(flag)
}
