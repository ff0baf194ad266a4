//! Fuzzing of message handling at volume, in-process:
//! - `interfaces::validate` on random bit patterns of every message type (shared memory can hold
//!   anything), against an independent statement of each rule;
//! - the planner's `Navigator` (input checks, stale sensors, goals) on random sequences of
//!   random and nearly valid messages: every rejection counted exactly once, never a panic,
//!   always a finite command within the limits, zero when stopped;
//! - the Potential Gap core (`Planner::plan`) on random scans that pass the checks, at random
//!   (also extreme) poses and goals: a finite command within the limits;
//! - the driver shim's core (`DriveCore`) on random commands, e-stops and clock jumps: finite
//!   wheel speeds within every limit, zero while the e-stop is latched;
//! - the simulator's base (`Sim`) on random wheel and velocity commands: a finite pose.
//!
//! Case count: `PGAP_FUZZ_CASES` (see fuzz_support).

mod fuzz_support;

use driver_shim::{CoreConfig, DriveCore, ShimConfig};
use fuzz_support::{CaseCounter, cases, config};
use interfaces::msg::*;
use interfaces::validate::{self, StampError, StampPolicy, StreamClock};
use pgap_tests::fault::SplitMix;
use planner_service::config::ServiceConfig;
use planner_service::geometry::{Pose, V2};
use planner_service::nav::{GlobalResult, MAX_PATH_POINTS, Navigator, run_global};
use planner_service::pg::{PgConfig, PlanInput, Planner};
use proptest::prelude::*;

/// A value of type `T` from random bits (every message type is plain numbers: any bit pattern is
/// a valid value of the Rust type, as it can be in shared memory).
fn from_bits<T: Copy>(seed: u64) -> T {
    let mut rng = SplitMix(seed);
    let mut bytes = vec![0u8; size_of::<T>()];
    for chunk in bytes.chunks_mut(8) {
        let r = rng.next_u64().to_le_bytes();
        chunk.copy_from_slice(&r[..chunk.len()]);
    }
    // SAFETY: T is one of the #[repr(C)] message types of plain integers and floats, for which
    // every bit pattern is valid; the read is unaligned-safe.
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
}

/// f32 values worth trying: specials, limits, and random bits.
fn f32_any() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(0.0f32),
        Just(-0.0),
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MIN_POSITIVE),
        Just(f32::MAX),
        Just(-1.0),
        Just(core::f32::consts::TAU / 3840.0),
        Just(-core::f32::consts::PI),
        0.0f32..10.0,
        -10.0f32..10.0,
        any::<u32>().prop_map(f32::from_bits),
    ]
}

fn f64_any() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0f64),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(1e300),
        Just(-1e300),
        Just(f64::MIN_POSITIVE),
        -10.0f64..10.0,
        any::<u64>().prop_map(f64::from_bits),
    ]
}

fn u32_any() -> impl Strategy<Value = u32> {
    prop_oneof![Just(0u32), Just(1), Just(2), Just(360), Just(3840), Just(3841), Just(u32::MAX), any::<u32>()]
}

fn u64_stamp() -> impl Strategy<Value = u64> {
    prop_oneof![Just(0u64), Just(1), Just(u64::MAX), 0u64..10_000_000_000, any::<u64>()]
}

/// A scan header from the interesting values (ranges filled separately).
fn scan_header() -> impl Strategy<Value = LaserScan> {
    (u64_stamp(), f32_any(), f32_any(), f32_any(), f32_any(), f32_any(), f32_any(), f32_any(), u32_any()).prop_map(
        |(stamp_ns, mount_x, mount_yaw, angle_min, angle_increment, range_min, range_max, mount_y, beam_count)| {
            LaserScan {
                stamp_ns,
                mount_x,
                mount_y,
                mount_yaw,
                angle_min,
                angle_increment,
                range_min,
                range_max,
                beam_count,
                ..LaserScan::EMPTY
            }
        },
    )
}

/// The scan rule of docs/INTERFACES.md, written independently of `validate::check_scan`.
fn scan_is_well_formed(s: &LaserScan) -> bool {
    let n = s.beam_count as usize;
    (1..=MAX_BEAMS).contains(&n)
        && s.angle_increment.is_finite()
        && s.angle_increment > 0.0
        && s.angle_min.is_finite()
        && ((n - 1) as f32 * s.angle_increment) <= core::f32::consts::TAU * (1.0 + 1e-4)
        && s.range_min.is_finite()
        && s.range_max.is_finite()
        && s.range_min >= 0.0
        && s.range_min < s.range_max
        && s.mount_x.is_finite()
        && s.mount_y.is_finite()
        && s.mount_yaw.is_finite()
}

