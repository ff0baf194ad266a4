//! Campaigns larger than one machine: `sim-feeder bench --shard K/N` makes the K-th of N
//! disjoint slices of the selected runs, and `sim-feeder bench merge` puts the slices' results
//! back together into the outputs one unsharded bench would have written.
//!
//! The split is round-robin over the plan order (run `i` belongs to shard `i mod N + 1`), so
//! every shard gets a like mix of families, fields of view and robots and finishes in about the
//! same time. Every bench, sharded or not, writes `shard.json`: its rows with their index in the
//! whole selection, and a digest of that selection, so that a merge refuses slices of different
//! campaigns, a slice given twice or a slice missing.

use serde::{Deserialize, Serialize};

use super::summary::BenchInfo;
use super::{Job, RunRow};
use crate::error::SimError;

/// File name of a bench's shard record, in its output directory.
pub const SHARD_FILE: &str = "shard.json";

/// Version of the `shard.json` layout; a merge refuses other versions.
pub const SHARD_FORMAT: u32 = 1;

/// The K-th of N slices of a selection (`K` counts from 1, as Slurm's and Kubernetes' task
/// numbers do once one is added).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This slice, 1 to `count`.
    pub index: usize,
    /// Number of slices.
    pub count: usize,
}

impl Shard {
    /// The whole selection as one slice.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Whether run `i` of the selection (plan order, from 0) belongs to this slice.
    pub fn keeps(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Parses `K/N` with 1 <= K <= N.
pub fn parse_shard(text: &str) -> Result<Shard, SimError> {
    let err = |m: &str| SimError::Selection(format!("shard '{text}': {m}"));
    let (k, n) = text.split_once('/').ok_or_else(|| err("expected K/N, e.g. 3/8"))?;
    let parse =
        |s: &str, what: &str| s.trim().parse::<usize>().map_err(|_| err(&format!("{what} is not a whole number")));
    let (index, count) = (parse(k, "K")?, parse(n, "N")?);
    if count == 0 || index == 0 || index > count {
        return Err(err("K must be between 1 and N, and N at least 1"));
    }
    Ok(Shard { index, count })
}

/// The runs of `jobs` (the whole selection in plan order) that `shard` makes, with their index
/// in the selection.
pub fn select(jobs: &[Job], shard: Shard) -> Vec<(usize, Job)> {
    jobs.iter().enumerate().filter(|(i, _)| shard.keeps(*i)).map(|(i, j)| (i, j.clone())).collect()
}

/// A digest of the whole selection (every run's directory name, in plan order): two shards
/// belong to one campaign only if their digests agree. FNV-1a, 64 bits, as hexadecimal: stable
/// across builds and platforms, unlike the standard library's hasher.
pub fn selection_digest(jobs: &[Job]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for j in jobs {
        for b in j.dir_name().bytes().chain([b'\n']) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// One run's row with its index in the whole selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndexedRow {
    /// Index in the selection's plan order, from 0.
    pub index: usize,
    /// What the run gave.
    pub row: RunRow,
}

/// `shard.json`: what one bench (one slice) made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardRecord {
    /// [`SHARD_FORMAT`].
    pub format: u32,
    /// The slice.
    pub shard: Shard,
    /// Runs in the whole selection (all slices).
    pub selected: u64,
    /// [`selection_digest`] of the whole selection.
    pub digest: String,
    /// The slice's elapsed wall time \[s\].
    pub wall_s: f64,
    /// Whether the slice was interrupted.
    pub interrupted: bool,
    /// The slice's parallel jobs.
    pub jobs: usize,
    /// The runs that ended, in plan order.
    pub rows: Vec<IndexedRow>,
}

impl ShardRecord {
    /// Parses a `shard.json`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let r: Self = serde_json::from_str(text).map_err(|e| format!("malformed {SHARD_FILE}: {e}"))?;
        if r.format != SHARD_FORMAT {
            return Err(format!("{SHARD_FILE} format {} (this sim-feeder reads {SHARD_FORMAT})", r.format));
        }
        Ok(r)
    }

    /// As JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":{:?}}}", e.to_string()))
    }
}

