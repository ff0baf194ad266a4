//! The flight recorder: the last seconds of the planner's inputs and outputs, kept per cycle in
//! memory reserved at start-up, and turned into a `.pgaplog` when something goes wrong so a field
//! incident can be replayed offline (`planner-service replay`).
//!
//! Recording is a copy of the messages the cycle drained into a preallocated ring slot: no
//! allocation, no lock. Writing the log happens elsewhere (the daemon hands the whole ring to a
//! writer thread and records into a second one meanwhile).

use interfaces::log::{LogError, LogHeader, LogWriter};
use interfaces::msg::{DriveState, LaserScan, Localization, NavGoal, Odometry, PlannerStatus, VelocityCommand};
use interfaces::topics::TopicId;

/// Scans kept per cycle (a 30 Hz lidar gives at most 2 per 20 Hz cycle).
pub const SCANS_PER_CYCLE: usize = 2;
/// Odometry messages kept per cycle.
pub const ODOM_PER_CYCLE: usize = 8;
/// Goal messages kept per cycle.
pub const GOALS_PER_CYCLE: usize = 4;

interfaces::config_section! {
    /// `[flight_recorder]`
    #[derive(Debug, Clone, PartialEq)]
    pub struct FlightRecorderConfig {
        /// Keep the last `seconds` of inputs and outputs and write them on an incident.
        pub enabled: bool = true, any;
        /// How much to keep [s].
        pub seconds: f64 = 10.0, left_open(0.0, 120.0);
        /// Where incident logs go. Unset: `$STATE_DIRECTORY/incidents` under systemd (the unit's
        /// `StateDirectory=pgap`), else `$XDG_STATE_HOME/pgap/incidents`, else
        /// `~/.local/state/pgap/incidents`.
        pub directory: Option<std::path::PathBuf> = None, any;
        /// An incident is also a stop from at least this forward speed to zero within one cycle
        /// while navigating (the planner had to brake: blocked, or the arc guard) [m/s].
        pub sudden_stop_speed: f64 = 0.15, left_open(0.0, 10.0);
        /// Two logs of the same kind of incident (a goal aborted, a sudden stop) are written at
        /// least this far apart [s]; the incidents in between are counted in the planner's
        /// periodic log line, not written. A robot braking among clutter stops suddenly every
        /// few seconds, each log holding the last `seconds`. A SIGUSR1 always writes. 0: every
        /// incident writes.
        pub min_interval: f64 = 60.0, closed(0.0, 86400.0);
        /// Incident logs kept in `directory` at most [MiB]: after writing one, the recorder
        /// deletes the oldest until the rest fit (the one just written is always kept).
        pub keep_mib: f64 = 256.0, left_open(0.0, 1.0e6);
    }
}

/// The kinds of incident [`IncidentGate`] spaces apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IncidentKind {
    /// A goal ended aborted.
    Aborted,
    /// A sudden stop from speed while navigating.
    SuddenStop,
}

/// Which incidents get a log: at most one per kind within `min_interval`, counting the rest.
#[derive(Debug, Clone)]
pub struct IncidentGate {
    min_interval_ns: u64,
    /// When the last log of each kind was written [ns, the cycle clock].
    last_ns: [Option<u64>; 2],
    /// Incidents not written: within the interval, or while both rings were with the writer.
    pub not_written: u64,
}

impl IncidentGate {
    /// A gate writing one log per kind per `min_interval` \[s\].
    pub fn new(min_interval: f64) -> Self {
        Self { min_interval_ns: (min_interval * 1e9) as u64, last_ns: [None; 2], not_written: 0 }
    }

    /// Whether an incident of `kind` at `now_ns` gets a log: the last one written of its kind is
    /// at least `min_interval` old. One that does not is counted.
    pub fn admit(&mut self, kind: IncidentKind, now_ns: u64) -> bool {
        let due = self.last_ns[kind as usize].is_none_or(|t| now_ns.saturating_sub(t) >= self.min_interval_ns);
        if !due {
            self.not_written += 1;
        }
        due
    }

    /// An admitted incident's log was handed to the writer: the interval starts again.
    pub fn written(&mut self, kind: IncidentKind, now_ns: u64) {
        self.last_ns[kind as usize] = Some(now_ns);
    }

    /// An incident could not be handed to the writer (no ring free).
    pub fn lost(&mut self) {
        self.not_written += 1;
    }
}

