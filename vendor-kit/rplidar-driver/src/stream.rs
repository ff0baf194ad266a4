//! The measurement stream after a SCAN or EXPRESS_SCAN descriptor: bytes in, timestamped
//! measurements out, resynchronising after corrupted or lost bytes.
//!
//! Resynchronisation: a unit (5-byte node, 84-byte capsule) that fails its checks is not trusted;
//! the parser drops one byte and tries again at the next offset, and counts it. A standard node
//! has only two check bits, so a misaligned stream passes them now and then: after any failure the
//! parser stays *unlocked* until two consecutive nodes are a plausible angular step apart, and
//! while locked a node that jumps implausibly unlocks it again. Express capsules carry a checksum;
//! after a lost capsule the next one only opens a new interpolation interval, since a capsule's
//! angles are known only from the start angle of the one after it.
//!
//! Timestamps: the caller passes the time its read returned (when the last byte of the chunk had
//! arrived) and the time one byte takes on the line; a byte's arrival is estimated backwards
//! from the end of the chunk. A standard node is stamped with the arrival of its last byte. An
//! express capsule's 32 measurements are spread evenly over the capsule period that ends with
//! its own arrival (the device sends a capsule once it has measured it).

use crate::error::ProtocolError;
use crate::protocol::{
    CAPSULE_LEN, CAPSULE_SAMPLES, Capsule, FULL_TURN_Q6, Measurement, NODE_LEN, capsule_measurements, decode_capsule,
    decode_node,
};

/// Which stream the device sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScanMode {
    /// SCAN (0x20): 5-byte nodes, about 2000 to 4000 measurements per second.
    Standard,
    /// EXPRESS_SCAN (0x82), legacy capsules: 84 bytes of 32 measurements, about 4000 to 8000 per second.
    Express,
}

/// A measurement with its estimated time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The measurement.
    pub m: Measurement,
    /// Estimated measurement time \[ns\].
    pub time_ns: u64,
}

/// What the parser has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Measurements produced.
    pub samples: u64,
    /// Bytes dropped to resynchronise.
    pub skipped_bytes: u64,
    /// Standard nodes failing their check bits or angle range.
    pub bad_nodes: u64,
    /// Standard nodes dropped while unlocked or as implausible jumps.
    pub implausible_nodes: u64,
    /// Express capsules with wrong sync nibbles.
    pub sync_errors: u64,
    /// Express capsules with a wrong checksum.
    pub checksum_errors: u64,
}

/// Largest angle step between consecutive standard nodes that counts as plausible [q6]: at the
/// slowest sample rates (about 2000 per second at 15 Hz) a step is under 3 degrees; a node
/// lost on the line doubles it.
const MAX_NODE_STEP_Q6: u32 = 12 * 64;

/// The stream parser (no I/O, no allocation).
#[derive(Debug, Clone)]
pub struct StreamParser {
    mode: ScanMode,
    buf: [u8; CAPSULE_LEN],
    /// Arrival times of the buffered bytes [ns].
    times: [u64; CAPSULE_LEN],
    len: usize,
    /// Standard: the last accepted node's angle while locked; the candidate while unlocked.
    last_angle_q6: Option<u32>,
    locked: bool,
    /// Standard: the node waiting for its successor's confirmation.
    pending: Option<Sample>,
    /// Express: the last good capsule and its arrival time.
    prev_capsule: Option<(Capsule, u64)>,
    prev_period_ns: u64,
    stats: StreamStats,
}

impl StreamParser {
    /// A parser for `mode`, right after the descriptor.
    pub fn new(mode: ScanMode) -> Self {
        Self {
            mode,
            buf: [0; CAPSULE_LEN],
            times: [0; CAPSULE_LEN],
            len: 0,
            last_angle_q6: None,
            locked: false,
            pending: None,
            prev_capsule: None,
            prev_period_ns: 0,
            stats: StreamStats::default(),
        }
    }

    /// The mode.
    pub fn mode(&self) -> ScanMode {
        self.mode
    }

    /// Counters since creation.
    pub fn stats(&self) -> StreamStats {
        self.stats
    }

    /// Feeds `bytes`, read at `arrival_ns` (when the last of them had arrived), each taking
    /// `byte_ns` on the line; calls `out` with every measurement, in order.
    pub fn push(&mut self, bytes: &[u8], arrival_ns: u64, byte_ns: u64, mut out: impl FnMut(Sample)) {
        let n = bytes.len() as u64;
        for (i, &b) in bytes.iter().enumerate() {
            let t = arrival_ns.saturating_sub((n - 1 - i as u64).saturating_mul(byte_ns));
            self.buf[self.len] = b;
            self.times[self.len] = t;
            self.len += 1;
            match self.mode {
                ScanMode::Standard => self.try_node(&mut out),
                ScanMode::Express => self.try_capsule(&mut out),
            }
        }
    }

