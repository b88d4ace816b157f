//! Arbitrary bytes to every message type's decoder: each must return an error or a value that
//! re-encodes to bytes decoding to the same value, never panic or allocate for a length the
//! bytes cannot hold (libFuzzer's `-malloc_limit_mb` catches that). The check is the one the
//! stable property test `tests/decode_untrusted.rs` runs.

#![no_main]

// The message samples and the check, shared with the tests.
#[path = "../../tests/common/mod.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    common::decode_check::check_decode_as_every_type(bytes);
});
