//! The Slamtec RPLIDAR serial protocol (A1, A2, A3, S-series): request framing, response
//! descriptors, and the measurement formats of the standard and the (legacy) express scan.
//!
//! Requests are `0xA5 cmd`, followed for commands with bit 7 set by `size payload checksum`
//! (checksum: XOR of every byte before it). Every response starts with a 7-byte descriptor
//! `0xA5 0x5A`, a little-endian u32 holding a 30-bit length and a 2-bit send mode (0: single
//! response, 1: a stream of responses), and a data type byte.

use crate::error::ProtocolError;

/// First byte of every request and of every response descriptor.
pub const SYNC: u8 = 0xA5;
/// Second byte of a response descriptor.
pub const DESCRIPTOR_SYNC: u8 = 0x5A;
/// Length of a response descriptor \[bytes\].
pub const DESCRIPTOR_LEN: usize = 7;
/// Length of a standard scan node \[bytes\].
pub const NODE_LEN: usize = 5;
/// Length of an express scan capsule \[bytes\].
pub const CAPSULE_LEN: usize = 84;
/// Measurements per express capsule (16 cabins of two).
pub const CAPSULE_SAMPLES: usize = 32;
/// A full turn in the q6 fixed-point angle unit (1/64 degree).
pub const FULL_TURN_Q6: u32 = 360 * 64;

/// Request commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Command {
    /// Leave the scan state; no response.
    Stop = 0x25,
    /// Reboot the core; no response (the device prints a boot banner).
    Reset = 0x40,
    /// Standard scan: a stream of 5-byte nodes.
    Scan = 0x20,
    /// Express scan: a stream of 84-byte capsules; payload of 5 bytes (mode 0: legacy).
    ExpressScan = 0x82,
    /// Device information: 20 bytes.
    GetInfo = 0x50,
    /// Health: 3 bytes.
    GetHealth = 0x52,
    /// Motor PWM (A2/A3 with a motor controller on the device): payload u16 duty 0..=1023.
    SetMotorPwm = 0xF0,
    /// Motor speed (S-series and later firmware): payload u16 rpm.
    MotorSpeedCtrl = 0xA8,
}

/// A framed request, ready to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    bytes: [u8; 12],
    len: usize,
}

impl Request {
    /// The bytes to write.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

/// Frames `cmd` with `payload` (at most 8 bytes; only for commands with bit 7 set).
pub fn request(cmd: Command, payload: &[u8]) -> Result<Request, ProtocolError> {
    let code = cmd as u8;
    let mut r = Request { bytes: [0; 12], len: 2 };
    r.bytes[0] = SYNC;
    r.bytes[1] = code;
    if code & 0x80 == 0 {
        if !payload.is_empty() {
            return Err(ProtocolError::Payload { cmd: code, len: payload.len() });
        }
        return Ok(r);
    }
    if payload.len() > 8 {
        return Err(ProtocolError::Payload { cmd: code, len: payload.len() });
    }
    r.bytes[2] = payload.len() as u8;
    r.bytes[3..3 + payload.len()].copy_from_slice(payload);
    let end = 3 + payload.len();
    r.bytes[end] = r.bytes[..end].iter().fold(0, |a, b| a ^ b);
    r.len = end + 1;
    Ok(r)
}

/// The express scan request in legacy mode (working mode 0, no flags).
pub fn express_scan_request() -> Request {
    request(Command::ExpressScan, &[0, 0, 0, 0, 0]).expect("5-byte payload")
}

/// A motor request with its u16 argument (duty for [`Command::SetMotorPwm`], rpm for
/// [`Command::MotorSpeedCtrl`]).
pub fn motor_request(cmd: Command, value: u16) -> Result<Request, ProtocolError> {
    request(cmd, &value.to_le_bytes())
}

/// Whether a response is one answer or a stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SendMode {
    /// One response of `len` bytes.
    Single,
    /// Responses of `len` bytes until stopped.
    Multiple,
}

/// A response descriptor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Descriptor {
    /// Length of one response \[bytes\].
    pub len: u32,
    /// Single or streamed.
    pub mode: SendMode,
    /// Response type code.
    pub data_type: u8,
}

