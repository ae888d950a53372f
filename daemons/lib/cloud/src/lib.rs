//! kestrel's point-cloud files, the one place they are read and written:
//! - [`write_ply`]: binary little-endian PLY, float32 `x y z` plus any per-point columns
//!   (`intensity`, `count`, colours, deviations), written atomically. Hand-written rather
//!   than through `ply-rs-bw`'s writer, which wants a vertex type per layout: the format is
//!   a text header and packed little-endian rows, and one function with columns serves
//!   every writer (map, cloud, truth cloud, deviation cloud);
//! - [`read_ply`] (any PLY encoding and numeric type, through `ply-rs-bw`), [`read_vtk`]
//!   (the legacy VTK ASCII POLYDATA of the libpointmatcher data) and [`read_cloud`] (by
//!   extension).
//!
//! Not for: registration or statistics (`kestrel-eval`), maps (`kestrel-mapper`).
//!
//! ## Adding a cloud format
//! A reader returning the points as `[f32; 3]` (or a writer taking columns, as [`write_ply`]),
//! and its extension in [`read_cloud`]; a test that reads a file of the format written by
//! another program.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{PropertyAccess, PropertyAccessResult};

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

/// The voxel of edge `voxel_m` that holds `p`, as integer cell indices (floor of each
/// coordinate over the edge); `None` for a point whose cell is not a finite `i32`. The mapper
/// and the viewer's copy of its map both place points by it, so they agree on every cell.
pub fn voxel_cell(p: [f32; 3], voxel_m: f64) -> Option<(i32, i32, i32)> {
    let mut k = [0i32; 3];
    for (ki, &c) in k.iter_mut().zip(p.iter()) {
        let cell = (f64::from(c) / voxel_m).floor();
        if !cell.is_finite() || cell.abs() >= f64::from(i32::MAX) {
            return None;
        }
        *ki = cell as i32;
    }
    Some((k[0], k[1], k[2]))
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

/// A per-point column written after `x y z`.
#[derive(Debug, Clone, Copy)]
pub enum Column<'a> {
    /// A float32 property, e.g. `intensity` or `deviation`.
    Float(&'a str, &'a [f32]),
    /// A uint32 property, e.g. `count` or `scan`.
    UInt(&'a str, &'a [u32]),
    /// A uchar property, e.g. `red`.
    UChar(&'a str, &'a [u8]),
}

impl Column<'_> {
    fn name(&self) -> &str {
        match self {
            Column::Float(n, _) | Column::UInt(n, _) | Column::UChar(n, _) => n,
        }
    }
    fn len(&self) -> usize {
        match self {
            Column::Float(_, v) => v.len(),
            Column::UInt(_, v) => v.len(),
            Column::UChar(_, v) => v.len(),
        }
    }
    fn ply_type(&self) -> &'static str {
        match self {
            Column::Float(..) => "float",
            Column::UInt(..) => "uint",
            Column::UChar(..) => "uchar",
        }
    }
}

