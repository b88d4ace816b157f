//! Helpers of the tests that talk over loopback: a free port, and waiting for a first delivery.

use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A free loopback port (the OS picks it; it stays free long enough in practice).
pub(crate) fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Publishes with `send` until `received` yields something (a subscription takes a moment to
/// reach the other peer), and returns it.
pub(crate) fn until_received<T>(received: &mpsc::Receiver<T>, mut send: impl FnMut()) -> T {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        send();
        if let Ok(value) = received.recv_timeout(Duration::from_millis(20)) {
            return value;
        }
        assert!(Instant::now() < deadline, "nothing arrived");
    }
}