impl Descriptor {
    /// The descriptor a standard scan answers with.
    pub const SCAN: Self = Self { len: NODE_LEN as u32, mode: SendMode::Multiple, data_type: 0x81 };
    /// The descriptor a legacy express scan answers with.
    pub const EXPRESS_SCAN: Self = Self { len: CAPSULE_LEN as u32, mode: SendMode::Multiple, data_type: 0x82 };
    /// The descriptor of GET_INFO.
    pub const INFO: Self = Self { len: 20, mode: SendMode::Single, data_type: 0x04 };
    /// The descriptor of GET_HEALTH.
    pub const HEALTH: Self = Self { len: 3, mode: SendMode::Single, data_type: 0x06 };

    /// Parses the 7 descriptor bytes.
    pub fn parse(b: &[u8; DESCRIPTOR_LEN]) -> Result<Self, ProtocolError> {
        if b[0] != SYNC || b[1] != DESCRIPTOR_SYNC {
            return Err(ProtocolError::DescriptorSync(b[0], b[1]));
        }
        let word = u32::from_le_bytes([b[2], b[3], b[4], b[5]]);
        let mode = match word >> 30 {
            0 => SendMode::Single,
            1 => SendMode::Multiple,
            m => return Err(ProtocolError::SendMode(m as u8)),
        };
        Ok(Self { len: word & 0x3FFF_FFFF, mode, data_type: b[6] })
    }

    /// The 7 bytes of this descriptor (what a device sends).
    pub fn encode(&self) -> [u8; DESCRIPTOR_LEN] {
        let mode = match self.mode {
            SendMode::Single => 0,
            SendMode::Multiple => 1u32 << 30,
        };
        let w = ((self.len & 0x3FFF_FFFF) | mode).to_le_bytes();
        [SYNC, DESCRIPTOR_SYNC, w[0], w[1], w[2], w[3], self.data_type]
    }

    /// `Ok` when this is the descriptor `expected`.
    pub fn expect(self, expected: Self) -> Result<(), ProtocolError> {
        if self == expected { Ok(()) } else { Err(ProtocolError::UnexpectedDescriptor { got: self, expected }) }
    }
}

/// Device health (GET_HEALTH).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Health {
    /// 0 good, 1 warning, 2 error (the device needs a reset).
    pub status: u8,
    /// Device-specific error code.
    pub error_code: u16,
}

impl Health {
    /// Parses the 3 payload bytes.
    pub fn parse(b: &[u8; 3]) -> Self {
        Self { status: b[0], error_code: u16::from_le_bytes([b[1], b[2]]) }
    }

    /// Human-readable status.
    pub fn status_name(&self) -> &'static str {
        match self.status {
            0 => "good",
            1 => "warning",
            2 => "error",
            _ => "unknown",
        }
    }
}

/// Device information (GET_INFO).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Info {
    /// Model code.
    pub model: u8,
    /// Firmware version, minor.
    pub firmware_minor: u8,
    /// Firmware version, major.
    pub firmware_major: u8,
    /// Hardware version.
    pub hardware: u8,
    /// Serial number.
    pub serial: [u8; 16],
}

impl Info {
    /// Parses the 20 payload bytes.
    pub fn parse(b: &[u8; 20]) -> Self {
        let mut serial = [0; 16];
        serial.copy_from_slice(&b[4..20]);
        Self { model: b[0], firmware_minor: b[1], firmware_major: b[2], hardware: b[3], serial }
    }
}

/// One measurement, in the device's own terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Angle clockwise from the device's zero [q6 degrees], `0..FULL_TURN_Q6`.
    pub angle_q6: u32,
    /// Distance [q2 mm]; 0: no return.
    pub distance_q2: u32,
    /// Signal quality (standard scan: 0..=63; express: 0 without a return, else 47).
    pub quality: u8,
    /// The first measurement of a new revolution.
    pub start: bool,
}

impl Measurement {
    /// Angle clockwise \[degrees\].
    pub fn angle_deg(&self) -> f64 {
        f64::from(self.angle_q6) / 64.0
    }

    /// Distance \[m\] (0: no return).
    pub fn distance_m(&self) -> f64 {
        f64::from(self.distance_q2) / 4000.0
    }
}