/// Deletes the oldest incident logs (`incident-<unix ns>-<reason>.pgaplog`) in `dir` until the
/// rest hold at most `keep_bytes`, never `newest`; other files are left alone. Returns how many
/// it deleted.
pub fn prune_incident_logs(dir: &std::path::Path, keep_bytes: u64, newest: &std::path::Path) -> std::io::Result<usize> {
    let mut logs = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(stamp) = name.strip_prefix("incident-").filter(|_| name.ends_with(".pgaplog")) else { continue };
        let created: u64 = stamp.split('-').next().and_then(|t| t.parse().ok()).unwrap_or(0);
        let meta = entry.metadata()?;
        if meta.is_file() {
            logs.push((created, entry.path(), meta.len()));
        }
    }
    logs.sort();
    let mut total: u64 = logs.iter().map(|l| l.2).sum();
    let mut deleted = 0;
    for (_, path, len) in logs {
        if total <= keep_bytes {
            break;
        }
        if path == newest {
            continue;
        }
        std::fs::remove_file(&path)?;
        total -= len;
        deleted += 1;
    }
    Ok(deleted)
}

impl FlightRecorderConfig {
    /// The directory incident logs go to.
    pub fn resolved_directory(&self) -> std::path::PathBuf {
        if let Some(d) = &self.directory {
            return d.clone();
        }
        let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(std::path::PathBuf::from);
        if let Some(d) = env("STATE_DIRECTORY") {
            return d.join("incidents");
        }
        if let Some(d) = env("XDG_STATE_HOME") {
            return d.join("pgap").join("incidents");
        }
        env("HOME").unwrap_or_else(|| ".".into()).join(".local/state/pgap/incidents")
    }
}

/// One planning cycle's inputs and outputs.
#[derive(Debug, Clone)]
pub struct CycleRecord {
    /// Cycle time \[ns\].
    pub now_ns: u64,
    scans: [LaserScan; SCANS_PER_CYCLE],
    n_scans: usize,
    odometry: [Odometry; ODOM_PER_CYCLE],
    n_odometry: usize,
    goals: [NavGoal; GOALS_PER_CYCLE],
    n_goals: usize,
    /// The newest driver-shim state of the cycle (what decides a motor fault).
    drive: Option<DriveState>,
    /// The localisation of the cycle (the daemon hands on only the newest).
    localization: Option<Localization>,
    /// Inputs that did not fit.
    pub dropped: u32,
    command: VelocityCommand,
    status: PlannerStatus,
}

impl CycleRecord {
    fn empty() -> Self {
        Self {
            now_ns: 0,
            scans: [LaserScan::EMPTY; SCANS_PER_CYCLE],
            n_scans: 0,
            odometry: [Odometry::default(); ODOM_PER_CYCLE],
            n_odometry: 0,
            goals: [NavGoal::default(); GOALS_PER_CYCLE],
            n_goals: 0,
            drive: None,
            localization: None,
            dropped: 0,
            command: VelocityCommand::default(),
            status: PlannerStatus::default(),
        }
    }

    /// Keeps a scan the cycle received (the newest ones if more arrive).
    pub fn scan(&mut self, s: &LaserScan) {
        if self.n_scans < SCANS_PER_CYCLE {
            self.scans[self.n_scans] = *s;
            self.n_scans += 1;
        } else {
            self.scans.rotate_left(1);
            self.scans[SCANS_PER_CYCLE - 1] = *s;
            self.dropped += 1;
        }
    }

    /// Keeps an odometry message.
    pub fn odometry(&mut self, o: &Odometry) {
        if self.n_odometry < ODOM_PER_CYCLE {
            self.odometry[self.n_odometry] = *o;
            self.n_odometry += 1;
        } else {
            self.dropped += 1;
        }
    }

    /// Keeps a driver-shim state (the newest of the cycle).
    pub fn drive_state(&mut self, d: &DriveState) {
        self.drive = Some(*d);
    }

    /// Keeps a localisation message (the newest of the cycle).
    pub fn localization(&mut self, l: &Localization) {
        self.localization = Some(*l);
    }

    /// Keeps a goal message.
    pub fn goal(&mut self, g: &NavGoal) {
        if self.n_goals < GOALS_PER_CYCLE {
            self.goals[self.n_goals] = *g;
            self.n_goals += 1;
        } else {
            self.dropped += 1;
        }
    }

