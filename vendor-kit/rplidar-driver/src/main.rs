//! pgap-rplidar: a Slamtec RPLIDAR on a serial port, published as `pgap/scan`.
//!
//! One session per connection: open the port, stop any running scan, check the device's health
//! (a RESET when it reports an error), read its information, start the motor and the scan, and
//! publish every revolution. A session ends when the device disappears (a read or write error:
//! unplugged), the stream stalls (`device.stall_timeout` without a measurement) or a response
//! does not come; the driver then reopens the port by name every `device.reconnect_interval`
//! until the device is back. Meanwhile it publishes nothing, so the planner sees the scan go
//! stale and stops the robot. Health (device status, revolutions, rate, resynchronisations,
//! reconnections) is logged every `health.interval`.

use std::os::fd::{AsFd, OwnedFd};
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use clap::Parser;
use interfaces::cli::DaemonArgs;
use interfaces::clock::wall_now_ns;
use interfaces::msg::LaserScan;
use interfaces::{Ipc, Publisher, ShutdownFlag, topics};
use nix::errno::Errno;
use nix::fcntl::{OFlag, open};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::stat::Mode;
use nix::sys::termios::{self, BaudRate, ControlFlags, SetArg};
use rplidar_driver::config::{DriverConfig, MotorControl};
use rplidar_driver::protocol::{
    Command, DESCRIPTOR_LEN, DESCRIPTOR_SYNC, Descriptor, Health, Info, SYNC, express_scan_request, motor_request,
    request,
};
use rplidar_driver::revolution::Assembler;
use rplidar_driver::stream::{ScanMode, StreamParser};

#[derive(Parser, Debug)]
#[command(
    name = "pgap-rplidar",
    version,
    about = "Slamtec RPLIDAR driver publishing pgap/scan",
    long_about = "Reads a Slamtec RPLIDAR (A1, A2, A3, S-series) over its serial protocol, standard or \
        express scan, and publishes one pgap/scan (pgap::LaserScan.v1) per revolution, with the \
        mount pose of its configuration, stamped with the time of the revolution's first \
        measurement. Corrupted bytes are skipped with a resynchronisation; a stalled stream or an \
        unplugged device ends the session and the driver reopens the port until the device is back.\n\n\
        Configuration: --config FILE, then each --set KEY=VALUE; start a file from \
        `pgap-rplidar --print-default-config > rplidar.toml`.\n\n\
        Exit codes: 0 done, 1 runtime failure, 2 usage error, 3 configuration error (README.md, \
        section Exit codes).\n\n\
        Examples:\n  \
        pgap-rplidar --print-default-config\n  \
        pgap-rplidar --check-config --config deploy/config/rplidar.toml\n  \
        pgap-rplidar --config deploy/config/rplidar.toml --set device.path=/dev/ttyUSB0"
)]
struct Cli {
    #[command(flatten)]
    args: DaemonArgs,
}

fn load_config(cli: &Cli) -> Result<DriverConfig> {
    let args = &cli.args;
    Ok(DriverConfig::load(args.config.as_deref(), &args.set)?)
}

fn main() -> ExitCode {
    interfaces::exit::require_cpu("pgap-rplidar");
    let cli = Cli::parse();
    if cli.args.print_default_config {
        print!("{}", DriverConfig::default().annotated());
        return ExitCode::SUCCESS;
    }
    interfaces::logging::init();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            ExitCode::from(interfaces::exit::code_for(e.as_ref()))
        }
    }
}

