//! [`shutdown_flag`]: SIGINT and SIGTERM as a request to stop, so that a binary can finish its
//! recording instead of dying with the signal.

use signal_hook::consts::{SIGINT, SIGTERM};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, PoisonError};

/// A flag that turns `true` when the process receives SIGINT (Ctrl-C) or SIGTERM (`kill`,
/// systemd, `docker stop`), installed on the first call; later calls return the same flag.
///
/// Both signals' default action kills the process on the spot, leaving a recording without its
/// summary (readable, but only by streaming through it). With the flag, the main loop sees the
/// request, stops and finishes its [`super::RecorderThread`]. Poll it where the loop already
/// wakes: loading an atomic costs nothing, and the signal handler does nothing but store to it,
/// which is what a signal handler may safely do.
///
/// A second SIGINT or SIGTERM, once the flag is set, exits at once with status 130 or 143 (what
/// a shell reports for death by that signal), so that a shutdown that hangs can still be
/// interrupted; the recording then keeps what its last flush wrote, as after SIGKILL.
///
/// Fails only if the operating system refuses to install a handler.
///
/// ```no_run
/// use std::sync::atomic::Ordering;
/// use tandem_shared::msg::sensor_msgs::JointState;
/// use tandem_shared::recorder::{RecorderOptions, RecorderThread, shutdown_flag};
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let stop = shutdown_flag()?;
/// let recorder = RecorderThread::spawn("run.mcap", RecorderOptions::default())?;
/// let handle = recorder.handle();
/// let states = handle.channel::<JointState>("/follower/joint_states")?;
/// let mut t = 0;
/// while !stop.load(Ordering::Relaxed) {
///     // One control tick; a dropped message is counted, so the result can be ignored.
///     let _ = handle.write(&states, t, &JointState::default());
///     t += 2_000_000;
///     # break;
/// }
/// let summary = recorder.finish()?;
/// eprintln!("{} messages, {} dropped", summary.total_messages(), summary.dropped);
/// # Ok(())
/// # }
/// ```
pub fn shutdown_flag() -> std::io::Result<Arc<AtomicBool>> {
    install(true)
}

/// As [`shutdown_flag`], but no signal ever exits the process: every SIGINT and SIGTERM only
/// sets the flag. For a program whose every way out must pass through its own last step: the
/// follower, which leaves its robot in joint damping. A second Ctrl-C that exited at once
/// would leave the motors holding their last command. Such a program must see the flag within a
/// bounded time (the follower: 100 ms); SIGKILL still ends it. A process installs one kind of
/// flag; the first call decides which, and later calls of either kind return the same flag.
pub fn stop_flag() -> std::io::Result<Arc<AtomicBool>> {
    install(false)
}

fn install(exit_on_second: bool) -> std::io::Result<Arc<AtomicBool>> {
    // A Mutex, not a OnceLock: installing can fail, and two first calls must not install twice.
    static FLAG: Mutex<Option<Arc<AtomicBool>>> = Mutex::new(None);
    let mut installed = FLAG.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(flag) = &*installed {
        return Ok(flag.clone());
    }
    let flag = Arc::new(AtomicBool::new(false));
    for (signal, status) in [(SIGINT, 130), (SIGTERM, 143)] {
        // Handlers run in the order installed: the exit first, so that it sees the flag as the
        // previous signal left it and the first signal only sets it.
        if exit_on_second {
            signal_hook::flag::register_conditional_shutdown(signal, status, flag.clone())?;
        }
        signal_hook::flag::register(signal, flag.clone())?;
    }
    *installed = Some(flag.clone());
    Ok(flag)
}
