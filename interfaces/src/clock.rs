//! Time for the daemons' fixed-rate cycles: the wall clock in deployment, or the simulator's
//! lockstep clock in tests and benchmarks, behind one [`CycleTimer`].
//!
//! Lockstep protocol (every participant and the simulator use this module, nothing else):
//! 1. The simulator publishes the sensor data of time `t`, then a [`SimClock`] tick with
//!    `stamp_ns = t` on [`topics::SIM_CLOCK`], then notifies [`topics::SIM_CLOCK_EVENT`].
//! 2. Each participant wakes, takes the newest tick it has not yet handled, runs the cycles due
//!    at `t` (all messages it reads were published before the tick), publishes a [`SimAck`] on
//!    [`topics::SIM_ACK`] (the tick and the time its next cycle is due) and notifies
//!    [`topics::SIM_ACK_EVENT`] with its [`Participant`] code as event id, once per tick it is
//!    woken for.
//! 3. When every participant due at `t` has acknowledged, the simulator integrates to
//!    `t + step`.
//!
//! A participant is due at `t` when the next due time of its last acknowledgement is at or
//! before `t` (or it never acknowledged); the simulator expects, and wakes, only the due ones.
//! The planner, at 20 Hz in a 100 Hz simulation, is thus woken on one tick in five instead of
//! handling and acknowledging every tick, which is most of what lockstep costs between its
//! cycles. An acknowledgement names its tick, so one that arrives after the simulator moved on
//! is not taken for the next tick's.
//!
//! The planner is a late participant ([`Participant::is_late`]): it runs a tick after every
//! other participant has, on the tick the simulator publishes again on
//! [`topics::SIM_CLOCK_LATE`] (notifying [`topics::SIM_CLOCK_LATE_EVENT`]) once the others
//! acknowledged. What the driver shim publishes in its cycle at `t` (the odometry it integrates
//! from the wheel feedback of `t`) is thus in the planner's cycle at `t` in every run, as the
//! simulator's own sensor data is.
//!
//! Determinism needs one more rule, applied by consumers of commands: a command is used by the
//! first cycle whose time is strictly later than the command's stamp, so a command computed at
//! `t` takes effect at `t + step` whichever process the scheduler ran first.

use std::fmt;
use std::time::Duration;

use crate::error::IpcError;
use crate::ipc::{Ipc, Listener, Notifier, Publisher, ShutdownFlag, Subscriber};
use crate::msg::{SimAck, SimClock};
use crate::service::Heartbeat;
use crate::topics;

/// A process taking part in lockstep simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Participant {
    /// planner-service
    Planner,
    /// driver-shim
    DriverShim,
    /// A test or tool that wants to step with the simulation.
    Tool,
}

impl Participant {
    /// Every participant, in code order.
    pub const ALL: [Participant; 3] = [Participant::Planner, Participant::DriverShim, Participant::Tool];

    /// Event id the participant acknowledges with.
    pub const fn code(self) -> usize {
        match self {
            Participant::Planner => 1,
            Participant::DriverShim => 2,
            Participant::Tool => 3,
        }
    }

    /// Name used in logs and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Participant::Planner => "planner",
            Participant::DriverShim => "driver-shim",
            Participant::Tool => "tool",
        }
    }

    /// True for the participant that runs each tick after the others (the planner, which reads
    /// what the driver shim publishes in the same tick).
    pub const fn is_late(self) -> bool {
        matches!(self, Participant::Planner)
    }

    fn bit(self) -> u8 {
        1 << self.code()
    }
}

/// A set of participants.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParticipantSet(u8);

impl ParticipantSet {
    /// The empty set.
    pub const EMPTY: Self = Self(0);

    /// The set of `members`.
    pub fn of(members: &[Participant]) -> Self {
        Self(members.iter().fold(0, |acc, p| acc | p.bit()))
    }

    /// Adds the participant acknowledging with event id `code`; false for an unknown code.
    pub fn insert_code(&mut self, code: usize) -> bool {
        match Participant::ALL.into_iter().find(|p| p.code() == code) {
            Some(p) => {
                self.0 |= p.bit();
                true
            }
            None => false,
        }
    }