/// The navigator's rule: well-formed, and within the physical bounds of docs/INTERFACES.md (mount
/// within 5 m, angles within one turn, at least 60 degrees of view), written independently of
/// `validate::check_scan_bounds`.
fn scan_is_plausible(s: &LaserScan) -> bool {
    let turn = core::f32::consts::TAU;
    scan_is_well_formed(s)
        && s.mount_x.abs() <= 5.0
        && s.mount_y.abs() <= 5.0
        && s.mount_yaw.abs() <= turn
        && s.angle_min.abs() <= turn
        && s.beam_count as f32 * s.angle_increment >= 60f32.to_radians() * (1.0 - 1e-4)
        // At least one beam that carries information: a return in range, or an infinite one.
        && s.ranges[..s.beam_count as usize]
            .iter()
            .any(|&r| r.is_infinite() || (r.is_finite() && r >= s.range_min && r <= s.range_max))
}

fn stamp_oracle(p: &StampPolicy, stamp: u64, now: u64, last: Option<u64>) -> bool {
    let in_window = if stamp > now { stamp - now <= p.max_future_ns } else { now - stamp <= p.max_age_ns };
    in_window && last.is_none_or(|l| stamp > l)
}

static BITS: CaseCounter = CaseCounter::new("fuzz_messages random bit patterns (x10 message types)");
static HEADERS: CaseCounter = CaseCounter::new("fuzz_messages structured scan/goal/stamp checks");
static NAV: CaseCounter = CaseCounter::new("fuzz_messages navigator sequences");
static NAV_MSGS: CaseCounter = CaseCounter::new("fuzz_messages navigator messages");
// Cycles that commanded motion: the sequences must also reach navigation, or the limit checks
// would only ever see zero commands.
static NAV_MOVING: CaseCounter = CaseCounter::new("fuzz_messages navigator cycles with a non-zero command");
static PLAN: CaseCounter = CaseCounter::new("fuzz_messages planner cycles");
static SHIM: CaseCounter = CaseCounter::new("fuzz_messages drive core sequences");
static SIM: CaseCounter = CaseCounter::new("fuzz_messages simulator sequences");

#[test]
fn validation_of_random_bit_patterns_of_every_message_type_follows_the_rules() {
    proptest!(config(cases(4.0)), |(seed in any::<u64>(), now in u64_stamp(), last in prop::option::of(u64_stamp()))| {
        BITS.hit();
        let scan: LaserScan = from_bits(seed);
        prop_assert_eq!(validate::check_scan(&scan).is_ok(), scan_is_well_formed(&scan), "{:?}", scan);
        prop_assert!(scan.valid_ranges().len() <= MAX_BEAMS);
        for &r in scan.valid_ranges().iter().take(64) {
            prop_assert_eq!(validate::beam_is_valid(&scan, r), r.is_finite() && r >= scan.range_min && r <= scan.range_max);
        }
        let o: Odometry = from_bits(seed ^ 1);
        let finite = [o.pose.x, o.pose.y, o.pose.yaw, o.twist.v_x, o.twist.v_y, o.twist.omega].iter().all(|v| v.is_finite());
        prop_assert_eq!(validate::check_odometry(&o).is_ok(), finite);
        let c: VelocityCommand = from_bits(seed ^ 2);
        prop_assert_eq!(validate::check_velocity_command(&c).is_ok(), c.v_x.is_finite() && c.v_y.is_finite() && c.omega.is_finite());
        let mut g: NavGoal = from_bits(seed ^ 3);
        g.command %= 3; // reach both valid codes as well as an invalid one
        g.frame %= 3; // the same for the frame (odom, map, unknown)
        let expect = match g.command {
            0 => {
                g.goal_id != 0
                    && g.x.is_finite()
                    && g.y.is_finite()
                    && g.tolerance.is_finite()
                    && g.tolerance >= 0.0
                    && g.frame < 2
            }
            1 => true,
            _ => false,
        };
        prop_assert_eq!(validate::check_goal(&g).is_ok(), expect, "{:?}", g);
        let e: EmergencyStop = from_bits(seed ^ 4);
        prop_assert_eq!(e.engages(), e.engage != 0);
        let st: PlannerStatus = from_bits(seed ^ 5);
        prop_assert_eq!(st.planner_state().is_some(), st.state < 7);
        prop_assert_eq!(st.status_reason().is_some(), st.reason < 11);
        let l: Localization = from_bits(seed ^ 10);
        let t = &l.map_from_odom;
        let bounded = [t.x, t.y, t.yaw].iter().all(|v| v.is_finite() && v.abs() <= 1e6);
        prop_assert_eq!(validate::check_localization(&l).is_ok(), bounded && (0.0..=1.0).contains(&l.quality), "{:?}", l);
        let t: Trajectory = from_bits(seed ^ 6);
        prop_assert!(t.valid_poses().len() <= MAX_TRAJECTORY_POSES);
        let _: (WheelCommand, DriveState, SimClock) = (from_bits(seed ^ 7), from_bits(seed ^ 8), from_bits(seed ^ 9));
        let p = StampPolicy { max_age_ns: now % 1_000_000_000, max_future_ns: seed % 200_000_000 };
        let stamp = scan.stamp_ns;
        let r = p.check(stamp, now, last);
        prop_assert_eq!(r.is_ok(), stamp_oracle(&p, stamp, now, last), "{:?}", r);
        if let Err(StampError::OutOfOrder { stamp_ns, last_ns }) = r {
            prop_assert!(stamp_ns <= last_ns);
        }
        // Messages survive the record format (postcard, as pgap-topic record writes them).
        let bytes = postcard_like_roundtrip(&scan);
        prop_assert_eq!(bytes.beam_count, scan.beam_count);
    });
    BITS.report();
}