/// Decodes a standard scan node: start flag and its inverse in bit 0 and 1 of byte 0 (they must
/// differ), quality in its upper 6 bits, a check bit (always 1) in bit 0 of byte 1, the angle in
/// the remaining 15 bits, the distance as a little-endian u16.
pub fn decode_node(b: &[u8; NODE_LEN]) -> Result<Measurement, ProtocolError> {
    let start = b[0] & 1;
    if start == (b[0] >> 1) & 1 {
        return Err(ProtocolError::StartFlags);
    }
    if b[1] & 1 != 1 {
        return Err(ProtocolError::CheckBit);
    }
    let angle_q6 = u32::from(b[1] >> 1) | (u32::from(b[2]) << 7);
    if angle_q6 >= FULL_TURN_Q6 {
        return Err(ProtocolError::Angle(angle_q6));
    }
    Ok(Measurement {
        angle_q6,
        distance_q2: u32::from(u16::from_le_bytes([b[3], b[4]])),
        quality: b[0] >> 2,
        start: start == 1,
    })
}

/// Encodes a standard scan node (what a device sends; for tests and emulators).
pub fn encode_node(m: &Measurement) -> [u8; NODE_LEN] {
    let s = u8::from(m.start);
    let d = (m.distance_q2.min(0xFFFF) as u16).to_le_bytes();
    let a = m.angle_q6 % FULL_TURN_Q6;
    [(m.quality.min(63) << 2) | ((1 - s) << 1) | s, (((a & 0x7F) as u8) << 1) | 1, (a >> 7) as u8, d[0], d[1]]
}

/// One express cabin: two distances and their angle compensations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cabin {
    /// Distance \[mm\] of the first measurement (14 bits, 0: no return).
    pub distance1_mm: u16,
    /// Distance \[mm\] of the second measurement.
    pub distance2_mm: u16,
    /// Angle compensation of the first measurement [q3 degrees] (6 bits).
    pub dtheta1_q3: u8,
    /// Angle compensation of the second measurement [q3 degrees].
    pub dtheta2_q3: u8,
}

/// An express scan capsule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capsule {
    /// Angle of the capsule's first measurement [q6 degrees].
    pub start_angle_q6: u16,
    /// Set in the first capsule after the scan started.
    pub new_scan: bool,
    /// The 16 cabins.
    pub cabins: [Cabin; 16],
}

/// Decodes an 84-byte capsule: sync nibbles 0xA and 0x5 in the upper halves of bytes 0 and 1,
/// the checksum (XOR of bytes 2..84) in their lower halves, the start angle (15 bits) and new-scan
/// flag, then 16 cabins of 5 bytes.
pub fn decode_capsule(b: &[u8; CAPSULE_LEN]) -> Result<Capsule, ProtocolError> {
    if b[0] >> 4 != 0xA || b[1] >> 4 != 0x5 {
        return Err(ProtocolError::CapsuleSync(b[0], b[1]));
    }
    let expected = (b[0] & 0x0F) | ((b[1] & 0x0F) << 4);
    let actual = b[2..].iter().fold(0, |a, x| a ^ x);
    if expected != actual {
        return Err(ProtocolError::Checksum { expected, actual });
    }
    let start = u16::from_le_bytes([b[2], b[3]]);
    let start_angle_q6 = start & 0x7FFF;
    if u32::from(start_angle_q6) >= FULL_TURN_Q6 {
        return Err(ProtocolError::Angle(u32::from(start_angle_q6)));
    }
    let mut cabins = [Cabin::default(); 16];
    for (i, c) in cabins.iter_mut().enumerate() {
        let o = 4 + 5 * i;
        let d1 = u16::from_le_bytes([b[o], b[o + 1]]);
        let d2 = u16::from_le_bytes([b[o + 2], b[o + 3]]);
        let offsets = b[o + 4];
        *c = Cabin {
            distance1_mm: d1 >> 2,
            distance2_mm: d2 >> 2,
            dtheta1_q3: (offsets & 0x0F) | (((d1 & 0x3) as u8) << 4),
            dtheta2_q3: (offsets >> 4) | (((d2 & 0x3) as u8) << 4),
        };
    }
    Ok(Capsule { start_angle_q6, new_scan: start & 0x8000 != 0, cabins })
}