    /// True if every member of `other` is in `self`.
    pub fn contains_all(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Members of `self` not in `other`.
    pub fn minus(self, other: Self) -> Self {
        Self(self.0 & !other.0)
    }

    /// Number of members.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// True for the empty set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Members in both sets.
    pub fn intersect(self, other: Self) -> Self {
        Self(self.0 & other.0)
    }

    /// Members of either set.
    pub fn union(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }

    /// The late participants ([`Participant::is_late`]).
    pub fn late() -> Self {
        Self(Participant::ALL.iter().filter(|p| p.is_late()).fold(0, |acc, p| acc | p.bit()))
    }
}

impl fmt::Display for ParticipantSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for p in Participant::ALL {
            if self.0 & p.bit() != 0 {
                write!(f, "{}{}", if first { "" } else { ", " }, p.name())?;
                first = false;
            }
        }
        if first { f.write_str("none") } else { Ok(()) }
    }
}

/// Nanoseconds on `CLOCK_REALTIME`: the stamp of messages in deployment.
pub fn wall_now_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; clock_gettime only writes it.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (absolute, so no drift accumulates).
fn sleep_until_monotonic(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME. EINTR
    // (a signal) simply returns early; the caller re-checks its shutdown flag.
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, core::ptr::null_mut()) };
}

/// The watchdog of a scan-triggered timer with cycle period `period_ns`: one and a half periods.
/// A lidar turning at the cycle rate delivers each scan one period after the last, give or take
/// its jitter; a watchdog of exactly one period would race that scan and often run a cycle on
/// the old one just before it, delaying the new scan by a whole cycle's compute.
pub const fn scan_watchdog_ns(period_ns: u64) -> u64 {
    period_ns + period_ns / 2
}

/// One due cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Time of the cycle on the timer's clock \[ns\]: wall time or simulated time.
    pub now_ns: u64,
    /// Cycles skipped because the previous one ran late (wall clock only).
    pub skipped: u64,
}

#[allow(
    clippy::large_enum_variant,
    reason = "one per daemon, built at start-up; kept inline so a tick follows no pointer"
)]
enum Source {
    Wall {
        next_mono_ns: u64,
    },
    /// Woken by each scan's arrival; `deadline_mono_ns` is the watchdog's (one period after the
    /// last cycle started).
    Scan {
        wake: Listener,
        deadline_mono_ns: u64,
    },
    Lockstep(LockstepPort),
}

struct LockstepPort {
    participant: Participant,
    clock: Subscriber<SimClock>,
    wake: Listener,
    ack: Notifier,
    ack_msg: Publisher<SimAck>,
    last_tick: Option<u64>,
    last_stamp_ns: u64,
    /// Simulated time per tick, from the last tick (0 before the first).
    last_step_ns: u64,
    pending_ack: bool,
    next_due_ns: Option<u64>,
}

/// Fixed-rate cycle timer of a daemon, on the wall clock or on the simulator's lockstep clock.
pub struct CycleTimer {
    period_ns: u64,
    source: Source,
    heartbeat: Option<Heartbeat>,
}

impl fmt::Debug for CycleTimer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mode = match self.source {
            Source::Wall { .. } => "wall",
            Source::Scan { .. } => "wall, scan-triggered",
            Source::Lockstep(_) => "lockstep",
        };
        f.debug_struct("CycleTimer").field("period_ns", &self.period_ns).field("mode", &mode).finish()
    }
}

/// How long a lockstep participant blocks before re-checking its shutdown flag.
const LOCKSTEP_POLL: Duration = Duration::from_millis(50);

/// How long a lockstep wait polls (yielding the CPU between polls) before it blocks. A blocking
/// wake-up costs tens of microseconds per hop (more on a virtual machine, whose idle CPUs halt),
/// and every tick makes two hops, so polling through the short gaps between the processes' turns
/// is what lets a lockstep run go many times faster than real time. Lockstep is a simulation
/// mode; on the wall clock nothing polls.
const LOCKSTEP_SPIN: Duration = Duration::from_micros(500);

/// Polls `ready` (yielding between polls) until it returns true or `LOCKSTEP_SPIN` has passed;
/// returns whether it did.
fn spin_until(mut ready: impl FnMut() -> Result<bool, IpcError>) -> Result<bool, IpcError> {
    let mut spin = SpinWait::new();
    while spin.again() {
        if ready()? {
            return Ok(true);
        }
    }
    Ok(false)
}

