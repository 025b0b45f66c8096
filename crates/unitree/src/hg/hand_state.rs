//! `HandState_`: what a Dex3 hand publishes on `rt/dex3/{left,right}/state`: its motors'
//! measured state and its tactile pads, as CDR sequences, then the hand's IMU and supply.
//! Hand messages carry no CRC.

use super::{ImuState, MotorState};
use crate::CdrError;
use crate::cdr::{CdrReader, CdrWriter, Sink};

pub const HAND_STATE_TYPE: &str = "unitree_hg::msg::dds_::HandState_";

/// `unitree_hg::msg::dds_::PressSensorState_`: one tactile pad (12 taxels).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PressSensorState {
    pub pressure: [f32; 12],
    pub temperature: [f32; 12],
    pub lost: u32,
    pub reserve: u32,
}

/// `unitree_hg::msg::dds_::HandState_`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HandState {
    pub motor_state: Vec<MotorState>,
    pub press_sensor_state: Vec<PressSensorState>,
    pub imu_state: ImuState,
    pub power_v: f32,
    pub power_a: f32,
    pub system_v: f32,
    pub device_v: f32,
    pub error: [u32; 2],
    pub reserve: [u32; 2],
}

/// Each element starts at a word boundary after its sequence's length word, so their sizes
/// are fixed: a motor state is 56 bytes, a pad 104.
const MOTOR_STATE_CDR: usize = 56;
const PRESS_SENSOR_CDR: usize = 104;
/// The IMU (54 bytes), 2 of alignment, 4 supply floats, 4 words.
const TAIL_CDR: usize = 54 + 2 + 16 + 16;
/// A bound on either sequence's length, against a corrupt length word.
const MAX_ELEMENTS: usize = 64;
const KIND: &str = "HandState_";

impl HandState {
    fn body_len(motors: usize, pads: usize) -> usize {
        4 + motors * MOTOR_STATE_CDR + 4 + pads * PRESS_SENSOR_CDR + TAIL_CDR
    }

    pub fn to_cdr(&self) -> Vec<u8> {
        let body = Self::body_len(self.motor_state.len(), self.press_sensor_state.len());
        let mut w = CdrWriter::with_capacity(body);
        w.u32(self.motor_state.len() as u32);
        self.motor_state.iter().for_each(|m| m.write(&mut w));
        w.u32(self.press_sensor_state.len() as u32);
        for p in &self.press_sensor_state {
            p.pressure
                .iter()
                .chain(&p.temperature)
                .for_each(|v| w.f32(*v));
            w.u32(p.lost);
            w.u32(p.reserve);
        }
        self.imu_state.write(&mut w);
        [self.power_v, self.power_a, self.system_v, self.device_v]
            .iter()
            .for_each(|v| w.f32(*v));
        self.error
            .iter()
            .chain(&self.reserve)
            .for_each(|v| w.u32(*v));
        w.finish(body)
    }

    pub fn from_cdr(sample: &[u8]) -> Result<Self, CdrError> {
        // Both sequence lengths come before their elements: read each only where the sample
        // holds it, and bound it, before trusting it.
        let too_short = || CdrError::Length {
            kind: KIND,
            found: sample.len(),
            expected: 4 + Self::body_len(7, 7),
        };
        let word_at = |at: usize| {
            sample
                .get(at..at + 4)
                .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
                .filter(|&n| n <= MAX_ELEMENTS)
        };
        let motors = word_at(4).ok_or_else(too_short)?;
        let pads = word_at(4 + 4 + motors * MOTOR_STATE_CDR).ok_or_else(too_short)?;
        let mut r = CdrReader::new(KIND, sample, Self::body_len(motors, pads))?;
        let _motors = r.u32();
        let motor_state = (0..motors).map(|_| MotorState::read(&mut r)).collect();
        let _pads = r.u32();
        let press_sensor_state = (0..pads)
            .map(|_| {
                let mut p = PressSensorState::default();
                for v in p.pressure.iter_mut().chain(&mut p.temperature) {
                    *v = r.f32();
                }
                p.lost = r.u32();
                p.reserve = r.u32();
                p
            })
            .collect();
        Ok(Self {
            motor_state,
            press_sensor_state,
            imu_state: ImuState::read(&mut r),
            power_v: r.f32(),
            power_a: r.f32(),
            system_v: r.f32(),
            device_v: r.f32(),
            error: [r.u32(), r.u32()],
            reserve: [r.u32(), r.u32()],
        })
    }
}
