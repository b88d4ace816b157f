//! The wire format: ROS 2 CDR (OMG XCDR1 plain CDR), little-endian, as rmw_fastrtps and
//! rmw_cyclonedds put it on the wire and rosbag2 stores it in MCAP files.
//!
//! Every serialized message starts with the 4-byte encapsulation header `00 01 00 00`
//! (representation identifier `CDR_LE`, then two option bytes). After it:
//!
//! * each primitive is aligned to its own size (1, 2, 4 or 8 bytes), measured from the first
//!   byte *after* the header, by inserting zero bytes; structs add no alignment of their own;
//! * `bool` is one byte, 0 or 1;
//! * a string is a `u32` length that counts the terminating NUL, the UTF-8 bytes, then the NUL;
//! * a sequence (`T[]`) is a `u32` element count, then the elements; a fixed array (`T[N]`) is
//!   the elements only. An empty sequence of primitives adds no alignment padding after its
//!   count, as Fast-CDR, CycloneDDS and rosbags do.
//!
//! [`CdrWriter`] appends to a reusable buffer; [`CdrReader`] decodes a borrowed one and never
//! panics: every malformed input is a [`CdrError`], and a length field is checked against the
//! bytes that remain before anything is allocated for it.

use std::str::Utf8Error;

/// The encapsulation header tandem writes: `CDR_LE` with no options.
pub const ENCAPSULATION_CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Length of the encapsulation header; alignment is measured from the byte after it.
const HEADER_LEN: usize = 4;

/// Why bytes could not be decoded as CDR. Offsets count from the start of the buffer given to
/// [`CdrReader::new`], header included, so they match a hex dump of the message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// The representation identifier is not `CDR_LE` (`00 01`): big-endian CDR, XCDR2 and
    /// parameter-list encodings are not supported.
    #[error("unsupported CDR encapsulation {found:02x?}: only CDR_LE (00 01) is supported")]
    UnsupportedEncapsulation {
        /// The first two bytes of the buffer.
        found: [u8; 2],
    },
    /// The buffer ended inside a value (or inside the header).
    #[error("truncated CDR data: needed {needed} bytes at offset {offset}, {available} available")]
    Truncated {
        /// Where the value starts (after alignment padding).
        offset: usize,
        /// The value's size in bytes.
        needed: usize,
        /// How many bytes the buffer has from `offset` on.
        available: usize,
    },
    /// A string or sequence length asks for more bytes than the buffer has left; rejected before
    /// allocating, so a corrupt length cannot cause a huge allocation.
    #[error(
        "length {length} at offset {offset} needs at least {needed} bytes, only {available} remain"
    )]
    LengthTooLarge {
        /// Where the length field starts.
        offset: usize,
        /// The length field's value (elements for a sequence, bytes for a string).
        length: u32,
        /// The fewest bytes the elements could occupy.
        needed: u64,
        /// Bytes left after the length field.
        available: usize,
    },
    /// A string's last byte is not NUL.
    #[error("string at offset {offset} is not NUL-terminated")]
    StringNotTerminated {
        /// Where the string's length field starts.
        offset: usize,
    },
    /// A string's bytes are not UTF-8.
    #[error("string at offset {offset} is not valid UTF-8: {source}")]
    InvalidUtf8 {
        /// Where the string's length field starts.
        offset: usize,
        /// Where in the string the encoding breaks.
        source: Utf8Error,
    },
    /// A `bool` byte is neither 0 nor 1 (Fast-CDR rejects these too).
    #[error("bool at offset {offset} has value {value}, expected 0 or 1")]
    InvalidBool {
        /// Where the byte is.
        offset: usize,
        /// The byte found.
        value: u8,
    },
    /// More bytes follow the message than CDR's final padding can explain; returned only by
    /// [`CdrReader::finish`].
    #[error("{count} unexpected bytes after the message at offset {offset}")]
    TrailingBytes {
        /// Where the message ended.
        offset: usize,
        /// How many bytes follow it.
        count: usize,
    },
}

