//! `LowCmd_`: the G1's low-level command, 35 motor slots (0–28 the 29-DoF body, 29: on
//! `rt/arm_sdk` the blend weight in `q`), a mode pair copied from the robot's lowstate, and
//! Unitree's CRC.

use crate::CdrError;
use crate::cdr::{CImage, CdrReader, CdrWriter, Sink};
use crate::crc::unitree_crc;

/// Motor slots in a `LowCmd_`.
pub const MOTORS: usize = 35;

/// `unitree_hg::msg::dds_::MotorCmd_`: one joint's PD target.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotorCmd {
    /// 1: enabled (PD active), 0: off.
    pub mode: u8,
    /// Target position (rad) and velocity (rad/s).
    pub q: f32,
    pub dq: f32,
    /// Feed-forward torque (N·m).
    pub tau: f32,
    pub kp: f32,
    pub kd: f32,
    pub reserve: u32,
}

impl MotorCmd {
    pub(crate) fn write(&self, s: &mut impl Sink) {
        s.u8(self.mode);
        s.c_pad(3);
        [self.q, self.dq, self.tau, self.kp, self.kd]
            .iter()
            .for_each(|v| s.f32(*v));
        s.u32(self.reserve);
    }

    pub(crate) fn read(r: &mut CdrReader<'_>) -> Self {
        Self {
            mode: r.u8(),
            q: r.f32(),
            dq: r.f32(),
            tau: r.f32(),
            kp: r.f32(),
            kd: r.f32(),
            reserve: r.u32(),
        }
    }
}

/// `unitree_hg::msg::dds_::LowCmd_`.
#[derive(Debug, Clone, PartialEq)]
pub struct LowCmd {
    pub mode_pr: u8,
    pub mode_machine: u8,
    pub motor_cmd: [MotorCmd; MOTORS],
    pub reserve: [u32; 4],
    pub crc: u32,
}

impl Default for LowCmd {
    fn default() -> Self {
        Self {
            mode_pr: 0,
            mode_machine: 0,
            motor_cmd: [MotorCmd::default(); MOTORS],
            reserve: [0; 4],
            crc: 0,
        }
    }
}

/// The DDS type name (`module::…::Type_`).
pub const LOW_CMD_TYPE: &str = "unitree_hg::msg::dds_::LowCmd_";
/// The CDR body: 2 mode bytes, then per motor its mode byte, 3 bytes of alignment (the body's
/// offsets are 2 + 28·i, so `q` lands on 4 + 28·i) and 6 words; the last motor ends at 982,
/// then the reserve words and the crc from 984.
const LOW_CMD_CDR_BODY: usize = 1000;
/// `sizeof(LowCmd_)` in C: 2 mode bytes + 2 of padding, 35 × 28, 5 words.
pub const LOW_CMD_C_SIZE: usize = 1004;

impl LowCmd {
    /// Every member in order, into a CDR body or a C image.
    fn write(&self, s: &mut impl Sink) {
        s.u8(self.mode_pr);
        s.u8(self.mode_machine);
        s.c_pad(2);
        self.motor_cmd.iter().for_each(|m| m.write(s));
        self.reserve.iter().for_each(|v| s.u32(*v));
        s.u32(self.crc);
    }

    /// The DDS sample: encapsulation header and XCDR1 body (1004 bytes).
    pub fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(LOW_CMD_CDR_BODY);
        self.write(&mut w);
        w.finish(LOW_CMD_CDR_BODY)
    }

    /// Decodes a DDS sample written by [`LowCmd::to_cdr`] or by Unitree's SDK.
    pub fn from_cdr(sample: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new("LowCmd_", sample, LOW_CMD_CDR_BODY)?;
        let mut cmd = Self {
            mode_pr: r.u8(),
            mode_machine: r.u8(),
            ..Self::default()
        };
        cmd.motor_cmd
            .iter_mut()
            .for_each(|m| *m = MotorCmd::read(&mut r));
        cmd.reserve.iter_mut().for_each(|v| *v = r.u32());
        cmd.crc = r.u32();
        Ok(cmd)
    }

    /// The message as the C struct lays it out (what Unitree's CRC reads).
    pub fn c_image(&self) -> [u8; LOW_CMD_C_SIZE] {
        let mut c = CImage::<LOW_CMD_C_SIZE>::new();
        self.write(&mut c);
        c.finish()
    }

    /// Unitree's CRC of this command (the `crc` field itself is not covered).
    pub fn compute_crc(&self) -> u32 {
        unitree_crc(&self.c_image())
    }

    /// Sets `crc` to [`LowCmd::compute_crc`]: call last, after every other field.
    pub fn seal(&mut self) {
        self.crc = self.compute_crc();
    }
}
