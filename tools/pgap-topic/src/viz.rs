//! The one mapping from the project's messages to Foxglove channels, shared by the live server
//! (`pgap-topic foxglove`), the MCAP writer (`pgap-topic mcap`, `record --mcap`,
//! `sim-feeder run --mcap`) and `pgap-topic play`, so every view shows the same channels with the
//! same schemas.
//!
//! | channel | schema (encoding) | from |
//! |---|---|---|
//! | `/scan` | `foxglove.LaserScan` (protobuf), frame `lidar` | `pgap/scan` |
//! | `/tf` | `foxglove.FrameTransforms` (protobuf) | `pgap/odom` (map→odom, odom→base_link), `pgap/scan` (base_link→lidar) |
//! | `/planner/trajectory` | `foxglove.PosesInFrame` (protobuf), frame `odom` | `pgap/trajectory` |
//! | `/goal` | `foxglove.PoseInFrame` (protobuf), frame `map` | `pgap/goal` |
//! | `/planner/gaps` | `foxglove.SceneUpdate` (protobuf), frame `odom` | `pgap/gaps` |
//! | `/planner/global_path` | `foxglove.PosesInFrame` (protobuf), frame `odom` | `pgap/global_path` |
//! | `/map` | `foxglove.Grid` (protobuf), frame `map` | the known map file |
//! | `/pgap/<topic>` | the message type (JSON, JSON Schema) | every topic but the scan |
//!
//! Frames follow REP-105: `map → odom → base_link → lidar`. No localiser runs yet, so `map → odom`
//! is published as the identity.

use std::any::Any;
use std::collections::BTreeMap;
use std::sync::Arc;

use foxglove::schemas::{
    Color, FrameTransform, FrameTransforms, Grid, KeyValuePair, LaserScan as FgLaserScan, LinePrimitive,
    PackedElementField, Point3, Pose, PoseInFrame, PosesInFrame, Quaternion, SceneEntity, SceneEntityDeletion,
    SceneUpdate, SpherePrimitive, Timestamp, Vector2, Vector3, line_primitive, packed_element_field::NumericType,
    scene_entity_deletion,
};
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema};
use interfaces::log::LogMessage;
use interfaces::map::OccupancyMap;
use interfaces::msg::*;
use interfaces::topics::TopicId;
use serde_json::{Map, Value, json};

/// Frame names (REP-105).
pub mod frames {
    /// The fixed world frame of the known map.
    pub const MAP: &str = "map";
    /// The odometry frame (continuous, drifts).
    pub const ODOM: &str = "odom";
    /// The robot base.
    pub const BASE_LINK: &str = "base_link";
    /// The lidar, at the scan's mount pose on the base.
    pub const LIDAR: &str = "lidar";
}

/// Names of the channels with a Foxglove schema (the JSON ones are [`json_channel_name`]).
pub mod channels {
    /// `foxglove.LaserScan` in the lidar frame.
    pub const SCAN: &str = "/scan";
    /// `foxglove.FrameTransforms`.
    pub const TF: &str = "/tf";
    /// `foxglove.PosesInFrame`: the trajectory the planner executes.
    pub const TRAJECTORY: &str = "/planner/trajectory";
    /// `foxglove.SceneUpdate`: gaps and local goals.
    pub const GAPS: &str = "/planner/gaps";
    /// `foxglove.PosesInFrame`: the global path being followed (each pose heading along it).
    pub const GLOBAL_PATH: &str = "/planner/global_path";
    /// `foxglove.PoseInFrame`: the navigation goal.
    pub const GOAL: &str = "/goal";
    /// `foxglove.Grid`: the known map.
    pub const MAP: &str = "/map";
}

/// The JSON channel of `topic` (`pgap/odom` → `/pgap/odom`).
pub fn json_channel_name(topic: TopicId) -> String {
    format!("/{}", topic.name())
}

