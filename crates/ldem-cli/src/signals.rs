//! SIGINT and SIGTERM: a run that receives one stops at the next step (through the libraries'
//! stop flag), writes its outputs and a checkpoint, marks itself interrupted and exits with
//! 128 + the signal (130, 143).

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::{Arc, OnceLock};

static RECEIVED: AtomicI32 = AtomicI32::new(0);
static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();

extern "C" fn on_signal(sig: libc::c_int) {
    // Only atomic loads and stores: async-signal-safe.
    RECEIVED.store(sig, Ordering::SeqCst);
    if let Some(s) = STOP.get() {
        s.store(true, Ordering::SeqCst);
    }
}

/// Installs the handlers (idempotent) and gives the stop flag they set.
pub fn install() -> Arc<AtomicBool> {
    let stop = STOP
        .get_or_init(|| Arc::new(AtomicBool::new(false)))
        .clone();
    #[cfg(unix)]
    // SAFETY: the handler only touches atomics, which is async-signal-safe; the flag exists
    // before the handler is installed.
    unsafe {
        let h = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGINT, h);
        libc::signal(libc::SIGTERM, h);
    }
    stop
}

/// The signal received, if any (0: none).
pub fn received() -> i32 {
    RECEIVED.load(Ordering::SeqCst)
}