fn run(cli: &Cli) -> Result<()> {
    let config = load_config(cli)?;
    let domain = cli.args.resolve_domain(&config.ipc)?;
    if cli.args.check_config {
        println!(
            "configuration OK: {} at {} baud, {:?} scan of {} beams, mount ({}, {}, {} rad); domain '{}' at '{}'",
            config.device.path.display(),
            config.device.baud,
            config.device.mode,
            config.scan.beams,
            config.mount.x,
            config.mount.y,
            config.mount.yaw,
            domain.name(),
            domain.root().display()
        );
        return Ok(());
    }
    let shutdown = ShutdownFlag::install()?;
    let ipc = Ipc::open(&domain, "pgap-rplidar")?;
    let scans = ipc.publisher(&topics::SCAN)?;
    tracing::info!(domain = domain.name(), device = %config.device.path.display(), mode = ?config.device.mode, "pgap-rplidar started");
    // systemd: READY once pgap/scan is open (the device may still be absent: the driver keeps
    // reconnecting). No watchdog: its waits on the device are long and bounded by the config.
    let mut service = interfaces::service::Service::from_env("pgap-rplidar");
    service.ready(&format!("publishing pgap/scan from {}", config.device.path.display()))?;
    let mut driver = Driver::new(config, scans);
    driver.run(&shutdown);
    service.stopping();
    tracing::info!(
        revolutions = driver.published,
        reconnects = driver.sessions.saturating_sub(1),
        "pgap-rplidar stopped"
    );
    Ok(())
}

