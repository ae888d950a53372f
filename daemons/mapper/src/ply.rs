//! Writing the map as binary little-endian PLY: `x y z` float32 (the kestrel cloud format),
//! plus `intensity` float32 and `count` uint32 per voxel.

use std::io::Write;
use std::path::Path;

use ply_rs_bw::ply::{Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType, ScalarType};
use ply_rs_bw::writer::Writer;

use crate::voxel_map::MapPoint;

/// Writing the file failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct PlyError {
    path: String,
    source: std::io::Error,
}

/// Writes `points` to `path` atomically (a temporary file renamed into place, so a reader
/// never sees half a map).
pub fn write_map(path: &Path, points: &[MapPoint]) -> Result<(), PlyError> {
    let err = |source| PlyError { path: path.display().to_string(), source };
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    ply.header.comments.push("kestrel voxel map: mean of the corrected world points in each voxel".into());
    let mut vertex = ElementDef::new("vertex".into());
    for name in ["x", "y", "z", "intensity"] {
        vertex.properties.add(PropertyDef::new(name.into(), PropertyType::Scalar(ScalarType::Float)));
    }
    vertex.properties.add(PropertyDef::new("count".into(), PropertyType::Scalar(ScalarType::UInt)));
    ply.header.elements.add(vertex);
    let rows: Vec<DefaultElement> = points
        .iter()
        .map(|p| {
            let mut e = DefaultElement::new();
            e.insert("x".into(), Property::Float(p.position_m[0]));
            e.insert("y".into(), Property::Float(p.position_m[1]));
            e.insert("z".into(), Property::Float(p.position_m[2]));
            e.insert("intensity".into(), Property::Float(p.intensity));
            e.insert("count".into(), Property::UInt(p.count));
            e
        })
        .collect();
    ply.payload.insert("vertex".into(), rows);

    let tmp = path.with_extension("ply.partial");
    let mut file = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(err)?);
    Writer::new().write_ply(&mut file, &mut ply).map_err(err)?;
    file.flush().map_err(err)?;
    file.get_ref().sync_all().map_err(err)?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(err)
}