/// Whether `topic` has a JSON channel (the scan is too large for JSON and has `/scan`).
pub fn has_json_channel(topic: TopicId) -> bool {
    topic != TopicId::Scan
}

/// A Foxglove timestamp from nanoseconds (saturating at the format's limit, year 2106).
pub fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

fn yaw_quaternion(yaw: f64) -> Quaternion {
    Quaternion { x: 0.0, y: 0.0, z: (yaw / 2.0).sin(), w: (yaw / 2.0).cos() }
}

fn pose2d(x: f64, y: f64, yaw: f64) -> Pose {
    Pose { position: Some(Vector3 { x, y, z: 0.0 }), orientation: Some(yaw_quaternion(yaw)) }
}

fn transform(ns: u64, parent: &str, child: &str, x: f64, y: f64, yaw: f64) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(ns)),
        parent_frame_id: parent.to_owned(),
        child_frame_id: child.to_owned(),
        translation: Some(Vector3 { x, y, z: 0.0 }),
        rotation: Some(yaw_quaternion(yaw)),
    }
}

/// The `foxglove.LaserScan` of a scan, in the lidar frame.
pub fn laser_scan(scan: &LaserScan) -> FgLaserScan {
    let ranges: Vec<f64> = scan
        .valid_ranges()
        .iter()
        // Foxglove draws no point for a non-finite range; an out-of-limits one is no return too.
        .map(|&r| if r.is_finite() && r >= scan.range_min && r <= scan.range_max { r as f64 } else { f64::INFINITY })
        .collect();
    let start = scan.angle_min as f64;
    let end = start + scan.angle_increment as f64 * (ranges.len().saturating_sub(1)) as f64;
    FgLaserScan {
        timestamp: Some(timestamp(scan.stamp_ns)),
        frame_id: frames::LIDAR.to_owned(),
        pose: Some(pose2d(0.0, 0.0, 0.0)),
        start_angle: start,
        end_angle: end,
        ranges,
        intensities: Vec::new(),
    }
}

