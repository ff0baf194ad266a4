//! Fuzzing of map loading (`interfaces::map::OccupancyMap::load`, which the simulator's world
//! and the planner's known map both use): generated and mutated map_server YAML files, PNG images
//! (every bit depth and colour type, broken chunks, bit flips, truncation) and PGM images, and
//! hostile files (huge dimensions, oversized YAML, YAML bombs, path tricks). Loading must return
//! a map or an error naming the file, never panic, and never allocate for dimensions beyond the
//! limits.
//!
//! Case count: `PGAP_FUZZ_CASES` (see fuzz_support).

mod fuzz_support;

use std::path::{Path, PathBuf};

use fuzz_support::{CaseCounter, cases, config, grey_png, png, png_chunk};
use interfaces::map::{FREE, MAX_MAP_CELLS, MAX_YAML_BYTES, MapError, OCCUPIED, OccupancyMap, UNKNOWN};
use pgap_tests::sim::Scratch;
use proptest::prelude::*;

const GOOD_YAML: &str =
    "image: m.png\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

/// Checks what a load returned: a consistent map, or an error naming a file. `names` are the
/// expected file names; a mutation may also rename the image, so a path inside `dir` counts too.
fn check_result(r: &Result<OccupancyMap, MapError>, dir: &Path, names: &[&str]) -> Result<(), TestCaseError> {
    match r {
        Ok(m) => {
            prop_assert!(m.width() > 0 && m.height() > 0);
            prop_assert!((m.width() * m.height()) as u64 <= MAX_MAP_CELLS);
            prop_assert_eq!(m.cells().len(), m.width() * m.height());
            prop_assert!(m.resolution().is_finite() && m.resolution() > 0.0);
            prop_assert!(m.origin().0.is_finite() && m.origin().1.is_finite());
            prop_assert!(m.cells().iter().all(|&c| c == FREE || c == OCCUPIED || c == UNKNOWN));
        }
        Err(e) => {
            let msg = e.to_string();
            let dir = dir.display().to_string();
            prop_assert!(
                names.iter().any(|n| msg.contains(n)) || msg.contains(&dir),
                "the error names no file: {}",
                msg
            );
        }
    }
    Ok(())
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// A YAML value for each field: sensible ones and every kind of wrong one.
fn field_value(field: &'static str) -> BoxedStrategy<Option<String>> {
    let numbers = prop_oneof![
        Just(".nan".to_string()),
        Just(".inf".to_string()),
        Just("-.inf".to_string()),
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("1e308".to_string()),
        Just("1e-308".to_string()),
        Just("\"text\"".to_string()),
        Just("[1, 2]".to_string()),
        Just("{a: 1}".to_string()),
        Just("~".to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<i64>().prop_map(|v| v.to_string()),
    ];
    let s: BoxedStrategy<String> = match field {
        "image" => prop_oneof![
            4 => Just("m.png".to_string()),
            2 => Just("m.pgm".to_string()),
            1 => Just("./m.png".to_string()),
            1 => Just("missing.png".to_string()),
            1 => Just("../m.png".to_string()),
            1 => Just("/etc/passwd".to_string()),
            1 => Just("sub/../m.png".to_string()),
            1 => Just("\"\"".to_string()),
            1 => Just(".".to_string()),
            1 => Just("\"m.png\\0x\"".to_string()),
            1 => Just("a".repeat(5000)),
            1 => Just("[m.png]".to_string()),
        ]
        .boxed(),
        "resolution" => prop_oneof![4 => Just("0.05".to_string()), 1 => Just("1e-9".to_string()), 3 => numbers].boxed(),
        "origin" => prop_oneof![
            4 => Just("[-1.0, -2.0, 0.0]".to_string()),
            1 => Just("[1.0]".to_string()),
            1 => Just("[]".to_string()),
            1 => Just("[0, 0, 0.5]".to_string()),
            1 => Just("[.nan, 0, 0]".to_string()),
            1 => Just("[1e308, -1e308, 0]".to_string()),
            1 => Just("[0, 0, 0, 0]".to_string()),
            2 => numbers,
        ]
        .boxed(),
        "negate" => prop_oneof![4 => Just("0".to_string()), 2 => Just("1".to_string()), 2 => numbers].boxed(),
        "occupied_thresh" | "free_thresh" => {
            prop_oneof![4 => (0.0..=1.0f64).prop_map(|v| v.to_string()), 2 => numbers].boxed()
        }
        "mode" => prop_oneof![Just("trinary".to_string()), Just("scale".to_string()), Just("raw".to_string()), numbers]
            .boxed(),
        _ => numbers.boxed(),
    };
    // Leave a field out now and then (mode is optional, the rest is required).
    prop_oneof![8 => s.prop_map(Some), 1 => Just(None)].boxed()
}

/// A YAML file: every field drawn at random, or (to reach the accepting path and the checks on
/// loaded maps often) the good file with one field replaced or left out.
fn yaml_text() -> impl Strategy<Value = String> {
    const FIELDS: [&str; 7] = ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"];
    let one_field = (0..FIELDS.len()).prop_flat_map(|i| {
        field_value(FIELDS[i]).prop_map(move |v| {
            let mut y: String =
                GOOD_YAML.lines().filter(|l| !l.starts_with(FIELDS[i])).map(|l| format!("{l}\n")).collect();
            if let Some(v) = v {
                y.push_str(&format!("{}: {v}\n", FIELDS[i]));
            }
            y
        })
    });
    prop_oneof![1 => Just(GOOD_YAML.to_string()), 2 => one_field, 3 => any_yaml_text()]
}

fn any_yaml_text() -> impl Strategy<Value = String> {
    (
        field_value("image"),
        field_value("resolution"),
        field_value("origin"),
        field_value("negate"),
        field_value("occupied_thresh"),
        field_value("free_thresh"),
        field_value("mode"),
        prop_oneof![4 => Just(String::new()), 1 => Just("unknown_key: 3\n".to_string()), 1 => Just("image: m.pgm\n".to_string())],
    )
        .prop_map(|(image, res, origin, negate, occ, free, mode, extra)| {
            let mut y = String::new();
            for (k, v) in [
                ("image", image),
                ("resolution", res),
                ("origin", origin),
                ("negate", negate),
                ("occupied_thresh", occ),
                ("free_thresh", free),
                ("mode", mode),
            ] {
                if let Some(v) = v {
                    y.push_str(&format!("{k}: {v}\n"));
                }
            }
            y + &extra
        })
}

/// Byte-level mutations: (position fraction, operation, byte).
fn mutations() -> impl Strategy<Value = Vec<(f64, u8, u8)>> {
    prop::collection::vec((0.0..1.0f64, 0u8..4, any::<u8>()), 0..6)
}

fn mutate(mut bytes: Vec<u8>, muts: &[(f64, u8, u8)]) -> Vec<u8> {
    for &(at, op, b) in muts {
        if bytes.is_empty() {
            bytes.push(b);
            continue;
        }
        let i = ((at * bytes.len() as f64) as usize).min(bytes.len() - 1);
        match op {
            0 => bytes[i] ^= 1 << (b % 8),
            1 => bytes[i] = b,
            2 => bytes.insert(i, b),
            _ => bytes.truncate(i),
        }
    }
    bytes
}

/// An image: PNG of any header (bit depth, colour type, interlace, filter bytes, data length)
/// or PGM (binary or ASCII, any maxval), possibly with a mutated header or body.
#[derive(Debug, Clone)]
enum Image {
    /// A well-formed 8-bit greyscale image of random pixels.
    Good {
        w: u32,
        h: u32,
        seed: u64,
    },
    Png {
        w: u32,
        h: u32,
        depth: u8,
        color: u8,
        interlace: u8,
        filter: u8,
        fill: u8,
        extra: i32,
        muts: Vec<(f64, u8, u8)>,
    },
    Pgm {
        magic: &'static str,
        w: u32,
        h: u32,
        maxval: u32,
        fill: u8,
        extra: i32,
        muts: Vec<(f64, u8, u8)>,
    },
}

fn dims() -> impl Strategy<Value = u32> {
    prop_oneof![8 => 1u32..40, 1 => Just(0u32), 1 => Just(u32::MAX), 1 => Just(8001u32), 1 => any::<u32>()]
}

fn image() -> impl Strategy<Value = Image> {
    prop_oneof![
        (1u32..40, 1u32..40, any::<u64>()).prop_map(|(w, h, seed)| Image::Good { w, h, seed }),
        (
            dims(),
            dims(),
            prop_oneof![Just(1u8), Just(2), Just(4), Just(8), Just(16), any::<u8>()],
            prop_oneof![Just(0u8), Just(2), Just(3), Just(4), Just(6), any::<u8>()],
            prop_oneof![4 => Just(0u8), 1 => Just(1u8), 1 => any::<u8>()],
            prop_oneof![6 => Just(0u8), 1 => 0u8..8],
            any::<u8>(),
            prop_oneof![4 => Just(0i32), 1 => -50i32..50],
            prop_oneof![3 => Just(Vec::new()), 1 => mutations()],
        )
            .prop_map(|(w, h, depth, color, interlace, filter, fill, extra, muts)| Image::Png {
                w,
                h,
                depth,
                color,
                interlace,
                filter,
                fill,
                extra,
                muts
            }),
        (
            prop_oneof![Just("P5"), Just("P2"), Just("P6"), Just("P4"), Just("PX")],
            dims(),
            dims(),
            prop_oneof![Just(255u32), Just(65535), Just(0), Just(1), Just(70000), any::<u32>()],
            any::<u8>(),
            prop_oneof![4 => Just(0i32), 1 => -50i32..50],
            prop_oneof![3 => Just(Vec::new()), 1 => mutations()],
        )
            .prop_map(|(magic, w, h, maxval, fill, extra, muts)| Image::Pgm {
                magic,
                w,
                h,
                maxval,
                fill,
                extra,
                muts
            }),
    ]
}

/// Writes an image's bytes; never more than a few hundred kilobytes whatever the header says.
fn image_bytes(img: &Image) -> Vec<u8> {
    // Both sides bounded: a zero width times a huge height is a small product but not a small
    // image (one filter byte per row would be gigabytes).
    let small = |w: u32, h: u32| w <= 4096 && h <= 4096 && w as u64 * h as u64 <= 4096;
    let body_len = |w: u32, h: u32, bytes_per_px: f64, rows_extra: usize, extra: i32| {
        let n = if small(w, h) { (w as f64 * h as f64 * bytes_per_px).ceil() as usize + rows_extra } else { 64 };
        (n as i64 + extra as i64).max(0) as usize
    };
    match img {
        Image::Png { w, h, depth, color, interlace, filter, fill, extra, muts } => {
            let channels = match color {
                2 => 3.0,
                4 => 2.0,
                6 => 4.0,
                _ => 1.0,
            };
            let rows = if small(*w, *h) { *h as usize } else { 0 };
            let mut raw = vec![*fill; body_len(*w, *h, channels * *depth as f64 / 8.0, rows, *extra)];
            let row_len = if *h > 0 { raw.len() / (*h as usize).max(1) } else { 0 };
            if row_len > 0 {
                for r in raw.chunks_mut(row_len) {
                    r[0] = *filter;
                }
            }
            mutate(png(*w, *h, *depth, *color, *interlace, &raw), muts)
        }
        Image::Good { w, h, seed } => {
            let mut rng = pgap_tests::fault::SplitMix(*seed);
            let pixels: Vec<u8> = (0..w * h).map(|_| rng.next_u64() as u8).collect();
            grey_png(*w, *h, &pixels)
        }
        Image::Pgm { magic, w, h, maxval, fill, extra, muts } => {
            let bpp = if *maxval > 255 { 2.0 } else { 1.0 };
            let mut bytes = format!("{magic}\n# fuzz\n{w} {h}\n{maxval}\n").into_bytes();
            if *magic == "P2" {
                let n = body_len(*w, *h, 1.0, 0, *extra);
                bytes.extend(std::iter::repeat_n(format!("{fill} "), n).flat_map(String::into_bytes));
            } else {
                bytes.extend(std::iter::repeat_n(*fill, body_len(*w, *h, bpp, 0, *extra)));
            }
            mutate(bytes, muts)
        }
    }
}

static GENERATED: CaseCounter = CaseCounter::new("fuzz_map generated YAML + image");
static MUTATED_YAML: CaseCounter = CaseCounter::new("fuzz_map mutated YAML bytes");
// Cases that produced a map: the generators must reach the accepting path too, or the checks on
// loaded maps would never run.
static LOADED: CaseCounter = CaseCounter::new("fuzz_map generated cases that loaded a map");

#[test]
fn generated_and_mutated_maps_load_or_fail_with_an_error_naming_the_file() {
    let dir = Scratch::new("fuzzmap");
    let d = dir.0.clone();
    std::fs::create_dir_all(d.join("sub")).unwrap();
    proptest!(config(cases(1.0)), |(yaml in yaml_text(), png_img in image(), pgm_img in image(), yaml_muts in prop_oneof![3 => Just(Vec::new()), 1 => mutations()])| {
        GENERATED.hit();
        let yaml = mutate(yaml.into_bytes(), &yaml_muts);
        let p = write(&d, "m.yaml", &yaml);
        write(&d, "m.png", &image_bytes(&png_img));
        write(&d, "m.pgm", &image_bytes(&pgm_img));
        let r = OccupancyMap::load(&p);
        if r.is_ok() {
            LOADED.hit();
        }
        check_result(&r, &d, &["m.yaml", "m.png", "m.pgm", "missing.png", "passwd"])?;
    });
    GENERATED.report();
    LOADED.report();
    assert!(LOADED.get() > 0, "no generated case loaded a map: the generator only exercises refusals");
}

#[test]
fn bit_flips_of_a_good_yaml_never_panic() {
    let dir = Scratch::new("fuzzyaml");
    let d = dir.0.clone();
    write(&d, "m.png", &grey_png(4, 3, &[0, 254, 205, 100, 254, 254, 0, 0, 254, 254, 254, 254]));
    proptest!(config(cases(2.0)), |(muts in prop::collection::vec((0.0..1.0f64, 0u8..4, any::<u8>()), 1..12))| {
        MUTATED_YAML.hit();
        let p = write(&d, "m.yaml", &mutate(GOOD_YAML.as_bytes().to_vec(), &muts));
        check_result(&OccupancyMap::load(&p), &d, &["m.yaml", "m.png"])?;
    });
    MUTATED_YAML.report();
}

#[test]
fn a_good_map_loads_with_its_cells() {
    let dir = Scratch::new("goodmap");
    write(&dir.0, "m.png", &grey_png(3, 2, &[0, 254, 205, 254, 254, 254]));
    let m = OccupancyMap::load(&write(&dir.0, "m.yaml", GOOD_YAML.as_bytes())).unwrap();
    assert_eq!((m.width(), m.height()), (3, 2));
    assert_eq!((m.get(0, 1), m.get(1, 1), m.get(2, 1), m.get(0, 0)), (OCCUPIED, FREE, UNKNOWN, FREE));
}

fn load_err(dir: &Path, yaml: &str) -> String {
    let p = write(dir, "h.yaml", yaml.as_bytes());
    match OccupancyMap::load(&p) {
        Ok(m) => {
            panic!("loaded a hostile map ({} x {}) from:\n{}", m.width(), m.height(), &yaml[..yaml.len().min(300)])
        }
        Err(e) => e.to_string(),
    }
}

#[test]
fn hostile_map_files_are_refused_with_a_clear_error() {
    let dir = Scratch::new("hostilemap");
    let d = &dir.0;
    let yaml_for = |image: &str| GOOD_YAML.replace("m.png", image);

    // Dimensions beyond the limit, in headers without (much) data: refused before decoding.
    let mut huge = png(100_000, 100_000, 8, 0, 0, &[0; 16]);
    write(d, "huge.png", &huge);
    let e = load_err(d, &yaml_for("huge.png"));
    assert!(e.contains("huge.png") && e.contains("100000 x 100000") && e.contains("at most"), "{e}");
    huge = png(8001, 8000, 8, 0, 0, &[0; 16]);
    write(d, "over.png", &huge);
    let e = load_err(d, &yaml_for("over.png"));
    assert!(e.contains("8001 x 8000"), "{e}");
    write(d, "wide.png", &png(u32::MAX, 1, 8, 0, 0, &[0; 16]));
    let e = load_err(d, &yaml_for("wide.png"));
    assert!(e.contains("wide.png"), "{e}");
    write(d, "huge.pgm", b"P5\n100000 100000\n255\n\0\0\0\0");
    let e = load_err(d, &yaml_for("huge.pgm"));
    assert!(e.contains("huge.pgm") && e.contains("100000 x 100000"), "{e}");
    write(d, "wide.pgm", b"P5\n4294967295 2\n255\n\0\0\0\0");
    let e = load_err(d, &yaml_for("wide.pgm"));
    assert!(e.contains("wide.pgm"), "{e}");
    // Exactly at the limit in the header but no data behind it: an image error, and the decoder
    // may not take more than the limit's worth of memory.
    write(d, "limit.png", &png(8000, 8000, 8, 0, 0, &[0; 16]));
    let e = load_err(d, &yaml_for("limit.png"));
    assert!(e.contains("limit.png"), "{e}");
    // A PNG whose IDAT claims more than the file holds.
    let mut cut = grey_png(20, 20, &[254; 400]);
    cut.truncate(cut.len() - 30);
    write(d, "cut.png", &cut);
    let e = load_err(d, &yaml_for("cut.png"));
    assert!(e.contains("cut.png"), "{e}");
    // A chunk length of 4 GiB.
    let mut bad_len = b"\x89PNG\r\n\x1a\n".to_vec();
    png_chunk(&mut bad_len, b"IHDR", &[0, 0, 0, 4, 0, 0, 0, 4, 8, 0, 0, 0, 0]);
    bad_len.extend_from_slice(&u32::MAX.to_be_bytes());
    bad_len.extend_from_slice(b"IDAT\0\0\0\0");
    write(d, "len.png", &bad_len);
    let e = load_err(d, &yaml_for("len.png"));
    assert!(e.contains("len.png"), "{e}");

    // A YAML file above the size limit.
    let big = format!("{GOOD_YAML}# {}\n", "x".repeat(MAX_YAML_BYTES as usize));
    let e = load_err(d, &big);
    assert!(e.contains("h.yaml") && e.contains("bytes"), "{e}");

    // Path tricks: the image must stay inside the YAML's directory.
    write(d, "m.png", &grey_png(2, 2, &[0, 254, 254, 0]));
    for trick in ["../m.png", "/etc/passwd", "sub/../../m.png", "sub/../m.png", "..", "/dev/zero", "/proc/self/mem"] {
        let e = load_err(d, &yaml_for(trick));
        assert!(e.contains("h.yaml") && e.contains("image"), "{trick}: {e}");
    }
    // Not an image: a directory, a text file, an empty file, a name too long for the system.
    // "." passes the lexical check (it stays inside the directory) and resolves to the directory
    // itself, which cannot be read as an image.
    std::fs::create_dir_all(d.join("adir")).unwrap();
    write(d, "text.png", b"image: not really\n");
    write(d, "empty.png", b"");
    for (name, expect) in [("adir", "adir"), ("text.png", "text.png"), ("empty.png", "empty.png"), (".", "cannot read")]
    {
        let e = load_err(d, &yaml_for(name));
        assert!(e.contains(expect), "{name}: {e}");
    }
    let long = "n".repeat(5000);
    let e = load_err(d, &yaml_for(&long));
    assert!(e.contains("nnnn"), "{e}");

    // YAML bombs within the size limit: exponential aliases and deep nesting.
    let mut bomb = String::from("a: &a [x, x, x, x, x, x, x, x, x, x]\n");
    for k in 1..12 {
        bomb.push_str(&format!(
            "{n}: &{n} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n",
            n = (b'a' + k) as char,
            p = (b'a' + k - 1) as char
        ));
    }
    // Under keys the loader does not read, the aliases are skipped without being expanded and
    // the map loads (map_server ignores unknown keys too); the point is that it returns at once.
    let p = write(d, "h.yaml", format!("{GOOD_YAML}{bomb}").as_bytes());
    let m = OccupancyMap::load(&p).expect("a map with an unread alias bomb loads");
    assert_eq!((m.width(), m.height()), (2, 2));
    // As the value of a field the loader reads, it is refused naming the file and the field.
    let e = load_err(d, &format!("{}{bomb}origin: *l\n", GOOD_YAML.replace("origin: [-1.0, -2.0, 0.0]\n", "")));
    assert!(e.contains("h.yaml") && e.contains("origin"), "{e}");
    // Deep nesting: skipped under an unread key (no stack overflow), refused in a read field.
    let deep = format!("{}1{}", "[".repeat(20_000), "]".repeat(20_000));
    let p = write(d, "h.yaml", format!("{GOOD_YAML}x: {deep}\n").as_bytes());
    assert!(OccupancyMap::load(&p).is_ok());
    let e = load_err(d, &GOOD_YAML.replace("[-1.0, -2.0, 0.0]", &deep));
    assert!(e.contains("h.yaml") && e.contains("origin"), "{e}");
    let e = load_err(d, &format!("image: m.png\nresolution: {}0.05{}\n", "{a: ".repeat(10_000), "}".repeat(10_000)));
    assert!(e.contains("h.yaml"), "{e}");
    // The YAML path itself is not a file.
    let e = OccupancyMap::load(d).unwrap_err().to_string();
    assert!(!e.is_empty());
}

#[test]
fn a_symlink_inside_the_map_directory_is_followed_but_a_non_image_target_is_refused() {
    // The path check is lexical: a link inside the directory may point anywhere. What it points
    // to must still decode as an image, so e.g. /etc/passwd is refused as a corrupt image.
    let dir = Scratch::new("symlinkmap");
    std::os::unix::fs::symlink("/etc/passwd", dir.0.join("link.png")).unwrap();
    let e = load_err(&dir.0, &GOOD_YAML.replace("m.png", "link.png"));
    assert!(e.contains("link.png"), "{e}");
}