mod sealed {
    /// The byte-level encoding of a primitive; sealed so that only CDR's primitives implement
    /// [`super::Primitive`].
    pub trait Sealed: Sized {
        /// Appends the little-endian bytes.
        fn encode(self, out: &mut Vec<u8>);
        /// Decodes exactly `SIZE` little-endian bytes; `None` if they are not a valid value.
        fn decode(bytes: &[u8]) -> Option<Self>;
        /// Appends every value's bytes. Bytes override it with one copy (a point cloud's data).
        fn encode_all(values: &[Self], out: &mut Vec<u8>)
        where
            Self: Copy,
        {
            for &value in values {
                value.encode(out);
            }
        }
        /// Decodes consecutive values from `bytes` (a whole number of them), which start at
        /// `offset` in the message; the offset of the first invalid one on error. Bytes override
        /// it with one copy.
        fn decode_all(bytes: &[u8], offset: usize) -> Result<Vec<Self>, super::CdrError>
        where
            Self: super::Primitive,
        {
            bytes
                .chunks_exact(Self::SIZE)
                .enumerate()
                .map(|(i, chunk)| super::decode_at(chunk, offset + i * Self::SIZE))
                .collect()
        }
    }
}

/// A CDR primitive type: fixed size, aligned to its own size. Implemented for `bool`, the
/// integers `u8`..`i64` and `f32`, `f64`.
pub trait Primitive: sealed::Sealed + Copy + Default {
    /// Size in bytes, which is also the alignment.
    const SIZE: usize;
}

macro_rules! numeric_primitive {
    ($($ty:ty),*) => {$(
        impl sealed::Sealed for $ty {
            fn encode(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn decode(bytes: &[u8]) -> Option<Self> {
                bytes.try_into().ok().map(<$ty>::from_le_bytes)
            }
        }
        impl Primitive for $ty {
            const SIZE: usize = size_of::<$ty>();
        }
    )*};
}
numeric_primitive!(i8, u16, i16, u32, i32, u64, i64, f32, f64);

impl sealed::Sealed for u8 {
    fn encode(self, out: &mut Vec<u8>) {
        out.push(self);
    }
    fn decode(bytes: &[u8]) -> Option<Self> {
        match bytes {
            [byte] => Some(*byte),
            _ => None,
        }
    }
    fn encode_all(values: &[Self], out: &mut Vec<u8>) {
        out.extend_from_slice(values);
    }
    fn decode_all(bytes: &[u8], _offset: usize) -> Result<Vec<Self>, CdrError> {
        Ok(bytes.to_vec())
    }
}
impl Primitive for u8 {
    const SIZE: usize = 1;
}

impl sealed::Sealed for bool {
    fn encode(self, out: &mut Vec<u8>) {
        out.push(u8::from(self));
    }
    fn decode(bytes: &[u8]) -> Option<Self> {
        match bytes {
            [0] => Some(false),
            [1] => Some(true),
            _ => None,
        }
    }
}
impl Primitive for bool {
    const SIZE: usize = 1;
}

/// Builds one encapsulated CDR message in a reusable buffer.
///
/// The buffer always starts with [`ENCAPSULATION_CDR_LE`]. [`CdrWriter::clear`] keeps the
/// capacity, so encoding message after message into one warm writer allocates nothing once the
/// buffer has grown to the largest message.
///
/// # Panics
///
/// Writing a string or sequence longer than `u32::MAX` panics: CDR cannot represent it.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// An empty message (just the header).
    pub fn new() -> Self {
        Self::with_capacity(0)
    }

    /// An empty message with room for `body_capacity` bytes after the header.
    pub fn with_capacity(body_capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(HEADER_LEN + body_capacity);
        buf.extend_from_slice(&ENCAPSULATION_CDR_LE);
        Self { buf }
    }

    /// An empty message (just the header) written into `buffer`, whose contents are discarded
    /// and whose allocation is kept: lets a caller that hands each message's bytes away
    /// ([`Self::into_bytes`]) recycle spent buffers instead of allocating one per message.
    pub fn from_buffer(mut buffer: Vec<u8>) -> Self {
        buffer.clear();
        buffer.extend_from_slice(&ENCAPSULATION_CDR_LE);
        Self { buf: buffer }
    }

    /// Starts a new message, keeping the allocated capacity.
    pub fn clear(&mut self) {
        self.buf.truncate(HEADER_LEN);
    }

    /// The encapsulated message so far, header included.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf
    }

    /// The encapsulated message, header included.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// Bytes allocated for the buffer (header included).
    pub fn capacity(&self) -> usize {
        self.buf.capacity()
    }

    /// Pads with zeros so that the next byte is at a multiple of `alignment` after the header.
    fn align(&mut self, alignment: usize) {
        let padding = (alignment - (self.buf.len() - HEADER_LEN) % alignment) % alignment;
        self.buf.resize(self.buf.len() + padding, 0);
    }

    /// Writes one primitive, aligned to its size.
    pub fn write<T: Primitive>(&mut self, value: T) {
        self.align(T::SIZE);
        value.encode(&mut self.buf);
    }

    /// Writes a fixed-size array (`T[N]`): the elements, with no count.
    pub fn write_array<T: Primitive>(&mut self, values: &[T]) {
        if values.is_empty() {
            return;
        }
        // Elements are as large as their alignment, so only the first needs padding.
        self.align(T::SIZE);
        self.buf.reserve(values.len() * T::SIZE);
        T::encode_all(values, &mut self.buf);
    }

    /// Writes a sequence of primitives (`T[]`): the count, then the elements.
    pub fn write_sequence<T: Primitive>(&mut self, values: &[T]) {
        self.write_len(values.len());
        self.write_array(values);
    }

    /// Writes a sequence's element count; the caller then writes the elements. For sequences of
    /// strings or structs.
    pub fn write_len(&mut self, len: usize) {
        self.write(checked_len(len));
    }

    /// Writes a string: length including the NUL, the bytes, the NUL.
    pub fn write_string(&mut self, value: &str) {
        self.write(checked_len(value.len() + 1));
        self.buf.extend_from_slice(value.as_bytes());
        self.buf.push(0);
    }

    /// Writes a sequence of strings (`string[]`).
    pub fn write_string_sequence<S: AsRef<str>>(&mut self, values: &[S]) {
        self.write_len(values.len());
        for value in values {
            self.write_string(value.as_ref());
        }
    }
}

