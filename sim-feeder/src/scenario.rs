//! Scenario files: the benchmark's CSV (family, seed, map, known_map, start_x, start_y,
//! start_yaw, goal_x, goal_y). Extra columns are kept, in order, and carried into results. Map
//! paths are relative to the CSV's directory.

use std::path::{Path, PathBuf};

use interfaces::msg::Pose2D;

use crate::error::SimError;

/// Columns every scenario file has.
pub const REQUIRED_COLUMNS: [&str; 9] =
    ["family", "seed", "map", "known_map", "start_x", "start_y", "start_yaw", "goal_x", "goal_y"];

/// Largest scenario file accepted \[bytes\].
pub const MAX_SCENARIO_BYTES: u64 = 16 << 20;

/// One scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Family (dense, campus, office, sector, ...).
    pub family: String,
    /// Seed within the family.
    pub seed: u64,
    /// World map YAML (resolved against the CSV's directory).
    pub map: PathBuf,
    /// Known static map YAML for the global planner (resolved likewise).
    pub known_map: PathBuf,
    /// Start pose in the map frame.
    pub start: Pose2D,
    /// Goal position in the map frame \[m\].
    pub goal: (f64, f64),
    /// Further columns of the row, as (header, value), in file order.
    pub extra: Vec<(String, String)>,
}

/// Parses scenario CSV text; `path` names the file in errors and anchors relative map paths.
pub fn parse_scenarios(text: &str, path: &Path) -> Result<Vec<Scenario>, SimError> {
    let err = |message: String| SimError::Scenario { path: path.to_owned(), message };
    let base = path.parent().unwrap_or(Path::new("."));
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| err(format!("header: {e}")))?.clone();
    let mut index = [0usize; 9];
    for (slot, name) in index.iter_mut().zip(REQUIRED_COLUMNS) {
        *slot = headers.iter().position(|h| h == name).ok_or_else(|| {
            err(format!("missing column '{name}' (the header is: {})", headers.iter().collect::<Vec<_>>().join(",")))
        })?;
    }
    let mut out = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let line = i + 2;
        let record = record.map_err(|e| err(format!("line {line}: {e}")))?;
        let field = |col: usize| record.get(index[col]).unwrap_or("");
        let number = |col: usize| -> Result<f64, SimError> {
            let v = field(col);
            v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                err(format!("line {line}, column '{}': '{v}' is not a finite number", REQUIRED_COLUMNS[col]))
            })
        };
        let seed = field(1)
            .parse::<u64>()
            .map_err(|_| err(format!("line {line}, column 'seed': '{}' is not a non-negative integer", field(1))))?;
        let map_path = |col: usize| -> Result<PathBuf, SimError> {
            let v = field(col);
            if v.is_empty() {
                return Err(err(format!("line {line}, column '{}' is empty", REQUIRED_COLUMNS[col])));
            }
            Ok(base.join(v))
        };
        let extra = headers
            .iter()
            .enumerate()
            .filter(|(j, _)| !index.contains(j))
            .map(|(j, h)| (h.to_owned(), record.get(j).unwrap_or("").to_owned()))
            .collect();
        out.push(Scenario {
            family: field(0).to_owned(),
            seed,
            map: map_path(2)?,
            known_map: map_path(3)?,
            start: Pose2D { x: number(4)?, y: number(5)?, yaw: number(6)? },
            goal: (number(7)?, number(8)?),
            extra,
        });
    }
    Ok(out)
}

/// Reads and parses a scenario file.
pub fn load_scenarios(path: &Path) -> Result<Vec<Scenario>, SimError> {
    // A regular file only, and at most the limit read (not trusting the reported size).
    let text = interfaces::config::read_text_limited(path, MAX_SCENARIO_BYTES)
        .map_err(|e| SimError::Scenario { path: path.to_owned(), message: e.to_string() })?;
    parse_scenarios(&text, path)
}

/// The scenario of `family` and `seed`.
pub fn find<'a>(scenarios: &'a [Scenario], family: &str, seed: u64, path: &Path) -> Result<&'a Scenario, SimError> {
    scenarios.iter().find(|s| s.family == family && s.seed == seed).ok_or_else(|| {
        let mut families: Vec<&str> = scenarios.iter().map(|s| s.family.as_str()).collect();
        families.dedup();
        SimError::Scenario {
            path: path.to_owned(),
            message: format!("no scenario with family '{family}' and seed {seed} (families: {})", families.join(", ")),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const CSV: &str = "family,seed,map,known_map,start_x,start_y,start_yaw,goal_x,goal_y,note\n\
        dense,0,dense_0.yaml,dense_known.yaml,-9.0,6.2,0.0,8.0,4.6,first\n\
        sector, 3 ,sector.yaml,sector_known.yaml,-9,-4.7,0,9,0.8,\n";

    #[test]
    fn rows_parse_with_paths_relative_to_the_file_and_extra_columns_kept() {
        let s = parse_scenarios(CSV, Path::new("/data/bench/scenarios.csv")).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].map, Path::new("/data/bench/dense_0.yaml"));
        assert_eq!(s[0].start, Pose2D { x: -9.0, y: 6.2, yaw: 0.0 });
        assert_eq!(s[0].extra, vec![("note".to_owned(), "first".to_owned())]);
        let p = Path::new("x.csv");
        assert_eq!(find(&s, "sector", 3, p).unwrap().goal, (9.0, 0.8));
        let e = find(&s, "campus", 0, p).unwrap_err().to_string();
        assert!(e.contains("campus") && e.contains("dense, sector"), "{e}");
    }

    #[test]
    fn malformed_files_name_the_line_and_column() {
        let p = Path::new("bad.csv");
        let e = parse_scenarios("family,seed,map\ndense,0,a.yaml\n", p).unwrap_err().to_string();
        assert!(e.contains("bad.csv") && e.contains("known_map"), "{e}");
        let e = parse_scenarios(&CSV.replace("-9.0,6.2", "-9.0,nan"), p).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("start_y"), "{e}");
        let e = parse_scenarios(&CSV.replace("sector, 3 ", "sector,-3"), p).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("seed"), "{e}");
        let e = parse_scenarios(&CSV.replace(",first", ""), p).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
    }

    #[test]
    fn the_bundled_scenarios_load_and_their_maps_exist() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds/scenarios.csv");
        let s = load_scenarios(&path).unwrap();
        assert_eq!(s.len(), 280);
        for sc in &s {
            assert!(sc.map.exists() && sc.known_map.exists(), "{sc:?}");
        }
        assert!(
            load_scenarios(Path::new("/nonexistent/s.csv")).unwrap_err().to_string().contains("/nonexistent/s.csv")
        );
    }
}
