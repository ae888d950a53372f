//! Point clouds in and out: PLY (any of its encodings, any numeric x/y/z type) and the
//! legacy VTK ASCII POLYDATA of the libpointmatcher data; binary PLY out, optionally with a
//! colour and a deviation per point.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{Addable, ElementDef, Encoding, Ply, PropertyAccess, PropertyAccessResult, PropertyDef, PropertyType, ScalarType};
use ply_rs_bw::writer::Writer;

/// A cloud file that could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CloudError {
    /// The OS refused.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not a valid file of its format.
    #[error("{}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

fn format_err(path: &Path, reason: impl Into<String>) -> CloudError {
    CloudError::Format { path: path.to_path_buf(), reason: reason.into() }
}

/// A vertex as read: x, y, z of any numeric type, other properties ignored.
#[derive(Debug, Default, Clone, Copy)]
struct ReadVertex {
    p: [f64; 3],
    seen: u8,
}

impl ReadVertex {
    fn set(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        let k = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        self.p[k] = value;
        self.seen |= 1 << k;
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for ReadVertex {
    fn new() -> Self {
        Self::default()
    }
    fn set_char(&mut self, n: &str, v: i8) -> PropertyAccessResult {
        self.set(n, f64::from(v))
    }
    fn set_uchar(&mut self, n: &str, v: u8) -> PropertyAccessResult {
        self.set(n, f64::from(v))
    }
    fn set_short(&mut self, n: &str, v: i16) -> PropertyAccessResult {
        self.set(n, f64::from(v))
    }
    fn set_ushort(&mut self, n: &str, v: u16) -> PropertyAccessResult {
        self.set(n, f64::from(v))
    }
    fn set_int(&mut self, n: &str, v: i32) -> PropertyAccessResult {
        self.set(n, f64::from(v))
    }
    fn set_uint(&mut self, n: &str, v: u32) -> PropertyAccessResult {
        self.set(n, f64::from(v))
    }
    fn set_float(&mut self, n: &str, v: f32) -> PropertyAccessResult {
        self.set(n, f64::from(v))
    }
    fn set_double(&mut self, n: &str, v: f64) -> PropertyAccessResult {
        self.set(n, v)
    }
}

/// Reads the `vertex` element's x, y, z of a PLY file.
pub fn read_ply(path: &Path) -> Result<Vec<[f64; 3]>, CloudError> {
    let file = File::open(path).map_err(|source| CloudError::Io { path: path.to_path_buf(), source })?;
    let mut reader = Reader::new(BufReader::new(file));
    let parser = Parser::<ReadVertex>::new();
    let header = parser.read_header(&mut reader).map_err(|e| format_err(path, format!("PLY header: {e}")))?;
    let Some(element) = header.elements.get("vertex") else {
        return Err(format_err(path, "PLY without a `vertex` element"));
    };
    // Elements are stored in order: read (and drop) any that come before the vertices.
    for (name, def) in header.elements.iter() {
        if name == "vertex" {
            break;
        }
        Parser::<ply_rs_bw::ply::DefaultElement>::new()
            .read_payload_for_element(&mut reader, def, &header)
            .map_err(|e| format_err(path, format!("PLY element `{name}`: {e}")))?;
    }
    let vertices = parser
        .read_payload_for_element(&mut reader, element, &header)
        .map_err(|e| format_err(path, format!("PLY vertices: {e}")))?;
    let mut points = Vec::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        if v.seen != 0b111 {
            return Err(format_err(path, format!("vertex {i} lacks x, y or z")));
        }
        if !v.p.iter().all(|c| c.is_finite()) {
            return Err(format_err(path, format!("vertex {i} is not finite: {:?}", v.p)));
        }
        points.push(v.p);
    }
    Ok(points)
}

/// Reads the points of a legacy VTK ASCII POLYDATA file (`POINTS n float|double`; the
/// vertex and cell sections after it are ignored).
pub fn read_vtk(path: &Path) -> Result<Vec<[f64; 3]>, CloudError> {
    let text = std::fs::read_to_string(path).map_err(|source| CloudError::Io { path: path.to_path_buf(), source })?;
    let mut lines = text.lines();
    let first = lines.next().unwrap_or_default();
    if !first.starts_with("# vtk DataFile") {
        return Err(format_err(path, "not a legacy VTK file (no `# vtk DataFile` line)"));
    }
    let _title = lines.next();
    match lines.next().map(str::trim) {
        Some("ASCII") => {}
        other => return Err(format_err(path, format!("only ASCII VTK is read, found {other:?}"))),
    }
    // Everything after the header is a whitespace-separated token stream.
    let mut tokens = lines.flat_map(str::split_whitespace);
    let mut count = None;
    while let Some(t) = tokens.next() {
        match t {
            "DATASET" if tokens.next() != Some("POLYDATA") => {
                return Err(format_err(path, "only DATASET POLYDATA is read"));
            }
            "POINTS" => {
                let n = tokens.next().and_then(|n| n.parse::<usize>().ok());
                let ty = tokens.next();
                match (n, ty) {
                    (Some(n), Some("float" | "double")) => {
                        count = Some(n);
                        break;
                    }
                    _ => return Err(format_err(path, "bad POINTS line (want `POINTS n float|double`)")),
                }
            }
            _ => {}
        }
    }
    let Some(n) = count else {
        return Err(format_err(path, "no POINTS section"));
    };
    let mut points = Vec::with_capacity(n);
    for i in 0..n {
        let mut p = [0.0; 3];
        for c in &mut p {
            *c = tokens
                .next()
                .and_then(|t| t.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| format_err(path, format!("point {i} of {n}: missing or bad coordinate")))?;
        }
        points.push(p);
    }
    Ok(points)
}

/// Reads a cloud by its extension: `.ply` or `.vtk`.
pub fn read_cloud(path: &Path) -> Result<Vec<[f64; 3]>, CloudError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("ply") => read_ply(path),
        Some("vtk") => read_vtk(path),
        _ => Err(format_err(path, "unknown cloud format (want .ply or .vtk)")),
    }
}