/// A length as CDR's `u32`.
fn checked_len(len: usize) -> u32 {
    match u32::try_from(len) {
        Ok(len) => len,
        Err(_) => panic!("CDR cannot encode a length of {len}: the limit is u32::MAX"),
    }
}

/// Decodes one encapsulated CDR message from a borrowed buffer.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    bytes: &'a [u8],
    /// Offset of the next byte to read, from the start of `bytes`.
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header and positions the reader after it. Any option bytes are
    /// accepted (some writers record the final padding length there).
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        let Some(header) = bytes.get(..HEADER_LEN) else {
            return Err(CdrError::Truncated {
                offset: 0,
                needed: HEADER_LEN,
                available: bytes.len(),
            });
        };
        if header[..2] != ENCAPSULATION_CDR_LE[..2] {
            return Err(CdrError::UnsupportedEncapsulation { found: [header[0], header[1]] });
        }
        Ok(Self { bytes, pos: HEADER_LEN })
    }

    /// Offset of the next byte to read, from the start of the buffer (header included).
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    /// Checks that the message has been read completely: at most the zero to three bytes of
    /// padding to the next 4-byte boundary may follow (Fast-DDS pads payloads that way). Readers
    /// that accept trailing bytes, like [`crate::msg::Message::from_cdr`], simply do not call it.
    pub fn finish(&self) -> Result<(), CdrError> {
        let padding = (4 - (self.pos - HEADER_LEN) % 4) % 4;
        let count = self.remaining();
        if count > padding {
            return Err(CdrError::TrailingBytes { offset: self.pos, count });
        }
        Ok(())
    }

    /// Skips alignment padding and takes the next `size` bytes, returning them and their offset.
    fn take(&mut self, alignment: usize, size: usize) -> Result<(&'a [u8], usize), CdrError> {
        let padding = (alignment - (self.pos - HEADER_LEN) % alignment) % alignment;
        let offset = self.pos + padding;
        let available = self.bytes.len().saturating_sub(offset);
        match self.bytes.get(offset..).and_then(|rest| rest.get(..size)) {
            Some(taken) => {
                self.pos = offset + size;
                Ok((taken, offset))
            }
            None => Err(CdrError::Truncated { offset, needed: size, available }),
        }
    }

    /// Reads one primitive.
    pub fn read<T: Primitive>(&mut self) -> Result<T, CdrError> {
        let (bytes, offset) = self.take(T::SIZE, T::SIZE)?;
        decode_at(bytes, offset)
    }

    /// Reads a fixed-size array (`T[N]`).
    pub fn read_array<T: Primitive, const N: usize>(&mut self) -> Result<[T; N], CdrError> {
        let mut out = [T::default(); N];
        if N > 0 {
            let (bytes, offset) = self.take(T::SIZE, N * T::SIZE)?;
            for (i, (slot, chunk)) in out.iter_mut().zip(bytes.chunks_exact(T::SIZE)).enumerate() {
                *slot = decode_at(chunk, offset + i * T::SIZE)?;
            }
        }
        Ok(out)
    }

    /// Reads a sequence of primitives (`T[]`).
    pub fn read_sequence<T: Primitive>(&mut self) -> Result<Vec<T>, CdrError> {
        let len = self.read_len(T::SIZE)?;
        if len == 0 {
            return Ok(Vec::new());
        }
        // `read_len` bounded `len * SIZE` by the remaining bytes, so this cannot overflow.
        let (bytes, offset) = self.take(T::SIZE, len * T::SIZE)?;
        T::decode_all(bytes, offset)
    }

    /// Reads a sequence's element count and checks that `count × min_element_size` bytes remain,
    /// so that the caller may allocate for `count` elements. `min_element_size` is the fewest
    /// bytes one element can occupy (4 for a string, the sum of its fields' sizes for a struct);
    /// it must be at least 1.
    pub fn read_len(&mut self, min_element_size: usize) -> Result<usize, CdrError> {
        let (bytes, offset) = self.take(4, 4)?;
        let length: u32 = decode_at(bytes, offset)?;
        let needed = u64::from(length) * min_element_size.max(1) as u64;
        let available = self.remaining();
        if needed > available as u64 {
            return Err(CdrError::LengthTooLarge { offset, length, needed, available });
        }
        // `needed` fits in the buffer, so the count fits in usize.
        Ok(length as usize)
    }

    /// Reads a string without copying it. A length of 0 (no NUL at all) is read as the empty
    /// string, as Fast-CDR does.
    pub fn read_str(&mut self) -> Result<&'a str, CdrError> {
        let (bytes, offset) = self.take(4, 4)?;
        let length: u32 = decode_at(bytes, offset)?;
        if length == 0 {
            return Ok("");
        }
        let available = self.remaining();
        if u64::from(length) > available as u64 {
            return Err(CdrError::LengthTooLarge {
                offset,
                length,
                needed: u64::from(length),
                available,
            });
        }
        let (bytes, _) = self.take(1, length as usize)?;
        let Some((&0, text)) = bytes.split_last() else {
            return Err(CdrError::StringNotTerminated { offset });
        };
        std::str::from_utf8(text).map_err(|source| CdrError::InvalidUtf8 { offset, source })
    }

    /// Reads a string.
    pub fn read_string(&mut self) -> Result<String, CdrError> {
        self.read_str().map(str::to_owned)
    }

    /// Reads a sequence of strings (`string[]`).
    pub fn read_string_sequence(&mut self) -> Result<Vec<String>, CdrError> {
        let len = self.read_len(4)?;
        let mut out = Vec::with_capacity(len);
        for _ in 0..len {
            out.push(self.read_string()?);
        }
        Ok(out)
    }
}

