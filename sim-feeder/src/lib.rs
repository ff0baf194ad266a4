//! sim-feeder: the simulator of the Potential Gap stack, as an I/O-free library.
//!
//! - [`world`]: occupancy grid from a map_server map, exact ray casting, footprint geometry.
//! - [`lidar`]: the simulated lidar (beam table, noise, REP-117 readings).
//! - [`base`]: differential-drive, unicycle and holonomic base models, exact arc integration.
//! - [`sim`]: the simulation stepped on a fixed time grid: command consumption, bumper,
//!   odometry, clearance and path length.
//! - [`lockstep`]: the lockstep driver: the one stepping order of `run`, `serve` and
//!   `pgap-inproc`, over any [`lockstep::Participants`].
//! - [`scenario`]: the benchmark's scenario CSV.
//! - [`report`]: outcomes, `result.json`, the SVG picture of a run.
//! - [`stats`]: the planner's figures of a run (compute time, allocations) and the mergeable
//!   compute-time histogram.
//! - [`bench`](mod@bench): many runs: selection, the paper's matrix, aggregation, and the bench's
//!   `runs.csv`, `summary.json`, `report.md` and plots, rendered as strings.
//! - [`config`]: the TOML configuration with its validation.
//!
//! Nothing here touches IPC or a clock; file reading happens only in the explicit `load`
//! functions. The `sim-feeder` binary wraps this library with `interfaces::ipc`.

pub mod base;
pub mod bench;
pub mod config;
pub mod error;
pub mod lidar;
pub mod localizer;
pub mod lockstep;
pub mod report;
pub mod scenario;
pub mod sim;
pub mod stats;
pub mod world;

pub use config::SimConfig;
pub use error::SimError;
pub use sim::Sim;
pub use world::World;