/// The `foxglove.Grid` of the known map, in the map frame; one `int8` field `occupancy` with
/// ROS's values (0 free, 100 occupied, -1 unknown).
pub fn grid(map: &OccupancyMap, ns: u64) -> Grid {
    let (ox, oy) = map.origin();
    Grid {
        timestamp: Some(timestamp(ns)),
        frame_id: frames::MAP.to_owned(),
        pose: Some(pose2d(ox, oy, 0.0)),
        column_count: map.width() as u32,
        cell_size: Some(Vector2 { x: map.resolution(), y: map.resolution() }),
        row_stride: map.width() as u32,
        cell_stride: 1,
        fields: vec![PackedElementField { name: "occupancy".to_owned(), offset: 0, r#type: NumericType::Int8 as i32 }],
        // The map's 255 (unknown) read as int8 is ROS's -1; rows start at the bottom in both.
        data: map.cells().to_vec().into(),
    }
}

/// Colours of a gap by what became of it: the one switched to, a feasible one, an infeasible
/// one; the direct-goal candidate (not a gap) in violet.
pub mod gap_colours {
    use super::Color;
    /// Switched to in this cycle.
    pub const CHOSEN: Color = Color { r: 0.1, g: 0.75, b: 0.25, a: 1.0 };
    /// Its trajectory is collision-free.
    pub const FEASIBLE: Color = Color { r: 0.2, g: 0.45, b: 0.95, a: 0.9 };
    /// Its trajectory collides.
    pub const INFEASIBLE: Color = Color { r: 0.9, g: 0.25, b: 0.2, a: 0.8 };
    /// The direct-goal candidate.
    pub const DIRECT_GOAL: Color = Color { r: 0.6, g: 0.3, b: 0.85, a: 0.9 };
}

/// The colour of a gap with `flags` ([`gap_flags`]).
pub fn gap_colour(flags: u32) -> Color {
    if flags & gap_flags::CHOSEN != 0 {
        gap_colours::CHOSEN
    } else if flags & gap_flags::DIRECT_GOAL_CANDIDATE != 0 {
        gap_colours::DIRECT_GOAL
    } else if flags & gap_flags::FEASIBLE != 0 {
        gap_colours::FEASIBLE
    } else {
        gap_colours::INFEASIBLE
    }
}

/// Names of the set bits of a gap's flags, for the entity's metadata.
fn flag_names(flags: u32) -> String {
    let names = [
        (gap_flags::RADIAL, "radial"),
        (gap_flags::CONVERTED, "converted"),
        (gap_flags::CLOSED, "closed"),
        (gap_flags::EXTENDED, "extended"),
        (gap_flags::DIRECT, "direct"),
        (gap_flags::FEASIBLE, "feasible"),
        (gap_flags::CHOSEN, "chosen"),
        (gap_flags::DIRECT_GOAL_CANDIDATE, "direct_goal_candidate"),
    ];
    names.iter().filter(|(b, _)| flags & b != 0).map(|(_, n)| *n).collect::<Vec<_>>().join(",")
}

/// The `foxglove.SceneUpdate` of a cycle's gaps, in the odom frame: it first deletes every entity
/// of the previous cycle, then draws each gap (entity `gap/<index>`) as two lines, its sides from
/// the polar origin (thin) and its mouth from side to side (thick), and its local goal as a sphere, coloured by [`gap_colour`], with the cycle, the
/// score and the flags as metadata.
pub fn gap_scene(g: &Gaps) -> SceneUpdate {
    let stamp = timestamp(g.stamp_ns);
    let (s, c) = g.pose.yaw.sin_cos();
    // Robot frame of the cycle's pose → odom.
    let odom = |x: f32, y: f32| {
        let (x, y) = (x as f64, y as f64);
        Point3 { x: g.pose.x + c * x - s * y, y: g.pose.y + s * x + c * y, z: 0.0 }
    };
    let entities = g
        .valid_gaps()
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let colour = gap_colour(e.flags);
            let goal = odom(e.goal_x, e.goal_y);
            let kv = |key: &str, value: String| KeyValuePair { key: key.to_owned(), value };
            let line = |thickness: f64, points: Vec<Point3>| LinePrimitive {
                r#type: line_primitive::Type::LineStrip as i32,
                pose: Some(pose2d(0.0, 0.0, 0.0)),
                thickness,
                scale_invariant: false,
                points,
                color: Some(colour),
                colors: Vec::new(),
                indices: Vec::new(),
            };
            SceneEntity {
                timestamp: Some(stamp),
                frame_id: frames::ODOM.to_owned(),
                id: format!("gap/{k}"),
                lifetime: None,
                frame_locked: false,
                metadata: vec![
                    kv("cycle", g.cycle.to_string()),
                    kv("score", e.score.to_string()),
                    kv("flags", flag_names(e.flags)),
                ],
                lines: vec![
                    line(
                        0.02,
                        vec![odom(e.right_x, e.right_y), odom(e.origin_x, e.origin_y), odom(e.left_x, e.left_y)],
                    ),
                    line(0.06, vec![odom(e.right_x, e.right_y), odom(e.left_x, e.left_y)]),
                ],
                spheres: vec![SpherePrimitive {
                    pose: Some(pose2d(goal.x, goal.y, 0.0)),
                    size: Some(Vector3 { x: 0.15, y: 0.15, z: 0.15 }),
                    color: Some(colour),
                }],
                ..SceneEntity::default()
            }
        })
        .collect();
    SceneUpdate {
        deletions: vec![SceneEntityDeletion {
            timestamp: Some(stamp),
            r#type: scene_entity_deletion::Type::All as i32,
            id: String::new(),
        }],
        entities,
    }
}

