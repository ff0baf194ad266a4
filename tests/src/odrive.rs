//! An ODrive emulated on a pseudo-terminal, for the tests of driver-shim's `odrive` back end:
//! the shim opens the slave side as its serial device, the test serves the master side.

use std::ffi::CStr;
use std::time::Instant;

/// The master side of a pseudo-terminal (raw) and the path of its slave.
pub struct Pty {
    master: libc::c_int,
    /// The slave's path, the shim's `backend.odrive.device`.
    pub slave_path: String,
}

impl Pty {
    /// A fresh pseudo-terminal, master non-blocking.
    pub fn open() -> Self {
        // SAFETY: plain libc calls on a descriptor we own; `name` is a valid buffer of its length.
        unsafe {
            let master = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK);
            assert!(master >= 0, "posix_openpt");
            assert_eq!(libc::grantpt(master), 0);
            assert_eq!(libc::unlockpt(master), 0);
            let mut name = [0 as libc::c_char; 128];
            assert_eq!(libc::ptsname_r(master, name.as_mut_ptr(), name.len()), 0);
            let slave_path = CStr::from_ptr(name.as_ptr()).to_string_lossy().into_owned();
            Self { master, slave_path }
        }
    }

    /// Appends what the shim wrote to `out`, without waiting.
    pub fn read_now(&self, out: &mut Vec<u8>) {
        let mut buf = [0u8; 4096];
        loop {
            // SAFETY: `buf` is valid for writes of its length.
            let n = unsafe { libc::read(self.master, buf.as_mut_ptr().cast(), buf.len()) };
            if n <= 0 {
                return;
            }
            out.extend_from_slice(&buf[..n as usize]);
        }
    }

    /// Writes `text` to the shim.
    pub fn write(&self, text: &str) {
        // SAFETY: the pointer and length describe `text`.
        let n = unsafe { libc::write(self.master, text.as_ptr().cast(), text.len()) };
        assert_eq!(n, text.len() as isize);
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        // SAFETY: closing our own descriptor once.
        unsafe { libc::close(self.master) };
    }
}

/// How the emulated ODrive misbehaves, from [`Odrive::fault_from`] on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Misbehaviour {
    /// None: the motors follow their setpoints and no axis reports an error.
    None,
    /// Axis 0 reports this error code.
    AxisError(u32),
    /// Motor 0 does not turn, whatever its setpoint (a stalled or blocked wheel).
    StallMotor0,
    /// No more answers (a hung controller or a broken receive line).
    Silent,
}

/// An ODrive whose motors follow their velocity setpoints ("v N <turns/s> 0") at once, answering
/// "f N" with position and velocity and "r axisN.error" with the axis error.
pub struct Odrive {
    pending: Vec<u8>,
    started: Instant,
    last: Option<f64>,
    /// Motor velocities [turns/s].
    pub velocity: [f64; 2],
    /// Motor positions \[turns\].
    pub position: [f64; 2],
    /// The misbehaviour and when it starts [s since creation].
    pub fault: Misbehaviour,
    /// When the misbehaviour starts [s since creation].
    pub fault_from: f64,
    /// Every setpoint line received after the misbehaviour started: (axis, turns/s).
    pub setpoints_after_fault: Vec<(u8, f64)>,
    /// Answers written.
    pub answered: usize,
}

impl Odrive {
    /// An emulator that misbehaves as `fault` from `fault_from` seconds on.
    pub fn new(fault: Misbehaviour, fault_from: f64) -> Self {
        Self {
            pending: Vec::new(),
            started: Instant::now(),
            last: None,
            velocity: [0.0; 2],
            position: [0.0; 2],
            fault,
            fault_from,
            setpoints_after_fault: Vec::new(),
            answered: 0,
        }
    }

    /// Whether the misbehaviour has started.
    pub fn faulty(&self) -> bool {
        self.started.elapsed().as_secs_f64() >= self.fault_from
    }

    /// Reads what the shim sent and answers it.
    pub fn serve(&mut self, pty: &Pty) {
        pty.read_now(&mut self.pending);
        let t = self.started.elapsed().as_secs_f64();
        if let Some(last) = self.last {
            for m in 0..2 {
                self.position[m] += self.velocity[m] * (t - last);
            }
        }
        self.last = Some(t);
        let faulty = self.faulty();
        while let Some(i) = self.pending.iter().position(|b| *b == b'\n') {
            let line: Vec<u8> = self.pending.drain(..=i).collect();
            let line = String::from_utf8_lossy(&line[..line.len() - 1]).into_owned();
            let words: Vec<&str> = line.split(' ').collect();
            let answer = match words.as_slice() {
                ["v", axis, turns, _] => {
                    let (axis, turns): (u8, f64) = (axis.parse().unwrap(), turns.parse().unwrap());
                    let stalled = faulty && self.fault == Misbehaviour::StallMotor0 && axis == 0;
                    self.velocity[usize::from(axis)] = if stalled { 0.0 } else { turns };
                    if faulty {
                        self.setpoints_after_fault.push((axis, turns));
                    }
                    None
                }
                ["f", axis] => {
                    let m: usize = axis.parse().unwrap();
                    Some(format!("{:.6} {:.6}\n", self.position[m], self.velocity[m]))
                }
                ["r", "axis0.error"] => match self.fault {
                    Misbehaviour::AxisError(code) if faulty => Some(format!("{code}\n")),
                    _ => Some("0\n".to_owned()),
                },
                ["r", "axis1.error"] => Some("0\n".to_owned()),
                _ => None,
            };
            if let Some(a) = answer
                && !(faulty && self.fault == Misbehaviour::Silent)
            {
                pty.write(&a);
                self.answered += 1;
            }
        }
    }
}
