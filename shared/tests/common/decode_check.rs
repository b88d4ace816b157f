//! The decoder's contract on untrusted bytes, checked by the property test
//! (`tests/decode_untrusted.rs`) and by the fuzz target (`fuzz/fuzz_targets/decode.rs`): any
//! bytes given to any message type's decoder either fail with a `CdrError` or decode to a value
//! whose encoding decodes again to the same value, bit for bit. A panic, an abort on a huge
//! allocation or a broken round trip is a bug in the codec.

use super::{Sample, Visitor, visit_samples};
use tandem_shared::cdr::CdrReader;

/// Decodes `bytes` as `M` and, if that succeeds, checks the round trip; returns whether `bytes`
/// decoded.
///
/// The input itself need not come back: padding bytes may hold anything and a zero string length
/// reads as the empty string, which is written with length 1. What must hold is that the value's
/// own encoding is a complete message (nothing left over) that decodes to that value again.
pub(crate) fn check_decode<M: Sample>(bytes: &[u8]) -> bool {
    let Ok(value) = M::from_cdr(bytes) else {
        return false;
    };
    let encoded = value.to_cdr();
    let mut reader = match CdrReader::new(&encoded) {
        Ok(reader) => reader,
        Err(error) => panic!("{}: the re-encoding has a bad header: {error}", M::TYPE),
    };
    let again = match M::read(&mut reader) {
        Ok(again) => again,
        Err(error) => panic!("{}: {value:?} re-encodes to bytes that fail: {error}", M::TYPE),
    };
    if let Err(error) = reader.finish() {
        panic!("{}: the re-encoding of {value:?} has bytes left over: {error}", M::TYPE);
    }
    // NaN is not equal to itself, so a value holding one is compared through its bytes, which
    // are bit-exact copies of the floats.
    assert!(
        again == value || again.to_cdr() == encoded,
        "{}: {value:?} came back as {again:?}",
        M::TYPE
    );
    true
}

/// [`check_decode`] of `bytes` as every message type; returns the types that decoded them.
pub(crate) fn check_decode_as_every_type(bytes: &[u8]) -> Vec<&'static str> {
    struct DecodeAs<'a> {
        bytes: &'a [u8],
        decoded: Vec<&'static str>,
    }
    impl Visitor for DecodeAs<'_> {
        fn visit<M: Sample>(&mut self, _topic: &str, _sample: M) {
            if check_decode::<M>(self.bytes) {
                self.decoded.push(M::TYPE);
            }
        }
    }
    let mut visitor = DecodeAs { bytes, decoded: Vec::new() };
    visit_samples(&mut visitor);
    visitor.decoded
}

/// Every sample's type name and encoding, in [`visit_samples`] order.
pub(crate) fn sample_encodings() -> Vec<(&'static str, Vec<u8>)> {
    struct Encode(Vec<(&'static str, Vec<u8>)>);
    impl Visitor for Encode {
        fn visit<M: Sample>(&mut self, _topic: &str, sample: M) {
            self.0.push((M::TYPE, sample.to_cdr()));
        }
    }
    let mut encode = Encode(Vec::new());
    visit_samples(&mut encode);
    encode.0
}
