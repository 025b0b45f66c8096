//! `LowState_`: what the G1 publishes on `rt/lowstate` (500 Hz): IMU, the 35 motor slots'
//! measured state, the remote's bytes, and Unitree's CRC.

use super::MOTORS;
use crate::CdrError;
use crate::cdr::{CImage, CdrReader, CdrWriter, Sink};
use crate::crc::unitree_crc;

/// `unitree_hg::msg::dds_::IMUState_`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuState {
    /// w, x, y, z.
    pub quaternion: [f32; 4],
    /// rad/s.
    pub gyroscope: [f32; 3],
    /// m/s².
    pub accelerometer: [f32; 3],
    /// rad.
    pub rpy: [f32; 3],
    pub temperature: i16,
}

/// `unitree_hg::msg::dds_::MotorState_`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotorState {
    pub mode: u8,
    /// Position (rad), velocity (rad/s), acceleration, estimated torque (N·m).
    pub q: f32,
    pub dq: f32,
    pub ddq: f32,
    pub tau_est: f32,
    pub temperature: [i16; 2],
    pub vol: f32,
    pub sensor: [u32; 2],
    pub motorstate: u32,
    pub reserve: [u32; 4],
}

impl ImuState {
    pub(crate) fn write(&self, s: &mut impl Sink) {
        self.quaternion
            .iter()
            .chain(&self.gyroscope)
            .chain(&self.accelerometer)
            .chain(&self.rpy)
            .for_each(|v| s.f32(*v));
        s.i16(self.temperature);
        s.c_pad(2);
    }

    pub(crate) fn read(r: &mut CdrReader<'_>) -> Self {
        let mut imu = Self::default();
        for v in imu
            .quaternion
            .iter_mut()
            .chain(&mut imu.gyroscope)
            .chain(&mut imu.accelerometer)
            .chain(&mut imu.rpy)
        {
            *v = r.f32();
        }
        imu.temperature = r.i16();
        imu
    }
}

impl MotorState {
    pub(crate) fn write(&self, s: &mut impl Sink) {
        s.u8(self.mode);
        s.c_pad(3);
        [self.q, self.dq, self.ddq, self.tau_est]
            .iter()
            .for_each(|v| s.f32(*v));
        self.temperature.iter().for_each(|v| s.i16(*v));
        s.f32(self.vol);
        self.sensor.iter().for_each(|v| s.u32(*v));
        s.u32(self.motorstate);
        self.reserve.iter().for_each(|v| s.u32(*v));
    }

    pub(crate) fn read(r: &mut CdrReader<'_>) -> Self {
        let mut m = Self {
            mode: r.u8(),
            ..Self::default()
        };
        for v in [&mut m.q, &mut m.dq, &mut m.ddq, &mut m.tau_est] {
            *v = r.f32();
        }
        m.temperature = [r.i16(), r.i16()];
        m.vol = r.f32();
        m.sensor = [r.u32(), r.u32()];
        m.motorstate = r.u32();
        m.reserve.iter_mut().for_each(|v| *v = r.u32());
        m
    }
}

/// `unitree_hg::msg::dds_::LowState_`.
#[derive(Debug, Clone, PartialEq)]
pub struct LowState {
    pub version: [u32; 2],
    pub mode_pr: u8,
    /// Copied into every `LowCmd_` sent to this robot.
    pub mode_machine: u8,
    pub tick: u32,
    pub imu_state: ImuState,
    pub motor_state: [MotorState; MOTORS],
    pub wireless_remote: [u8; 40],
    pub reserve: [u32; 4],
    pub crc: u32,
}

impl Default for LowState {
    fn default() -> Self {
        Self {
            version: [0; 2],
            mode_pr: 0,
            mode_machine: 0,
            tick: 0,
            imu_state: ImuState::default(),
            motor_state: [MotorState::default(); MOTORS],
            wireless_remote: [0; 40],
            reserve: [0; 4],
            crc: 0,
        }
    }
}

pub const LOW_STATE_TYPE: &str = "unitree_hg::msg::dds_::LowState_";
/// The CDR body: the IMU ends at 70, so the first motor's `q` needs 1 byte of alignment after
/// `mode` (54 bytes), every later motor 3 (56 bytes); the C struct pads the IMU to 72 instead.
const LOW_STATE_CDR_BODY: usize = 2088;
/// `sizeof(LowState_)` in C.
pub const LOW_STATE_C_SIZE: usize = 2092;

impl LowState {
    /// Every member in order, into a CDR body or a C image.
    fn write(&self, s: &mut impl Sink) {
        self.version.iter().for_each(|v| s.u32(*v));
        s.u8(self.mode_pr);
        s.u8(self.mode_machine);
        s.c_pad(2);
        s.u32(self.tick);
        self.imu_state.write(s);
        self.motor_state.iter().for_each(|m| m.write(s));
        self.wireless_remote.iter().for_each(|v| s.u8(*v));
        self.reserve.iter().for_each(|v| s.u32(*v));
        s.u32(self.crc);
    }

    pub fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(LOW_STATE_CDR_BODY);
        self.write(&mut w);
        w.finish(LOW_STATE_CDR_BODY)
    }

    pub fn from_cdr(sample: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new("LowState_", sample, LOW_STATE_CDR_BODY)?;
        let mut s = Self {
            version: [r.u32(), r.u32()],
            mode_pr: r.u8(),
            mode_machine: r.u8(),
            tick: r.u32(),
            ..Self::default()
        };
        s.imu_state = ImuState::read(&mut r);
        s.motor_state
            .iter_mut()
            .for_each(|m| *m = MotorState::read(&mut r));
        s.wireless_remote.iter_mut().for_each(|v| *v = r.u8());
        s.reserve.iter_mut().for_each(|v| *v = r.u32());
        s.crc = r.u32();
        Ok(s)
    }

    /// The message as the C struct lays it out (what Unitree's CRC reads).
    pub fn c_image(&self) -> [u8; LOW_STATE_C_SIZE] {
        let mut c = CImage::<LOW_STATE_C_SIZE>::new();
        self.write(&mut c);
        c.finish()
    }

    /// Unitree's CRC of this state (the `crc` field itself is not covered).
    pub fn compute_crc(&self) -> u32 {
        unitree_crc(&self.c_image())
    }

    /// Whether `crc` is what Unitree's CRC gives: a state that fails it is corrupt.
    pub fn crc_ok(&self) -> bool {
        self.crc == self.compute_crc()
    }
}