/// Why a session ended.
#[derive(Debug, thiserror::Error)]
enum SessionEnd {
    #[error("cannot open the serial port: {0}")]
    Open(Errno),
    #[error("serial I/O failed (device unplugged?): {0}")]
    Io(Errno),
    #[error("the device closed the line (unplugged?)")]
    Hangup,
    #[error("no {0} response within the response timeout")]
    NoResponse(&'static str),
    #[error("{0}")]
    Protocol(#[from] rplidar_driver::ProtocolError),
    #[error("device health is 'error' (code {0:#06x}) even after a reset")]
    DeviceError(u16),
    #[error("the scan stream stalled: no measurement for {0:.1} s")]
    Stalled(f64),
}

struct Driver {
    config: DriverConfig,
    scans: Publisher<LaserScan>,
    assembler: Assembler,
    sessions: u64,
    published: u64,
    publish_errors: u64,
    health: Option<Health>,
}

impl Driver {
    fn new(config: DriverConfig, scans: Publisher<LaserScan>) -> Self {
        let assembler = Assembler::new(config.geometry());
        Self { config, scans, assembler, sessions: 0, published: 0, publish_errors: 0, health: None }
    }

    fn run(&mut self, shutdown: &ShutdownFlag) {
        let retry = Duration::from_secs_f64(self.config.device.reconnect_interval);
        let mut last_error = String::new();
        while !shutdown.is_set() {
            match self.session(shutdown) {
                Ok(()) => return,
                Err(e) => {
                    // An absent device is reported once, not every retry.
                    let text = e.to_string();
                    if text != last_error {
                        tracing::warn!(error = %text, retry_s = retry.as_secs_f64(), "lidar session ended; reconnecting");
                        last_error = text;
                    }
                }
            }
            sleep_unless(shutdown, retry);
        }
    }

    fn session(&mut self, shutdown: &ShutdownFlag) -> Result<(), SessionEnd> {
        let dev = &self.config.device;
        let fd = open_port(&dev.path, dev.baud).map_err(SessionEnd::Open)?;
        self.sessions += 1;
        let timeout = Duration::from_secs_f64(dev.response_timeout);
        let mut port = Port { fd, pending: Vec::new() };
        // A scan left running by a previous process would bury the responses.
        port.write(request(Command::Stop, &[])?.as_bytes())?;
        std::thread::sleep(Duration::from_millis(20));
        port.discard_input();

        let mut health = port.health(timeout)?;
        if health.status == 2 {
            tracing::warn!(code = health.error_code, "device health 'error': resetting it");
            port.write(request(Command::Reset, &[])?.as_bytes())?;
            std::thread::sleep(Duration::from_secs_f64(dev.reset_wait));
            port.discard_input();
            health = port.health(timeout)?;
            if health.status == 2 {
                return Err(SessionEnd::DeviceError(health.error_code));
            }
        }
        self.health = Some(health);
        let info = port.info(timeout)?;
        let serial: String = info.serial.iter().map(|b| format!("{b:02X}")).collect();
        tracing::info!(
            model = info.model,
            firmware = format!("{}.{:02}", info.firmware_major, info.firmware_minor),
            hardware = info.hardware,
            serial = %serial,
            health = health.status_name(),
            health_code = health.error_code,
            session = self.sessions,
            "lidar connected"
        );

        self.motor(&mut port, true)?;
        sleep_unless(shutdown, Duration::from_secs_f64(dev.spin_up));
        let (req, expected) = match dev.mode {
            ScanMode::Standard => (request(Command::Scan, &[])?, Descriptor::SCAN),
            ScanMode::Express => (express_scan_request(), Descriptor::EXPRESS_SCAN),
        };
        port.write(req.as_bytes())?;
        port.descriptor(timeout, "scan")?.expect(expected)?;

        let result = self.stream(&mut port, shutdown);
        // Leave the device quiet: scan stopped, motor off (best effort, it may be gone).
        let _ = port.write(request(Command::Stop, &[])?.as_bytes());
        let _ = self.motor(&mut port, false);
        result
    }

    fn motor(&self, port: &mut Port, on: bool) -> Result<(), SessionEnd> {
        let dev = &self.config.device;
        match dev.motor {
            MotorControl::Dtr => {
                // DTR low runs the motor on the A1/A2 adapters. A line without modem control (a
                // pseudo-terminal, some adapters) refuses: the motor then runs on its own.
                if let Err(e) = set_dtr(&port.fd, !on) {
                    tracing::debug!(error = %e, "cannot set DTR");
                }
                Ok(())
            }
            MotorControl::Pwm => {
                port.write(motor_request(Command::SetMotorPwm, if on { dev.motor_pwm } else { 0 })?.as_bytes())
            }
            MotorControl::SpeedCtrl => {
                port.write(motor_request(Command::MotorSpeedCtrl, if on { dev.motor_rpm } else { 0 })?.as_bytes())
            }
            MotorControl::None => Ok(()),
        }
    }

    fn stream(&mut self, port: &mut Port, shutdown: &ShutdownFlag) -> Result<(), SessionEnd> {
        let mut parser = StreamParser::new(self.config.device.mode);
        self.assembler.reset();
        let byte_ns = self.config.byte_ns();
        let stall = Duration::from_secs_f64(self.config.device.stall_timeout);
        let report_every = Duration::from_secs_f64(self.config.health.interval);
        let mut last_sample = Instant::now();
        let mut last_report = Instant::now();
        let mut revs_at_report = self.published;
        // Bytes that came with the descriptor belong to the stream.
        let mut buf = [0u8; 4096];
        let early = std::mem::take(&mut port.pending);
        let mut chunk: &[u8] = &early;
        let mut arrival = wall_now_ns();
        loop {
            if shutdown.is_set() {
                return Ok(());
            }
            if !chunk.is_empty() {
                let before = parser.stats().samples;
                let (assembler, scans) = (&mut self.assembler, &self.scans);
                let (mut published, mut errors) = (0u64, 0u64);
                parser.push(chunk, arrival, byte_ns, |s| {
                    if assembler.push(s).is_some() {
                        match scans.publish_with(|m| assembler.fill(m)) {
                            Ok(_) => published += 1,
                            Err(_) => errors += 1,
                        }
                    }
                });
                self.published += published;
                self.publish_errors += errors;
                if parser.stats().samples > before {
                    last_sample = Instant::now();
                }
            }
            if last_sample.elapsed() > stall {
                return Err(SessionEnd::Stalled(stall.as_secs_f64()));
            }
            if last_report.elapsed() >= report_every {
                let secs = last_report.elapsed().as_secs_f64();
                let st = parser.stats();
                let asm = self.assembler.stats();
                tracing::info!(
                    health = self.health.map_or("unknown", |h| h.status_name()),
                    revolutions = self.published,
                    rate_hz = format!("{:.1}", (self.published - revs_at_report) as f64 / secs),
                    samples = st.samples,
                    skipped_bytes = st.skipped_bytes,
                    bad_nodes = st.bad_nodes,
                    implausible_nodes = st.implausible_nodes,
                    checksum_errors = st.checksum_errors,
                    sync_errors = st.sync_errors,
                    dropped_revolutions = asm.dropped,
                    publish_errors = self.publish_errors,
                    reconnects = self.sessions.saturating_sub(1),
                    "lidar health"
                );
                last_report = Instant::now();
                revs_at_report = self.published;
            }
            let n = port.read_some(&mut buf, Duration::from_millis(50))?;
            // When the read returned, the chunk's last byte had just arrived.
            arrival = wall_now_ns();
            chunk = &buf[..n];
        }
    }
}

/// The open serial port and bytes read past a descriptor.
struct Port {
    fd: OwnedFd,
    pending: Vec<u8>,
}

impl Port {
    fn write(&mut self, mut bytes: &[u8]) -> Result<(), SessionEnd> {
        let deadline = Instant::now() + Duration::from_secs(1);
        while !bytes.is_empty() {
            match nix::unistd::write(self.fd.as_fd(), bytes) {
                Ok(n) => bytes = &bytes[n..],
                Err(Errno::EAGAIN | Errno::EINTR) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => return Err(SessionEnd::Io(e)),
            }
        }
        Ok(())
    }

    fn discard_input(&mut self) {
        let _ = termios::tcflush(&self.fd, termios::FlushArg::TCIFLUSH);
        let mut buf = [0u8; 1024];
        while matches!(nix::unistd::read(self.fd.as_fd(), &mut buf), Ok(n) if n > 0) {}
        self.pending.clear();
    }

    /// Reads what is available, waiting up to `timeout`; 0 bytes if none came.
    fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, SessionEnd> {
        let mut fds = [PollFd::new(self.fd.as_fd(), PollFlags::POLLIN)];
        let ms = PollTimeout::try_from(timeout.as_millis().min(60_000) as i32).unwrap_or(PollTimeout::ZERO);
        match poll(&mut fds, ms) {
            Ok(0) | Err(Errno::EINTR) => return Ok(0),
            Ok(_) => {}
            Err(e) => return Err(SessionEnd::Io(e)),
        }
        let revents = fds[0].revents().unwrap_or(PollFlags::empty());
        match nix::unistd::read(self.fd.as_fd(), buf) {
            Ok(0) => Err(SessionEnd::Hangup),
            Ok(n) => Ok(n),
            Err(Errno::EAGAIN | Errno::EINTR) if !revents.contains(PollFlags::POLLHUP) => Ok(0),
            Err(Errno::EAGAIN) => Err(SessionEnd::Hangup),
            Err(e) => Err(SessionEnd::Io(e)),
        }
    }

    /// Waits for a descriptor (skipping anything before `A5 5A`); keeps bytes after it.
    fn descriptor(&mut self, timeout: Duration, what: &'static str) -> Result<Descriptor, SessionEnd> {
        let deadline = Instant::now() + timeout;
        let mut data = std::mem::take(&mut self.pending);
        let mut buf = [0u8; 512];
        loop {
            if let Some(i) = data.windows(2).position(|w| w == [SYNC, DESCRIPTOR_SYNC])
                && data.len() >= i + DESCRIPTOR_LEN
            {
                let mut d = [0u8; DESCRIPTOR_LEN];
                d.copy_from_slice(&data[i..i + DESCRIPTOR_LEN]);
                self.pending = data[i + DESCRIPTOR_LEN..].to_vec();
                return Ok(Descriptor::parse(&d)?);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(SessionEnd::NoResponse(what));
            }
            let n = self.read_some(&mut buf, left)?;
            data.extend_from_slice(&buf[..n]);
        }
    }

    /// Reads exactly `out.len()` bytes after a descriptor.
    fn payload(&mut self, out: &mut [u8], timeout: Duration, what: &'static str) -> Result<(), SessionEnd> {
        let deadline = Instant::now() + timeout;
        let mut buf = [0u8; 512];
        while self.pending.len() < out.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(SessionEnd::NoResponse(what));
            }
            let n = self.read_some(&mut buf, left)?;
            self.pending.extend_from_slice(&buf[..n]);
        }
        out.copy_from_slice(&self.pending[..out.len()]);
        self.pending.drain(..out.len());
        Ok(())
    }

