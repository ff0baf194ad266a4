//! systemd service notification (`sd_notify`), shared by every daemon: `READY=1` once the
//! daemon's topics are open, `STATUS=`, `STOPPING=1` on an orderly stop, and a watchdog feeder
//! thread that sends `WATCHDOG=1` at half of `WATCHDOG_USEC` — but only while the daemon's cycle
//! [`Heartbeat`] advances, so a stalled cycle thread stops the pings and systemd restarts the
//! process after `WatchdogSec`.
//!
//! Without `NOTIFY_SOCKET` (not started by systemd, or `Type=simple`) everything is a no-op; a
//! failed notification is logged, never fatal (the daemon's job comes first).
//!
//! The cycle thread only bumps an atomic counter ([`Heartbeat::beat`]): the datagrams are
//! formatted and sent on the feeder thread, never in the real-time cycle.

use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use sd_notify::NotifyState;

/// Errors of the service notification set-up.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The watchdog feeder thread could not be started.
    #[error("cannot start the systemd watchdog thread: {0}")]
    Spawn(#[source] io::Error),
}

/// A counter the daemon's cycle bumps once per cycle (or per wait round while it waits for a
/// lockstep tick); the watchdog feeder pings systemd only while it advances. Cloning shares it.
#[derive(Debug, Clone, Default)]
pub struct Heartbeat(Arc<AtomicU64>);

impl Heartbeat {
    /// A heartbeat at zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// One beat. Lock- and allocation-free: safe in the real-time cycle.
    #[inline]
    pub fn beat(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }

    /// Beats so far.
    pub fn count(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// The rule of the feeder: ping only if the heartbeat moved since the last check.
#[derive(Debug, Clone, Copy)]
struct Liveness {
    last: u64,
}

impl Liveness {
    fn new(count: u64) -> Self {
        Self { last: count }
    }

    /// Whether to ping now, given the heartbeat's current count.
    fn check(&mut self, count: u64) -> bool {
        let advanced = count != self.last;
        self.last = count;
        advanced
    }
}

/// Where notifications go: the real socket, or a recorder in unit tests.
type Sink = Box<dyn FnMut(&[NotifyState<'_>]) -> io::Result<()> + Send>;

fn systemd_sink() -> Sink {
    Box::new(sd_notify::notify)
}

/// Shared by the daemon's main thread and the feeder (never by the real-time cycle).
type SharedSink = Arc<Mutex<Sink>>;

fn send_to(sink: &SharedSink, state: &[NotifyState<'_>]) -> io::Result<()> {
    // A poisoned lock only means a panicking sender; the sink itself is still usable.
    let mut sink = sink.lock().unwrap_or_else(|p| p.into_inner());
    sink(state)
}

/// A thread inherits its creator's scheduling: a feeder started from a `SCHED_FIFO` thread must
/// not compete with the cycle. Lowering the policy needs no privilege.
fn leave_realtime_scheduling() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain call on the calling thread with a valid parameter block.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param) };
}

/// The daemon's side of systemd's notification protocol.
pub struct Service {
    name: &'static str,
    /// `NOTIFY_SOCKET` is set.
    enabled: bool,
    /// Interval between watchdog pings (half of `WATCHDOG_USEC`), if the watchdog is on.
    ping_interval: Option<Duration>,
    heartbeat: Heartbeat,
    sink: SharedSink,
    feeder: Option<(SyncSender<()>, JoinHandle<()>)>,
    warned: bool,
}

impl std::fmt::Debug for Service {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Service")
            .field("name", &self.name)
            .field("enabled", &self.enabled)
            .field("ping_interval", &self.ping_interval)
            .field("heartbeat", &self.heartbeat.count())
            .finish_non_exhaustive()
    }
}

impl Service {
    /// Reads `NOTIFY_SOCKET`, `WATCHDOG_USEC` and `WATCHDOG_PID` (a watchdog meant for another
    /// process is ignored). `name` labels the feeder thread and the log messages.
    ///
    /// The variables stay set: unsetting them is unsafe once threads run, and a child (which
    /// only `sim-feeder run` spawns) is ignored by systemd under `NotifyAccess=main`.
    pub fn from_env(name: &'static str) -> Self {
        let enabled = std::env::var_os("NOTIFY_SOCKET").is_some();
        let watchdog = if enabled { sd_notify::watchdog_enabled() } else { None };
        Self::with_sink(name, enabled, watchdog, systemd_sink())
    }