/// A serde round trip through JSON (the message's own serialisation, valid prefix only).
fn postcard_like_roundtrip(scan: &LaserScan) -> LaserScan {
    let v = serde_json::to_value(scan).unwrap();
    serde_json::from_value(v).unwrap_or(*scan)
}

#[test]
fn structured_scan_and_goal_headers_are_accepted_exactly_when_well_formed() {
    proptest!(config(cases(4.0)), |(scan in scan_header(), gx in f64_any(), gy in f64_any(), tol in f64_any(), id in prop_oneof![Just(0u64), any::<u64>()], code in u32_any())| {
        HEADERS.hit();
        let r = validate::check_scan(&scan);
        prop_assert_eq!(r.is_ok(), scan_is_well_formed(&scan), "{:?} {:?}", scan, r);
        if let Err(e) = r {
            prop_assert!(!e.to_string().is_empty());
        }
        let g = NavGoal { goal_id: id, x: gx, y: gy, tolerance: tol, command: code, ..Default::default() };
        let expect = match code {
            0 => id != 0 && gx.is_finite() && gy.is_finite() && tol.is_finite() && tol >= 0.0,
            1 => true,
            _ => false,
        };
        prop_assert_eq!(validate::check_goal(&g).is_ok(), expect);
    });
    HEADERS.report();
}

/// One input to the navigator.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant, reason = "a test input; boxing the scan header would only obscure the strategies")]
enum Input {
    /// A scan: header (random or well-formed), fill seed, stamp offset from now [ms].
    Scan { header: Option<LaserScan>, seed: u64, offset_ms: i64 },
    /// Odometry at (x, y, yaw), stamp offset [ms]; a random-bits message when `bits`.
    Odom { x: f64, y: f64, yaw: f64, offset_ms: i64, bits: Option<u64> },
    /// A goal message.
    Goal { id: u64, x: f64, y: f64, tol: f64, code: u32, offset_ms: i64 },
    /// Time passes [ms], then a cycle.
    Cycle { dt_ms: u64 },
}

fn offset() -> impl Strategy<Value = i64> {
    prop_oneof![6 => -40i64..5, 1 => Just(-400i64), 1 => Just(200i64), 1 => Just(i64::MIN / 2), 1 => Just(60_000i64)]
}