/// A vertex as written: position, optional colour and deviation.
#[derive(Debug, Default, Clone, Copy)]
struct WriteVertex {
    p: [f32; 3],
    rgb: [u8; 3],
    deviation: f32,
}

impl PropertyAccess for WriteVertex {
    fn new() -> Self {
        Self::default()
    }
    fn get_float(&self, name: &str) -> Option<f32> {
        match name {
            "x" => Some(self.p[0]),
            "y" => Some(self.p[1]),
            "z" => Some(self.p[2]),
            "deviation" => Some(self.deviation),
            _ => None,
        }
    }
    fn get_uchar(&self, name: &str) -> Option<u8> {
        match name {
            "red" => Some(self.rgb[0]),
            "green" => Some(self.rgb[1]),
            "blue" => Some(self.rgb[2]),
            _ => None,
        }
    }
}

/// Writes a binary little-endian PLY: float32 x y z, and with `colours` uchar red green
/// blue plus float32 `deviation` (m).
pub fn write_ply(path: &Path, points: &[[f64; 3]], colours: Option<(&[[u8; 3]], &[f64])>, comment: &str) -> Result<(), CloudError> {
    let mut ply = Ply::<WriteVertex>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    ply.header.comments.push(comment.to_string());
    let mut vertex = ElementDef::new("vertex".to_string());
    let float = || PropertyType::Scalar(ScalarType::Float);
    for name in ["x", "y", "z"] {
        vertex.properties.add(PropertyDef::new(name.to_string(), float()));
    }
    if colours.is_some() {
        for name in ["red", "green", "blue"] {
            vertex.properties.add(PropertyDef::new(name.to_string(), PropertyType::Scalar(ScalarType::UChar)));
        }
        vertex.properties.add(PropertyDef::new("deviation".to_string(), float()));
    }
    ply.header.elements.add(vertex);
    let rows = points
        .iter()
        .enumerate()
        .map(|(i, p)| WriteVertex {
            p: p.map(|c| c as f32),
            rgb: colours.map_or([0; 3], |(c, _)| c[i]),
            deviation: colours.map_or(0.0, |(_, d)| d[i] as f32),
        })
        .collect();
    ply.payload.insert("vertex".to_string(), rows);
    let io = |source| CloudError::Io { path: path.to_path_buf(), source };
    let mut out = BufWriter::new(File::create(path).map_err(io)?);
    Writer::new().write_ply(&mut out, &mut ply).map_err(|e| format_err(path, format!("PLY write: {e}")))?;
    out.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("kestrel-eval-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    #[test]
    fn ply_round_trips_with_colours() {
        let dir = scratch("ply");
        let path = dir.join("a.ply");
        let points = vec![[1.0, 2.0, 3.0], [-0.5, 0.25, 1e3]];
        let rgb = vec![[255, 0, 0], [0, 10, 20]];
        write_ply(&path, &points, Some((&rgb, &[0.1, 0.2])), "test").expect("write");
        assert_eq!(read_ply(&path).expect("read"), points);
        let bytes = std::fs::read(&path).expect("bytes");
        let text = String::from_utf8_lossy(&bytes[..200.min(bytes.len())]).to_string();
        assert!(text.contains("binary_little_endian") && text.contains("property uchar red"), "{text}");
    }

    #[test]
    fn ascii_ply_with_double_and_faces_reads() {
        let dir = scratch("ascii");
        let path = dir.join("b.ply");
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty float y\nproperty int z\nproperty uchar red\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n1.5 2 3 9\n4 5 6 9\n",
        )
        .expect("write");
        assert_eq!(read_ply(&path).expect("read"), vec![[1.5, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    }

    #[test]
    fn bad_files_are_errors_not_panics() {
        let dir = scratch("bad");
        let path = dir.join("c.ply");
        std::fs::write(&path, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nend_header\n1 2\n").expect("write");
        assert!(read_ply(&path).is_err());
        let vtk = dir.join("d.vtk");
        std::fs::write(&vtk, "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n1 2 3 4 5\n").expect("write");
        let err = read_vtk(&vtk).expect_err("short").to_string();
        assert!(err.contains("point 1 of 3"), "{err}");
        assert!(read_cloud(&dir.join("e.xyz")).is_err());
    }

    #[test]
    fn libpointmatcher_vtk_reads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/libpointmatcher_icp/cloud.00000.vtk");
        let points = read_vtk(&path).expect("read");
        assert_eq!(points.len(), 24_989);
        assert_eq!(points[0], [-3.79521, 0.0131325, -0.95763]);
    }
}