    fn with_sink(name: &'static str, enabled: bool, watchdog: Option<Duration>, sink: Sink) -> Self {
        // Half the timeout, as sd_watchdog_enabled(3) recommends; a zero timeout means off.
        let ping_interval = watchdog.filter(|w| !w.is_zero()).map(|w| w / 2);
        Self {
            name,
            enabled,
            ping_interval,
            heartbeat: Heartbeat::new(),
            sink: Arc::new(Mutex::new(sink)),
            feeder: None,
            warned: false,
        }
    }

    /// The heartbeat the daemon's cycle must bump (hand it to the `CycleTimer`).
    pub fn heartbeat(&self) -> Heartbeat {
        self.heartbeat.clone()
    }

    /// The watchdog timeout systemd asked for, if any.
    pub fn watchdog_timeout(&self) -> Option<Duration> {
        self.ping_interval.map(|i| i * 2)
    }

    /// Tells systemd the daemon is up (`READY=1` with a `STATUS=`) and starts the watchdog
    /// feeder. Call once the daemon's topics are open and before its first cycle.
    pub fn ready(&mut self, status: &str) -> Result<(), ServiceError> {
        if !self.enabled {
            return Ok(());
        }
        self.send(&[NotifyState::Ready, NotifyState::Status(status)]);
        if let Some(interval) = self.ping_interval
            && self.feeder.is_none()
        {
            let sink = Arc::clone(&self.sink);
            let heartbeat = self.heartbeat.clone();
            let name = self.name;
            let (stop, stopped) = mpsc::sync_channel::<()>(1);
            let handle = std::thread::Builder::new()
                .name("pgap-watchdog".into())
                .spawn(move || {
                    leave_realtime_scheduling();
                    let mut live = Liveness::new(heartbeat.count());
                    let mut warned = false;
                    // Woken early (and ended) by a message or by the sender's drop.
                    while let Err(RecvTimeoutError::Timeout) = stopped.recv_timeout(interval) {
                        if !live.check(heartbeat.count()) {
                            continue;
                        }
                        if let Err(e) = send_to(&sink, &[NotifyState::Watchdog])
                            && !std::mem::replace(&mut warned, true)
                        {
                            tracing::warn!(daemon = name, error = %e, "cannot send the systemd watchdog ping");
                        }
                    }
                })
                .map_err(ServiceError::Spawn)?;
            self.feeder = Some((stop, handle));
            tracing::info!(
                daemon = self.name,
                watchdog_ms = (interval * 2).as_millis() as u64,
                "systemd watchdog on: pinging while the cycle runs"
            );
        }
        Ok(())
    }

    /// `STATUS=` for `systemctl status`.
    pub fn status(&mut self, status: &str) {
        if self.enabled {
            self.send(&[NotifyState::Status(status)]);
        }
    }

    /// Stops the watchdog pings and tells systemd the daemon is stopping (`STOPPING=1`). Call
    /// when the cycle has ended on SIGTERM or SIGINT, before the orderly stop's last steps.
    pub fn stopping(&mut self) {
        self.stop_feeder();
        if self.enabled {
            self.send(&[NotifyState::Stopping, NotifyState::Status("stopping")]);
            self.enabled = false;
        }
    }

    fn stop_feeder(&mut self) {
        if let Some((stop, handle)) = self.feeder.take() {
            let _ = stop.try_send(());
            drop(stop);
            let _ = handle.join();
        }
    }