/// Encodes a capsule with its sync nibbles and checksum (for tests and emulators).
pub fn encode_capsule(c: &Capsule) -> [u8; CAPSULE_LEN] {
    let mut b = [0u8; CAPSULE_LEN];
    let start = (c.start_angle_q6 & 0x7FFF) | if c.new_scan { 0x8000 } else { 0 };
    b[2..4].copy_from_slice(&start.to_le_bytes());
    for (i, cab) in c.cabins.iter().enumerate() {
        let o = 4 + 5 * i;
        let d1 = ((cab.distance1_mm & 0x3FFF) << 2) | u16::from((cab.dtheta1_q3 >> 4) & 0x3);
        let d2 = ((cab.distance2_mm & 0x3FFF) << 2) | u16::from((cab.dtheta2_q3 >> 4) & 0x3);
        b[o..o + 2].copy_from_slice(&d1.to_le_bytes());
        b[o + 2..o + 4].copy_from_slice(&d2.to_le_bytes());
        b[o + 4] = (cab.dtheta1_q3 & 0x0F) | ((cab.dtheta2_q3 & 0x0F) << 4);
    }
    let sum = b[2..].iter().fold(0, |a, x| a ^ x);
    b[0] = 0xA0 | (sum & 0x0F);
    b[1] = 0x50 | (sum >> 4);
    b
}

