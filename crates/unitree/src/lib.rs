//! Unitree SDK2's messages for the G1, as the robot reads them off DDS.
//!
//! - [`hg`]: `unitree_hg::msg::dds_::LowCmd_` and `MotorCmd_` (what `rt/lowcmd` and
//!   `rt/arm_sdk` carry) and `LowState_` (`rt/lowstate`), with their XCDR1 little-endian
//!   encoding (the DDS sample) and the
//!   C-struct image Unitree's CRC is computed over. The two differ: CDR aligns each member to its
//!   own size from the start of the body, the C compiler pads the struct to 4-byte members.
//! - [`crc`]: Unitree's CRC.
//! - [`dds`]: the channels (rustdds), typed by these messages and named as Unitree names them.
//!
//! No dora and no control here: this crate is what the actuator and the simulated robot agree
//! on, tested byte-exact against Unitree's own Python SDK (`tests/fixtures`) and live against it
//! as a DDS peer (`tests/interop.rs`).

mod cdr;
pub mod crc;
pub mod dds;
pub mod hg;

/// A CDR sample that does not decode.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CdrError {
    #[error("{kind}: {found} bytes, expected {expected} (is it a {kind} sample?)")]
    Length {
        kind: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("{kind}: encapsulation {found:02x?}, expected CDR little-endian [00, 01, ..]")]
    Encapsulation { kind: &'static str, found: [u8; 2] },
}