/// Decodes a primitive from exactly its bytes, which start at `offset` in the buffer.
fn decode_at<T: Primitive>(bytes: &[u8], offset: usize) -> Result<T, CdrError> {
    T::decode(bytes)
        .ok_or(CdrError::InvalidBool { offset, value: bytes.first().copied().unwrap_or(0) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_sequences_copied_in_one_block_match_the_per_element_path() {
        // i8 takes the per-element path; u8 overrides it with one copy. Same bits, same bytes.
        let bytes: Vec<u8> = (0..=255).chain([7, 0, 255]).collect();
        let signed: Vec<i8> = bytes.iter().map(|&b| b as i8).collect();
        let mut w = CdrWriter::new();
        w.write(1u16); // misalign: the count must still be padded to 4
        w.write_sequence(&bytes);
        let mut v = CdrWriter::new();
        v.write(1u16);
        v.write_sequence(&signed);
        assert_eq!(w.as_bytes(), v.as_bytes());
        let mut r = CdrReader::new(w.as_bytes()).unwrap();
        assert_eq!(r.read::<u16>(), Ok(1));
        assert_eq!(r.read_sequence::<u8>().unwrap(), bytes);
        let mut r = CdrReader::new(v.as_bytes()).unwrap();
        assert_eq!(r.read::<u16>(), Ok(1));
        assert_eq!(r.read_sequence::<i8>().unwrap(), signed);
    }

    #[test]
    fn primitives_align_to_their_size_after_the_header() {
        let mut w = CdrWriter::new();
        w.write(1u8); // body offset 0
        w.write(2u16); // 1 byte of padding, then offset 2
        w.write(3u8); // offset 4
        w.write(4u32); // 3 bytes of padding, then offset 8
        w.write(5u8); // offset 12
        w.write(6.0f64); // 3 bytes of padding, then offset 16 (20 in the buffer)
        #[rustfmt::skip]
        let expected = [
            0x00, 0x01, 0x00, 0x00, // CDR_LE
            0x01, 0x00, 0x02, 0x00,
            0x03, 0x00, 0x00, 0x00, 0x04, 0x00, 0x00, 0x00,
            0x05, 0x00, 0x00, 0x00,
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x18, 0x40, // 6.0
        ];
        assert_eq!(w.as_bytes(), expected);

        let mut r = CdrReader::new(&expected).unwrap();
        assert_eq!(r.read::<u8>(), Ok(1));
        assert_eq!(r.read::<u16>(), Ok(2));
        assert_eq!(r.read::<u8>(), Ok(3));
        assert_eq!(r.read::<u32>(), Ok(4));
        assert_eq!(r.read::<u8>(), Ok(5));
        assert_eq!(r.read::<f64>(), Ok(6.0));
        assert_eq!(r.remaining(), 0);
        assert_eq!(r.finish(), Ok(()));
    }

    #[test]
    fn every_primitive_round_trips() {
        let mut w = CdrWriter::new();
        w.write(true);
        w.write(-3i8);
        w.write(u16::MAX);
        w.write(i16::MIN);
        w.write(u32::MAX);
        w.write(i32::MIN);
        w.write(u64::MAX);
        w.write(i64::MIN);
        w.write(-1.5f32);
        w.write(f64::MIN_POSITIVE);
        let bytes = w.into_bytes();
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.read::<bool>(), Ok(true));
        assert_eq!(r.read::<i8>(), Ok(-3));
        assert_eq!(r.read::<u16>(), Ok(u16::MAX));
        assert_eq!(r.read::<i16>(), Ok(i16::MIN));
        assert_eq!(r.read::<u32>(), Ok(u32::MAX));
        assert_eq!(r.read::<i32>(), Ok(i32::MIN));
        assert_eq!(r.read::<u64>(), Ok(u64::MAX));
        assert_eq!(r.read::<i64>(), Ok(i64::MIN));
        assert_eq!(r.read::<f32>(), Ok(-1.5));
        assert_eq!(r.read::<f64>(), Ok(f64::MIN_POSITIVE));
        assert_eq!(r.finish(), Ok(()));
    }

    #[test]
    fn empty_sequence_adds_no_padding_after_its_count() {
        let mut w = CdrWriter::new();
        w.write_sequence::<f64>(&[]);
        w.write(7u32);
        assert_eq!(w.as_bytes(), [0, 1, 0, 0, 0, 0, 0, 0, 7, 0, 0, 0]);
        let mut r = CdrReader::new(w.as_bytes()).unwrap();
        assert_eq!(r.read_sequence::<f64>(), Ok(vec![]));
        assert_eq!(r.read::<u32>(), Ok(7));
    }

    #[test]
    fn clear_keeps_the_header_and_the_capacity() {
        let mut w = CdrWriter::with_capacity(64);
        w.write_string("warm");
        let capacity = w.capacity();
        w.clear();
        assert_eq!(w.as_bytes(), ENCAPSULATION_CDR_LE);
        assert_eq!(w.capacity(), capacity);
    }

    #[test]
    fn header_errors() {
        assert_eq!(
            CdrReader::new(&[0, 1, 0]).err(),
            Some(CdrError::Truncated { offset: 0, needed: 4, available: 3 })
        );
        // Big-endian CDR.
        assert_eq!(
            CdrReader::new(&[0, 0, 0, 0]).err(),
            Some(CdrError::UnsupportedEncapsulation { found: [0, 0] })
        );
        // XCDR2 little-endian (PLAIN_CDR2).
        assert_eq!(
            CdrReader::new(&[0, 7, 0, 0]).err(),
            Some(CdrError::UnsupportedEncapsulation { found: [0, 7] })
        );
        // Option bytes are not interpreted.
        assert!(CdrReader::new(&[0, 1, 0, 3]).is_ok());
    }

    #[test]
    fn truncation_reports_the_aligned_offset() {
        // A u8, then an f64 would start at offset 4 + 8 = 12; only 2 bytes exist there.
        let bytes = [0, 1, 0, 0, 9, 0, 0, 0, 0, 0, 0, 0, 1, 2];
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.read::<u8>(), Ok(9));
        assert_eq!(
            r.read::<f64>(),
            Err(CdrError::Truncated { offset: 12, needed: 8, available: 2 })
        );
    }

    #[test]
    fn string_errors() {
        let unterminated = [0, 1, 0, 0, 2, 0, 0, 0, b'a', b'b'];
        assert_eq!(
            CdrReader::new(&unterminated).unwrap().read_str(),
            Err(CdrError::StringNotTerminated { offset: 4 })
        );
        let not_utf8 = [0, 1, 0, 0, 2, 0, 0, 0, 0xff, 0];
        assert!(matches!(
            CdrReader::new(&not_utf8).unwrap().read_str(),
            Err(CdrError::InvalidUtf8 { offset: 4, .. })
        ));
        let huge = [0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff, b'a', 0];
        assert_eq!(
            CdrReader::new(&huge).unwrap().read_str(),
            Err(CdrError::LengthTooLarge {
                offset: 4,
                length: u32::MAX,
                needed: u64::from(u32::MAX),
                available: 2
            })
        );
        let zero_length = [0, 1, 0, 0, 0, 0, 0, 0];
        assert_eq!(CdrReader::new(&zero_length).unwrap().read_str(), Ok(""));
    }

    #[test]
    fn oversized_sequence_counts_are_rejected_before_allocating() {
        let bytes = [0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff, 0, 0, 0, 0, 0, 0, 0, 0];
        let expected = CdrError::LengthTooLarge {
            offset: 4,
            length: u32::MAX,
            needed: u64::from(u32::MAX) * 8,
            available: 8,
        };
        assert_eq!(CdrReader::new(&bytes).unwrap().read_sequence::<f64>(), Err(expected));
        assert!(matches!(
            CdrReader::new(&bytes).unwrap().read_string_sequence(),
            Err(CdrError::LengthTooLarge { needed: 17_179_869_180, .. })
        ));
        // A zero minimum size is treated as 1, so even that cannot claim 4 G elements.
        assert!(CdrReader::new(&bytes).unwrap().read_len(0).is_err());
    }

    #[test]
    fn bools_other_than_0_and_1_are_rejected() {
        let bytes = [0, 1, 0, 0, 1, 2];
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.read::<bool>(), Ok(true));
        assert_eq!(r.read::<bool>(), Err(CdrError::InvalidBool { offset: 5, value: 2 }));
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.read_array::<bool, 2>(), Err(CdrError::InvalidBool { offset: 5, value: 2 }));
    }

    #[test]
    fn finish_allows_only_final_padding() {
        let bytes = [0, 1, 0, 0, 1, 0, 0, 0, 0];
        let mut r = CdrReader::new(&bytes).unwrap();
        r.read::<u8>().unwrap();
        assert_eq!(r.finish(), Err(CdrError::TrailingBytes { offset: 5, count: 4 }));
        let mut r = CdrReader::new(&bytes[..8]).unwrap();
        r.read::<u8>().unwrap();
        assert_eq!(r.finish(), Ok(()));
    }
}
