//! The record/replay log format (`.pgaplog`): every message of a run, in arrival order, compact
//! and versioned. Written by `pgap-topic record`, by the scenario runner for failed runs and by
//! planner-service's flight recorder; read by `planner-service replay`.
//!
//! Layout (all integers little-endian):
//! ```text
//! file   = magic header frame*
//! magic  = "PGAPLOG\0"                       8 bytes
//! header = len:u32  postcard(LogHeader)      the header's version is FORMAT_VERSION
//! frame  = len:u32  topic:u8  recv_ns:u64  postcard(message)
//!          len counts the bytes after itself (9 + message bytes, at most MAX_FRAME_BYTES)
//! ```
//! `topic` is a [`TopicId`] code and says which message type follows; `recv_ns` is when the
//! recorder received (or published) it, on the recorder's clock. Messages are postcard-encoded
//! with the serde form of `interfaces::msg` (fixed-capacity arrays write only their valid part).
//! A reader stops cleanly at the end of the file; a truncated last frame (a recorder killed
//! mid-write) is reported as such, everything before it is usable.

use std::borrow::Borrow;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::msg::*;
use crate::topics::TopicId;

/// First bytes of every log.
pub const MAGIC: [u8; 8] = *b"PGAPLOG\0";
/// Version of the format this code writes and reads. Version 4 holds `PlannerStatus.v4`;
/// version 3 logs (`PlannerStatus.v3`, without `scan_age_ns` and `odom_age_ns`, read as unknown:
/// `u64::MAX`), version 2 logs (`PlannerStatus.v2`, without `cycle_pool_allocs` and
/// `cycle_loans` either) and version 1 logs (`PlannerStatus.v1`, without the candidate fields
/// either) are still read, the missing counters zero.
///
/// Compatibility rules: a message type may only grow by fields appended at its end (a new `.vN`
/// type name), the format version is raised with it, and the reader pads an older frame's body
/// (see `status_fields_missing`); topic codes are never reused.
pub const FORMAT_VERSION: u16 = 4;

/// postcard's encoding of each field appended to `PlannerStatus` since version 1 of the format,
/// as an older log's status reads: candidate, candidate_flags, cycle_pool_allocs, cycle_loans
/// (zero: one byte each), scan_age_ns and odom_age_ns (unknown: the varint of `u64::MAX`).
const STATUS_FIELDS_APPENDED: [&[u8]; 6] = [&[0], &[0], &[0], &[0], &U64_MAX_VARINT, &U64_MAX_VARINT];

/// postcard's varint of `u64::MAX`.
const U64_MAX_VARINT: [u8; 10] = [0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01];

/// How many of the appended `PlannerStatus` fields a log of `version` lacks.
const fn status_fields_missing(version: u16) -> usize {
    match version {
        0 | 1 => STATUS_FIELDS_APPENDED.len(), // v2: candidate, candidate_flags; then v3 and v4's
        2 => 4,                                // v3: cycle_pool_allocs, cycle_loans; v4's
        3 => 2,                                // v4: scan_age_ns, odom_age_ns
        _ => 0,
    }
}
/// Largest frame accepted \[bytes\] (a 3840-beam scan takes about 15 KB).
pub const MAX_FRAME_BYTES: u32 = 1 << 20;
/// Largest header accepted \[bytes\].
pub const MAX_HEADER_BYTES: u32 = 1 << 20;

/// What a log says about itself.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogHeader {
    /// [`FORMAT_VERSION`] of the writer.
    pub version: u16,
    /// When the log was started [ns since the Unix epoch].
    pub created_unix_ns: u64,
    /// Who wrote it ("pgap-topic record", "sim-feeder run", "planner-service flight recorder").
    pub producer: String,
    /// The domain recorded.
    pub domain: String,
    /// planner-service's command-line arguments in the recorded run (for replay), if known.
    pub planner_args: Vec<String>,
    /// Free text (scenario, reason of a flight-recorder dump, ...).
    pub note: String,
}