/// The global path as poses in the odom frame, each heading towards the next point.
pub fn path_poses(p: &GlobalPath) -> PosesInFrame {
    let pts = p.valid_points();
    let poses = pts
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let b = pts.get(k + 1).or(k.checked_sub(1).map(|j| &pts[j]));
            let yaw = match b {
                Some(b) if k + 1 < pts.len() => ((b.y - a.y) as f64).atan2((b.x - a.x) as f64),
                Some(b) => ((a.y - b.y) as f64).atan2((a.x - b.x) as f64),
                None => 0.0,
            };
            pose2d(a.x as f64, a.y as f64, yaw)
        })
        .collect();
    PosesInFrame { timestamp: Some(timestamp(p.stamp_ns)), frame_id: frames::ODOM.to_owned(), poses }
}

/// A JSON Schema for the JSON form of `value` (from a sample message: every message type has a
/// fixed set of fields, and counted arrays hold elements of one type).
fn json_schema(value: &Value) -> Value {
    match value {
        Value::Null => json!({}),
        Value::Bool(_) => json!({"type": "boolean"}),
        Value::Number(n) if n.is_f64() => json!({"type": "number"}),
        Value::Number(_) => json!({"type": "integer"}),
        Value::String(_) => json!({"type": "string"}),
        Value::Array(a) => match a.first() {
            Some(first) => json!({"type": "array", "items": json_schema(first)}),
            None => json!({"type": "array"}),
        },
        Value::Object(o) => {
            let props: Map<String, Value> = o.iter().map(|(k, v)| (k.clone(), json_schema(v))).collect();
            json!({"type": "object", "properties": props})
        }
    }
}

/// The JSON form of a message: its serde form (docs/INTERFACES.md) plus readable names of the
/// coded fields, so that plots and the raw message panel need no code table.
pub fn json_value<T: Message>(msg: &T) -> Value {
    let mut v = serde_json::to_value(msg).unwrap_or(Value::Null);
    let any = msg as &dyn Any;
    if let (Some(s), Value::Object(o)) = (any.downcast_ref::<PlannerStatus>(), &mut v) {
        let name = |n: Option<&'static str>| Value::from(n.unwrap_or("unknown"));
        o.insert("state_name".into(), name(PlannerState::from_code(s.state).map(PlannerState::name)));
        o.insert("reason_name".into(), name(StatusReason::from_code(s.reason).map(StatusReason::name)));
        o.insert("candidate_name".into(), name(Candidate::from_code(s.candidate).map(Candidate::name)));
    }
    v
}

/// A sample of `T` whose JSON form has every field, counted arrays with one element (so their
/// element type shows in the schema).
fn sample<T: Message>() -> T {
    let mut m = T::default();
    let any = &mut m as &mut dyn Any;
    if let Some(t) = any.downcast_mut::<Trajectory>() {
        t.pose_count = 1;
    } else if let Some(g) = any.downcast_mut::<Gaps>() {
        g.gap_count = 1;
    } else if let Some(p) = any.downcast_mut::<GlobalPath>() {
        p.point_count = 1;
    }
    m
}

/// How many messages each channel got, and how many were not mapped.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ChannelCounts(pub BTreeMap<String, u64>);

impl ChannelCounts {
    fn add(&mut self, channel: &str) {
        *self.0.entry(channel.to_owned()).or_default() += 1;
    }

    /// Messages logged on `channel`.
    pub fn get(&self, channel: &str) -> u64 {
        self.0.get(channel).copied().unwrap_or(0)
    }
}

/// The Foxglove channels of the project, on one [`Context`]; sinks (an MCAP writer, a WebSocket
/// server) attached to the context receive what is logged.
pub struct Viz {
    ctx: Arc<Context>,
    scan: Channel<FgLaserScan>,
    tf: Channel<FrameTransforms>,
    trajectory: Channel<PosesInFrame>,
    goal: Channel<PoseInFrame>,
    map: Channel<Grid>,
    gaps: Channel<SceneUpdate>,
    global_path: Channel<PosesInFrame>,
    json: Vec<Option<Arc<RawChannel>>>,
    counts: ChannelCounts,
}

