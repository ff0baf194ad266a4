//! ROS map_server occupancy maps (YAML + PNG/PGM): the world files of the simulator and the known
//! maps of the global planner share this one loader.
//!
//! Format: the YAML gives `image` (relative to the YAML file), `resolution` [m/pixel], `origin`
//! ([x, y, yaw] of the lower-left pixel; yaw must be 0), `negate`, `occupied_thresh`,
//! `free_thresh`. Pixel value v has occupancy p = (255 - v) / 255 (p = v / 255 with negate);
//! p > occupied_thresh is occupied, p < free_thresh is free, anything else unknown. Image row 0 is
//! the top of the map (largest y); [`OccupancyMap`] stores row 0 at the bottom so that cell
//! (ix, iy) grows with (x, y).
//!
//! Hostile files are refused before any large allocation: the YAML is limited in size, the image
//! dimensions are read from its header and bounded, and the image path may not leave the YAML's
//! directory.

use std::path::{Component, Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

use crate::config::LimitedReadError;

/// Largest accepted map, in cells (e.g. 8000 x 8000 at 2 cm is a 160 m square).
pub const MAX_MAP_CELLS: u64 = 64_000_000;
/// Largest accepted YAML file \[bytes\].
pub const MAX_YAML_BYTES: u64 = 64 * 1024;
/// Largest accepted image file \[bytes\]: a 16-bit PGM of [`MAX_MAP_CELLS`] with room to spare.
pub const MAX_IMAGE_BYTES: u64 = 4 * MAX_MAP_CELLS;

/// Cell value: free space.
pub const FREE: u8 = 0;
/// Cell value: occupied.
pub const OCCUPIED: u8 = 100;
/// Cell value: unknown.
pub const UNKNOWN: u8 = 255;

/// A map could not be loaded; every variant names the file, and the field where one is at fault.
#[derive(Debug, Error)]
pub enum MapError {
    /// A file could not be read.
    #[error("cannot read map file '{path}'")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The YAML is malformed, or a field is missing or of the wrong type.
    #[error("map file '{path}': {message}")]
    Yaml {
        /// The YAML file.
        path: PathBuf,
        /// The parser's message, naming the field.
        message: String,
    },
    /// A field has a value outside its valid range.
    #[error("map file '{path}': field '{field}' {message}")]
    Field {
        /// The YAML file.
        path: PathBuf,
        /// The field.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The image is corrupt or of an unsupported format.
    #[error("map image '{path}': {message}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The file or the image is larger than the limits.
    #[error("map file '{path}': {message}")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Which limit.
        message: String,
    },
}

#[derive(Debug, Deserialize)]
struct MapYaml {
    image: String,
    resolution: f64,
    origin: Vec<f64>,
    #[serde(default)]
    negate: u8,
    occupied_thresh: f64,
    free_thresh: f64,
    #[serde(default)]
    mode: Option<String>,
}

/// An occupancy grid: row 0 at the bottom (smallest y).
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyMap {
    width: usize,
    height: usize,
    resolution: f64,
    origin_x: f64,
    origin_y: f64,
    cells: Vec<u8>,
}

impl OccupancyMap {
    /// A map of `width` x `height` cells of `resolution` metres, lower-left corner at
    /// (`origin_x`, `origin_y`), every cell `fill`.
    pub fn new(width: usize, height: usize, resolution: f64, origin_x: f64, origin_y: f64, fill: u8) -> Self {
        Self { width, height, resolution, origin_x, origin_y, cells: vec![fill; width * height] }
    }

    /// Loads a map_server YAML file and its image.
    pub fn load(yaml_path: &Path) -> Result<Self, MapError> {
        let text = match crate::config::read_text_limited(yaml_path, MAX_YAML_BYTES) {
            Ok(t) => t,
            Err(LimitedReadError::TooLarge { max }) => {
                return Err(MapError::TooLarge {
                    path: yaml_path.to_owned(),
                    message: format!("more than the {max} bytes allowed for a map YAML"),
                });
            }
            Err(LimitedReadError::Io(source)) => return Err(MapError::Read { path: yaml_path.to_owned(), source }),
        };
        let meta: MapYaml = serde_norway::from_str(&text)
            .map_err(|e| MapError::Yaml { path: yaml_path.to_owned(), message: e.to_string() })?;
        let field = |field, message: String| MapError::Field { path: yaml_path.to_owned(), field, message };
        if !(meta.resolution.is_finite() && meta.resolution > 0.0) {
            return Err(field("resolution", format!("is {}, must be a positive number of metres", meta.resolution)));
        }
        if meta.origin.len() != 3 || meta.origin.iter().any(|v| !v.is_finite()) {
            return Err(field("origin", format!("is {:?}, must be [x, y, yaw] of finite numbers", meta.origin)));
        }
        if meta.origin[2] != 0.0 {
            return Err(field("origin", format!("has yaw {}, only 0 is supported", meta.origin[2])));
        }
        if meta.negate > 1 {
            return Err(field("negate", format!("is {}, must be 0 or 1", meta.negate)));
        }
        let unit = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        if !unit(meta.occupied_thresh) {
            return Err(field("occupied_thresh", format!("is {}, must be within [0, 1]", meta.occupied_thresh)));
        }
        if !unit(meta.free_thresh) || meta.free_thresh > meta.occupied_thresh {
            return Err(field(
                "free_thresh",
                format!("is {}, must be within [0, occupied_thresh = {}]", meta.free_thresh, meta.occupied_thresh),
            ));
        }
        if let Some(mode) = meta.mode.as_deref()
            && mode != "trinary"
        {
            return Err(field("mode", format!("is '{mode}', only 'trinary' is supported")));
        }
        let image_path = resolve_image(yaml_path, &meta.image).map_err(|m| field("image", m))?;
        let grey = decode_image(&image_path)?;
        let (width, height) = (grey.width() as usize, grey.height() as usize);
        let mut cells = vec![UNKNOWN; width * height];
        for (row, pixels) in grey.rows().enumerate() {
            // Image row 0 is the top of the map.
            let iy = height - 1 - row;
            for (ix, px) in pixels.enumerate() {
                let v = px.0[0] as f64;
                let p = if meta.negate == 1 { v / 255.0 } else { (255.0 - v) / 255.0 };
                cells[iy * width + ix] = if p > meta.occupied_thresh {
                    OCCUPIED
                } else if p < meta.free_thresh {
                    FREE
                } else {
                    UNKNOWN
                };
            }
        }
        Ok(Self {
            width,
            height,
            resolution: meta.resolution,
            origin_x: meta.origin[0],
            origin_y: meta.origin[1],
            cells,
        })
    }

    /// Width \[cells\].
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height \[cells\].
    pub fn height(&self) -> usize {
        self.height
    }

    /// Cell size \[m\].
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// World position of the lower-left corner of cell (0, 0) \[m\].
    pub fn origin(&self) -> (f64, f64) {
        (self.origin_x, self.origin_y)
    }

    /// Cell values, row-major, row 0 at the bottom.
    pub fn cells(&self) -> &[u8] {
        &self.cells
    }

    /// Value of cell (ix, iy); out of the map reads as unknown.
    #[inline]
    pub fn get(&self, ix: i64, iy: i64) -> u8 {
        if ix < 0 || iy < 0 || ix >= self.width as i64 || iy >= self.height as i64 {
            UNKNOWN
        } else {
            self.cells[iy as usize * self.width + ix as usize]
        }
    }

    /// Sets cell (ix, iy); ignored outside the map.
    pub fn set(&mut self, ix: i64, iy: i64, value: u8) {
        if ix >= 0 && iy >= 0 && (ix as usize) < self.width && (iy as usize) < self.height {
            self.cells[iy as usize * self.width + ix as usize] = value;
        }
    }

    /// True if cell (ix, iy) is occupied.
    #[inline]
    pub fn is_occupied(&self, ix: i64, iy: i64) -> bool {
        self.get(ix, iy) == OCCUPIED
    }

    /// Cell containing world point (x, y), possibly outside the map.
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> (i64, i64) {
        (((x - self.origin_x) / self.resolution).floor() as i64, ((y - self.origin_y) / self.resolution).floor() as i64)
    }

    /// World position of the centre of cell (ix, iy).
    #[inline]
    pub fn cell_center(&self, ix: i64, iy: i64) -> (f64, f64) {
        (self.origin_x + (ix as f64 + 0.5) * self.resolution, self.origin_y + (iy as f64 + 0.5) * self.resolution)
    }

    /// True if (ix, iy) lies in the map.
    #[inline]
    pub fn contains(&self, ix: i64, iy: i64) -> bool {
        ix >= 0 && iy >= 0 && (ix as usize) < self.width && (iy as usize) < self.height
    }
}

/// The image path of a map YAML: relative to the YAML's directory, and never outside it.
fn resolve_image(yaml_path: &Path, image: &str) -> Result<PathBuf, String> {
    let rel = Path::new(image);
    if image.is_empty() {
        return Err("is empty".into());
    }
    if rel.is_absolute() || rel.components().any(|c| !matches!(c, Component::Normal(_) | Component::CurDir)) {
        return Err(format!("is '{image}': must be a path inside the YAML's directory (no '/' or '..' prefix)"));
    }
    Ok(yaml_path.parent().unwrap_or(Path::new(".")).join(rel))
}

fn decode_image(path: &Path) -> Result<image::GrayImage, MapError> {
    let open = || -> Result<image::ImageReader<std::io::BufReader<Capped>>, MapError> {
        let read = |source| MapError::Read { path: path.to_owned(), source };
        let file = crate::config::open_regular(path).map_err(read)?;
        let capped = Capped { file, pos: 0, max: MAX_IMAGE_BYTES };
        image::ImageReader::new(std::io::BufReader::new(capped)).with_guessed_format().map_err(read)
    };
    let image_err = |e: image::ImageError| MapError::Image { path: path.to_owned(), message: e.to_string() };
    let (w, h) = open()?.into_dimensions().map_err(image_err)?;
    if w == 0 || h == 0 || w as u64 * h as u64 > MAX_MAP_CELLS {
        return Err(MapError::TooLarge {
            path: path.to_owned(),
            message: format!("image is {w} x {h} pixels; maps must be non-empty and at most {MAX_MAP_CELLS} cells"),
        });
    }
    let mut reader = open()?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(w);
    limits.max_image_height = Some(h);
    limits.max_alloc = Some(MAX_MAP_CELLS * 4);
    reader.limits(limits);
    Ok(reader.decode().map_err(image_err)?.to_luma8())
}

/// A regular file from which at most `max` bytes are read: reading past them is an error, so a
/// file that grows while decoded cannot keep the decoder reading.
struct Capped {
    file: std::fs::File,
    pos: u64,
    max: u64,
}

impl std::io::Read for Capped {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let left = self.max.saturating_sub(self.pos);
        if left == 0 {
            // At the limit: only the end of the file is acceptable.
            let mut probe = [0u8; 1];
            return match self.file.read(&mut probe)? {
                0 => Ok(0),
                _ => Err(std::io::Error::other(format!("image file larger than the {} bytes allowed", self.max))),
            };
        }
        let n = buf.len().min(usize::try_from(left).unwrap_or(usize::MAX));
        let got = self.file.read(&mut buf[..n])?;
        self.pos += got as u64;
        Ok(got)
    }
}