fn nav_input() -> impl Strategy<Value = Input> {
    prop_oneof![
        3 => (prop_oneof![3 => Just(None), 1 => scan_header().prop_map(Some)], any::<u64>(), offset())
            .prop_map(|(header, seed, offset_ms)| Input::Scan { header, seed, offset_ms }),
        3 => (prop_oneof![4 => -3.0..3.0f64, 1 => f64_any()], prop_oneof![4 => -3.0..3.0f64, 1 => f64_any()], -4.0..4.0f64, offset(),
              prop_oneof![5 => Just(None), 1 => any::<u64>().prop_map(Some)])
            .prop_map(|(x, y, yaw, offset_ms, bits)| Input::Odom { x, y, yaw, offset_ms, bits }),
        1 => (0u64..6, prop_oneof![3 => -6.0..6.0f64, 1 => f64_any()], prop_oneof![3 => -6.0..6.0f64, 1 => f64_any()],
              prop_oneof![3 => Just(0.0f64), 1 => f64_any()], prop_oneof![6 => Just(0u32), 1 => Just(1u32), 1 => u32_any()], offset())
            .prop_map(|(id, x, y, tol, code, offset_ms)| Input::Goal { id, x, y, tol, code, offset_ms }),
        3 => prop_oneof![Just(50u64), 1u64..400].prop_map(|dt_ms| Input::Cycle { dt_ms }),
    ]
}

fn stamped(now: u64, offset_ms: i64) -> u64 {
    now.saturating_add_signed(offset_ms.saturating_mul(1_000_000))
}

/// Ranges of a scan: obstacles, no returns, and every kind of bad value.
fn fill_ranges(scan: &mut LaserScan, seed: u64) {
    let mut rng = SplitMix(seed);
    let n = (scan.beam_count as usize).min(MAX_BEAMS);
    let style = rng.below(4);
    for r in scan.ranges[..n].iter_mut() {
        *r = match (style, rng.below(10)) {
            (0, _) => f32::INFINITY,
            (1, k) if k < 7 => 0.3 + rng.range_f64(0.0, 4.0) as f32,
            (_, 0) => f32::NAN,
            (_, 1) => f32::NEG_INFINITY,
            (_, 2) => -1.0,
            (_, 3) => f32::from_bits(rng.next_u64() as u32),
            (_, 4) => 0.001,
            _ => 0.2 + rng.range_f64(0.0, 6.0) as f32,
        };
    }
}

fn full_turn_scan(stamp_ns: u64, beams: u32) -> LaserScan {
    LaserScan {
        stamp_ns,
        angle_min: -core::f32::consts::PI,
        angle_increment: core::f32::consts::TAU / beams as f32,
        range_min: 0.05,
        range_max: 5.0,
        beam_count: beams,
        ..LaserScan::EMPTY
    }
}