/// The polling budget of one lockstep wait: `again` is true at once, then, yielding the CPU
/// before each further poll, until `LOCKSTEP_SPIN` has passed.
struct SpinWait {
    until: std::time::Instant,
    first: bool,
}

impl SpinWait {
    fn new() -> Self {
        Self { until: std::time::Instant::now() + LOCKSTEP_SPIN, first: true }
    }

    fn again(&mut self) -> bool {
        if std::mem::take(&mut self.first) {
            return true;
        }
        if std::time::Instant::now() >= self.until {
            return false;
        }
        std::thread::yield_now();
        true
    }
}

impl CycleTimer {
    /// A timer on the wall clock with the given period.
    pub fn wall(period: Duration) -> Self {
        let period_ns = period.as_nanos().max(1) as u64;
        Self { period_ns, source: Source::Wall { next_mono_ns: clock_ns(libc::CLOCK_MONOTONIC) }, heartbeat: None }
    }

    /// On the wall clock, a cycle per arriving scan (the arrival event of [`topics::SCAN`]), and
    /// one if no scan came for [`scan_watchdog_ns`] after the last cycle.
    pub fn scan_triggered(ipc: &Ipc, period: Duration) -> Result<Self, IpcError> {
        let period_ns = period.as_nanos().max(1) as u64;
        let wake = ipc.arrival_listener(&topics::SCAN)?;
        let deadline_mono_ns = clock_ns(libc::CLOCK_MONOTONIC) + scan_watchdog_ns(period_ns);
        Ok(Self { period_ns, source: Source::Scan { wake, deadline_mono_ns }, heartbeat: None })
    }

    /// A timer on the simulator's clock, taking part in lockstep as `participant`.
    pub fn lockstep(ipc: &Ipc, participant: Participant, period: Duration) -> Result<Self, IpcError> {
        let period_ns = period.as_nanos().max(1) as u64;
        let (clock, wake) = if participant.is_late() {
            (ipc.subscriber(&topics::SIM_CLOCK_LATE)?, ipc.listener(topics::SIM_CLOCK_LATE_EVENT)?)
        } else {
            (ipc.subscriber(&topics::SIM_CLOCK)?, ipc.listener(topics::SIM_CLOCK_EVENT)?)
        };
        let port = LockstepPort {
            participant,
            clock,
            wake,
            ack: ipc.notifier(topics::SIM_ACK_EVENT)?,
            ack_msg: ipc.publisher(&topics::SIM_ACK)?,
            last_tick: None,
            last_stamp_ns: 0,
            last_step_ns: 0,
            pending_ack: false,
            next_due_ns: None,
        };
        Ok(Self { period_ns, source: Source::Lockstep(port), heartbeat: None })
    }

    /// Beats `heartbeat` (the systemd watchdog's, `interfaces::service`) once per cycle on the
    /// wall clock, and once per wait round (at least every 50 ms) while waiting for a lockstep
    /// tick: a paused simulator is not the participant's fault, so its watchdog stays fed; a
    /// cycle that never returns to `wait` starves it.
    pub fn set_heartbeat(&mut self, heartbeat: Heartbeat) {
        self.heartbeat = Some(heartbeat);
    }

    /// The cycle period \[ns\].
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// True on the simulator's clock.
    pub fn is_lockstep(&self) -> bool {
        matches!(self.source, Source::Lockstep(_))
    }