    fn health(&mut self, timeout: Duration) -> Result<Health, SessionEnd> {
        self.write(request(Command::GetHealth, &[])?.as_bytes())?;
        self.descriptor(timeout, "health")?.expect(Descriptor::HEALTH)?;
        let mut b = [0u8; 3];
        self.payload(&mut b, timeout, "health")?;
        Ok(Health::parse(&b))
    }

    fn info(&mut self, timeout: Duration) -> Result<Info, SessionEnd> {
        self.write(request(Command::GetInfo, &[])?.as_bytes())?;
        self.descriptor(timeout, "info")?.expect(Descriptor::INFO)?;
        let mut b = [0u8; 20];
        self.payload(&mut b, timeout, "info")?;
        Ok(Info::parse(&b))
    }
}

fn sleep_unless(shutdown: &ShutdownFlag, d: Duration) {
    let end = Instant::now() + d;
    while !shutdown.is_set() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20).min(end.saturating_duration_since(Instant::now())));
    }
}

fn baud_rate(baud: u32) -> Option<BaudRate> {
    Some(match baud {
        9600 => BaudRate::B9600,
        19_200 => BaudRate::B19200,
        38_400 => BaudRate::B38400,
        57_600 => BaudRate::B57600,
        115_200 => BaudRate::B115200,
        230_400 => BaudRate::B230400,
        460_800 => BaudRate::B460800,
        921_600 => BaudRate::B921600,
        1_000_000 => BaudRate::B1000000,
        _ => return None,
    })
}