    /// The cycle's outputs.
    pub fn outputs(&mut self, command: &VelocityCommand, status: &PlannerStatus) {
        self.command = *command;
        self.status = *status;
    }
}

/// A ring of cycle records.
#[derive(Debug)]
pub struct FlightRecorder {
    slots: Vec<CycleRecord>,
    next: usize,
    len: usize,
}

impl FlightRecorder {
    /// A recorder of `cycles` cycles (allocated here, once).
    pub fn new(cycles: usize) -> Self {
        Self { slots: (0..cycles.max(1)).map(|_| CycleRecord::empty()).collect(), next: 0, len: 0 }
    }

    /// Starts the record of the cycle at `now_ns`, overwriting the oldest. Allocation-free.
    pub fn begin(&mut self, now_ns: u64) -> &mut CycleRecord {
        let i = self.next;
        self.next = (self.next + 1) % self.slots.len();
        self.len = (self.len + 1).min(self.slots.len());
        let r = &mut self.slots[i];
        r.now_ns = now_ns;
        r.n_scans = 0;
        r.n_odometry = 0;
        r.n_goals = 0;
        r.drive = None;
        r.dropped = 0;
        r
    }

    /// The record of the current cycle (the last begun), to add its outputs.
    pub fn records_mut_last(&mut self) -> Option<&mut CycleRecord> {
        if self.len == 0 {
            return None;
        }
        let n = self.slots.len();
        Some(&mut self.slots[(self.next + n - 1) % n])
    }

