//! The `odrive` back end: the ODrive ASCII protocol (frames from [`driver_shim::odrive`]) on a
//! serial port opened non-blocking.
//!
//! The control cycle must never wait for the port, and a motor controller must never receive a
//! garbled line, so:
//! - the port is opened `O_NONBLOCK`, raw 8N1, no flow control, `CLOCAL` (no modem lines);
//! - each cycle writes one whole frame; what the kernel does not take is not queued up (a newer
//!   frame follows 10 ms later and supersedes it) except the rest of a line that was cut in
//!   the middle, which is written first in the next cycle so the controller sees whole lines.
//!   Pending data is thus bounded by one line;
//! - an I/O error closes the port; reopening is attempted every `reopen_interval`, from the cycle
//!   (opening a tty non-blocking returns at once);
//! - the port is the shim's alone: `TIOCEXCL` makes the kernel refuse further opens of the tty
//!   (except to root), and an exclusive advisory `flock` stops a second shim (even one running
//!   as root) and any tool that asks; two shims on one device would interleave setpoints.

use std::os::fd::{AsFd, AsRawFd, OwnedFd};
use std::path::Path;
use std::time::{Duration, Instant};

use driver_shim::WheelSpeeds;
use driver_shim::config::OdriveConfig;
use driver_shim::odometry::WheelReading;
use driver_shim::odrive::{FRAME_CAPACITY, FeedbackParser, Frame, OdriveMapping};
use nix::errno::Errno;
use nix::fcntl::{OFlag, open};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::stat::Mode;
use nix::sys::termios::{self, BaudRate, ControlFlags, SetArg};

use super::{Backend, BackendError, Feedback, FeedbackCounts};

/// The termios speed constant of a baud rate the configuration allows.
fn baud_rate(baud: u32) -> Option<BaudRate> {
    Some(match baud {
        9600 => BaudRate::B9600,
        19200 => BaudRate::B19200,
        38400 => BaudRate::B38400,
        57600 => BaudRate::B57600,
        115_200 => BaudRate::B115200,
        230_400 => BaudRate::B230400,
        460_800 => BaudRate::B460800,
        500_000 => BaudRate::B500000,
        576_000 => BaudRate::B576000,
        921_600 => BaudRate::B921600,
        1_000_000 => BaudRate::B1000000,
        2_000_000 => BaudRate::B2000000,
        _ => return None,
    })
}