impl LogHeader {
    /// A header for `producer` now, with the current format version.
    pub fn new(producer: &str, domain: &str) -> Self {
        Self {
            version: FORMAT_VERSION,
            created_unix_ns: crate::clock::wall_now_ns(),
            producer: producer.to_owned(),
            domain: domain.to_owned(),
            planner_args: Vec::new(),
            note: String::new(),
        }
    }
}

/// How [`LogMessage`] holds a small message: as it is (large ones are boxed).
pub type Inline<T> = T;

/// Generates [`LogMessage`] and its per-topic encoding and decoding from the topic table.
macro_rules! define_log_message {
    ($( $(#[$doc:meta])* $variant:ident = $code:literal, $konst:ident, $name:literal, $msg:ty, $qos:ident, $holder:ident; )*) => {
        /// A decoded message of any topic.
        #[derive(Debug, Clone, PartialEq)]
        pub enum LogMessage {
            $(
                #[doc = concat!("`", $name, "`")]
                $variant($holder<$msg>),
            )*
        }

        impl LogMessage {
            /// The topic the message belongs to.
            pub fn topic(&self) -> TopicId {
                match self {
                    $(LogMessage::$variant(_) => TopicId::$variant,)*
                }
            }

            /// Decodes a frame's postcard body as a message of `topic`.
            fn decode(topic: TopicId, body: &[u8]) -> Result<Self, postcard::Error> {
                Ok(match topic {
                    $(TopicId::$variant => LogMessage::$variant(<$holder<$msg>>::from(postcard::from_bytes::<$msg>(body)?)),)*
                })
            }

            /// Appends the message to `log` as a frame received at `recv_ns`.
            fn write_to<W: Write>(&self, log: &mut LogWriter<W>, recv_ns: u64) -> Result<(), LogError> {
                match self {
                    $(LogMessage::$variant(m) => log.write(TopicId::$variant, recv_ns, Borrow::<$msg>::borrow(m)),)*
                }
            }
        }
    };
}

crate::topics::topic_table!(define_log_message);

/// One frame of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// When the recorder received it \[ns\].
    pub recv_ns: u64,
    /// The message.
    pub message: LogMessage,
}

/// A log could not be written or read.
#[derive(Debug, Error)]
pub enum LogError {
    /// The file could not be read or written.
    #[error("log I/O: {0}")]
    Io(#[from] std::io::Error),
    /// Not a pgap log.
    #[error("not a pgap log (bad magic bytes)")]
    BadMagic,
    /// Written by a newer format.
    #[error("log format version {0} is not supported (this build reads version {FORMAT_VERSION})")]
    UnsupportedVersion(u16),
    /// A length field is out of bounds or a message does not decode.
    #[error("corrupt log at byte {offset}: {reason}")]
    Corrupt {
        /// Byte offset of the frame.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// A message was written under a topic of another message type.
    #[error("a {type_name} cannot be logged as {}, which carries {}", topic.name(), topic.type_name())]
    WrongType {
        /// The topic given.
        topic: TopicId,
        /// The message's type.
        type_name: &'static str,
    },
    /// The file ends inside a frame (the writer was stopped mid-frame).
    #[error("log truncated at byte {offset} (the recorder stopped mid-frame)")]
    Truncated {
        /// Byte offset of the incomplete frame.
        offset: u64,
    },
}

/// Writes a log.
pub struct LogWriter<W: Write> {
    out: W,
    buf: Vec<u8>,
}

impl LogWriter<BufWriter<std::fs::File>> {
    /// Creates (or truncates) the file at `path` and writes the header.
    pub fn create(path: &Path, header: &LogHeader) -> Result<Self, LogError> {
        Self::new(BufWriter::new(std::fs::File::create(path)?), header)
    }
}

impl<W: Write> LogWriter<W> {
    /// Writes the magic and `header` to `out`.
    pub fn new(mut out: W, header: &LogHeader) -> Result<Self, LogError> {
        out.write_all(&MAGIC)?;
        let bytes =
            postcard::to_allocvec(header).map_err(|e| LogError::Corrupt { offset: 8, reason: e.to_string() })?;
        out.write_all(&(bytes.len() as u32).to_le_bytes())?;
        out.write_all(&bytes)?;
        Ok(Self { out, buf: Vec::with_capacity(32 * 1024) })
    }

    /// Appends one message of `topic` received at `recv_ns`.
    pub fn write<T: Message>(&mut self, topic: TopicId, recv_ns: u64, msg: &T) -> Result<(), LogError> {
        // A frame under the wrong topic would decode as another type, or not at all.
        if topic.type_name() != T::TYPE_NAME {
            return Err(LogError::WrongType { topic, type_name: T::TYPE_NAME });
        }
        self.buf.clear();
        self.buf.extend_from_slice(&[0; 4]);
        self.buf.push(topic.code());
        self.buf.extend_from_slice(&recv_ns.to_le_bytes());
        let body = postcard::to_extend(msg, std::mem::take(&mut self.buf))
            .map_err(|e| LogError::Corrupt { offset: 0, reason: e.to_string() })?;
        self.buf = body;
        let len = (self.buf.len() - 4) as u32;
        self.buf[..4].copy_from_slice(&len.to_le_bytes());
        self.out.write_all(&self.buf)?;
        Ok(())
    }

    /// Appends a decoded message.
    pub fn write_message(&mut self, recv_ns: u64, m: &LogMessage) -> Result<(), LogError> {
        m.write_to(self, recv_ns)
    }

    /// Flushes buffered frames to the underlying writer.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.out.flush()?;
        Ok(())
    }

    /// Flushes and returns the underlying writer.
    pub fn into_inner(mut self) -> Result<W, LogError> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Reads a log frame by frame.
pub struct LogReader<R: Read> {
    input: R,
    header: LogHeader,
    offset: u64,
    buf: Vec<u8>,
    done: bool,
}

impl LogReader<BufReader<std::fs::File>> {
    /// Opens the log at `path` (a regular file: a FIFO or device is refused, see
    /// [`crate::config::open_regular`]) and reads its header.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        Self::new(BufReader::new(crate::config::open_regular(path)?))
    }
}

/// Reads exactly `buf.len()` bytes; `Ok(false)` at a clean end of input before the first byte.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> Result<bool, std::io::Error> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) if got == 0 => return Ok(false),
            Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(true)
}

impl<R: Read> LogReader<R> {
    /// Reads the magic and the header from `input`.
    pub fn new(mut input: R) -> Result<Self, LogError> {
        let mut magic = [0u8; 8];
        if !read_full(&mut input, &mut magic)? || magic != MAGIC {
            return Err(LogError::BadMagic);
        }
        let mut len = [0u8; 4];
        if !read_full(&mut input, &mut len)? {
            return Err(LogError::Truncated { offset: 8 });
        }
        let len = u32::from_le_bytes(len);
        if len > MAX_HEADER_BYTES {
            return Err(LogError::Corrupt {
                offset: 8,
                reason: format!("header length {len} exceeds {MAX_HEADER_BYTES}"),
            });
        }
        let mut bytes = vec![0u8; len as usize];
        if !read_full(&mut input, &mut bytes).map_err(|_| LogError::Truncated { offset: 12 })? {
            return Err(LogError::Truncated { offset: 12 });
        }
        let header: LogHeader = postcard::from_bytes(&bytes)
            .map_err(|e| LogError::Corrupt { offset: 12, reason: format!("header: {e}") })?;
        if header.version > FORMAT_VERSION {
            return Err(LogError::UnsupportedVersion(header.version));
        }
        Ok(Self { input, header, offset: 12 + len as u64, buf: Vec::with_capacity(32 * 1024), done: false })
    }

    /// The log's header.
    pub fn header(&self) -> &LogHeader {
        &self.header
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, LogError> {
        let at = self.offset;
        let mut len = [0u8; 4];
        match read_full(&mut self.input, &mut len) {
            Ok(false) => return Ok(None),
            Ok(true) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                return Err(LogError::Truncated { offset: at });
            }
            Err(e) => return Err(e.into()),
        }
        let len = u32::from_le_bytes(len);
        if !(9..=MAX_FRAME_BYTES).contains(&len) {
            return Err(LogError::Corrupt { offset: at, reason: format!("frame length {len}") });
        }
        self.buf.resize(len as usize, 0);
        match read_full(&mut self.input, &mut self.buf) {
            Ok(true) => {}
            Ok(false) => return Err(LogError::Truncated { offset: at }),
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                return Err(LogError::Truncated { offset: at });
            }
            Err(e) => return Err(e.into()),
        }
        self.offset += 4 + len as u64;
        let topic = TopicId::from_code(self.buf[0])
            .ok_or_else(|| LogError::Corrupt { offset: at, reason: format!("unknown topic code {}", self.buf[0]) })?;
        let recv_ns = u64::from_le_bytes(self.buf[1..9].try_into().expect("8 bytes"));
        let body = &self.buf[9..];
        let corrupt = |e: postcard::Error| LogError::Corrupt { offset: at, reason: format!("{}: {e}", topic.name()) };
        // An older status lacks the fields appended since: postcard writes them last, so the
        // old body plus the encoding of each missing field is the current encoding of the same
        // status with those fields at their "not recorded" values.
        let padded;
        let missing = status_fields_missing(self.header.version);
        let body = if missing > 0 && topic == TopicId::PlannerStatus {
            let appended = &STATUS_FIELDS_APPENDED[STATUS_FIELDS_APPENDED.len() - missing..];
            padded = [&[body][..], appended].concat().concat();
            &padded[..]
        } else {
            body
        };
        let message = LogMessage::decode(topic, body).map_err(corrupt)?;
        Ok(Some(Frame { recv_ns, message }))
    }
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<Frame, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.next_frame() {
            Ok(Some(f)) => Some(Ok(f)),
            Ok(None) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample_log() -> Vec<u8> {
        let mut h = LogHeader::new("test", "d1");
        h.planner_args = vec!["--lockstep".into()];
        let mut w = LogWriter::new(Vec::new(), &h).unwrap();
        let mut scan =
            LaserScan { stamp_ns: 5, beam_count: 3, angle_increment: 0.1, range_max: 5.0, ..LaserScan::EMPTY };
        scan.ranges[..3].copy_from_slice(&[1.0, f32::INFINITY, 2.5]);
        w.write(TopicId::Scan, 10, &scan).unwrap();
        w.write(TopicId::Odom, 11, &Odometry { stamp_ns: 6, ..Default::default() }).unwrap();
        w.write(TopicId::CmdVel, 12, &VelocityCommand { stamp_ns: 7, v_x: 0.25, ..Default::default() }).unwrap();
        w.write(TopicId::SimClock, 13, &SimClock { stamp_ns: 8, tick: 2, step_ns: 10 }).unwrap();
        w.into_inner().unwrap()
    }

    #[test]
    fn a_log_reads_back_what_was_written() {
        let bytes = sample_log();
        let r = LogReader::new(&bytes[..]).unwrap();
        assert_eq!(r.header().producer, "test");
        assert_eq!(r.header().planner_args, vec!["--lockstep".to_string()]);
        let frames: Vec<Frame> = r.map(|f| f.unwrap()).collect();
        assert_eq!(frames.len(), 4);
        assert_eq!(frames[0].recv_ns, 10);
        match &frames[0].message {
            LogMessage::Scan(s) => assert_eq!(s.valid_ranges(), &[1.0, f32::INFINITY, 2.5]),
            m => panic!("{m:?}"),
        }
        assert_eq!(
            frames[2].message,
            LogMessage::CmdVel(VelocityCommand { stamp_ns: 7, v_x: 0.25, ..Default::default() })
        );
        assert_eq!(frames[3].message.topic(), TopicId::SimClock);
    }

    #[test]
    fn every_topic_round_trips_through_a_log_and_a_wrong_topic_is_refused() {
        let mut w = LogWriter::new(Vec::new(), &LogHeader::new("test", "d")).unwrap();
        let mut traj = Trajectory { stamp_ns: 3, pose_count: 2, ..Trajectory::EMPTY };
        traj.poses[1] = TrajectoryPose { x: 1.0, y: 2.0, yaw: 0.5 };
        let messages = [
            LogMessage::Scan(Box::new(LaserScan { stamp_ns: 1, beam_count: 1, ..LaserScan::EMPTY })),
            LogMessage::Odom(Odometry { stamp_ns: 2, ..Default::default() }),
            LogMessage::CmdVel(VelocityCommand { v_x: 0.5, ..Default::default() }),
            LogMessage::WheelCmd(WheelCommand { left_rad_s: 1.0, ..Default::default() }),
            LogMessage::Goal(NavGoal { goal_id: 4, ..Default::default() }),
            LogMessage::PlannerStatus(PlannerStatus {
                cycle: 5,
                cycle_pool_allocs: 3,
                cycle_loans: 3,
                ..Default::default()
            }),
            LogMessage::Trajectory(Box::new(traj)),
            LogMessage::DriveState(DriveState { cycle: 6, ..Default::default() }),
            LogMessage::Estop(EmergencyStop { engage: 1, ..Default::default() }),
            LogMessage::SimClock(SimClock { tick: 7, ..Default::default() }),
            LogMessage::Gaps(Box::new(Gaps { cycle: 8, gap_count: 1, ..Gaps::EMPTY })),
            LogMessage::GlobalPath(Box::new(GlobalPath { goal_id: 9, point_count: 2, ..GlobalPath::EMPTY })),
            LogMessage::WheelState(WheelState { left_position_rad: 9.0, ..Default::default() }),
            LogMessage::SimClockLate(SimClock { tick: 10, ..Default::default() }),
            LogMessage::SimAck(SimAck { tick: 11, participant: 1, ..Default::default() }),
            LogMessage::Localization(Localization { seq: 12, quality: 1.0, ..Default::default() }),
        ];
        assert_eq!(messages.len(), TopicId::COUNT);
        for (i, m) in messages.iter().enumerate() {
            assert_eq!(m.topic(), TopicId::ALL[i]);
            w.write_message(i as u64, m).unwrap();
        }
        let bytes = w.into_inner().unwrap();
        let back: Vec<LogMessage> = LogReader::new(&bytes[..]).unwrap().map(|f| f.unwrap().message).collect();
        assert_eq!(back, messages);

        let mut w = LogWriter::new(Vec::new(), &LogHeader::new("test", "d")).unwrap();
        let e = w.write(TopicId::Scan, 0, &Odometry::default()).unwrap_err();
        assert!(matches!(e, LogError::WrongType { topic: TopicId::Scan, .. }), "{e}");
        assert_eq!(
            w.into_inner().unwrap().len(),
            LogWriter::new(Vec::new(), &LogHeader::new("test", "d")).unwrap().into_inner().unwrap().len()
        );
    }

    /// A version 2 log (`PlannerStatus.v2`) reads with the v3 fields zero and the v4 ages unknown.
    #[test]
    fn a_version_2_log_reads_its_statuses_without_the_pool_fields() {
        let v4 = PlannerStatus { cycle: 42, candidate: 3, candidate_flags: 1, ..Default::default() };
        let body = postcard::to_allocvec(&v4).unwrap();
        // The v2 encoding is the v4 one without its last four (zero, one byte each) fields.
        let v2_body = &body[..body.len() - 4];
        let v3 = PlannerStatus { scan_age_ns: u64::MAX, odom_age_ns: u64::MAX, ..v4 };
        let mut h = LogHeader::new("old", "d");
        h.version = 2;
        let mut w = LogWriter::new(Vec::new(), &h).unwrap();
        w.out.write_all(&(9 + v2_body.len() as u32).to_le_bytes()).unwrap();
        w.out.write_all(&[TopicId::PlannerStatus.code()]).unwrap();
        w.out.write_all(&5u64.to_le_bytes()).unwrap();
        w.out.write_all(v2_body).unwrap();
        let bytes = w.into_inner().unwrap();
        let frames: Vec<Frame> = LogReader::new(&bytes[..]).unwrap().map(|f| f.unwrap()).collect();
        assert_eq!(frames[0].message, LogMessage::PlannerStatus(v3));
    }

    #[test]
    fn a_version_1_log_reads_its_statuses_without_the_candidate_fields() {
        /// `PlannerStatus.v1`: the v3 layout without `candidate`, `candidate_flags`,
        /// `cycle_pool_allocs` and `cycle_loans`.
        #[derive(Serialize)]
        struct StatusV1 {
            stamp_ns: u64,
            cycle: u64,
            goal_id: u64,
            state: u32,
            reason: u32,
            compute_ns: u64,
            worst_compute_ns: u64,
            deadline_overruns: u64,
            cycle_heap_allocs: u32,
            gaps: u32,
            heap_allocs_after_warmup: u64,
            trajectories_evaluated: u32,
            trajectories_feasible: u32,
            rejected_scans: u64,
            rejected_odometry: u64,
            rejected_goals: u64,
            invalid_beams: u32,
            replans: u32,
            distance_to_goal: f64,
        }
        let v1 = StatusV1 {
            stamp_ns: 1,
            cycle: 300,
            goal_id: 7,
            state: 1,
            reason: 0,
            compute_ns: 250_000,
            worst_compute_ns: 400_000,
            deadline_overruns: 2,
            cycle_heap_allocs: 0,
            gaps: 4,
            heap_allocs_after_warmup: 0,
            trajectories_evaluated: 5,
            trajectories_feasible: 3,
            rejected_scans: 1,
            rejected_odometry: 0,
            rejected_goals: 0,
            invalid_beams: 9,
            replans: 2,
            distance_to_goal: 4.5,
        };
        let mut h = LogHeader::new("old", "d");
        h.version = 1;
        let mut w = LogWriter::new(Vec::new(), &h).unwrap();
        let body = postcard::to_allocvec(&v1).unwrap();
        w.out.write_all(&(9 + body.len() as u32).to_le_bytes()).unwrap();
        w.out.write_all(&[TopicId::PlannerStatus.code()]).unwrap();
        w.out.write_all(&5u64.to_le_bytes()).unwrap();
        w.out.write_all(&body).unwrap();
        let bytes = w.into_inner().unwrap();
        let frames: Vec<Frame> = LogReader::new(&bytes[..]).unwrap().map(|f| f.unwrap()).collect();
        let LogMessage::PlannerStatus(s) = frames[0].message else { panic!("{:?}", frames[0]) };
        assert_eq!((s.cycle, s.gaps, s.invalid_beams, s.distance_to_goal), (300, 4, 9, 4.5));
        assert_eq!((s.candidate, s.candidate_flags), (0, 0));
        assert_eq!((s.cycle_pool_allocs, s.cycle_loans), (0, 0));
        assert_eq!((s.scan_age_ns, s.odom_age_ns), (u64::MAX, u64::MAX), "not recorded");
    }

    #[test]
    fn bad_magic_and_newer_versions_are_refused() {
        assert!(matches!(LogReader::new(&b"NOTALOG!...."[..]), Err(LogError::BadMagic)));
        let mut h = LogHeader::new("test", "d");
        h.version = FORMAT_VERSION + 1;
        let bytes = LogWriter::new(Vec::new(), &h).unwrap().into_inner().unwrap();
        assert!(matches!(LogReader::new(&bytes[..]), Err(LogError::UnsupportedVersion(_))));
    }

    #[test]
    fn a_truncated_last_frame_is_reported_after_the_good_ones() {
        let bytes = sample_log();
        let cut = &bytes[..bytes.len() - 5];
        let items: Vec<_> = LogReader::new(cut).unwrap().collect();
        assert_eq!(items.len(), 4);
        assert!(items[..3].iter().all(|f| f.is_ok()));
        assert!(matches!(items[3], Err(LogError::Truncated { .. })));
    }

    proptest! {
        /// Any bytes after a valid header give frames or one error, never a panic.
        #[test]
        fn garbage_never_panics(tail in proptest::collection::vec(any::<u8>(), 0..2000)) {
            let mut bytes = LogWriter::new(Vec::new(), &LogHeader::new("t", "d")).unwrap().into_inner().unwrap();
            bytes.extend_from_slice(&tail);
            let r = LogReader::new(&bytes[..]).unwrap();
            let mut errors = 0;
            for f in r {
                if f.is_err() {
                    errors += 1;
                }
            }
            prop_assert!(errors <= 1);
        }
    }
}
