//! `tandem-leader run`'s sources as the operator meets them when something is missing: each
//! fails at once, before dialling anyone, with exit 2 and a message that names the problem.
//! The machines that run these tests have no gamepad and give the tests no terminal.

use std::process::{Command, Output, Stdio};

fn tandem_leader(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tandem-leader"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn assert_refused(args: &[&str], expected: &str) {
    let output = tandem_leader(args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(stderr.contains(expected), "{args:?}: expected '{expected}' in: {stderr}");
}

#[cfg(target_os = "linux")]
#[test]
fn without_a_gamepad_the_gamepad_source_says_so() {
    assert_refused(&["run", "--gamepad"], "no gamepad found");
    assert_refused(&["run", "--gamepad", "--gamepad-id", "3"], "no gamepad found");
}

#[test]
fn without_a_terminal_the_keyboard_source_says_so() {
    assert_refused(&["run", "--keyboard"], "--keyboard needs a terminal");
}

#[test]
fn exactly_one_source_is_taken() {
    assert_refused(&["run", "--gamepad", "--keyboard"], "cannot be used with");
    assert_refused(&["run", "--script", "s.toml", "--keyboard"], "cannot be used with");
    assert_refused(&["run", "--script", "s.toml", "--gamepad"], "cannot be used with");
    assert_refused(&["run"], "--script <FILE>|--gamepad|--keyboard");
    // Options of one source with another.
    assert_refused(&["run", "--keyboard", "--gamepad-id", "0"], "cannot be used with");
    assert_refused(&["run", "--gamepad", "--key-idle-stop-s", "2"], "cannot be used with");
}

#[test]
fn bad_limits_are_refused_by_name() {
    for (flag, value) in [
        ("--max-vx", "0"),
        ("--max-vy", "-1"),
        ("--max-yaw-rate", "nan"),
        ("--max-vx", "inf"),
        ("--dead-zone", "1"),
        ("--dead-zone", "-0.1"),
    ] {
        assert_refused(&["run", "--keyboard", flag, value], flag);
    }
    assert_refused(&["run", "--keyboard", "--key-idle-stop-s", "-2"], "--key-idle-stop-s");
}