    fn drop_front(&mut self, k: usize) {
        self.buf.copy_within(k..self.len, 0);
        self.times.copy_within(k..self.len, 0);
        self.len -= k;
    }

    fn try_node(&mut self, out: &mut impl FnMut(Sample)) {
        while self.len >= NODE_LEN {
            let mut node = [0u8; NODE_LEN];
            node.copy_from_slice(&self.buf[..NODE_LEN]);
            match decode_node(&node) {
                Ok(m) => {
                    let time_ns = self.times[NODE_LEN - 1];
                    self.drop_front(NODE_LEN);
                    self.accept_node(m, time_ns, out);
                }
                Err(_) => {
                    self.stats.bad_nodes += 1;
                    self.resync();
                }
            }
        }
    }

    fn resync(&mut self) {
        self.stats.skipped_bytes += 1;
        self.drop_front(1);
        self.unlock();
    }

    fn unlock(&mut self) {
        if self.pending.take().is_some() {
            self.stats.implausible_nodes += 1;
        }
        self.locked = false;
        self.last_angle_q6 = None;
    }

    /// A node is emitted only once the node after it decoded at the very next offset and a
    /// plausible step further: a byte lost inside a node (say, in its unchecked distance) shifts
    /// its successor, which then fails, and the damaged node is dropped with it.
    fn accept_node(&mut self, m: Measurement, time_ns: u64, out: &mut impl FnMut(Sample)) {
        let plausible = self.last_angle_q6.is_some_and(|prev| {
            let step = (m.angle_q6 + FULL_TURN_Q6 - prev) % FULL_TURN_Q6;
            step > 0 && step <= MAX_NODE_STEP_Q6
        });
        if !plausible {
            if self.locked {
                self.stats.implausible_nodes += 1;
            }
            self.unlock();
            self.last_angle_q6 = Some(m.angle_q6);
            return;
        }
        if let Some(p) = self.pending.take() {
            self.stats.samples += 1;
            out(p);
        }
        self.locked = true;
        self.pending = Some(Sample { m, time_ns });
        self.last_angle_q6 = Some(m.angle_q6);
    }

    fn try_capsule(&mut self, out: &mut impl FnMut(Sample)) {
        // Find the sync nibbles first, so that lost bytes cost a shift, not a whole capsule.
        while self.len >= 2 && (self.buf[0] >> 4 != 0xA || self.buf[1] >> 4 != 0x5) {
            self.stats.sync_errors += 1;
            self.stats.skipped_bytes += 1;
            self.drop_front(1);
            self.prev_capsule = None;
        }
        if self.len == 1 && self.buf[0] >> 4 != 0xA {
            self.stats.sync_errors += 1;
            self.stats.skipped_bytes += 1;
            self.drop_front(1);
            self.prev_capsule = None;
        }
        if self.len < CAPSULE_LEN {
            return;
        }
        let time_ns = self.times[CAPSULE_LEN - 1];
        match decode_capsule(&self.buf) {
            Ok(c) => {
                self.len = 0;
                if let Some((prev, prev_t)) = self.prev_capsule {
                    let period = time_ns.saturating_sub(prev_t);
                    self.emit_capsule(&prev, prev_t, c.start_angle_q6, period, out);
                }
                self.prev_capsule = Some((c, time_ns));
            }
            Err(e) => {
                match e {
                    ProtocolError::Checksum { .. } => self.stats.checksum_errors += 1,
                    _ => self.stats.sync_errors += 1,
                }
                self.stats.skipped_bytes += 1;
                self.drop_front(1);
                self.prev_capsule = None;
            }
        }
    }