    /// Blocks until the next cycle is due and returns it; `None` once `shutdown` is set.
    ///
    /// In lockstep, call [`CycleTimer::done`] after the cycle's work (before the next `wait`,
    /// which acknowledges a forgotten tick itself so the simulation never stalls).
    /// Allocation-free.
    pub fn wait(&mut self, shutdown: &ShutdownFlag) -> Result<Option<Tick>, IpcError> {
        let period_ns = self.period_ns;
        let heartbeat = self.heartbeat.as_ref();
        match &mut self.source {
            Source::Wall { next_mono_ns } => {
                if let Some(h) = heartbeat {
                    h.beat();
                }
                sleep_until_monotonic(*next_mono_ns);
                if shutdown.is_set() {
                    return Ok(None);
                }
                let now_mono = clock_ns(libc::CLOCK_MONOTONIC);
                *next_mono_ns += period_ns;
                let mut skipped = 0;
                if now_mono >= *next_mono_ns {
                    // Overran by more than a period: skip the missed cycles, keep the phase.
                    skipped = (now_mono - *next_mono_ns) / period_ns + 1;
                    *next_mono_ns += skipped * period_ns;
                }
                Ok(Some(Tick { now_ns: wall_now_ns(), skipped }))
            }
            Source::Scan { wake, deadline_mono_ns } => {
                if let Some(h) = heartbeat {
                    h.beat();
                }
                loop {
                    if shutdown.is_set() {
                        return Ok(None);
                    }
                    let now_mono = clock_ns(libc::CLOCK_MONOTONIC);
                    let mut arrived = false;
                    if now_mono < *deadline_mono_ns {
                        // Also collects notifications that came during the last cycle: a scan
                        // that arrived while planning starts the next cycle at once.
                        wake.wait(Duration::from_nanos(*deadline_mono_ns - now_mono), |_| arrived = true)?;
                    }
                    let now_mono = clock_ns(libc::CLOCK_MONOTONIC);
                    if arrived || now_mono >= *deadline_mono_ns {
                        *deadline_mono_ns = now_mono + scan_watchdog_ns(period_ns);
                        return Ok(Some(Tick { now_ns: wall_now_ns(), skipped: 0 }));
                    }
                    // Woken early without a scan (a signal): wait on, re-checking the flag.
                }
            }
            Source::Lockstep(port) => port.wait(period_ns, shutdown, heartbeat),
        }
    }

    /// Lockstep: acknowledges the current tick to the simulator. Wall clock: nothing.
    pub fn done(&mut self) -> Result<(), IpcError> {
        match &mut self.source {
            Source::Wall { .. } | Source::Scan { .. } => Ok(()),
            Source::Lockstep(port) => port.acknowledge(),
        }
    }
}

impl LockstepPort {
    /// Whether this participant's next cycle is due at the simulator's next tick (or it has not
    /// run one yet). Only then is the tick worth polling for: the simulator wakes a participant
    /// only at the ticks it is due, and a participant polling through the ticks between (the
    /// planner, due at one in five) takes turns on the CPU from the processes that have work.
    fn due_next_tick(&self) -> bool {
        self.next_due_ns.is_none_or(|due| due <= self.last_stamp_ns.saturating_add(self.last_step_ns))
    }

    fn acknowledge(&mut self) -> Result<(), IpcError> {
        if self.pending_ack {
            self.pending_ack = false;
            let ack = SimAck {
                stamp_ns: self.last_stamp_ns,
                tick: self.last_tick.unwrap_or(0),
                next_due_ns: self.next_due_ns.unwrap_or(0),
                participant: self.participant.code() as u32,
                _reserved: 0,
            };
            // The sample first: the simulator may be polling it instead of the event.
            self.ack_msg.publish(&ack)?;
            self.ack.notify(self.participant.code())?;
        }
        Ok(())
    }

    fn wait(
        &mut self,
        period_ns: u64,
        shutdown: &ShutdownFlag,
        heartbeat: Option<&Heartbeat>,
    ) -> Result<Option<Tick>, IpcError> {
        self.acknowledge()?;
        let mut spun = false;
        loop {
            if let Some(h) = heartbeat {
                h.beat();
            }
            if shutdown.is_set() {
                return Ok(None);
            }
            let mut newest: Option<SimClock> = None;
            self.clock.drain(|c| {
                if newest.is_none_or(|n| c.tick > n.tick) {
                    newest = Some(*c);
                }
            })?;
            if let Some(c) = newest.filter(|c| self.last_tick.is_none_or(|t| c.tick > t)) {
                self.last_tick = Some(c.tick);
                self.last_stamp_ns = c.stamp_ns;
                self.last_step_ns = c.step_ns;
                self.pending_ack = true;
                let due = *self.next_due_ns.get_or_insert(c.stamp_ns);
                if c.stamp_ns >= due {
                    // Run on the tick grid: the next cycle is one period after this one's due
                    // time, so a period that is not a multiple of the step does not drift.
                    let mut next = due + period_ns;
                    if next <= c.stamp_ns {
                        next = c.stamp_ns + period_ns;
                    }
                    self.next_due_ns = Some(next);
                    return Ok(Some(Tick { now_ns: c.stamp_ns, skipped: 0 }));
                }
                // Nothing due at this tick: acknowledge at once.
                self.acknowledge()?;
                spun = false;
                continue;
            }
            if !spun && self.due_next_tick() {
                spun = true;
                // The tick's sample is published before its notification: poll the sample.
                let clock = &self.clock;
                if spin_until(|| clock.has_samples())? {
                    continue;
                }
            }
            self.wake.wait(LOCKSTEP_POLL, |_| {})?;
        }
    }
}

