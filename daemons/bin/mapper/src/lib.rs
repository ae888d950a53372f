//! The kestrel-mapper daemon: subscribes to the corrected world points (`points`), keeps a
//! voxel map of them with bounded memory, publishes the changed voxels on `map` for viewers,
//! and writes the map as binary PLY when asked (`kestrel map save FILE`, the `map/save`
//! request-response service) and at exit.
//!
//! Not for: registration or loop closure; the map takes the estimator's points as final.

pub mod daemon;
pub mod ply;
pub mod voxel_map;