/// The whole campaign from its slices: the rows in plan order and the bench figures (elapsed
/// time: the longest slice's, as when they run side by side; jobs: all slices' together).
/// Errors name what does not fit: slices of different campaigns or counts, a slice given twice,
/// a missing slice, or rows outside their slice.
pub fn merge(records: &[ShardRecord]) -> Result<(Vec<RunRow>, BenchInfo), SimError> {
    let err = |m: String| SimError::Selection(format!("merge: {m}"));
    let first = records.first().ok_or_else(|| err("no shard given".into()))?;
    let count = first.shard.count;
    let mut seen = vec![false; count];
    for r in records {
        if r.shard.count != count || r.selected != first.selected || r.digest != first.digest {
            return Err(err(format!(
                "shard {} is of another campaign ({} runs, digest {}) than shard {} ({} runs, digest {})",
                r.shard, r.selected, r.digest, first.shard, first.selected, first.digest
            )));
        }
        let slot = &mut seen[r.shard.index - 1];
        if *slot {
            return Err(err(format!("shard {} given twice", r.shard)));
        }
        *slot = true;
        if let Some(x) = r.rows.iter().find(|x| !r.shard.keeps(x.index) || x.index as u64 >= r.selected) {
            return Err(err(format!(
                "shard {} holds run {} ({}), which is not its own",
                r.shard,
                x.index,
                x.row.job.title()
            )));
        }
    }
    if let Some(k) = seen.iter().position(|s| !s) {
        return Err(err(format!("shard {}/{count} is missing", k + 1)));
    }
    let mut rows: Vec<&IndexedRow> = records.iter().flat_map(|r| &r.rows).collect();
    rows.sort_by_key(|x| x.index);
    let info = BenchInfo {
        wall_s: records.iter().map(|r| r.wall_s).fold(0.0, f64::max),
        planned: first.selected,
        interrupted: records.iter().any(|r| r.interrupted),
        jobs: records.iter().map(|r| r.jobs).sum(),
    };
    Ok((rows.into_iter().map(|x| x.row.clone()).collect(), info))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::render::{runs_csv, summary_json};
    use crate::bench::summary::Summary;
    use crate::bench::summary::tests::rows;

    #[test]
    fn shards_parse_as_k_of_n_and_nonsense_is_refused() {
        assert_eq!(parse_shard("3/8").unwrap(), Shard { index: 3, count: 8 });
        assert_eq!(parse_shard("1/1").unwrap(), Shard::WHOLE);
        for bad in ["0/4", "5/4", "1/0", "3", "a/4", "1/b", ""] {
            let e = parse_shard(bad).unwrap_err().to_string();
            assert!(e.contains(&format!("shard '{bad}'")), "{e}");
        }
    }

    #[test]
    fn the_slices_are_disjoint_round_robin_and_cover_the_selection() {
        let jobs: Vec<Job> = rows().into_iter().map(|r| r.job).collect();
        assert!(jobs.len() >= 4);
        let mut all: Vec<usize> =
            (1..=3).flat_map(|k| select(&jobs, Shard { index: k, count: 3 })).map(|(i, _)| i).collect();
        all.sort_unstable();
        assert_eq!(all, (0..jobs.len()).collect::<Vec<_>>());
        let second: Vec<usize> = select(&jobs, Shard { index: 2, count: 3 }).into_iter().map(|(i, _)| i).collect();
        assert!(second.iter().all(|i| i % 3 == 1));
        assert_ne!(selection_digest(&jobs), selection_digest(&jobs[1..]));
    }

    /// The records of `rows` split `count` ways, as the slices' benches write them.
    fn split(rows: &[RunRow], count: usize) -> Vec<ShardRecord> {
        let jobs: Vec<Job> = rows.iter().map(|r| r.job.clone()).collect();
        (1..=count)
            .map(|index| {
                let shard = Shard { index, count };
                ShardRecord {
                    format: SHARD_FORMAT,
                    shard,
                    selected: rows.len() as u64,
                    digest: selection_digest(&jobs),
                    wall_s: 10.0 * index as f64,
                    interrupted: false,
                    jobs: 2,
                    rows: rows
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| shard.keeps(*i))
                        .map(|(index, row)| IndexedRow { index, row: row.clone() })
                        .collect(),
                }
            })
            .collect()
    }

    #[test]
    fn merged_slices_give_the_outputs_of_the_whole_bench() {
        let rows = rows();
        let mut records = split(&rows, 3);
        records.reverse(); // the order the slices are named in does not matter
        let records: Vec<ShardRecord> =
            records.iter().map(|r| ShardRecord::parse(&r.to_json()).expect("round trip")).collect();
        let (merged, info) = merge(&records).unwrap();
        assert_eq!(merged, rows);
        assert_eq!(runs_csv(&merged).unwrap(), runs_csv(&rows).unwrap());
        assert_eq!((info.planned, info.jobs, info.wall_s, info.interrupted), (rows.len() as u64, 6, 30.0, false));
        let whole = BenchInfo { wall_s: 30.0, planned: rows.len() as u64, interrupted: false, jobs: 6 };
        assert_eq!(summary_json(&Summary::new(&merged, info)), summary_json(&Summary::new(&rows, whole)));
    }

    #[test]
    fn a_merge_refuses_missing_doubled_foreign_and_misplaced_slices() {
        let rows = rows();
        let records = split(&rows, 3);
        let msg = |r: &[ShardRecord]| merge(r).unwrap_err().to_string();
        assert!(msg(&records[..2]).contains("shard 3/3 is missing"));
        assert!(msg(&[records[0].clone(), records[0].clone(), records[2].clone()]).contains("given twice"));
        let mut foreign = records.clone();
        foreign[1].digest = "0".repeat(16);
        assert!(msg(&foreign).contains("another campaign"));
        let mut misplaced = records.clone();
        let stray = misplaced[0].rows[0].clone();
        misplaced[1].rows.push(stray);
        assert!(msg(&misplaced).contains("not its own"));
        assert!(msg(&[]).contains("no shard"));
        let mut future = records[0].clone();
        future.format = SHARD_FORMAT + 1;
        assert!(ShardRecord::parse(&future.to_json()).unwrap_err().contains("format"));
    }
}