    fn emit_capsule(
        &mut self,
        c: &Capsule,
        arrival_ns: u64,
        next_start_q6: u16,
        period_ns: u64,
        out: &mut impl FnMut(Sample),
    ) {
        // The period between two arrivals; if the reads bunched two capsules together, the
        // previous period is the better estimate.
        let period = if period_ns > 0 { period_ns } else { self.prev_period_ns };
        self.prev_period_ns = period;
        let mut ms = [Measurement { angle_q6: 0, distance_q2: 0, quality: 0, start: false }; CAPSULE_SAMPLES];
        capsule_measurements(c, next_start_q6, &mut ms);
        let start_ns = arrival_ns.saturating_sub(period);
        for (j, m) in ms.into_iter().enumerate() {
            let time_ns = start_ns + period * (j as u64 + 1) / CAPSULE_SAMPLES as u64;
            self.stats.samples += 1;
            out(Sample { m, time_ns });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{Cabin, encode_capsule, encode_node};

    fn node(angle_deg: f64, mm: u32, start: bool) -> [u8; 5] {
        encode_node(&Measurement { angle_q6: (angle_deg * 64.0) as u32, distance_q2: mm * 4, quality: 40, start })
    }

    /// Two revolutions of 360 nodes, one per degree.
    fn stream() -> Vec<u8> {
        let mut v = Vec::new();
        for _ in 0..2 {
            for a in 0..360 {
                v.extend_from_slice(&node(a as f64, 1000 + a, a == 0));
            }
        }
        v
    }

    fn collect(p: &mut StreamParser, bytes: &[u8]) -> Vec<Sample> {
        let mut out = Vec::new();
        p.push(bytes, 1_000_000_000, 100, |s| out.push(s));
        out
    }

    #[test]
    fn a_clean_stream_yields_every_node_with_its_arrival_time() {
        let mut p = StreamParser::new(ScanMode::Standard);
        let bytes = stream();
        let out = collect(&mut p, &bytes);
        // The first node only establishes the lock; the last waits for its successor.
        assert_eq!(out.len(), 718);
        assert_eq!(out[0].m.angle_q6, 64);
        // Node k (0-based, whole stream) ends at byte 5k+4; the chunk's last byte arrived at 1 s.
        let last = bytes.len() as u64 - 1;
        assert_eq!(out[0].time_ns, 1_000_000_000 - (last - 9) * 100);
        assert_eq!(out.last().unwrap().time_ns, 1_000_000_000 - 5 * 100);
        assert_eq!(p.stats().bad_nodes, 0);
    }

    #[test]
    fn byte_by_byte_feeding_gives_the_same_measurements() {
        let bytes = stream();
        let mut a = StreamParser::new(ScanMode::Standard);
        let whole: Vec<Measurement> = collect(&mut a, &bytes).into_iter().map(|s| s.m).collect();
        let mut b = StreamParser::new(ScanMode::Standard);
        let mut pieces = Vec::new();
        for chunk in bytes.chunks(7) {
            b.push(chunk, 5, 0, |s| pieces.push(s.m));
        }
        assert_eq!(whole, pieces);
    }

    #[test]
    fn a_lost_byte_costs_a_few_nodes_and_the_stream_resynchronises() {
        let mut bytes = stream();
        bytes.remove(1003); // inside node 200
        let mut p = StreamParser::new(ScanMode::Standard);
        let out = collect(&mut p, &bytes);
        assert!(p.stats().skipped_bytes > 0);
        // Every measurement that came out is one that was sent (1000 + angle mm).
        for s in &out {
            assert_eq!(s.m.distance_q2 / 4, 1000 + s.m.angle_q6 / 64, "{s:?}");
        }
        assert!(out.len() >= 705, "{} of 718", out.len());
    }

    fn capsules(n: usize) -> Vec<u8> {
        let mut v = Vec::new();
        for k in 0..n {
            // 32 measurements 0.5 degree apart: a capsule every 16 degrees.
            let start = ((k * 16) % 360) as u16 * 64;
            let cab = Cabin { distance1_mm: 2000, distance2_mm: 2500, dtheta1_q3: 0, dtheta2_q3: 0 };
            v.extend_from_slice(&encode_capsule(&Capsule {
                start_angle_q6: start,
                new_scan: k == 0,
                cabins: [cab; 16],
            }));
        }
        v
    }

    #[test]
    fn express_capsules_yield_32_measurements_each_once_the_next_arrives() {
        let mut p = StreamParser::new(ScanMode::Express);
        let mut out = Vec::new();
        let bytes = capsules(3);
        // One capsule per read, 10 ms apart.
        for (k, c) in bytes.chunks(CAPSULE_LEN).enumerate() {
            p.push(c, 1_000_000_000 + k as u64 * 10_000_000, 0, |s| out.push(s));
        }
        assert_eq!(out.len(), 64);
        assert_eq!(out[0].m.angle_q6, 0);
        assert_eq!(out[1].m.angle_q6, 32, "0.5 degree");
        assert_eq!((out[0].m.distance_q2, out[1].m.distance_q2), (8000, 10_000));
        // Capsule 0 arrived at 1 s: its measurements span the 10 ms before.
        assert_eq!(out[0].time_ns, 1_000_000_000 - 10_000_000 + 10_000_000 / 32);
        assert_eq!(out[31].time_ns, 1_000_000_000);
        assert_eq!(out[32].time_ns, 1_010_000_000 - 10_000_000 + 10_000_000 / 32);
    }

    #[test]
    fn a_corrupted_capsule_is_dropped_and_the_stream_recovers() {
        let mut bytes = capsules(6);
        bytes[CAPSULE_LEN * 2 + 30] ^= 0x04;
        let mut p = StreamParser::new(ScanMode::Express);
        let mut out = Vec::new();
        p.push(&bytes, 1, 0, |s| out.push(s));
        assert!(p.stats().checksum_errors + p.stats().sync_errors >= 1);
        // Capsules 0 and 1 decode (0 with 1's start angle); 2 is lost, so 1 has no successor and
        // 3 starts afresh: 3 and 4 decode with their successors.
        assert_eq!(out.len(), 3 * 32);
        for s in &out {
            assert!(s.m.distance_q2 == 8000 || s.m.distance_q2 == 10_000);
        }
    }
}