/// Writes a binary little-endian PLY: float32 `x y z` per point, then `columns` in order.
/// The file appears complete or not at all (written beside it, then renamed). A point or
/// float value that is not finite is an error naming it: nothing non-finite is ever written.
pub fn write_ply(path: &Path, comment: &str, xyz: &[[f32; 3]], columns: &[Column<'_>]) -> Result<(), CloudError> {
    if let Some(i) = xyz.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(format_err(path, format!("point {i} is not finite: {:?}", xyz[i])));
    }
    for c in columns {
        if let Column::Float(name, v) = c
            && let Some(i) = v.iter().position(|x| !x.is_finite())
        {
            return Err(format_err(path, format!("`{name}` of point {i} is not finite: {}", v[i])));
        }
    }
    for c in columns {
        if c.len() != xyz.len() {
            return Err(format_err(
                path,
                format!("column `{}` has {} values for {} points", c.name(), c.len(), xyz.len()),
            ));
        }
        if c.name().is_empty() || c.name().contains(char::is_whitespace) {
            return Err(format_err(path, format!("bad PLY property name {:?}", c.name())));
        }
    }
    let io = |source| CloudError::Io { path: path.to_path_buf(), source };
    let partial = path.with_extension("ply.partial");
    let mut out = BufWriter::new(File::create(&partial).map_err(io)?);
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    for line in comment.lines() {
        header.push_str(&format!("comment {line}\n"));
    }
    header.push_str(&format!("element vertex {}\nproperty float x\nproperty float y\nproperty float z\n", xyz.len()));
    for c in columns {
        header.push_str(&format!("property {} {}\n", c.ply_type(), c.name()));
    }
    header.push_str("end_header\n");
    out.write_all(header.as_bytes()).map_err(io)?;
    for (i, p) in xyz.iter().enumerate() {
        for v in p {
            out.write_all(&v.to_le_bytes()).map_err(io)?;
        }
        for c in columns {
            match c {
                Column::Float(_, v) => out.write_all(&v[i].to_le_bytes()),
                Column::UInt(_, v) => out.write_all(&v[i].to_le_bytes()),
                Column::UChar(_, v) => out.write_all(&[v[i]]),
            }
            .map_err(io)?;
        }
    }
    out.flush().map_err(io)?;
    drop(out);
    std::fs::rename(&partial, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch() -> tempfile::TempDir {
        tempfile::tempdir().expect("scratch dir")
    }

    #[test]
    fn a_non_finite_point_or_value_is_refused_and_named() {
        let dir = scratch();
        let path = dir.path().join("n.ply");
        let e = write_ply(&path, "", &[[0.0; 3], [f32::NAN, 0.0, 0.0]], &[]).expect_err("nan point");
        assert!(e.to_string().contains("point 1"), "{e}");
        let e =
            write_ply(&path, "", &[[0.0; 3]], &[Column::Float("intensity", &[f32::INFINITY])]).expect_err("inf value");
        assert!(e.to_string().contains("intensity") && e.to_string().contains("point 0"), "{e}");
        assert!(!path.exists(), "nothing written");
    }

    #[test]
    fn ply_round_trips_with_colours() {
        let dir = scratch();
        let path = dir.path().join("a.ply");
        let points = vec![[1.0, 2.0, 3.0], [-0.5, 0.25, 1e3]];
        let rgb = [[255, 0, 0], [0, 10, 20]];
        let xyz: Vec<[f32; 3]> = points.iter().map(|p: &[f64; 3]| p.map(|c| c as f32)).collect();
        let (r, g, b): (Vec<u8>, Vec<u8>, Vec<u8>) = (
            rgb.iter().map(|c: &[u8; 3]| c[0]).collect(),
            rgb.iter().map(|c| c[1]).collect(),
            rgb.iter().map(|c| c[2]).collect(),
        );
        let columns = [
            Column::UChar("red", &r),
            Column::UChar("green", &g),
            Column::UChar("blue", &b),
            Column::Float("deviation", &[0.1, 0.2]),
        ];
        write_ply(&path, "test", &xyz, &columns).expect("write");
        assert_eq!(read_ply(&path).expect("read"), points);
        let bytes = std::fs::read(&path).expect("bytes");
        let text = String::from_utf8_lossy(&bytes[..200.min(bytes.len())]).to_string();
        assert!(text.contains("binary_little_endian") && text.contains("property uchar red"), "{text}");
    }

    #[test]
    fn columns_of_every_kind_are_written_in_order_and_checked() {
        let dir = scratch();
        let path = dir.path().join("c.ply");
        write_ply(
            &path,
            "two\nlines",
            &[[1.0, 2.0, 3.0]],
            &[Column::Float("intensity", &[7.5]), Column::UInt("count", &[9])],
        )
        .expect("write");
        let bytes = std::fs::read(&path).expect("bytes");
        let head = b"ply\nformat binary_little_endian 1.0\ncomment two\ncomment lines\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty float intensity\nproperty uint count\nend_header\n";
        assert_eq!(&bytes[..head.len()], head);
        let body = &bytes[head.len()..];
        assert_eq!(body.len(), 20);
        assert_eq!(f32::from_le_bytes(body[12..16].try_into().expect("4")), 7.5);
        assert_eq!(u32::from_le_bytes(body[16..20].try_into().expect("4")), 9);
        assert!(!dir.path().join("c.ply.partial").exists());
        let err = write_ply(&path, "", &[[0.0; 3]; 2], &[Column::UInt("count", &[1])]).expect_err("length").to_string();
        assert!(err.contains("`count` has 1 values for 2 points"), "{err}");
    }

    #[test]
    fn ascii_ply_with_double_and_faces_reads() {
        let dir = scratch();
        let path = dir.path().join("b.ply");
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty float y\nproperty int z\nproperty uchar red\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n1.5 2 3 9\n4 5 6 9\n",
        )
        .expect("write");
        assert_eq!(read_ply(&path).expect("read"), vec![[1.5, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    }

    #[test]
    fn bad_files_are_errors_not_panics() {
        let dir = scratch();
        let path = dir.path().join("c.ply");
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nend_header\n1 2\n",
        )
        .expect("write");
        assert!(read_ply(&path).is_err());
        let vtk = dir.path().join("d.vtk");
        std::fs::write(&vtk, "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n1 2 3 4 5\n")
            .expect("write");
        let err = read_vtk(&vtk).expect_err("short").to_string();
        assert!(err.contains("point 1 of 3"), "{err}");
        assert!(read_cloud(&dir.path().join("e.xyz")).is_err());
    }

    #[test]
    fn libpointmatcher_vtk_reads() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data/libpointmatcher_icp/cloud.00000.vtk");
        let points = read_vtk(&path).expect("read");
        assert_eq!(points.len(), 24_989);
        assert_eq!(points[0], [-3.79521, 0.0131325, -0.95763]);
    }
}