/// The simulator's side of lockstep: publishes ticks and waits for every participant due.
pub struct LockstepMaster {
    clock: Publisher<SimClock>,
    wake: Notifier,
    clock_late: Publisher<SimClock>,
    wake_late: Notifier,
    acks: Subscriber<SimAck>,
    ack_wake: Listener,
    expected: ParticipantSet,
    /// Per participant code: simulated time of its next due cycle (0: due at every tick, and
    /// before its first acknowledgement).
    next_due_ns: [u64; PARTICIPANT_SLOTS],
    /// Participants due at the current tick, and those of them that acknowledged it.
    due: ParticipantSet,
    acked: ParticipantSet,
    /// Early participants that did not acknowledge the current tick in time.
    missing_early: ParticipantSet,
    step_ns: u64,
    tick: u64,
    ack_timeout: Duration,
    heartbeat: Option<Heartbeat>,
}

/// How often [`LockstepMaster::start`] publishes the first tick again while participants join.
const JOIN_ROUND: Duration = Duration::from_millis(10);

/// Slots of [`LockstepMaster`]'s per-participant table, indexed by [`Participant::code`].
const PARTICIPANT_SLOTS: usize = 4;

impl fmt::Debug for LockstepMaster {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LockstepMaster")
            .field("expected", &self.expected)
            .field("step_ns", &self.step_ns)
            .field("tick", &self.tick)
            .finish_non_exhaustive()
    }
}

/// Result of one lockstep tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickReport {
    /// Participants that did not acknowledge within the timeout (empty normally).
    pub missing: ParticipantSet,
}

impl LockstepMaster {
    /// A master expecting `participants`, stepping `step` of simulated time per tick. A
    /// participant that does not acknowledge within `ack_timeout` of wall time is reported
    /// missing, and the simulation goes on without it (a crashed process must not hang a run).
    pub fn new(
        ipc: &Ipc,
        participants: &[Participant],
        step: Duration,
        ack_timeout: Duration,
    ) -> Result<Self, IpcError> {
        Ok(Self {
            clock: ipc.publisher(&topics::SIM_CLOCK)?,
            wake: ipc.notifier(topics::SIM_CLOCK_EVENT)?,
            clock_late: ipc.publisher(&topics::SIM_CLOCK_LATE)?,
            wake_late: ipc.notifier(topics::SIM_CLOCK_LATE_EVENT)?,
            acks: ipc.subscriber(&topics::SIM_ACK)?,
            ack_wake: ipc.listener(topics::SIM_ACK_EVENT)?,
            expected: ParticipantSet::of(participants),
            next_due_ns: [0; PARTICIPANT_SLOTS],
            due: ParticipantSet::EMPTY,
            acked: ParticipantSet::EMPTY,
            missing_early: ParticipantSet::EMPTY,
            step_ns: step.as_nanos() as u64,
            tick: 0,
            ack_timeout,
            heartbeat: None,
        })
    }

    /// Beats `heartbeat` (the systemd watchdog's) once per tick and once per wait round while
    /// waiting for participants to join or acknowledge (at least every 100 ms): slow or absent
    /// participants are reported by the master itself, not by a watchdog restart.
    pub fn set_heartbeat(&mut self, heartbeat: Heartbeat) {
        self.heartbeat = Some(heartbeat);
    }

    fn beat(&self) {
        if let Some(h) = &self.heartbeat {
            h.beat();
        }
    }