/// Code that runs with the typed message inside a [`LogMessage`].
pub trait MessageVisitor {
    /// Called with the message's topic and the message.
    fn visit<T: Message>(&mut self, topic: TopicId, msg: &T);
}

/// Calls `visitor` with the typed message inside `m`.
pub fn visit_message<V: MessageVisitor>(m: &LogMessage, visitor: &mut V) {
    match m {
        LogMessage::Scan(x) => visitor.visit(TopicId::Scan, &**x),
        LogMessage::Odom(x) => visitor.visit(TopicId::Odom, x),
        LogMessage::CmdVel(x) => visitor.visit(TopicId::CmdVel, x),
        LogMessage::WheelCmd(x) => visitor.visit(TopicId::WheelCmd, x),
        LogMessage::Goal(x) => visitor.visit(TopicId::Goal, x),
        LogMessage::PlannerStatus(x) => visitor.visit(TopicId::PlannerStatus, x),
        LogMessage::Trajectory(x) => visitor.visit(TopicId::Trajectory, &**x),
        LogMessage::DriveState(x) => visitor.visit(TopicId::DriveState, x),
        LogMessage::Estop(x) => visitor.visit(TopicId::Estop, x),
        LogMessage::SimClock(x) => visitor.visit(TopicId::SimClock, x),
        LogMessage::Gaps(x) => visitor.visit(TopicId::Gaps, &**x),
        LogMessage::GlobalPath(x) => visitor.visit(TopicId::GlobalPath, &**x),
        LogMessage::WheelState(x) => visitor.visit(TopicId::WheelState, x),
        LogMessage::SimClockLate(x) => visitor.visit(TopicId::SimClockLate, x),
        LogMessage::SimAck(x) => visitor.visit(TopicId::SimAck, x),
        LogMessage::Localization(x) => visitor.visit(TopicId::Localization, x),
    }
}

/// A JSON channel of one topic, built by [`TopicId::visit`] with its type known.
struct JsonChannel<'a>(&'a Arc<Context>);

impl interfaces::topics::TopicVisitor for JsonChannel<'_> {
    type Output = Result<Arc<RawChannel>, foxglove::FoxgloveError>;
    fn visit<T: Message>(&mut self, id: TopicId, _: &'static interfaces::topics::Topic<T>) -> Self::Output {
        let mut schema = json_schema(&json_value(&sample::<T>()));
        if let Value::Object(o) = &mut schema {
            o.insert("title".into(), Value::from(T::TYPE_NAME));
        }
        let schema = Schema::new(T::TYPE_NAME, "jsonschema", serde_json::to_vec(&schema).unwrap_or_default());
        self.0.channel_builder(json_channel_name(id)).message_encoding("json").schema(schema).build_raw()
    }
}

/// Sets `log_time` of a message \[ns\].
fn at(ns: u64) -> PartialMetadata {
    PartialMetadata::with_log_time(ns)
}

