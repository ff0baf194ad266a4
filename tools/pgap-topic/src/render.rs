//! A PNG of a run from its log, for documents and issue reports: the known map, the path driven,
//! and at one moment the scan, the gaps with their local goals, the trajectory being executed and
//! the goal. The same data the live view shows, in the map frame (= odom, no localiser yet), with
//! the gaps in the colours of [`crate::viz::gap_colour`].

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use interfaces::log::{LogError, LogMessage, LogReader};
use interfaces::map::{OCCUPIED, OccupancyMap, UNKNOWN};
use interfaces::msg::*;
use thiserror::Error;

/// A picture could not be made.
#[derive(Debug, Error)]
pub enum RenderError {
    /// The log could not be read.
    #[error("log '{path}': {source}")]
    Log {
        /// The log.
        path: PathBuf,
        /// Why.
        source: LogError,
    },
    /// Nothing to draw.
    #[error("log '{path}' has no odometry to draw a run from")]
    Empty {
        /// The log.
        path: PathBuf,
    },
    /// The known map could not be loaded.
    #[error(transparent)]
    Map(#[from] interfaces::map::MapError),
    /// The PNG could not be written.
    #[error("cannot write '{path}': {source}")]
    Write {
        /// The PNG.
        path: PathBuf,
        /// Why.
        source: image::ImageError,
    },
}

/// What to draw.
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// The moment drawn, seconds after the first message (`None`: the middle of the log).
    pub at_s: Option<f64>,
    /// The known map; `None`: the one the header names, if it loads.
    pub map: Option<PathBuf>,
    /// Pixels per metre.
    pub pixels_per_m: f64,
    /// Draw only a square of this half-width \[m\] centred on the robot at the moment drawn
    /// (`None`: the whole map).
    pub around_m: Option<f64>,
}

/// What was drawn.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// Image width \[px\].
    pub width: u32,
    /// Image height \[px\].
    pub height: u32,
    /// The moment drawn \[s after the first message\].
    pub at_s: f64,
    /// A one-line account of the layers drawn.
    pub drawn: String,
}

/// The largest image side \[px\].
const MAX_SIDE: f64 = 4000.0;

const FREE_COLOUR: Rgb<u8> = Rgb([250, 250, 250]);
const UNKNOWN_COLOUR: Rgb<u8> = Rgb([205, 205, 210]);
const WALL_COLOUR: Rgb<u8> = Rgb([40, 40, 48]);
const PATH_COLOUR: Rgb<u8> = Rgb([120, 130, 150]);
const SCAN_COLOUR: Rgb<u8> = Rgb([200, 20, 170]);
const TRAJECTORY_COLOUR: Rgb<u8> = Rgb([20, 170, 60]);
const GOAL_COLOUR: Rgb<u8> = Rgb([200, 120, 0]);
const ROBOT_COLOUR: Rgb<u8> = Rgb([20, 20, 120]);

/// World → pixel transform (y up in the world, down in the image).
struct View {
    x0: f64,
    y1: f64,
    scale: f64,
    img: RgbImage,
}

impl View {
    fn px(&self, x: f64, y: f64) -> (i64, i64) {
        (((x - self.x0) * self.scale).floor() as i64, ((self.y1 - y) * self.scale).floor() as i64)
    }

    fn put(&mut self, x: i64, y: i64, c: Rgb<u8>) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, c);
        }
    }

    fn dot(&mut self, x: f64, y: f64, radius_px: i64, c: Rgb<u8>) {
        let (cx, cy) = self.px(x, y);
        for dy in -radius_px..=radius_px {
            for dx in -radius_px..=radius_px {
                if dx * dx + dy * dy <= radius_px * radius_px {
                    self.put(cx + dx, cy + dy, c);
                }
            }
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), width_px: i64, c: Rgb<u8>) {
        let (pa, pb) = (self.px(a.0, a.1), self.px(b.0, b.1));
        let steps = (pb.0 - pa.0).abs().max((pb.1 - pa.1).abs()).clamp(1, 20_000);
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let x = pa.0 as f64 + (pb.0 - pa.0) as f64 * t;
            let y = pa.1 as f64 + (pb.1 - pa.1) as f64 * t;
            for dy in 0..width_px {
                for dx in 0..width_px {
                    self.put(x.round() as i64 + dx - width_px / 2, y.round() as i64 + dy - width_px / 2, c);
                }
            }
        }
    }
}