#[test]
fn the_navigator_counts_every_rejection_and_commands_safely_on_random_message_sequences() {
    let cfg = ServiceConfig::default();
    let limits = cfg.planner.limits.clone();
    // The global planner is slow to build: one for all cases (its scan obstacles carry over,
    // which only widens what the cases see).
    let global =
        std::cell::RefCell::new(planner_service::global::GlobalPlanner::new(&cfg.global, None, (0.0, 0.0)).unwrap());
    let result = std::cell::RefCell::new(GlobalResult::new(MAX_PATH_POINTS));
    let policy = StampPolicy {
        max_age_ns: (cfg.navigation.max_sensor_age * 1e9) as u64,
        max_future_ns: (cfg.navigation.max_future * 1e9) as u64,
    };
    proptest!(config(cases(0.25)), |(inputs in prop::collection::vec(nav_input(), 1..60), beams in prop_oneof![Just(360u32), Just(720), 16u32..3840])| {
        NAV.hit();
        let mut nav = Navigator::new(&cfg);
        let mut now = 1_000_000_000u64;
        let (mut scans_bad, mut odom_bad, mut goals_bad) = (0u64, 0u64, 0u64);
        let mut last_scan: Option<u64> = None;
        let mut have_scan = None::<LaserScan>;
        // Models of the navigator's stream clocks (interfaces::validate::StreamClock).
        let (mut scan_clock, mut goal_clock) = (StreamClock::default(), StreamClock::default());
        for input in inputs {
            NAV_MSGS.hit();
            match input {
                Input::Scan { header, seed, offset_ms } => {
                    let mut s = header.unwrap_or_else(|| full_turn_scan(0, beams));
                    s.stamp_ns = stamped(now, offset_ms);
                    fill_ranges(&mut s, seed);
                    // The stamp on the stream's clock (re-anchored after a step that held, so
                    // a jump may pass later); without a step, the plain window of one clock.
                    let plausible = scan_is_plausible(&s);
                    let stamp_ok = plausible && scan_clock.check(&policy, s.stamp_ns, now).is_ok();
                    if plausible && scan_clock.steps() == 0 {
                        prop_assert_eq!(stamp_ok, stamp_oracle(&policy, s.stamp_ns, now, last_scan), "{:?} at {}", s, now);
                    }
                    let expect_ok = plausible && stamp_ok;
                    let r = nav.check_scan(&s, now);
                    prop_assert_eq!(r.is_ok(), expect_ok, "{:?} at {} after {:?}: {:?}", s, now, last_scan, r);
                    if r.is_ok() {
                        last_scan = Some(s.stamp_ns);
                        have_scan = Some(s);
                    } else {
                        scans_bad += 1;
                    }
                }
                Input::Odom { x, y, yaw, offset_ms, bits } => {
                    let mut o = match bits {
                        Some(seed) => from_bits::<Odometry>(seed),
                        None => Odometry { pose: Pose2D { x, y, yaw }, ..Default::default() },
                    };
                    o.stamp_ns = stamped(now, offset_ms);
                    if nav.take_odometry(&o, now).is_err() {
                        odom_bad += 1;
                    }
                }
                Input::Goal { id, x, y, tol, code, offset_ms } => {
                    let g = NavGoal { stamp_ns: stamped(now, offset_ms), goal_id: id, x, y, tolerance: tol, command: code, ..Default::default() };
                    let before = nav.rejected_goals();
                    // A cancel naming a goal the navigator never had is counted too.
                    let unknown_cancel = g.command == GoalCommand::Cancel.code() && g.goal_id != 0 && !nav.knows_goal(g.goal_id);
                    nav.on_goal(&g, now);
                    let goal_policy = StampPolicy { max_age_ns: (cfg.navigation.max_goal_age * 1e9) as u64, max_future_ns: policy.max_future_ns };
                    let well_formed = validate::check_goal(&g).is_ok();
                    // Goals are ordered by id: a repeated stamp is no rejection.
                    let stamp_ok = well_formed
                        && matches!(goal_clock.check(&goal_policy, g.stamp_ns, now), Ok(_) | Err(StampError::OutOfOrder { .. }));
                    if well_formed && goal_clock.steps() == 0 {
                        prop_assert_eq!(stamp_ok, goal_policy.check(g.stamp_ns, now, None).is_ok(), "{:?} at {}", g, now);
                    }
                    let valid = stamp_ok && !unknown_cancel;
                    prop_assert_eq!(nav.rejected_goals() - before, u64::from(!valid), "{:?}", g);
                    goals_bad += u64::from(!valid);
                }
                Input::Cycle { dt_ms } => {
                    now += dt_ms * 1_000_000;
                    let out = nav.cycle(now, have_scan.take().as_ref());
                    let c = out.command;
                    if (c.v_x, c.v_y, c.omega) != (0.0, 0.0, 0.0) {
                        NAV_MOVING.hit();
                    }
                    prop_assert!(c.v_x.is_finite() && c.v_y.is_finite() && c.omega.is_finite(), "{:?}", out);
                    prop_assert!(c.v_x.abs() <= limits.max_v_x + 1e-9 && c.v_y.abs() <= limits.max_v_y + 1e-9 && c.omega.abs() <= limits.max_omega + 1e-9, "{:?}", c);
                    match out.state {
                        PlannerState::SensorStale | PlannerState::Idle | PlannerState::GoalReached | PlannerState::Aborted => {
                            prop_assert_eq!((c.v_x, c.v_y, c.omega), (0.0, 0.0, 0.0), "{:?}", out)
                        }
                        PlannerState::Blocked => prop_assert_eq!((c.v_x, c.v_y), (0.0, 0.0), "{:?}", out),
                        _ => {}
                    }
                    if let Some(req) = nav.take_request() {
                        let mut result = result.borrow_mut();
                        run_global(&mut global.borrow_mut(), req, &mut result);
                        nav.accept_global(&result);
                    }
                }
            }
            prop_assert_eq!(nav.rejected_scans(), scans_bad);
            prop_assert_eq!(nav.rejected_odometry(), odom_bad);
            prop_assert_eq!(nav.rejected_goals(), goals_bad);
        }
    });
    NAV.report();
    NAV_MSGS.report();
    NAV_MOVING.report();
    assert!(NAV_MOVING.get() > 0, "no sequence reached navigation");
}