/// Opens `path` non-blocking and exclusively, and configures it raw 8N1 at `baud` without flow
/// control. A port another process holds is `EBUSY`.
pub fn open_port(path: &Path, baud: u32) -> Result<OwnedFd, Errno> {
    let fd = open(path, OFlag::O_RDWR | OFlag::O_NOCTTY | OFlag::O_NONBLOCK | OFlag::O_CLOEXEC, Mode::empty())?;
    // SAFETY: plain ioctl and flock on a descriptor we own; neither takes a pointer.
    if unsafe { libc::ioctl(fd.as_raw_fd(), libc::TIOCEXCL) } != 0 {
        return Err(Errno::last());
    }
    // SAFETY: as above.
    if unsafe { libc::flock(fd.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let e = Errno::last();
        return Err(if e == Errno::EWOULDBLOCK { Errno::EBUSY } else { e });
    }
    let mut t = termios::tcgetattr(&fd)?;
    termios::cfmakeraw(&mut t);
    termios::cfsetspeed(&mut t, baud_rate(baud).ok_or(Errno::EINVAL)?)?;
    t.control_flags |= ControlFlags::CLOCAL | ControlFlags::CREAD;
    t.control_flags &= !(ControlFlags::CRTSCTS | ControlFlags::CSTOPB | ControlFlags::PARENB);
    termios::tcsetattr(&fd, SetArg::TCSANOW, &t)?;
    // Whatever an earlier process left in the output queue is stale.
    let _ = termios::tcflush(&fd, termios::FlushArg::TCOFLUSH);
    Ok(fd)
}

/// The ODrive back end.
pub struct OdriveSerial {
    cfg: OdriveConfig,
    mapping: OdriveMapping,
    port: Option<OwnedFd>,
    frame: Frame,
    /// The unwritten rest of a line cut by a short write: `tail[start..end]`.
    tail: [u8; FRAME_CAPACITY],
    tail_start: usize,
    tail_end: usize,
    /// When the closed port may be opened again (cycle clock) [ns].
    next_open_ns: Option<u64>,
    reopen_interval_ns: u64,
    parser: FeedbackParser,
    /// Cycle time the outstanding queries were sent at [ns].
    queried_ns: Option<u64>,
    late_counted: bool,
    feedback_timeout_ns: u64,
    counts: FeedbackCounts,
}

impl OdriveSerial {
    /// A back end for a validated configuration; tries to open the port at once and returns the
    /// back end together with the error if that failed (it keeps trying from the cycle).
    pub fn new(cfg: &OdriveConfig) -> (Self, Option<Errno>) {
        let mut this = Self {
            cfg: cfg.clone(),
            mapping: OdriveMapping::new(cfg),
            port: None,
            frame: Frame::default(),
            tail: [0; FRAME_CAPACITY],
            tail_start: 0,
            tail_end: 0,
            next_open_ns: None,
            reopen_interval_ns: (cfg.reopen_interval * 1e9) as u64,
            parser: FeedbackParser::default(),
            queried_ns: None,
            late_counted: false,
            feedback_timeout_ns: (cfg.feedback_timeout * 1e9) as u64,
            counts: FeedbackCounts::default(),
        };
        let err = match open_port(&cfg.device, cfg.baud) {
            Ok(fd) => {
                this.port = Some(fd);
                None
            }
            Err(e) => Some(e),
        };
        (this, err)
    }

    /// True while the port is open.
    #[cfg(test)]
    pub fn is_open(&self) -> bool {
        self.port.is_some()
    }

    fn ensure_open(&mut self, now_ns: u64) -> Result<(), BackendError> {
        if self.port.is_some() {
            return Ok(());
        }
        if let Some(next) = self.next_open_ns {
            // A clock that stepped back by more than the interval must not postpone retrying.
            if now_ns < next && next - now_ns <= self.reopen_interval_ns {
                return Err(BackendError::NotOpen);
            }
        }
        match open_port(&self.cfg.device, self.cfg.baud) {
            Ok(fd) => {
                self.port = Some(fd);
                self.next_open_ns = None;
                self.tail_start = 0;
                self.tail_end = 0;
                Ok(())
            }
            Err(e) => {
                self.next_open_ns = Some(now_ns.saturating_add(self.reopen_interval_ns));
                Err(BackendError::Open(e))
            }
        }
    }

    /// Forgets the outstanding queries (after a timeout, or with the port closed).
    fn drop_queries(&mut self) {
        self.parser.reset();
        self.queried_ns = None;
        self.late_counted = false;
    }

    /// Reads what the port holds (never waits) and matches it to the outstanding queries.
    fn read_answers(&mut self) -> Result<Option<driver_shim::odrive::Answers>, BackendError> {
        let mut buf = [0u8; 256];
        let mut done = None;
        loop {
            let Some(fd) = self.port.as_ref() else {
                return Ok(done);
            };
            match nix::unistd::read(fd.as_fd(), &mut buf) {
                Ok(0) => return Ok(done),
                Ok(n) => {
                    if let Some(a) = self.parser.push(&buf[..n]) {
                        done = Some(a);
                    }
                    if n < buf.len() {
                        return Ok(done);
                    }
                }
                Err(Errno::EAGAIN | Errno::EINTR) => return Ok(done),
                Err(e) => return Err(BackendError::Io(e)),
            }
        }
    }

    /// One non-blocking write; `Ok(0)` when the port takes nothing now.
    fn write_some(&mut self, bytes: &[u8], now_ns: u64) -> Result<usize, BackendError> {
        let Some(fd) = self.port.as_ref() else {
            return Err(BackendError::NotOpen);
        };
        let mut result = nix::unistd::write(fd.as_fd(), bytes);
        if result == Err(Errno::EINTR) {
            result = nix::unistd::write(fd.as_fd(), bytes);
        }
        match result {
            Ok(n) => Ok(n),
            Err(Errno::EAGAIN | Errno::EINTR) => Ok(0),
            Err(e) => {
                // Unplugged, hung up, or worse: close, and reopen when due.
                self.port = None;
                self.tail_start = 0;
                self.tail_end = 0;
                self.next_open_ns = Some(now_ns.saturating_add(self.reopen_interval_ns));
                Err(BackendError::Io(e))
            }
        }
    }

    /// Writes the pending tail, then the current frame, as far as the port takes them now.
    fn flush_once(&mut self, now_ns: u64) -> Result<(), BackendError> {
        if self.tail_start < self.tail_end {
            let (start, end) = (self.tail_start, self.tail_end);
            let tail = self.tail;
            let n = self.write_some(&tail[start..end], now_ns)?;
            self.tail_start += n;
            if self.tail_start < self.tail_end {
                return Err(BackendError::Busy);
            }
        }
        let frame = self.frame;
        let bytes = frame.as_bytes();
        let n = self.write_some(bytes, now_ns)?;
        let queries = frame.queries_sent(n);
        if queries > 0 {
            self.parser.expect(queries);
            self.queried_ns = Some(now_ns);
            self.late_counted = false;
        }
        if n == bytes.len() {
            return Ok(());
        }
        if n == 0 {
            return Err(BackendError::Busy);
        }
        // Keep the rest of the line that was cut; drop the following whole lines.
        let end = bytes[n..].iter().position(|b| *b == b'\n').map_or(bytes.len(), |p| n + p + 1);
        let len = end - n;
        self.tail[..len].copy_from_slice(&bytes[n..end]);
        self.tail_start = 0;
        self.tail_end = len;
        Err(BackendError::ShortWrite)
    }
}

impl Backend for OdriveSerial {
    fn name(&self) -> &'static str {
        "odrive"
    }

    fn send(&mut self, now_ns: u64, wheels: WheelSpeeds) -> Result<(), BackendError> {
        // Ask again only when the last answers are in (or were given up): one set in flight.
        if self.queried_ns.is_none() {
            self.mapping.encode_with_queries(wheels, &mut self.frame);
        } else {
            self.mapping.encode(wheels, &mut self.frame);
        }
        self.ensure_open(now_ns)?;
        self.flush_once(now_ns)
    }

    fn feedback_counts(&self) -> Option<FeedbackCounts> {
        Some(FeedbackCounts { malformed: self.parser.malformed, ..self.counts })
    }

    fn poll_feedback(&mut self, now_ns: u64) -> Result<Option<Feedback>, BackendError> {
        if self.port.is_none() {
            self.drop_queries();
            return Ok(None);
        }
        let Some(sent_ns) = self.queried_ns else {
            // Nothing asked: whatever arrives is unexpected (counted by the parser).
            let _ = self.read_answers()?;
            return Ok(None);
        };
        match self.read_answers()? {
            Some(a) => {
                self.queried_ns = None;
                let (Some(l), Some(r)) = (a.left, a.right) else {
                    // Answered, but not with positions: a malformed answer, already counted.
                    return Ok(None);
                };
                self.counts.answered += 1;
                let (lp, lv) = self.mapping.wheel_of(false, l.0, l.1);
                let (rp, rv) = self.mapping.wheel_of(true, r.0, r.1);
                let error = match (a.left_error, a.right_error) {
                    (Some(e), _) if e != 0 => e,
                    (_, Some(e)) => e,
                    _ => 0,
                };
                Ok(Some(Feedback {
                    reading: WheelReading {
                        stamp_ns: sent_ns,
                        left_position: lp,
                        right_position: rp,
                        velocity: WheelSpeeds { left: lv, right: rv },
                    },
                    error,
                }))
            }
            None => {
                let waited = now_ns.saturating_sub(sent_ns);
                if waited >= self.feedback_timeout_ns {
                    // Missing: a fault for the caller to notice (no feedback), not a stall.
                    self.counts.missing += 1;
                    if let Some(fd) = self.port.as_ref() {
                        let _ = termios::tcflush(fd, termios::FlushArg::TCIFLUSH);
                    }
                    self.drop_queries();
                } else if waited > 0 && !self.late_counted {
                    self.late_counted = true;
                    self.counts.late += 1;
                }
                Ok(None)
            }
        }
    }

    fn stop(&mut self, now_ns: u64, timeout: Duration) -> Result<(), BackendError> {
        self.mapping.encode(WheelSpeeds::ZERO, &mut self.frame);
        // Shutdown may retry at once, whatever the reopen interval says.
        self.next_open_ns = None;
        let deadline = Instant::now() + timeout;
        loop {
            // After a short write the next attempt completes the cut line and then sends the
            // whole zero frame again (its lines are idempotent), until one frame went out whole.
            match self.ensure_open(now_ns).and_then(|()| self.flush_once(now_ns)) {
                Ok(()) => return Ok(()),
                Err(BackendError::ShortWrite | BackendError::Busy) => {}
                Err(e) => {
                    if Instant::now() >= deadline {
                        return Err(e);
                    }
                    std::thread::sleep(Duration::from_millis(10));
                    continue;
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(BackendError::Busy);
            }
            if let Some(fd) = self.port.as_ref() {
                let mut fds = [PollFd::new(fd.as_fd(), PollFlags::POLLOUT)];
                let ms = PollTimeout::try_from(left.min(Duration::from_millis(50))).unwrap_or(PollTimeout::ZERO);
                let _ = poll(&mut fds, ms);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::TAU;
    use nix::pty::openpty;

    struct Pty {
        master: OwnedFd,
        // Held open so the slave side does not hang up while the back end opens it by path.
        _slave: OwnedFd,
        path: std::path::PathBuf,
    }

    fn pty() -> Pty {
        let p = openpty(None, None).expect("openpty");
        let path = nix::unistd::ttyname(&p.slave).expect("ttyname");
        // Raw master side too, so the line discipline passes bytes through unchanged.
        let mut t = termios::tcgetattr(&p.slave).unwrap();
        termios::cfmakeraw(&mut t);
        termios::tcsetattr(&p.slave, SetArg::TCSANOW, &t).unwrap();
        Pty { master: p.master, _slave: p.slave, path }
    }

    fn read_available(fd: &OwnedFd, want: usize, timeout: Duration) -> Vec<u8> {
        let deadline = Instant::now() + timeout;
        let mut out = Vec::new();
        let mut buf = [0u8; 4096];
        while out.len() < want && Instant::now() < deadline {
            let mut fds = [PollFd::new(fd.as_fd(), PollFlags::POLLIN)];
            if poll(&mut fds, PollTimeout::from(20u8)).unwrap_or(0) > 0 {
                match nix::unistd::read(fd.as_fd(), &mut buf) {
                    Ok(n) => out.extend_from_slice(&buf[..n]),
                    Err(_) => break,
                }
            }
        }
        out
    }

    fn config(path: &Path) -> OdriveConfig {
        OdriveConfig { device: path.to_owned(), right_direction: -1, ..Default::default() }
    }

    #[test]
    fn setpoints_and_watchdog_feeds_arrive_as_ascii_lines() {
        let p = pty();
        let (mut b, err) = OdriveSerial::new(&config(&p.path));
        assert_eq!(err, None);
        b.send(1, WheelSpeeds { left: TAU, right: TAU * 0.5 }).unwrap();
        b.send(2, WheelSpeeds { left: -TAU * 0.25, right: 0.0 }).unwrap();
        // The first frame asks for feedback; while those answers are outstanding the next does not.
        let expected = "v 0 1.0000 0\nv 1 -0.5000 0\nu 0\nu 1\nf 0\nf 1\nr axis0.error\nr axis1.error\n\
                        v 0 -0.2500 0\nv 1 0.0000 0\nu 0\nu 1\n";
        let got = read_available(&p.master, expected.len(), Duration::from_secs(5));
        assert_eq!(String::from_utf8_lossy(&got), expected);
    }

    #[test]
    fn the_port_is_configured_raw_at_the_requested_baud_rate() {
        let p = pty();
        let cfg = OdriveConfig { baud: 921_600, ..config(&p.path) };
        let (b, err) = OdriveSerial::new(&cfg);
        assert_eq!(err, None);
        let t = termios::tcgetattr(b.port.as_ref().unwrap()).unwrap();
        assert_eq!(termios::cfgetospeed(&t), BaudRate::B921600);
        assert!(t.control_flags.contains(ControlFlags::CLOCAL | ControlFlags::CREAD));
        assert!(!t.local_flags.contains(termios::LocalFlags::ICANON));
        assert!(!t.output_flags.contains(termios::OutputFlags::OPOST), "no \\n -> \\r\\n translation");
    }

    #[test]
    fn a_port_that_does_not_drain_drops_whole_frames_without_blocking() {
        let p = pty();
        let (mut b, _) = OdriveSerial::new(&config(&p.path));
        // Nobody reads the master: the pty buffer fills, then writes would block (a blocking
        // port would hang this loop).
        let mut failures = 0;
        for i in 0..5_000u64 {
            if b.send(i, WheelSpeeds { left: 1.0, right: 1.0 }).is_err() {
                failures += 1;
            }
        }
        assert!(failures > 0, "a full port is reported");
        assert!(b.is_open(), "a full buffer is not an I/O error");
        // Drain, then send a distinct frame: the stream holds whole lines only and ends with it.
        let mut all = read_available(&p.master, usize::MAX, Duration::from_millis(300));
        b.send(20_000, WheelSpeeds { left: TAU * 2.0, right: 0.0 }).unwrap();
        all.extend(read_available(&p.master, usize::MAX, Duration::from_millis(300)));
        let text = String::from_utf8_lossy(&all);
        assert!(
            text.ends_with("\nv 0 2.0000 0\nv 1 0.0000 0\nu 0\nu 1\n"),
            "{:?}",
            &text[text.len().saturating_sub(80)..]
        );
        for line in text.lines() {
            let query = line == "f 0" || line == "f 1" || line == "r axis0.error" || line == "r axis1.error";
            let ok = query
                || line == "v 0 0.1592 0"
                || line == "v 1 -0.1592 0"
                || line == "u 0"
                || line == "u 1"
                || line == "v 0 2.0000 0"
                || line == "v 1 0.0000 0";
            assert!(ok, "garbled line {line:?}");
        }
    }

    #[test]
    fn a_vanished_port_is_an_error_and_is_reopened_when_due() {
        let p = pty();
        let (mut b, _) = OdriveSerial::new(&config(&p.path));
        let Pty { master, _slave, path } = p;
        drop(master);
        drop(_slave);
        // The hang-up surfaces as an I/O error (EIO) and closes the port.
        let mut saw_io = false;
        for i in 0..5 {
            match b.send(i, WheelSpeeds::ZERO) {
                Err(BackendError::Io(_)) | Err(BackendError::Open(_)) => saw_io = true,
                Err(BackendError::NotOpen) => {}
                other => {
                    let _ = other;
                }
            }
        }
        assert!(saw_io);
        assert!(!b.is_open());
        // Within the reopen interval nothing is tried.
        assert_eq!(b.send(10, WheelSpeeds::ZERO), Err(BackendError::NotOpen));
        // A device that does not exist fails to open, with the reason.
        let mut missing = OdriveSerial::new(&config(&path.with_file_name("no-such-tty"))).0;
        assert_eq!(missing.send(0, WheelSpeeds::ZERO), Err(BackendError::Open(Errno::ENOENT)));
    }

    /// Writes `text` to the master side (the controller's answers).
    fn answer(p: &Pty, text: &str) {
        nix::unistd::write(p.master.as_fd(), text.as_bytes()).unwrap();
    }

    /// Polls the back end (at cycle time `now_ns`) for up to a second until feedback arrives.
    fn poll_until_feedback(b: &mut OdriveSerial, now_ns: u64) -> Option<Feedback> {
        let deadline = Instant::now() + Duration::from_secs(1);
        while Instant::now() < deadline {
            if let Some(f) = b.poll_feedback(now_ns).unwrap() {
                return Some(f);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        None
    }

    #[test]
    fn feedback_answers_become_wheel_readings_stamped_with_the_query_cycle() {
        let p = pty();
        let cfg = OdriveConfig { gear_ratio: 2.0, ..config(&p.path) };
        let (mut b, _) = OdriveSerial::new(&cfg);
        assert_eq!(b.poll_feedback(1_000).unwrap(), None, "nothing asked yet");
        b.send(1_000, WheelSpeeds::ZERO).unwrap();
        let sent = read_available(&p.master, 74, Duration::from_secs(5));
        assert!(String::from_utf8_lossy(&sent).ends_with("f 0\nf 1\nr axis0.error\nr axis1.error\n"));
        // One motor turn is half a wheel turn; the right motor is mirrored.
        answer(&p, "2.0 1.0\n-4.0 -2.0\n0\n0\n");
        let f = poll_until_feedback(&mut b, 1_000).expect("feedback");
        assert_eq!((f.reading.stamp_ns, f.error), (1_000, 0));
        assert!((f.reading.left_position - TAU).abs() < 1e-12, "{f:?}");
        assert!((f.reading.right_position - TAU * 2.0).abs() < 1e-12, "{f:?}");
        assert!((f.reading.velocity.left - TAU * 0.5).abs() < 1e-12 && (f.reading.velocity.right - TAU).abs() < 1e-12);
        // The next frame asks again; an axis error is reported.
        b.send(11_000_000, WheelSpeeds::ZERO).unwrap();
        let _ = read_available(&p.master, 74, Duration::from_secs(5));
        answer(&p, "2.0 0.0\n-4.0 0.0\n0\n256\n");
        assert_eq!(poll_until_feedback(&mut b, 11_000_000).map(|f| f.error), Some(256));
        let c = b.feedback_counts().unwrap();
        assert_eq!((c.answered, c.late, c.missing, c.malformed), (2, 0, 0, 0));
    }

    #[test]
    fn unanswered_queries_are_late_then_missing_and_asked_again() {
        let p = pty();
        let cfg = OdriveConfig { feedback_timeout: 0.05, ..config(&p.path) };
        let (mut b, _) = OdriveSerial::new(&cfg);
        let ms = 1_000_000;
        b.send(0, WheelSpeeds::ZERO).unwrap();
        // Next cycle: no answer yet, late (the cycle does not wait).
        let started = Instant::now();
        assert_eq!(b.poll_feedback(10 * ms).unwrap(), None);
        assert!(started.elapsed() < Duration::from_millis(20), "polling never waits");
        b.send(10 * ms, WheelSpeeds::ZERO).unwrap();
        assert_eq!(b.poll_feedback(20 * ms).unwrap(), None);
        assert_eq!(b.feedback_counts().unwrap().late, 1, "counted once per set");
        // Past the timeout: missing, and the next frame asks again.
        assert_eq!(b.poll_feedback(60 * ms).unwrap(), None);
        assert_eq!(b.feedback_counts().unwrap().missing, 1);
        let _ = read_available(&p.master, usize::MAX, Duration::from_millis(100));
        b.send(70 * ms, WheelSpeeds::ZERO).unwrap();
        let text = read_available(&p.master, 74, Duration::from_secs(5));
        assert!(String::from_utf8_lossy(&text).contains("f 0\nf 1\n"), "{:?}", String::from_utf8_lossy(&text));
        // Garbage answers are counted, and give no reading.
        answer(&p, "unknown command\n1 2\n0\n0\n");
        let deadline = Instant::now() + Duration::from_secs(1);
        while b.feedback_counts().unwrap().malformed == 0 && Instant::now() < deadline {
            assert_eq!(b.poll_feedback(71 * ms).unwrap(), None);
            std::thread::sleep(Duration::from_millis(2));
        }
        assert_eq!(b.feedback_counts().unwrap().malformed, 1);
    }

    #[test]
    fn stop_sends_a_zero_frame() {
        let p = pty();
        let (mut b, _) = OdriveSerial::new(&config(&p.path));
        b.stop(5, Duration::from_millis(500)).unwrap();
        let got = read_available(&p.master, 36, Duration::from_secs(5));
        assert_eq!(String::from_utf8_lossy(&got), "v 0 0.0000 0\nv 1 0.0000 0\nu 0\nu 1\n");
    }

    #[test]
    fn a_port_is_opened_exclusively_and_free_again_when_closed() {
        let p = pty();
        let (first, err) = OdriveSerial::new(&config(&p.path));
        assert_eq!(err, None);
        // A second shim (as root too: the lock holds where TIOCEXCL does not) is refused.
        let (second, err) = OdriveSerial::new(&config(&p.path));
        assert_eq!(err, Some(Errno::EBUSY));
        assert!(!second.is_open());
        drop(first);
        let (third, err) = OdriveSerial::new(&config(&p.path));
        assert_eq!(err, None);
        assert!(third.is_open());
    }

    #[test]
    fn a_non_terminal_device_is_refused() {
        let (mut b, err) = OdriveSerial::new(&config(Path::new("/dev/null")));
        assert_eq!(err, Some(Errno::ENOTTY));
        assert_eq!(b.send(0, WheelSpeeds::ZERO), Err(BackendError::Open(Errno::ENOTTY)));
    }
}