/// The 32 measurements of capsule `cur`, whose angles run from its start angle to that of the
/// capsule after it, `next_start_q6` (the express format needs both), as Slamtec's SDK decodes
/// them: evenly spaced, each minus its angle compensation (an unsigned q3 value, as in the SDK).
/// The first measurement whose interpolated angle reaches zero starts a new revolution.
pub fn capsule_measurements(cur: &Capsule, next_start_q6: u16, out: &mut [Measurement; CAPSULE_SAMPLES]) {
    let full_q16: i64 = i64::from(FULL_TURN_Q6) << 10;
    let cur_q8 = i64::from(cur.start_angle_q6) << 2;
    let next_q8 = i64::from(next_start_q6) << 2;
    let mut diff_q8 = next_q8 - cur_q8;
    if cur_q8 > next_q8 {
        diff_q8 += 360 << 8;
    }
    let inc_q16 = diff_q8 << 3; // diff / 32 in q16
    let mut angle_q16 = cur_q8 << 8;
    for (pos, cab) in cur.cabins.iter().enumerate() {
        for (k, (dist_mm, dtheta_q3)) in
            [(cab.distance1_mm, cab.dtheta1_q3), (cab.distance2_mm, cab.dtheta2_q3)].into_iter().enumerate()
        {
            let mut a_q6 = (angle_q16 - (i64::from(dtheta_q3) << 13)) >> 10;
            // The SDK flags the measurement before the wrap; this flags the first one at or past
            // zero, so that a revolution holds exactly the angles [0, 360).
            let start = angle_q16.rem_euclid(full_q16) < inc_q16;
            angle_q16 += inc_q16;
            a_q6 = a_q6.rem_euclid(i64::from(FULL_TURN_Q6));
            out[2 * pos + k] = Measurement {
                angle_q6: a_q6 as u32,
                distance_q2: u32::from(dist_mm) * 4,
                quality: if dist_mm > 0 { 47 } else { 0 },
                start,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_framed_with_their_checksum() {
        assert_eq!(request(Command::Stop, &[]).unwrap().as_bytes(), [0xA5, 0x25]);
        assert_eq!(request(Command::GetHealth, &[]).unwrap().as_bytes(), [0xA5, 0x52]);
        // The SDK's express scan request: A5 82 05 00 00 00 00 00 22.
        assert_eq!(express_scan_request().as_bytes(), [0xA5, 0x82, 0x05, 0, 0, 0, 0, 0, 0x22]);
        // PWM 660 = 0x0294: A5 F0 02 94 02 checksum.
        let r = motor_request(Command::SetMotorPwm, 660).unwrap();
        assert_eq!(r.as_bytes(), [0xA5, 0xF0, 0x02, 0x94, 0x02, 0xA5 ^ 0xF0 ^ 0x02 ^ 0x94 ^ 0x02]);
        assert!(request(Command::Scan, &[1]).is_err(), "no payload for commands below 0x80");
        assert!(request(Command::SetMotorPwm, &[0; 9]).is_err());
    }

    #[test]
    fn descriptors_round_trip_and_known_ones_match_the_datasheet() {
        assert_eq!(Descriptor::SCAN.encode(), [0xA5, 0x5A, 0x05, 0x00, 0x00, 0x40, 0x81]);
        assert_eq!(Descriptor::EXPRESS_SCAN.encode(), [0xA5, 0x5A, 0x54, 0x00, 0x00, 0x40, 0x82]);
        assert_eq!(Descriptor::HEALTH.encode(), [0xA5, 0x5A, 0x03, 0x00, 0x00, 0x00, 0x06]);
        assert_eq!(Descriptor::INFO.encode(), [0xA5, 0x5A, 0x14, 0x00, 0x00, 0x00, 0x04]);
        for d in [Descriptor::SCAN, Descriptor::EXPRESS_SCAN, Descriptor::HEALTH, Descriptor::INFO] {
            assert_eq!(Descriptor::parse(&d.encode()).unwrap(), d);
        }
        assert!(Descriptor::parse(&[0xA5, 0x5B, 5, 0, 0, 0x40, 0x81]).is_err());
        assert!(Descriptor::parse(&[0xA5, 0x5A, 5, 0, 0, 0xC0, 0x81]).is_err(), "send mode 3");
        assert!(Descriptor::parse(&Descriptor::HEALTH.encode()).unwrap().expect(Descriptor::SCAN).is_err());
    }

    #[test]
    fn nodes_decode_as_the_datasheet_describes() {
        // Start of a revolution, quality 15, 90 degrees (5760 q6), 1000 mm (4000 q2).
        // 5760 = 45 * 128: its low 7 bits are zero, so byte 1 holds only the check bit.
        let b = [(15 << 2) | 0b01, 1, (5760 >> 7) as u8, 0xA0, 0x0F];
        let m = decode_node(&b).unwrap();
        assert_eq!(m, Measurement { angle_q6: 5760, distance_q2: 4000, quality: 15, start: true });
        assert_eq!((m.angle_deg(), m.distance_m()), (90.0, 1.0));
        assert_eq!(encode_node(&m), b);
        let mut bad = b;
        bad[0] |= 0b10; // start and inverse start both set
        assert_eq!(decode_node(&bad), Err(ProtocolError::StartFlags));
        let mut bad = b;
        bad[1] &= !1;
        assert_eq!(decode_node(&bad), Err(ProtocolError::CheckBit));
        let bad = encode_node(&Measurement { angle_q6: 0, ..m });
        let mut bad = bad;
        bad[2] = 0xFF; // angle beyond a full turn
        assert!(matches!(decode_node(&bad), Err(ProtocolError::Angle(_))));
    }

    #[test]
    fn capsules_round_trip_and_detect_corruption() {
        let mut c = Capsule { start_angle_q6: 100 * 64, new_scan: true, cabins: [Cabin::default(); 16] };
        for (i, cab) in c.cabins.iter_mut().enumerate() {
            *cab = Cabin {
                distance1_mm: 1000 + i as u16,
                distance2_mm: 16_000,
                dtheta1_q3: (i as u8) & 0x3F,
                dtheta2_q3: 63,
            };
        }
        let b = encode_capsule(&c);
        assert_eq!(decode_capsule(&b).unwrap(), c);
        let mut bad = b;
        bad[40] ^= 0x10;
        assert!(matches!(decode_capsule(&bad), Err(ProtocolError::Checksum { .. })));
        let mut bad = b;
        bad[0] = 0xB0 | (b[0] & 0xF);
        assert!(matches!(decode_capsule(&bad), Err(ProtocolError::CapsuleSync(..))));
    }

    #[test]
    fn capsule_angles_are_interpolated_to_the_next_start_angle() {
        let c = Capsule {
            start_angle_q6: 350 * 64,
            new_scan: false,
            cabins: [Cabin { distance1_mm: 500, distance2_mm: 0, ..Default::default() }; 16],
        };
        let mut out = [Measurement { angle_q6: 0, distance_q2: 0, quality: 0, start: false }; 32];
        // Next capsule at 6 degrees: 16 degrees over 32 measurements, 0.5 degree apart, crossing 0.
        capsule_measurements(&c, 6 * 64, &mut out);
        for (j, m) in out.iter().enumerate() {
            let expected = (350.0 + 0.5 * j as f64) % 360.0;
            assert!((m.angle_deg() - expected).abs() < 1e-6, "{j}: {} vs {expected}", m.angle_deg());
        }
        // The first measurement at 0 degrees (350 + 20 * 0.5) starts the revolution.
        let starts: Vec<usize> = out.iter().enumerate().filter(|(_, m)| m.start).map(|(j, _)| j).collect();
        assert_eq!(starts, [20]);
        assert_eq!(out[0].distance_q2, 2000);
        assert_eq!((out[1].distance_q2, out[1].quality), (0, 0));
        assert_eq!(out[0].quality, 47);
    }
}