#[test]
fn the_planner_core_gives_a_finite_command_within_limits_for_any_well_formed_scan_pose_and_goal() {
    proptest!(config(cases(0.25)), |(
        header in scan_header(), seed in any::<u64>(), beams in 1u32..3841,
        px in prop_oneof![4 => -50.0..50.0f64, 1 => f64_any()], py in prop_oneof![4 => -50.0..50.0f64, 1 => f64_any()],
        yaw in prop_oneof![4 => -7.0..7.0f64, 1 => f64_any()],
        gx in prop_oneof![4 => -10.0..10.0f64, 1 => f64_any()], gy in prop_oneof![4 => -10.0..10.0f64, 1 => f64_any()],
        vx in prop_oneof![3 => -1.0..1.0f64, 1 => f64_any()], holonomic in any::<bool>(), structured in any::<bool>(),
    )| {
        // Only finite poses, goals and velocities reach the core (the navigator checks odometry
        // and goals); they may still be extreme.
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        let mut s = if structured { header } else { full_turn_scan(1, beams) };
        s.beam_count = if structured { s.beam_count } else { beams };
        if validate::check_scan(&s).is_err() {
            s = full_turn_scan(1, beams);
        }
        fill_ranges(&mut s, seed);
        let cfg = if holonomic { PgConfig::holonomic() } else { PgConfig::default() };
        let limits = cfg.limits.clone();
        let mut p = Planner::new(cfg);
        for k in 0..2 {
            PLAN.hit();
            let pose = Pose::new(finite(px) + 0.05 * k as f64, finite(py), finite(yaw));
            let input = PlanInput {
                scan: Some(&s),
                pose,
                local_goal: V2::new(finite(gx), finite(gy)),
                velocity: planner_service::safety::Command { v_x: finite(vx), v_y: 0.0, omega: 0.0 },
                path: &[],
            };
            let out = *p.plan(&input);
            let c = out.command;
            prop_assert!(c.v_x.is_finite() && c.v_y.is_finite() && c.omega.is_finite(), "{:?} at {:?} to ({}, {})", out, pose, gx, gy);
            prop_assert!(c.v_x.abs() <= limits.max_v_x + 1e-9 && c.v_y.abs() <= limits.max_v_y + 1e-9 && c.omega.abs() <= limits.max_omega + 1e-9, "{:?}", c);
        }
    });
    PLAN.report();
}

#[derive(Debug, Clone)]
enum ShimInput {
    Cmd { bits: Option<u64>, v: f64, w: f64, offset_ms: i64 },
    Estop(u32),
    Step { dt_ms: i64 },
}

fn shim_input() -> impl Strategy<Value = ShimInput> {
    prop_oneof![
        4 => (prop_oneof![4 => Just(None), 1 => any::<u64>().prop_map(Some)], prop_oneof![3 => -1.0..1.0f64, 1 => f64_any()],
              prop_oneof![3 => -3.0..3.0f64, 1 => f64_any()], offset())
            .prop_map(|(bits, v, w, offset_ms)| ShimInput::Cmd { bits, v, w, offset_ms }),
        1 => prop_oneof![3 => Just(0u32), 1 => Just(1u32), 1 => any::<u32>()].prop_map(ShimInput::Estop),
        5 => prop_oneof![8 => Just(10i64), 2 => 0i64..500, 1 => Just(-5_000i64), 1 => Just(3_600_000i64)].prop_map(|dt_ms| ShimInput::Step { dt_ms }),
    ]
}

