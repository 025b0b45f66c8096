//! XCDR1 little-endian bodies (each primitive aligned to its size from the body's start) and
//! the C-struct images Unitree's CRC reads (members padded as the C compiler does).

use crate::CdrError;

/// Where a message writes its members, in order: a CDR body or a C-struct image. One `write`
/// per message serves both; `c_pad` marks where the C compiler pads (CDR aligns on its own).
pub(crate) trait Sink {
    fn u8(&mut self, v: u8);
    fn i16(&mut self, v: i16);
    fn u32(&mut self, v: u32);
    fn f32(&mut self, v: f32) {
        self.u32(v.to_bits());
    }
    fn c_pad(&mut self, n: usize);
}

/// XCDR1 little-endian encapsulation header.
pub(crate) const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Writes a CDR body.
pub(crate) struct CdrWriter {
    bytes: Vec<u8>,
}

impl CdrWriter {
    pub fn with_capacity(n: usize) -> Self {
        Self {
            bytes: Vec::with_capacity(n),
        }
    }
    fn align(&mut self, to: usize) {
        while !self.bytes.len().is_multiple_of(to) {
            self.bytes.push(0);
        }
    }
    /// The sample: header and body.
    pub fn finish(self, body_len: usize) -> Vec<u8> {
        debug_assert_eq!(self.bytes.len(), body_len);
        let mut sample = CDR_LE.to_vec();
        sample.extend(self.bytes);
        sample
    }
}

impl Sink for CdrWriter {
    fn u8(&mut self, v: u8) {
        self.bytes.push(v);
    }
    fn i16(&mut self, v: i16) {
        self.align(2);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    fn c_pad(&mut self, _n: usize) {}
}

/// Reads a CDR body whose length [`CdrReader::new`] checked.
pub(crate) struct CdrReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> CdrReader<'a> {
    /// Checks the sample's length and header; the body follows.
    pub fn new(kind: &'static str, sample: &'a [u8], body_len: usize) -> Result<Self, CdrError> {
        if sample.len() != CDR_LE.len() + body_len {
            return Err(CdrError::Length {
                kind,
                found: sample.len(),
                expected: CDR_LE.len() + body_len,
            });
        }
        if sample[..2] != CDR_LE[..2] {
            return Err(CdrError::Encapsulation {
                kind,
                found: [sample[0], sample[1]],
            });
        }
        Ok(Self {
            bytes: &sample[CDR_LE.len()..],
            at: 0,
        })
    }
    fn take<const N: usize>(&mut self, align: usize) -> [u8; N] {
        self.at = self.at.next_multiple_of(align);
        let mut out = [0u8; N];
        out.copy_from_slice(&self.bytes[self.at..self.at + N]);
        self.at += N;
        out
    }
    pub fn u8(&mut self) -> u8 {
        self.take::<1>(1)[0]
    }
    pub fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.take(2))
    }
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4))
    }
    pub fn f32(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }
}

/// Writes a C-struct image: the caller says where the compiler pads.
pub(crate) struct CImage<const N: usize> {
    bytes: [u8; N],
    at: usize,
}

impl<const N: usize> CImage<N> {
    pub fn new() -> Self {
        Self {
            bytes: [0; N],
            at: 0,
        }
    }
    pub fn finish(self) -> [u8; N] {
        debug_assert_eq!(self.at, N);
        self.bytes
    }
}

impl<const N: usize> Sink for CImage<N> {
    fn u8(&mut self, v: u8) {
        self.bytes[self.at] = v;
        self.at += 1;
    }
    fn i16(&mut self, v: i16) {
        self.bytes[self.at..self.at + 2].copy_from_slice(&v.to_le_bytes());
        self.at += 2;
    }
    fn u32(&mut self, v: u32) {
        self.bytes[self.at..self.at + 4].copy_from_slice(&v.to_le_bytes());
        self.at += 4;
    }
    fn c_pad(&mut self, n: usize) {
        self.at += n;
    }
}
