//! Round trips for every message type, and every kind of malformed input: each must be an
//! error of the right kind, never a panic.

mod common;

use common::{Sample, Visitor};
use tandem_shared::cdr::{CdrError, CdrReader, CdrWriter};
use tandem_shared::msg::Message;
use tandem_shared::msg::sensor_msgs::{JointState, PointCloud2};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::FootContacts;

/// Runs `check` on every sample.
fn for_each_sample(check: impl FnMut(&str, &[u8], &dyn Fn(&[u8]) -> Result<(), CdrError>)) {
    struct Each<F>(F);
    impl<F: FnMut(&str, &[u8], &dyn Fn(&[u8]) -> Result<(), CdrError>)> Visitor for Each<F> {
        fn visit<M: Sample>(&mut self, _topic: &str, sample: M) {
            let decode = |bytes: &[u8]| M::from_cdr(bytes).map(drop);
            (self.0)(M::TYPE, &sample.to_cdr(), &decode);
        }
    }
    common::visit_samples(&mut Each(check));
}

struct RoundTrip {
    types: Vec<&'static str>,
    warm: CdrWriter,
}

impl Visitor for RoundTrip {
    fn visit<M: Sample>(&mut self, _topic: &str, sample: M) {
        let default = M::default();
        assert_eq!(M::from_cdr(&default.to_cdr()).as_ref(), Ok(&default), "{}", M::TYPE);

        let bytes = sample.to_cdr();
        let mut reader = CdrReader::new(&bytes).unwrap();
        assert_eq!(M::read(&mut reader).as_ref(), Ok(&sample), "{}", M::TYPE);
        assert_eq!(reader.remaining(), 0, "{}", M::TYPE);
        assert_eq!(reader.finish(), Ok(()));

        // A warm writer produces the same bytes without reallocating.
        self.warm.clear();
        sample.write(&mut self.warm);
        let (capacity, address) = (self.warm.capacity(), self.warm.as_bytes().as_ptr());
        self.warm.clear();
        sample.write(&mut self.warm);
        assert_eq!(self.warm.as_bytes(), bytes, "{}", M::TYPE);
        assert_eq!((self.warm.capacity(), self.warm.as_bytes().as_ptr()), (capacity, address));
        self.types.push(M::TYPE);
    }
}

/// Every sample, and every type's default, decodes to itself.
#[test]
fn every_message_type_round_trips() {
    let mut round_trip = RoundTrip { types: Vec::new(), warm: CdrWriter::new() };
    common::visit_samples(&mut round_trip);
    let mut types = round_trip.types;
    assert_eq!(types.len(), common::MESSAGE_TYPES, "one sample per message type");
    types.sort_unstable();
    types.dedup();
    assert_eq!(types.len(), common::MESSAGE_TYPES, "no type sampled twice");
}

#[test]
fn every_truncation_is_an_error() {
    for_each_sample(|name, bytes, decode| {
        for len in 0..bytes.len() {
            match decode(&bytes[..len]) {
                Err(CdrError::Truncated { .. } | CdrError::LengthTooLarge { .. }) => {}
                other => panic!("{name} truncated to {len} bytes: {other:?}"),
            }
        }
    });
}

#[test]
fn a_bad_header_is_rejected() {
    for_each_sample(|name, bytes, decode| {
        for kind in [[0x00, 0x00], [0x00, 0x02], [0x00, 0x07], [0x00, 0x0b], [0x01, 0x01]] {
            let mut bad = bytes.to_vec();
            bad[..2].copy_from_slice(&kind);
            assert_eq!(
                decode(&bad),
                Err(CdrError::UnsupportedEncapsulation { found: kind }),
                "{name}"
            );
        }
    });
}