    fn send(&mut self, state: &[NotifyState<'_>]) {
        if let Err(e) = send_to(&self.sink, state)
            && !std::mem::replace(&mut self.warned, true)
        {
            tracing::warn!(daemon = self.name, error = %e, "cannot notify systemd");
        }
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        self.stop_feeder();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    type Sent = Arc<Mutex<Vec<(Instant, String)>>>;

    fn recorder() -> (Sink, Sent) {
        let log = Arc::new(Mutex::new(Vec::new()));
        let l = Arc::clone(&log);
        let sink: Sink = Box::new(move |state| {
            let text: Vec<String> = state.iter().map(|s| s.to_string()).collect();
            l.lock().unwrap().push((Instant::now(), text.join("\n")));
            Ok(())
        });
        (sink, log)
    }

    fn pings(log: &Mutex<Vec<(Instant, String)>>) -> usize {
        log.lock().unwrap().iter().filter(|(_, m)| m == "WATCHDOG=1").count()
    }

    #[test]
    fn the_liveness_rule_pings_only_after_a_beat() {
        let hb = Heartbeat::new();
        let mut live = Liveness::new(hb.count());
        assert!(!live.check(hb.count()), "no beat since the start: no ping");
        hb.beat();
        assert!(live.check(hb.count()));
        assert!(!live.check(hb.count()), "stalled: no ping");
        hb.beat();
        hb.beat();
        assert!(live.check(hb.count()));
    }

    #[test]
    fn a_stalled_heartbeat_stops_the_pings_and_a_beating_one_resumes_them() {
        let (sink, log) = recorder();
        let mut service = Service::with_sink("test", true, Some(Duration::from_millis(40)), sink);
        let hb = service.heartbeat();
        service.ready("testing").unwrap();
        assert_eq!(log.lock().unwrap()[0].1, "READY=1\nSTATUS=testing");
        let beat_for = |d: Duration| {
            let end = Instant::now() + d;
            while Instant::now() < end {
                hb.beat();
                std::thread::sleep(Duration::from_millis(2));
            }
        };
        beat_for(Duration::from_millis(300));
        let beating = pings(&log);
        // Every 20 ms for 300 ms: about 15, fewer on a loaded machine.
        assert!(beating >= 4, "pings while beating: {beating}");
        // Stalled: the first check after the last beat still pings, no later one does (five
        // intervals of margin for a loaded machine).
        std::thread::sleep(Duration::from_millis(100));
        let at_stall = pings(&log);
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(pings(&log), at_stall, "no ping while the heartbeat stands still");
        beat_for(Duration::from_millis(200));
        assert!(pings(&log) > at_stall, "pings resume with the heartbeat");
        service.stopping();
        let after_stop = pings(&log);
        assert_eq!(log.lock().unwrap().last().unwrap().1, "STOPPING=1\nSTATUS=stopping");
        beat_for(Duration::from_millis(100));
        assert_eq!(pings(&log), after_stop, "no ping after STOPPING=1");
    }

    #[test]
    fn without_notify_socket_nothing_is_sent() {
        let (sink, log) = recorder();
        let mut service = Service::with_sink("test", false, None, sink);
        service.ready("x").unwrap();
        service.status("y");
        service.stopping();
        assert!(log.lock().unwrap().is_empty());
    }

    #[test]
    fn without_a_watchdog_only_the_state_changes_are_sent() {
        let (sink, log) = recorder();
        let mut service = Service::with_sink("test", true, None, sink);
        let hb = service.heartbeat();
        service.ready("up").unwrap();
        for _ in 0..10 {
            hb.beat();
            std::thread::sleep(Duration::from_millis(5));
        }
        service.stopping();
        let sent: Vec<String> = log.lock().unwrap().iter().map(|(_, m)| m.clone()).collect();
        assert_eq!(sent, ["READY=1\nSTATUS=up", "STOPPING=1\nSTATUS=stopping"]);
    }
}
