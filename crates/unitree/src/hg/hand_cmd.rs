//! `HandCmd_`: a Dex3 hand's command on `rt/dex3/{left,right}/cmd`, one `MotorCmd_` per motor
//! (7 on the Dex3-1) as a CDR sequence. Hand messages carry no CRC.

use super::MotorCmd;
use crate::CdrError;
use crate::cdr::{CdrReader, CdrWriter, Sink};

/// Motors of a Dex3-1 hand.
pub const DEX3_MOTORS: usize = 7;
pub const HAND_CMD_TYPE: &str = "unitree_hg::msg::dds_::HandCmd_";

/// `unitree_hg::msg::dds_::HandCmd_`.
#[derive(Debug, Clone, PartialEq)]
pub struct HandCmd {
    pub motor_cmd: Vec<MotorCmd>,
    pub reserve: [u32; 4],
}

/// A Dex3 motor's `mode` byte: its id in the low 4 bits, a 3-bit status, the timeout flag on top.
pub fn dex3_mode(id: u8, status: u8, timeout: bool) -> u8 {
    (id & 0x0f) | ((status & 0x07) << 4) | (u8::from(timeout) << 7)
}

impl HandCmd {
    fn body_len(motors: usize) -> usize {
        // The length word, then motors of 28 bytes each (their mode byte at a word boundary,
        // so 3 bytes of alignment before `q`), then the reserve words.
        4 + motors * 28 + 16
    }

    pub fn to_cdr(&self) -> Vec<u8> {
        let body = Self::body_len(self.motor_cmd.len());
        let mut w = CdrWriter::with_capacity(body);
        w.u32(self.motor_cmd.len() as u32);
        self.motor_cmd.iter().for_each(|m| m.write(&mut w));
        self.reserve.iter().for_each(|v| w.u32(*v));
        w.finish(body)
    }

    pub fn from_cdr(sample: &[u8]) -> Result<Self, CdrError> {
        const KIND: &str = "HandCmd_";
        // The motor count comes first; bound it by what the sample can hold before trusting it.
        let motors = sample
            .get(4..8)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .filter(|&n| n <= 64)
            .ok_or(CdrError::Length {
                kind: KIND,
                found: sample.len(),
                expected: 4 + Self::body_len(DEX3_MOTORS),
            })?;
        let mut r = CdrReader::new(KIND, sample, Self::body_len(motors))?;
        let _count = r.u32();
        let motor_cmd = (0..motors).map(|_| MotorCmd::read(&mut r)).collect();
        let reserve = [r.u32(), r.u32(), r.u32(), r.u32()];
        Ok(Self { motor_cmd, reserve })
    }
}