    /// Forgets everything recorded.
    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
    }

    /// Cycles held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if nothing is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The records, oldest first.
    pub fn records(&self) -> impl Iterator<Item = &CycleRecord> {
        let n = self.slots.len();
        let first = (self.next + n - self.len) % n;
        (0..self.len).map(move |k| &self.slots[(first + k) % n])
    }

    /// Writes the records as a log: per cycle its goals, scans, odometry, drive state and localisation (stamped with the
    /// cycle time, in the order the daemon drains them), then its status and command. The
    /// active goal, if the first record has none, is written first so a replay has it.
    pub fn write_log<W: std::io::Write>(
        &self,
        out: W,
        header: &LogHeader,
        active_goal: Option<NavGoal>,
    ) -> Result<W, LogError> {
        let mut log = LogWriter::new(out, header)?;
        if let (Some(g), Some(first)) = (active_goal, self.records().next()) {
            log.write(TopicId::Goal, first.now_ns, &NavGoal { stamp_ns: first.now_ns, ..g })?;
        }
        for r in self.records() {
            for g in &r.goals[..r.n_goals] {
                log.write(TopicId::Goal, r.now_ns, g)?;
            }
            for s in &r.scans[..r.n_scans] {
                log.write(TopicId::Scan, r.now_ns, s)?;
            }
            for o in &r.odometry[..r.n_odometry] {
                log.write(TopicId::Odom, r.now_ns, o)?;
            }
            if let Some(d) = &r.drive {
                log.write(TopicId::DriveState, r.now_ns, d)?;
            }
            if let Some(l) = &r.localization {
                log.write(TopicId::Localization, r.now_ns, l)?;
            }
            log.write(TopicId::PlannerStatus, r.now_ns, &r.status)?;
            log.write(TopicId::CmdVel, r.now_ns, &r.command)?;
        }
        log.into_inner()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::log::{LogMessage, LogReader};

    #[test]
    fn out_of_range_recorder_settings_name_the_field() {
        let c = FlightRecorderConfig {
            seconds: 0.0,
            sudden_stop_speed: 10.5,
            min_interval: -1.0,
            keep_mib: 0.0,
            ..Default::default()
        };
        let text: Vec<String> =
            interfaces::params::range_errors(&c, "flight_recorder").iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "flight_recorder.seconds = 0 is out of range: must be within (0, 120]",
                "flight_recorder.sudden_stop_speed = 10.5 is out of range: must be within (0, 10]",
                "flight_recorder.min_interval = -1 is out of range: must be within [0, 86400]",
                "flight_recorder.keep_mib = 0 is out of range: must be within (0, 1000000]",
            ]
        );
        assert!(interfaces::params::range_errors(&FlightRecorderConfig::default(), "").is_empty());
    }

    #[test]
    fn one_log_per_kind_of_incident_within_the_interval() {
        let s = 1_000_000_000u64;
        let mut g = IncidentGate::new(60.0);
        let write = |g: &mut IncidentGate, kind, t: u64| {
            let admitted = g.admit(kind, t * s);
            if admitted {
                g.written(kind, t * s);
            }
            admitted
        };
        assert!(write(&mut g, IncidentKind::SuddenStop, 10));
        // Every few seconds among clutter: counted, not written, until the interval has passed
        // since the last one written.
        for t in [15, 40, 69] {
            assert!(!write(&mut g, IncidentKind::SuddenStop, t), "{t} s");
        }
        // Another kind has its own interval.
        assert!(write(&mut g, IncidentKind::Aborted, 20));
        assert!(write(&mut g, IncidentKind::SuddenStop, 70));
        // One admitted but not handed over (no ring free) does not start the interval again.
        assert!(g.admit(IncidentKind::Aborted, 90 * s));
        g.lost();
        assert!(write(&mut g, IncidentKind::Aborted, 91));
        assert_eq!(g.not_written, 4);
        let mut every = IncidentGate::new(0.0);
        assert!((0..5).all(|t| write(&mut every, IncidentKind::SuddenStop, t)));
    }

    #[test]
    fn the_oldest_incident_logs_go_beyond_the_budget_and_the_newest_stays() {
        let dir = std::env::temp_dir().join(format!("pgap-prune-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, len: usize| {
            let p = dir.join(name);
            std::fs::write(&p, vec![0u8; len]).unwrap();
            p
        };
        // Names sort by creation time as numbers (9 digits before 10), not as text.
        write("incident-900-sudden-stop.pgaplog", 400);
        write("incident-1000-aborted-blocked.pgaplog", 300);
        write("incident-1100-signal.pgaplog", 300);
        write("notes.txt", 5000);
        let newest = write("incident-1200-sudden-stop.pgaplog", 600);
        assert_eq!(prune_incident_logs(&dir, 1000, &newest).unwrap(), 2);
        let mut left: Vec<String> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        left.sort();
        assert_eq!(left, ["incident-1100-signal.pgaplog", "incident-1200-sudden-stop.pgaplog", "notes.txt"]);
        // A budget below the newest log alone deletes all the others, never that one.
        assert_eq!(prune_incident_logs(&dir, 10, &newest).unwrap(), 1);
        assert!(newest.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_ring_keeps_the_newest_cycles_in_order() {
        let mut f = FlightRecorder::new(3);
        for t in 1..=5u64 {
            let r = f.begin(t);
            r.odometry(&Odometry { stamp_ns: t, ..Default::default() });
            r.outputs(
                &VelocityCommand { stamp_ns: t, v_x: t as f64, ..Default::default() },
                &PlannerStatus { stamp_ns: t, ..Default::default() },
            );
        }
        let times: Vec<u64> = f.records().map(|r| r.now_ns).collect();
        assert_eq!(times, vec![3, 4, 5]);
    }

    #[test]
    fn the_log_holds_every_recorded_cycle_and_the_active_goal() {
        let mut f = FlightRecorder::new(10);
        for t in 1..=4u64 {
            let r = f.begin(t * 50);
            let mut s =
                LaserScan { stamp_ns: t * 50, beam_count: 2, angle_increment: 0.1, range_max: 5.0, ..LaserScan::EMPTY };
            s.ranges[0] = 1.5;
            r.scan(&s);
            r.outputs(
                &VelocityCommand { stamp_ns: t * 50, ..Default::default() },
                &PlannerStatus { stamp_ns: t * 50, ..Default::default() },
            );
        }
        let goal = NavGoal { goal_id: 9, x: 1.0, y: 2.0, ..Default::default() };
        let bytes = f.write_log(Vec::new(), &LogHeader::new("test", "d"), Some(goal)).unwrap();
        let frames: Vec<_> = LogReader::new(&bytes[..]).unwrap().map(|x| x.unwrap()).collect();
        assert!(matches!(frames[0].message, LogMessage::Goal(g) if g.goal_id == 9));
        assert_eq!(frames.iter().filter(|f| matches!(f.message, LogMessage::PlannerStatus(_))).count(), 4);
        assert_eq!(frames.iter().filter(|f| matches!(f.message, LogMessage::Scan(_))).count(), 4);
    }

    #[test]
    fn overflowing_inputs_are_counted() {
        let mut f = FlightRecorder::new(1);
        let r = f.begin(1);
        for _ in 0..(ODOM_PER_CYCLE + 3) {
            r.odometry(&Odometry::default());
        }
        assert_eq!(r.dropped, 3);
    }
}
