//! `.pgaplog` → MCAP, with the channels and schemas of [`crate::viz`]; used by `pgap-topic mcap`,
//! `pgap-topic record --mcap` and `sim-feeder run --mcap`.
//!
//! Log times in the MCAP are the log's `recv_ns` (simulated time in lockstep runs), so Foxglove's
//! timeline is the run's. The known map, when found, is logged once at the first message's time.

use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use interfaces::log::{LogError, LogHeader, LogReader};
use interfaces::map::OccupancyMap;
use thiserror::Error;

use crate::viz::{ChannelCounts, Viz};

/// A log could not be converted.
#[derive(Debug, Error)]
pub enum McapError {
    /// The log could not be opened or read (the frames before a bad one were converted).
    #[error("log '{path}': {source}")]
    Log {
        /// The log.
        path: PathBuf,
        /// Why.
        source: LogError,
    },
    /// The MCAP file could not be written.
    #[error("MCAP file '{path}': {source}")]
    Write {
        /// The MCAP file.
        path: PathBuf,
        /// Why.
        source: foxglove::FoxgloveError,
    },
    /// The output file could not be created.
    #[error("cannot create '{path}': {source}")]
    Create {
        /// The MCAP file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The known map could not be loaded.
    #[error(transparent)]
    Map(#[from] interfaces::map::MapError),
}

/// What a conversion wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Summary {
    /// Frames read from the log.
    pub frames: u64,
    /// Messages written, per channel.
    pub channels: ChannelCounts,
    /// The known map included, if any.
    pub map: Option<PathBuf>,
}

/// Where the known map of a log is: `map` if given, else the `global.known_map` setting among
/// the planner's arguments kept in the header (as `sim-feeder run` writes them), if any.
pub fn known_map_of(header: &LogHeader, map: Option<&Path>) -> Option<PathBuf> {
    if let Some(m) = map {
        return Some(m.to_owned());
    }
    header.planner_args.iter().rev().find_map(|a| {
        let table: toml::Table = toml::from_str(a).ok()?;
        table.get("global")?.get("known_map")?.as_str().map(PathBuf::from)
    })
}

/// Converts the log at `input` into a new MCAP file at `output` (replaced if it exists), with the
/// known map `map` (or the one the header names, when it loads; a missing one is left out with
/// a warning since the rest is still worth seeing).
pub fn convert_file(input: &Path, output: &Path, map: Option<&Path>) -> Result<Summary, McapError> {
    let log_err = |source| McapError::Log { path: input.to_owned(), source };
    let reader = LogReader::open(input).map_err(log_err)?;
    let file = std::fs::File::create(output).map_err(|source| McapError::Create { path: output.to_owned(), source })?;
    convert(reader, std::io::BufWriter::new(file), map, input, output)
}

/// Converts the frames of `reader` into an MCAP written to `out`; `input` and `output` name them
/// in errors.
pub fn convert<R: Read, W: Write + Seek + Send + 'static>(
    reader: LogReader<R>,
    out: W,
    map: Option<&Path>,
    input: &Path,
    output: &Path,
) -> Result<Summary, McapError> {
    let write_err = |source| McapError::Write { path: output.to_owned(), source };
    let mut viz = Viz::new().map_err(write_err)?;
    let map_path = known_map_of(reader.header(), map);
    let known_map = match &map_path {
        Some(p) if map.is_some() => Some(OccupancyMap::load(p)?),
        Some(p) => match OccupancyMap::load(p) {
            Ok(m) => Some(m),
            Err(e) => {
                tracing::warn!(error = %e, "the log's known map is left out");
                None
            }
        },
        None => None,
    };
    let header = reader.header().clone();
    // Uncompressed: every MCAP reader reads it without a decompression library (the Python
    // package needs one installed for zstd), and the builds need no C compression code.
    let options = foxglove::McapWriteOptions::default().library("pgap-topic").compression(None);
    let writer = foxglove::McapWriter::with_options(options).context(viz.context()).create(out).map_err(write_err)?;
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("producer".to_owned(), header.producer.clone());
    meta.insert("domain".to_owned(), header.domain.clone());
    meta.insert("note".to_owned(), header.note.clone());
    meta.insert("planner_args".to_owned(), header.planner_args.join(" "));
    meta.insert("format_version".to_owned(), header.version.to_string());
    writer.write_metadata("pgaplog", meta).map_err(write_err)?;
    let mut summary = Summary { map: known_map.as_ref().and(map_path), ..Summary::default() };
    let mut first = true;
    let mut failure = None;
    for frame in reader {
        let frame = match frame {
            Ok(f) => f,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        if first {
            first = false;
            if let Some(m) = &known_map {
                viz.log_map(m, frame.recv_ns);
            }
        }
        viz.log_message(frame.recv_ns, &frame.message);
        summary.frames += 1;
    }
    summary.channels = viz.counts().clone();
    // Close the file whatever happened: the frames before a bad one stay viewable.
    writer.close().map_err(write_err)?;
    match failure {
        Some(source) => Err(McapError::Log { path: input.to_owned(), source }),
        None => Ok(summary),
    }
}
