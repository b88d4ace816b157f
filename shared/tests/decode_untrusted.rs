//! The fuzz target's check (`fuzz/fuzz_targets/decode.rs`) on stable Rust, so that CI exercises
//! it without nightly: random bytes, and valid encodings with bits flipped, 4-byte words set to
//! huge lengths and tails cut off, go to every message type's decoder, which must return an
//! error or a value that round-trips (`common::decode_check`), and never panic.

mod common;

use common::decode_check::{check_decode_as_every_type, sample_encodings};
use proptest::prelude::*;
use std::sync::OnceLock;
use tandem_shared::cdr::ENCAPSULATION_CDR_LE;

/// One change to a valid encoding. Positions are taken modulo the message's length, so that any
/// generated value applies to any message.
#[derive(Debug, Clone)]
enum Mutation {
    /// Flips one bit of the body (the header is left valid, or nothing would get past it).
    FlipBit { at: usize, bit: u8 },
    /// Overwrites one aligned 4-byte word of the body, where every string and sequence length
    /// lives, with `value`.
    SetWord { word: usize, value: u32 },
    /// Keeps only the first bytes.
    Truncate { keep: usize },
}

impl Mutation {
    fn apply(&self, bytes: &mut Vec<u8>) {
        let body = bytes.len().saturating_sub(ENCAPSULATION_CDR_LE.len());
        match *self {
            Mutation::FlipBit { at, bit } if body > 0 => {
                bytes[4 + at % body] ^= 1 << bit;
            }
            Mutation::SetWord { word, value } if body >= 4 => {
                let at = 4 + 4 * (word % (body / 4));
                bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
            }
            Mutation::Truncate { keep } if !bytes.is_empty() => bytes.truncate(keep % bytes.len()),
            _ => {}
        }
    }
}

fn mutation() -> impl Strategy<Value = Mutation> {
    // Lengths just past what any buffer holds, past what fits in memory, and small ones that a
    // wrong element size would misjudge.
    let length =
        prop_oneof![Just(u32::MAX), Just(0x8000_0000), Just(0x1000_0000), 0u32..64, any::<u32>(),];
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Mutation::FlipBit { at, bit }),
        (any::<usize>(), length).prop_map(|(word, value)| Mutation::SetWord { word, value }),
        any::<usize>().prop_map(|keep| Mutation::Truncate { keep }),
    ]
}

fn samples() -> &'static [(&'static str, Vec<u8>)] {
    static SAMPLES: OnceLock<Vec<(&'static str, Vec<u8>)>> = OnceLock::new();
    SAMPLES.get_or_init(sample_encodings)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2_000))]

    #[test]
    fn random_bytes_decode_or_fail_cleanly(
        with_header in any::<bool>(),
        tail in prop::collection::vec(any::<u8>(), 0..512),
    ) {
        let mut bytes = if with_header { ENCAPSULATION_CDR_LE.to_vec() } else { Vec::new() };
        bytes.extend_from_slice(&tail);
        check_decode_as_every_type(&bytes);
    }

    #[test]
    fn mutated_encodings_decode_or_fail_cleanly(
        index in 0..common::MESSAGE_TYPES,
        mutations in prop::collection::vec(mutation(), 0..4),
    ) {
        let (type_name, encoding) = &samples()[index];
        let mut bytes = encoding.clone();
        for mutation in &mutations {
            mutation.apply(&mut bytes);
        }
        let decoded = check_decode_as_every_type(&bytes);
        let own_type_decoded = decoded.contains(type_name);
        if mutations.is_empty() {
            prop_assert!(own_type_decoded, "{type_name}: its own encoding did not decode");
        }
        // Cutting bytes off alone leaves a prefix of the encoding, which always ends inside a
        // value: the decoder must notice.
        let only_truncated = mutations.iter().all(|m| matches!(m, Mutation::Truncate { .. }));
        if !mutations.is_empty() && only_truncated {
            prop_assert!(!own_type_decoded, "{type_name}: a truncation of {} bytes decoded", bytes.len());
        }
    }
}

#[test]
fn every_sample_is_mutated() {
    // The property picks samples by index: it must cover them all.
    assert_eq!(samples().len(), common::MESSAGE_TYPES);
}