/// Opens `path` non-blocking, raw 8N1 at `baud`, no flow control.
fn open_port(path: &Path, baud: u32) -> Result<OwnedFd, Errno> {
    let fd = open(path, OFlag::O_RDWR | OFlag::O_NOCTTY | OFlag::O_NONBLOCK | OFlag::O_CLOEXEC, Mode::empty())?;
    let mut t = termios::tcgetattr(&fd)?;
    termios::cfmakeraw(&mut t);
    termios::cfsetspeed(&mut t, baud_rate(baud).unwrap_or(BaudRate::B115200))?;
    t.control_flags |= ControlFlags::CLOCAL | ControlFlags::CREAD;
    t.control_flags &= !(ControlFlags::CRTSCTS | ControlFlags::CSTOPB | ControlFlags::PARENB);
    termios::tcsetattr(&fd, SetArg::TCSANOW, &t)?;
    if baud_rate(baud).is_none() {
        set_custom_baud(&fd, baud)?;
    }
    Ok(fd)
}

/// Rates without a POSIX constant (256000 of the A2M12, A3 and S1) through Linux's termios2.
fn set_custom_baud(fd: &OwnedFd, baud: u32) -> Result<(), Errno> {
    use nix::libc;
    use std::os::fd::AsRawFd;
    // SAFETY: TCGETS2/TCSETS2 read and write one termios2 through the pointer, which is valid.
    unsafe {
        let mut t: libc::termios2 = core::mem::zeroed();
        if libc::ioctl(fd.as_raw_fd(), libc::TCGETS2, &mut t) != 0 {
            return Err(Errno::last());
        }
        t.c_cflag &= !libc::CBAUD;
        t.c_cflag |= libc::BOTHER;
        t.c_ispeed = baud;
        t.c_ospeed = baud;
        if libc::ioctl(fd.as_raw_fd(), libc::TCSETS2, &t) != 0 {
            return Err(Errno::last());
        }
    }
    Ok(())
}

/// Sets (true) or clears the DTR modem line.
fn set_dtr(fd: &OwnedFd, high: bool) -> Result<(), Errno> {
    use std::os::fd::AsRawFd;
    let bits: nix::libc::c_int = nix::libc::TIOCM_DTR;
    let req = if high { nix::libc::TIOCMBIS } else { nix::libc::TIOCMBIC };
    // SAFETY: TIOCMBIS/TIOCMBIC read one c_int through the pointer, which is valid.
    let rc = unsafe { nix::libc::ioctl(fd.as_raw_fd(), req, &bits) };
    if rc == 0 { Ok(()) } else { Err(Errno::last()) }
}