impl std::io::Seek for Capped {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.pos = self.file.seek(to)?;
        Ok(self.pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pgap-map-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn write_map(dir: &Path, yaml: &str, png: Option<&image::GrayImage>) -> PathBuf {
        if let Some(img) = png {
            img.save(dir.join("m.png")).unwrap();
        }
        let p = dir.join("m.yaml");
        std::fs::write(&p, yaml).unwrap();
        p
    }

    const GOOD: &str = "image: m.png\nresolution: 0.5\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

    #[test]
    fn pixels_map_to_cells_with_row_zero_at_the_top_of_the_image() {
        let dir = temp_dir("good");
        // 3 x 2 image: top row black (occupied), white, grey 205 (unknown); bottom row all white.
        let mut img = image::GrayImage::from_pixel(3, 2, image::Luma([254]));
        img.put_pixel(0, 0, image::Luma([0]));
        img.put_pixel(2, 0, image::Luma([205]));
        let m = OccupancyMap::load(&write_map(&dir, GOOD, Some(&img))).unwrap();
        assert_eq!((m.width(), m.height(), m.resolution()), (3, 2, 0.5));
        assert_eq!(m.get(0, 1), OCCUPIED, "image top-left is the map's upper-left cell");
        assert_eq!(m.get(1, 1), FREE);
        assert_eq!(m.get(2, 1), UNKNOWN);
        assert_eq!(m.get(0, 0), FREE);
        assert_eq!(m.get(-1, 0), UNKNOWN);
        assert_eq!(m.cell_of(-0.9, -1.1), (0, 1));
        assert_eq!(m.cell_center(0, 1), (-0.75, -1.25));
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn bad_map_files_are_errors_naming_file_and_field() {
        let dir = temp_dir("bad");
        let img = image::GrayImage::from_pixel(4, 4, image::Luma([254]));
        let cases = [
            (GOOD.replace("resolution: 0.5", "resolution: 0.0"), "resolution"),
            (GOOD.replace("resolution: 0.5", "resolution: -1"), "resolution"),
            (GOOD.replace("[-1.0, -2.0, 0.0]", "[1.0]"), "origin"),
            (GOOD.replace("[-1.0, -2.0, 0.0]", "[1.0, 2.0, 0.5]"), "origin"),
            (GOOD.replace("negate: 0", "negate: 3"), "negate"),
            (GOOD.replace("free_thresh: 0.196", "free_thresh: 0.9"), "free_thresh"),
            (GOOD.replace("image: m.png", "image: ../../etc/passwd"), "image"),
            (GOOD.replace("image: m.png", "image: /etc/passwd"), "image"),
            (GOOD.replace("resolution: 0.5\n", ""), "resolution"),
            ("image: [unclosed".to_string(), "m.yaml"),
        ];
        for (yaml, field) in cases {
            let p = write_map(&dir, &yaml, Some(&img));
            let err = OccupancyMap::load(&p).unwrap_err().to_string();
            assert!(err.contains("m.yaml") && err.contains(field), "{field}: {err}");
        }
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn missing_and_corrupt_images_are_errors_naming_the_image() {
        let dir = temp_dir("img");
        let p = write_map(&dir, &GOOD.replace("m.png", "absent.png"), None);
        let err = OccupancyMap::load(&p).unwrap_err().to_string();
        assert!(err.contains("absent.png"), "{err}");
        std::fs::write(dir.join("corrupt.png"), b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
        let p = write_map(&dir, &GOOD.replace("m.png", "corrupt.png"), None);
        let err = OccupancyMap::load(&p).unwrap_err().to_string();
        assert!(err.contains("corrupt.png"), "{err}");
        let err = OccupancyMap::load(&dir.join("nope.yaml")).unwrap_err().to_string();
        assert!(err.contains("nope.yaml"), "{err}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn huge_image_dimensions_are_refused_before_decoding() {
        let dir = temp_dir("huge");
        // A valid PNG header claiming 100000 x 100000 pixels, with no image data behind it.
        let mut png = Vec::new();
        png.extend_from_slice(b"\x89PNG\r\n\x1a\n");
        let mut ihdr = Vec::new();
        ihdr.extend_from_slice(b"IHDR");
        ihdr.extend_from_slice(&100_000u32.to_be_bytes());
        ihdr.extend_from_slice(&100_000u32.to_be_bytes());
        ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
        png.extend_from_slice(&13u32.to_be_bytes());
        png.extend_from_slice(&ihdr);
        png.extend_from_slice(&crc32(&ihdr).to_be_bytes());
        for chunk in [&b"IDAT"[..], &b"IEND"[..]] {
            png.extend_from_slice(&0u32.to_be_bytes());
            png.extend_from_slice(chunk);
            png.extend_from_slice(&crc32(chunk).to_be_bytes());
        }
        std::fs::write(dir.join("huge.png"), &png).unwrap();
        let p = write_map(&dir, &GOOD.replace("m.png", "huge.png"), None);
        let err = OccupancyMap::load(&p).unwrap_err().to_string();
        assert!(err.contains("huge.png") && err.contains("100000"), "{err}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn devices_and_fifos_are_refused_as_yaml_and_as_image() {
        let dir = temp_dir("special");
        let chain = |e: MapError| format!("{:#}", anyhow::Error::new(e));
        // The YAML itself on /dev/zero: never ends.
        let e = chain(OccupancyMap::load(Path::new("/dev/zero")).unwrap_err());
        assert!(e.contains("/dev/zero") && e.contains("character device"), "{e}");
        // An image inside the directory that is a link to /dev/zero, or a FIFO without a writer.
        std::os::unix::fs::symlink("/dev/zero", dir.join("zero.png")).unwrap();
        let fifo = std::ffi::CString::new(dir.join("fifo.png").as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o600) }, 0);
        for (image, kind) in [("zero.png", "character device"), ("fifo.png", "FIFO")] {
            let p = write_map(&dir, &GOOD.replace("m.png", image), None);
            let e = chain(OccupancyMap::load(&p).unwrap_err());
            assert!(e.contains(image) && e.contains(kind), "{e}");
        }
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn capped_reads_stop_at_the_limit() {
        use std::io::{Read, Seek};
        let dir = temp_dir("capped");
        let f = dir.join("f");
        std::fs::write(&f, [7u8; 100]).unwrap();
        let mut c = Capped { file: std::fs::File::open(&f).unwrap(), pos: 0, max: 100 };
        let mut all = Vec::new();
        c.read_to_end(&mut all).unwrap();
        assert_eq!(all.len(), 100);
        let mut c = Capped { file: std::fs::File::open(&f).unwrap(), pos: 0, max: 99 };
        assert!(c.read_to_end(&mut Vec::new()).is_err());
        // Seeking back makes the bytes readable again (the decoder probes, then rewinds).
        c.rewind().unwrap();
        let mut head = [0u8; 10];
        c.read_exact(&mut head).unwrap();
        let _ = std::fs::remove_dir_all(dir);
    }

    fn crc32(data: &[u8]) -> u32 {
        let mut crc = 0xFFFF_FFFFu32;
        for &b in data {
            crc ^= b as u32;
            for _ in 0..8 {
                crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
            }
        }
        !crc
    }

    #[test]
    fn the_bundled_worlds_load() {
        let worlds = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds");
        for name in ["sector.yaml", "dense_0.yaml", "office_known.yaml", "campus_3.yaml"] {
            let m = OccupancyMap::load(&worlds.join(name)).unwrap();
            assert!(m.cells().contains(&OCCUPIED), "{name}");
            // Worlds are free space and obstacles; known maps mark what is not a wall unknown.
            let open = if name.contains("known") { UNKNOWN } else { FREE };
            assert!(m.cells().contains(&open), "{name}");
        }
    }
}