/// A point of the robot frame at `pose`, in the odom frame.
fn to_odom(pose: &Pose2D, x: f64, y: f64) -> (f64, f64) {
    let (s, c) = pose.yaw.sin_cos();
    (pose.x + c * x - s * y, pose.y + s * x + c * y)
}

/// The scan's valid returns in the odom frame, with the robot at `pose`.
fn scan_points(scan: &LaserScan, pose: &Pose2D) -> Vec<(f64, f64)> {
    let (ms, mc) = (scan.mount_yaw as f64).sin_cos();
    scan.valid_ranges()
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_finite() && **r >= scan.range_min && **r <= scan.range_max)
        .map(|(i, &r)| {
            let a = scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
            let (lx, ly) = (r as f64 * a.cos(), r as f64 * a.sin());
            let (bx, by) = (scan.mount_x as f64 + mc * lx - ms * ly, scan.mount_y as f64 + ms * lx + mc * ly);
            to_odom(pose, bx, by)
        })
        .collect()
}

/// Renders the log at `input` into the PNG `output`.
pub fn render_file(input: &Path, output: &Path, opts: &RenderOptions) -> Result<Rendered, RenderError> {
    let log_err = |source| RenderError::Log { path: input.to_owned(), source };
    let reader = LogReader::open(input).map_err(log_err)?;
    let map_path = crate::mcap::known_map_of(reader.header(), opts.map.as_deref());
    let map = match (&map_path, &opts.map) {
        (Some(p), Some(_)) => Some(OccupancyMap::load(p)?),
        (Some(p), None) => OccupancyMap::load(p).ok(),
        (None, _) => None,
    };
    let frames = reader.collect::<Result<Vec<_>, _>>().map_err(log_err)?;
    let path: Vec<(u64, Pose2D)> = frames
        .iter()
        .filter_map(|f| match &f.message {
            LogMessage::Odom(o) => Some((f.recv_ns, o.pose)),
            _ => None,
        })
        .collect();
    let (Some(first), Some(last)) = (frames.first(), frames.last()) else {
        return Err(RenderError::Empty { path: input.to_owned() });
    };
    if path.is_empty() {
        return Err(RenderError::Empty { path: input.to_owned() });
    }
    let span_s = (last.recv_ns - first.recv_ns) as f64 * 1e-9;
    let at_s = opts.at_s.unwrap_or(span_s / 2.0).min(span_s);
    let at_ns = first.recv_ns + (at_s * 1e9) as u64;
    // The newest of each layer at the moment drawn.
    let before = |f: &&interfaces::log::Frame| f.recv_ns <= at_ns;
    let pose = path.iter().rev().find(|(t, _)| *t <= at_ns).map_or(path[0].1, |(_, p)| *p);
    let scan = frames.iter().rev().filter(before).find_map(|f| match &f.message {
        LogMessage::Scan(s) => Some(s),
        _ => None,
    });
    let trajectory = frames.iter().rev().filter(before).find_map(|f| match &f.message {
        LogMessage::Trajectory(t) => Some(t),
        _ => None,
    });
    let gaps = frames.iter().rev().filter(before).find_map(|f| match &f.message {
        LogMessage::Gaps(g) => Some(g),
        _ => None,
    });
    let goal = frames.iter().rev().filter(before).find_map(|f| match &f.message {
        LogMessage::Goal(g) => Some(g),
        _ => None,
    });

    // Bounds: the map, else what is drawn, with a margin.
    let (x0, y0, x1, y1) = match (&map, opts.around_m) {
        (_, Some(r)) => (pose.x - r, pose.y - r, pose.x + r, pose.y + r),
        (Some(m), None) => {
            let (ox, oy) = m.origin();
            (ox, oy, ox + m.width() as f64 * m.resolution(), oy + m.height() as f64 * m.resolution())
        }
        (None, None) => {
            let pts = path.iter().map(|(_, p)| (p.x, p.y)).chain(goal.map(|g| (g.x, g.y)));
            let (mut a, mut b, mut c, mut d) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for (x, y) in pts {
                (a, b, c, d) = (a.min(x), b.min(y), c.max(x), d.max(y));
            }
            (a - 2.0, b - 2.0, c + 2.0, d + 2.0)
        }
    };
    let scale = opts.pixels_per_m.min(MAX_SIDE / (x1 - x0).max(y1 - y0).max(1e-3));
    let (w, h) = (((x1 - x0) * scale).ceil().max(1.0) as u32, ((y1 - y0) * scale).ceil().max(1.0) as u32);
    let mut v = View { x0, y1, scale, img: RgbImage::from_pixel(w, h, FREE_COLOUR) };
    let mut drawn = Vec::new();
    if let Some(m) = &map {
        for py in 0..h {
            for px in 0..w {
                let x = x0 + (px as f64 + 0.5) / scale;
                let y = y1 - (py as f64 + 0.5) / scale;
                let (ix, iy) = m.cell_of(x, y);
                let c = match m.get(ix, iy) {
                    OCCUPIED => WALL_COLOUR,
                    UNKNOWN => UNKNOWN_COLOUR,
                    _ => FREE_COLOUR,
                };
                v.img.put_pixel(px, py, c);
            }
        }
        drawn.push("map".to_owned());
    }
    let driven: Vec<(f64, f64)> = path.iter().filter(|(t, _)| *t <= at_ns).map(|(_, p)| (p.x, p.y)).collect();
    for p in driven.windows(2) {
        v.line(p[0], p[1], 2, PATH_COLOUR);
    }
    drawn.push(format!("path of {} poses", driven.len()));
    if let Some(t) = trajectory {
        let pts: Vec<(f64, f64)> = t.valid_poses().iter().map(|p| (p.x as f64, p.y as f64)).collect();
        for p in pts.windows(2) {
            v.line(p[0], p[1], 3, TRAJECTORY_COLOUR);
        }
        drawn.push(format!("trajectory of {} poses", pts.len()));
    }
    if let Some(g) = gaps {
        let (s, c) = g.pose.yaw.sin_cos();
        let odom = |x: f32, y: f32| (g.pose.x + c * x as f64 - s * y as f64, g.pose.y + s * x as f64 + c * y as f64);
        for e in g.valid_gaps() {
            let col = crate::viz::gap_colour(e.flags);
            let col = Rgb([(col.r * 255.0) as u8, (col.g * 255.0) as u8, (col.b * 255.0) as u8]);
            // The mouth thick, the sides from the polar origin thin (radial extension can move
            // the origin a metre or more behind the robot).
            let (origin, right, left) =
                (odom(e.origin_x, e.origin_y), odom(e.right_x, e.right_y), odom(e.left_x, e.left_y));
            v.line(right, left, 3, col);
            v.line(origin, right, 1, col);
            v.line(origin, left, 1, col);
            let goal = odom(e.goal_x, e.goal_y);
            v.dot(goal.0, goal.1, 4, col);
        }
        drawn.push(format!("{} gaps", g.valid_gaps().len()));
    }
    if let Some(s) = scan {
        let pts = scan_points(s, &pose);
        for &(x, y) in &pts {
            v.dot(x, y, 1, SCAN_COLOUR);
        }
        drawn.push(format!("{} scan returns", pts.len()));
    }
    if let Some(g) = goal {
        v.dot(g.x, g.y, 6, GOAL_COLOUR);
        drawn.push("goal".to_owned());
    }
    v.dot(pose.x, pose.y, 5, ROBOT_COLOUR);
    let nose = to_odom(&pose, 0.4, 0.0);
    v.line((pose.x, pose.y), nose, 3, ROBOT_COLOUR);
    v.img.save(output).map_err(|source| RenderError::Write { path: output.to_owned(), source })?;
    Ok(Rendered { width: w, height: h, at_s, drawn: drawn.join(", ") })
}