    /// Simulated time per tick \[ns\].
    pub fn step_ns(&self) -> u64 {
        self.step_ns
    }

    /// Waits (up to `timeout`) until every participant has joined: publishes tick 1 at
    /// `stamp_ns` and repeats it until all acknowledged (the early participants first, then the
    /// late ones on the same tick). Returns those still missing.
    pub fn start(
        &mut self,
        stamp_ns: u64,
        timeout: Duration,
        shutdown: &ShutdownFlag,
    ) -> Result<ParticipantSet, IpcError> {
        let started = std::time::Instant::now();
        // Ticks start at 1 so that a participant's "newer than the last tick" test is simple.
        self.tick = 1;
        self.due = self.expected;
        self.acked = ParticipantSet::EMPTY;
        for late in [false, true] {
            let phase = self.phase(self.expected, late);
            while !self.acked.contains_all(phase) {
                self.beat();
                if shutdown.is_set() || started.elapsed() > timeout {
                    return Ok(self.expected.minus(self.acked));
                }
                // A participant that subscribes after a publication misses it (the clock keeps
                // no history), so the tick is published again every round: a short round lets a
                // participant that starts just after one join at once, which every run waits for.
                self.publish(stamp_ns, late)?;
                let round = std::time::Instant::now();
                while round.elapsed() < JOIN_ROUND && !self.acked.contains_all(phase) {
                    self.ack_wake.wait(JOIN_ROUND, |_| {})?;
                    self.collect_acks()?;
                }
            }
        }
        Ok(ParticipantSet::EMPTY)
    }