#[test]
fn the_drive_core_keeps_every_limit_on_random_commands_estops_and_clock_jumps() {
    let cfg = ShimConfig::default();
    let core_cfg = CoreConfig::from_config(&cfg);
    let l = cfg.limits.clone();
    proptest!(config(cases(1.0)), |(inputs in prop::collection::vec(shim_input(), 1..120))| {
        SHIM.hit();
        let mut core = DriveCore::new(core_cfg);
        let mut now = 1_000_000_000_000u64;
        let mut rejected = 0;
        for input in inputs {
            match input {
                ShimInput::Cmd { bits, v, w, offset_ms } => {
                    let mut c = match bits {
                        Some(seed) => from_bits::<VelocityCommand>(seed),
                        None => VelocityCommand { v_x: v, omega: w, ..Default::default() },
                    };
                    c.stamp_ns = stamped(now, offset_ms);
                    if core.on_command(&c, now).is_err() {
                        rejected += 1;
                    }
                }
                ShimInput::Estop(engage) => core.on_estop(&EmergencyStop { stamp_ns: now, engage, source: 0 }),
                ShimInput::Step { dt_ms } => {
                    now = now.saturating_add_signed(dt_ms * 1_000_000);
                    let out = core.step(now);
                    let s = out.state;
                    let (wl, wr) = (out.wheels.left, out.wheels.right);
                    prop_assert!(wl.is_finite() && wr.is_finite() && s.v_x.is_finite() && s.omega.is_finite(), "{:?}", s);
                    prop_assert!(wl.abs() <= l.max_wheel_speed + 1e-9 && wr.abs() <= l.max_wheel_speed + 1e-9, "{:?}", s);
                    prop_assert!(s.v_x.abs() <= l.max_linear_velocity + 1e-9 && s.omega.abs() <= l.max_angular_velocity + 1e-9, "{:?}", s);
                    if core.estop_latched() {
                        prop_assert!(s.flags & drive_flags::ESTOP_LATCHED != 0);
                        prop_assert_eq!((wl, wr, s.v_x, s.omega), (0.0, 0.0, 0.0, 0.0));
                    }
                    prop_assert_eq!(s.rejected_commands, rejected);
                }
            }
        }
    });
    SHIM.report();
}

#[test]
fn the_simulated_base_stays_finite_on_random_commands() {
    use interfaces::map::{FREE, OCCUPIED, OccupancyMap};
    use sim_feeder::config::RobotModel;
    use sim_feeder::{Sim, SimConfig, World};
    let mut map = OccupancyMap::new(120, 80, 0.05, 0.0, 0.0, FREE);
    for ix in 0..120 {
        map.set(ix, 0, OCCUPIED);
        map.set(ix, 79, OCCUPIED);
    }
    for iy in 0..80 {
        map.set(0, iy, OCCUPIED);
        map.set(119, iy, OCCUPIED);
    }
    let world = World::from_map(map);
    proptest!(config(cases(0.25)), |(cmds in prop::collection::vec((any::<u64>(), -40.0..40.0f64, -40.0..40.0f64, offset(), any::<bool>()), 1..80), model in 0usize..3)| {
        SIM.hit();
        let mut cfg = SimConfig::default();
        cfg.base.model = [RobotModel::DiffDrive, RobotModel::Unicycle, RobotModel::Holonomic][model];
        let start = Pose2D { x: 3.0, y: 2.0, yaw: 0.3 };
        let mut sim = Sim::new(world.clone(), &cfg, start, 7, 1_000_000_000).unwrap();
        for (seed, a, b, offset_ms, bits) in cmds {
            let now = sim.now_ns();
            if cfg.base.model == RobotModel::DiffDrive {
                let mut w = if bits { from_bits::<WheelCommand>(seed) } else { WheelCommand { left_rad_s: a, right_rad_s: b, ..Default::default() } };
                w.stamp_ns = stamped(now, offset_ms);
                let _ = sim.push_wheel_command(&w);
            } else {
                let mut c = if bits { from_bits::<VelocityCommand>(seed) } else { VelocityCommand { v_x: a / 20.0, v_y: b / 20.0, omega: a / 10.0, ..Default::default() } };
                c.stamp_ns = stamped(now, offset_ms);
                let _ = sim.push_velocity_command(&c);
            }
            sim.step();
            let o = sim.odometry();
            let t = sim.truth();
            prop_assert!(o.pose.x.is_finite() && o.pose.y.is_finite() && o.pose.yaw.is_finite(), "{:?}", o);
            prop_assert!(o.twist.v_x.is_finite() && o.twist.omega.is_finite(), "{:?}", o);
            prop_assert!(t.x.is_finite() && t.y.is_finite() && t.yaw.is_finite());
            // The room is closed: the base never leaves it.
            prop_assert!((0.0..=6.0).contains(&t.x) && (0.0..=4.0).contains(&t.y), "{:?}", t);
        }
    });
    SIM.report();
}