impl Viz {
    /// Creates every channel on a new context.
    pub fn new() -> Result<Self, foxglove::FoxgloveError> {
        let ctx = Context::new();
        let json = TopicId::ALL
            .into_iter()
            .map(|t| if has_json_channel(t) { t.visit(&mut JsonChannel(&ctx)).map(Some) } else { Ok(None) })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            scan: ctx.channel_builder(channels::SCAN).build(),
            tf: ctx.channel_builder(channels::TF).build(),
            trajectory: ctx.channel_builder(channels::TRAJECTORY).build(),
            goal: ctx.channel_builder(channels::GOAL).build(),
            map: ctx.channel_builder(channels::MAP).build(),
            gaps: ctx.channel_builder(channels::GAPS).build(),
            global_path: ctx.channel_builder(channels::GLOBAL_PATH).build(),
            json,
            counts: ChannelCounts::default(),
            ctx,
        })
    }

    /// The context sinks attach to.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// Messages logged so far, per channel.
    pub fn counts(&self) -> &ChannelCounts {
        &self.counts
    }

    /// Logs the known map at `ns`.
    pub fn log_map(&mut self, map: &OccupancyMap, ns: u64) {
        self.map.log_with_meta(&grid(map, ns), at(ns));
        self.counts.add(channels::MAP);
    }

    /// Logs a message of `topic` received at `log_ns` on its channels.
    pub fn log<T: Message>(&mut self, topic: TopicId, log_ns: u64, msg: &T) {
        let any = msg as &dyn Any;
        if let Some(s) = any.downcast_ref::<LaserScan>() {
            self.scan.log_with_meta(&laser_scan(s), at(log_ns));
            self.counts.add(channels::SCAN);
            let mount = transform(
                s.stamp_ns,
                frames::BASE_LINK,
                frames::LIDAR,
                s.mount_x as f64,
                s.mount_y as f64,
                s.mount_yaw as f64,
            );
            self.tf.log_with_meta(&FrameTransforms { transforms: vec![mount] }, at(log_ns));
            self.counts.add(channels::TF);
        } else if let Some(o) = any.downcast_ref::<Odometry>() {
            let transforms = vec![
                // No localiser yet: the odometry frame is the map frame.
                transform(o.stamp_ns, frames::MAP, frames::ODOM, 0.0, 0.0, 0.0),
                transform(o.stamp_ns, frames::ODOM, frames::BASE_LINK, o.pose.x, o.pose.y, o.pose.yaw),
            ];
            self.tf.log_with_meta(&FrameTransforms { transforms }, at(log_ns));
            self.counts.add(channels::TF);
        } else if let Some(t) = any.downcast_ref::<Trajectory>() {
            let poses = t.valid_poses().iter().map(|p| pose2d(p.x as f64, p.y as f64, p.yaw as f64)).collect();
            let msg = PosesInFrame { timestamp: Some(timestamp(t.stamp_ns)), frame_id: frames::ODOM.to_owned(), poses };
            self.trajectory.log_with_meta(&msg, at(log_ns));
            self.counts.add(channels::TRAJECTORY);
        } else if let Some(g) = any.downcast_ref::<NavGoal>() {
            let msg = PoseInFrame {
                timestamp: Some(timestamp(g.stamp_ns)),
                frame_id: frames::MAP.to_owned(),
                pose: Some(pose2d(g.x, g.y, g.yaw)),
            };
            self.goal.log_with_meta(&msg, at(log_ns));
            self.counts.add(channels::GOAL);
        } else if let Some(g) = any.downcast_ref::<Gaps>() {
            self.gaps.log_with_meta(&gap_scene(g), at(log_ns));
            self.counts.add(channels::GAPS);
        } else if let Some(p) = any.downcast_ref::<GlobalPath>() {
            self.global_path.log_with_meta(&path_poses(p), at(log_ns));
            self.counts.add(channels::GLOBAL_PATH);
        }
        if let Some(Some(ch)) = self.json.get(topic.code() as usize) {
            match serde_json::to_vec(&json_value(msg)) {
                Ok(bytes) => {
                    ch.log_with_meta(&bytes, at(log_ns));
                    self.counts.add(ch.topic());
                }
                Err(e) => tracing::warn!(topic = topic.name(), error = %e, "message not encodable as JSON"),
            }
        }
    }

    /// Logs a message read from a log, received at `log_ns`.
    pub fn log_message(&mut self, log_ns: u64, m: &LogMessage) {
        struct Log<'a>(&'a mut Viz, u64);
        impl MessageVisitor for Log<'_> {
            fn visit<T: Message>(&mut self, topic: TopicId, msg: &T) {
                self.0.log(topic, self.1, msg);
            }
        }
        visit_message(m, &mut Log(self, log_ns));
    }
}
