//! SIGINT, SIGTERM and SIGHUP for a command that ends in order when interrupted (`uplan run`):
//! caught, the signal is only noted, and the command looks at the note between steps, so
//! that what it writes is whole when it stops. (`uplan launch` has its own, in its tokio
//! runtime.)

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Arc;
use uplan_compiler::{Error, Result};

/// Catch SIGINT, SIGTERM and SIGHUP from now on: the returned cell holds the number of the first
/// that arrived, 0 until one does.
pub fn catch() -> Result<Arc<AtomicI32>> {
    let got = Arc::new(AtomicI32::new(0));
    for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        let cell = Arc::clone(&got);
        let note = move || {
            let _ = cell.compare_exchange(0, signal, Ordering::Relaxed, Ordering::Relaxed);
        };
        // SAFETY: the action only touches an atomic integer, which is async-signal-safe:
        // no lock, no allocation, no I/O.
        unsafe { signal_hook_registry::register(signal, note) }
            .map_err(|e| Error::io("a signal handler", e))?;
    }
    Ok(got)
}