    /// Waits (up to `timeout`) until as many processes subscribe to the tick topics as
    /// participants are expected, early and late; false if they did not. A participant opens
    /// its data topics before its tick topic, so once it is counted here, sensor data published
    /// from then on, and the last sample a publisher hands to new subscribers
    /// (`Publisher::deliver_history`), reach it: its first cycle sees the first tick's data in
    /// every run. Without this wait a participant that started after the early ones had run the
    /// first tick (the planner, after the shim published its first odometry) could miss that
    /// data in one run and not in the next.
    pub fn await_subscribers(&self, timeout: Duration, shutdown: &ShutdownFlag) -> bool {
        let (early, late) = (self.phase(self.expected, false).len(), self.phase(self.expected, true).len());
        let started = std::time::Instant::now();
        loop {
            if self.clock.registered_subscribers() >= early && self.clock_late.registered_subscribers() >= late {
                return true;
            }
            if shutdown.is_set() || started.elapsed() > timeout {
                return false;
            }
            self.beat();
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// The members of `set` in the early or the late phase.
    fn phase(&self, set: ParticipantSet, late: bool) -> ParticipantSet {
        let l = set.intersect(ParticipantSet::late());
        if late { l } else { set.minus(l) }
    }

    /// Publishes the next tick at `stamp_ns` and waits for every participant's acknowledgement.
    pub fn tick(&mut self, stamp_ns: u64, shutdown: &ShutdownFlag) -> Result<TickReport, IpcError> {
        self.publish_tick(stamp_ns, shutdown)?;
        self.wait_acks(shutdown)
    }

    /// Publishes the next tick at `stamp_ns` to the participants due at it. When a late
    /// participant (the planner) is due, it first waits for the early ones (the driver shim:
    /// tens of microseconds) and then publishes the tick for the late ones. Returns without
    /// waiting for the rest: the simulator may work on the step after it (which must not
    /// depend on this tick's outputs) while they run, and then calls
    /// [`LockstepMaster::wait_acks`].
    pub fn publish_tick(&mut self, stamp_ns: u64, shutdown: &ShutdownFlag) -> Result<(), IpcError> {
        self.tick += 1;
        self.acked = ParticipantSet::EMPTY;
        self.missing_early = ParticipantSet::EMPTY;
        let mut due = ParticipantSet::EMPTY;
        for p in Participant::ALL {
            if self.expected.contains_all(ParticipantSet::of(&[p])) && self.next_due_ns[p.code()] <= stamp_ns {
                due.insert_code(p.code());
            }
        }
        self.due = due;
        let (early, late) = (self.phase(due, false), self.phase(due, true));
        if !early.is_empty() {
            self.publish(stamp_ns, false)?;
        }
        if !late.is_empty() {
            if !early.is_empty() {
                self.missing_early = self.wait_for(early, shutdown)?;
            }
            self.publish(stamp_ns, true)?;
        }
        Ok(())
    }

    /// Waits for the acknowledgements of the last published tick; reports every participant
    /// due at it, early or late, that did not acknowledge it in time.
    pub fn wait_acks(&mut self, shutdown: &ShutdownFlag) -> Result<TickReport, IpcError> {
        let rest = self.due.minus(self.missing_early);
        let missing = self.wait_for(rest, shutdown)?;
        Ok(TickReport { missing: missing.union(self.missing_early) })
    }

    /// Takes the acknowledgements that arrived: those of the current tick count, with the
    /// acknowledger's next due time; older ones (a participant woken for a tick it had nothing
    /// due at, answering after the simulator moved on) are dropped.
    fn collect_acks(&mut self) -> Result<(), IpcError> {
        let (tick, acked, next_due) = (self.tick, &mut self.acked, &mut self.next_due_ns);
        self.acks.drain(|a| {
            if a.tick == tick && acked.insert_code(a.participant as usize) {
                next_due[a.participant as usize] = a.next_due_ns;
            }
        })?;
        Ok(())
    }

    /// Waits up to the acknowledgement timeout for every member of `set`; returns those missing.
    fn wait_for(&mut self, set: ParticipantSet, shutdown: &ShutdownFlag) -> Result<ParticipantSet, IpcError> {
        self.beat();
        let started = std::time::Instant::now();
        // Polls the samples (shared memory, no system call) while the participants are quick.
        let mut spin = SpinWait::new();
        while !self.acked.contains_all(set) && spin.again() {
            self.collect_acks()?;
        }
        while !self.acked.contains_all(set) {
            self.beat();
            let left = self.ack_timeout.saturating_sub(started.elapsed());
            if left.is_zero() || shutdown.is_set() {
                return Ok(set.minus(self.acked));
            }
            self.ack_wake.wait(left.min(LOCKSTEP_POLL), |_| {})?;
            self.collect_acks()?;
        }
        // The notifications of acknowledgements taken while polling stay pending on purpose:
        // while one is pending, iceoryx2 sends no further ones (a participant's `notify` makes no
        // system call), and draining them would cost one here per tick. They end the next
        // blocking wait at once, which then re-checks and waits again.
        Ok(ParticipantSet::EMPTY)
    }

    /// Stops waiting for `participants` (they were reported missing and are presumed dead).
    pub fn forget(&mut self, participants: ParticipantSet) {
        self.expected = self.expected.minus(participants);
    }

    fn publish(&mut self, stamp_ns: u64, late: bool) -> Result<(), IpcError> {
        let msg = SimClock { stamp_ns, tick: self.tick, step_ns: self.step_ns };
        if late {
            self.clock_late.publish(&msg)?;
            self.wake_late.notify(0)
        } else {
            self.clock.publish(&msg)?;
            self.wake.notify(0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn participant_sets_track_acknowledgements() {
        let expected = ParticipantSet::of(&[Participant::Planner, Participant::DriverShim]);
        let mut acked = ParticipantSet::EMPTY;
        assert!(acked.insert_code(Participant::Planner.code()));
        assert!(!acked.contains_all(expected));
        assert_eq!(expected.minus(acked).to_string(), "driver-shim");
        assert!(!acked.insert_code(42));
        assert!(acked.insert_code(Participant::DriverShim.code()));
        assert!(acked.contains_all(expected));
        assert_eq!(ParticipantSet::EMPTY.to_string(), "none");
    }

    #[test]
    fn wall_timer_returns_increasing_times_and_stops_on_shutdown() {
        let mut t = CycleTimer::wall(Duration::from_millis(2));
        let stop = ShutdownFlag::manual();
        let a = t.wait(&stop).unwrap().unwrap();
        let b = t.wait(&stop).unwrap().unwrap();
        assert!(b.now_ns > a.now_ns);
        stop.set();
        assert_eq!(t.wait(&stop).unwrap(), None);
    }
}