#[test]
fn oversized_lengths_are_rejected_before_allocating() {
    let joint_state = common::sample::<JointState>();
    let mut bytes = joint_state.to_cdr();
    // Body offset 0..8 stamp, 8..12 frame_id length 1, 12 NUL, padding to 16, 16..20 name count.
    bytes[4 + 16..4 + 20].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        JointState::from_cdr(&bytes),
        Err(CdrError::LengthTooLarge { offset: 20, length: u32::MAX, .. })
    ));

    let mut bytes = joint_state.to_cdr();
    bytes[4 + 8..4 + 12].copy_from_slice(&0x8000_0000u32.to_le_bytes()); // frame_id length
    assert!(matches!(
        JointState::from_cdr(&bytes),
        Err(CdrError::LengthTooLarge { offset: 12, length: 0x8000_0000, .. })
    ));

    // The point cloud's data length is the 4 bytes before the 12 × 3 data bytes and is_dense.
    let cloud = common::sample::<PointCloud2>();
    let mut bytes = cloud.to_cdr();
    let at = bytes.len() - 1 - cloud.data.len() - 4;
    assert_eq!(bytes[at..at + 4], 36u32.to_le_bytes());
    bytes[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert_eq!(
        PointCloud2::from_cdr(&bytes),
        Err(CdrError::LengthTooLarge {
            offset: at,
            length: u32::MAX,
            needed: u64::from(u32::MAX),
            available: 37
        })
    );

    // Any length field of any message set to a huge value: an error, never an allocation of it.
    for_each_sample(|name, bytes, decode| {
        for at in (4..bytes.len().saturating_sub(3)).step_by(4) {
            let mut bad = bytes.to_vec();
            bad[at..at + 4].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
            // Most positions hold numbers, for which any value decodes; only check no panic.
            let _ = (name, decode(&bad));
        }
    });
}

#[test]
fn bad_strings_and_bools_are_rejected() {
    let header = Header::new(Default::default(), "abc");
    let mut bytes = header.to_cdr();
    *bytes.last_mut().unwrap() = b'x'; // replace the NUL
    assert_eq!(Header::from_cdr(&bytes), Err(CdrError::StringNotTerminated { offset: 12 }));
    let mut bytes = header.to_cdr();
    bytes[16] = 0xc3; // a UTF-8 lead byte followed by 'b'
    assert!(matches!(Header::from_cdr(&bytes), Err(CdrError::InvalidUtf8 { offset: 12, .. })));

    let mut bytes = FootContacts::default().to_cdr();
    // Body: 0..8 stamp, 8..12 length 1, 12 NUL, 13..17 in_contact.
    bytes[4 + 14] = 2;
    assert_eq!(FootContacts::from_cdr(&bytes), Err(CdrError::InvalidBool { offset: 18, value: 2 }));
}

#[test]
fn trailing_bytes_are_ignored_by_from_cdr_and_caught_by_finish() {
    for_each_sample(|name, bytes, decode| {
        let mut padded = bytes.to_vec();
        padded.extend_from_slice(&[0; 9]);
        assert_eq!(decode(&padded), Ok(()), "{name}");
    });
    let header = Header::new(Default::default(), "abc"); // body is 16 bytes
    let mut bytes = header.to_cdr();
    bytes.extend_from_slice(&[0, 0, 0, 0]);
    let mut reader = CdrReader::new(&bytes).unwrap();
    Header::read(&mut reader).unwrap();
    assert_eq!(reader.finish(), Err(CdrError::TrailingBytes { offset: 20, count: 4 }));
}

#[test]
fn random_corruption_never_panics() {
    // xorshift64*: deterministic and dependency-free.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_f491_4f6c_dd1d)
    };
    for_each_sample(|_, bytes, decode| {
        for _ in 0..500 {
            let mut bad = bytes.to_vec();
            for _ in 0..1 + next() % 4 {
                let at = 4 + (next() as usize) % (bad.len() - 4);
                bad[at] = next() as u8;
            }
            let len = 4 + (next() as usize) % (bad.len() - 3);
            let _ = decode(&bad[..len]);
        }
    });
}
