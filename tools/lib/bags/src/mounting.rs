//! Where the LiDAR sits on the IMU: `body_from_lidar` (kestrel's body frame is the IMU's)
//! from the chain of joints between the IMU message's frame and the scan's frame, in a URDF
//! (parsed with `urdf-rs`) or in the bag's `/tf_static`.

use std::collections::BTreeSet;
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::BagError;
use crate::msg::TransformMsg;

/// One joint or static transform: the child's pose in the parent.
#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    child: String,
    parent_from_child: Isometry3<f64>,
    /// `None` for a fixed joint or a static transform, else the joint's name and type: a
    /// moving joint has no one transform.
    moving: Option<String>,
}

/// The frames of a URDF or of `/tf_static`, as a tree of rigid transforms.
#[derive(Debug, Clone, Default)]
pub struct FrameTree {
    edges: Vec<Edge>,
}

/// Frame names without the leading `/` some ROS 1 publishers give them.
fn frame(name: &str) -> &str {
    name.trim_start_matches('/')
}

impl FrameTree {
    /// The joints of the URDF file `path` at their zero position.
    pub fn from_urdf(path: &Path) -> Result<Self, BagError> {
        let robot = urdf_rs::read_file(path).map_err(|source| BagError::Urdf { path: path.to_path_buf(), source })?;
        let edges = robot
            .joints
            .iter()
            .map(|j| {
                let [x, y, z] = *j.origin.xyz;
                let [roll, pitch, yaw] = *j.origin.rpy;
                // URDF's rpy: fixed axes x, y, z, i.e. Rz(yaw) Ry(pitch) Rx(roll), which is
                // nalgebra's from_euler_angles.
                let rotation = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
                let moving = match j.joint_type {
                    urdf_rs::JointType::Fixed => None,
                    ref other => Some(format!("{} ({other:?})", j.name)),
                };
                Edge {
                    parent: j.parent.link.clone(),
                    child: j.child.link.clone(),
                    parent_from_child: Isometry3::from_parts(Translation3::new(x, y, z), rotation),
                    moving,
                }
            })
            .collect();
        Ok(Self { edges })
    }

    /// The transforms of `/tf_static` messages (a later one for the same child wins).
    pub fn from_tf(transforms: &[TransformMsg]) -> Self {
        let mut tree = Self::default();
        for t in transforms {
            let [w, x, y, z] = t.rotation_wxyz;
            let rotation = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            let edge = Edge {
                parent: frame(&t.parent).to_string(),
                child: frame(&t.child).to_string(),
                parent_from_child: Isometry3::from_parts(Vector3::from(t.translation).into(), rotation),
                moving: None,
            };
            tree.edges.retain(|e| e.child != edge.child);
            tree.edges.push(edge);
        }
        tree
    }

    /// Every frame (link) named.
    pub fn frames(&self) -> BTreeSet<&str> {
        self.edges.iter().flat_map(|e| [e.parent.as_str(), e.child.as_str()]).collect()
    }

    /// True when `name` is one of the frames.
    pub fn contains(&self, name: &str) -> bool {
        self.frames().contains(frame(name))
    }

    /// `root_from_frame` up the chain of parents, with the root's name.
    fn root_from(&self, name: &str) -> Result<(String, Isometry3<f64>), String> {
        let mut at = frame(name).to_string();
        let mut root_from_at = Isometry3::identity();
        for _ in 0..=self.edges.len() {
            match self.edges.iter().find(|e| e.child == at) {
                None => return Ok((at, root_from_at)),
                Some(e) => {
                    if let Some(joint) = &e.moving {
                        return Err(format!(
                            "the chain from {name} passes the moving joint {joint}, which has no one transform"
                        ));
                    }
                    root_from_at = e.parent_from_child * root_from_at;
                    at = e.parent.clone();
                }
            }
        }
        Err(format!("the frames above {name} form a loop"))
    }

    /// `a_from_b`: a point in frame `b` moved into frame `a`.
    pub fn lookup(&self, a: &str, b: &str) -> Result<Isometry3<f64>, String> {
        for name in [a, b] {
            if !self.contains(name) {
                let known: Vec<&str> = self.frames().into_iter().collect();
                if known.is_empty() {
                    return Err(format!("no frame {name}: there are no joints, so no frames, to look it up in"));
                }
                return Err(format!("no frame {name} (the frames are: {})", known.join(", ")));
            }
        }
        let (root_a, root_from_a) = self.root_from(a)?;
        let (root_b, root_from_b) = self.root_from(b)?;
        if root_a != root_b {
            return Err(format!("{a} and {b} are not connected (their roots are {root_a} and {root_b})"));
        }
        Ok(root_from_a.inverse() * root_from_b)
    }
}

/// Where the mounting came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MountingSource {
    /// The URDF file, by the joint chain between the two frames.
    Urdf(std::path::PathBuf),
    /// The bag's `/tf_static`.
    TfStatic,
    /// Neither: the estimator's configured `body_from_lidar` applies.
    Configured,
}

/// The LiDAR's mounting on the IMU, and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Mounting {
    /// Its source.
    pub source: MountingSource,
    /// `body_from_lidar` (body = the IMU's frame); `None` with [`MountingSource::Configured`].
    pub body_from_lidar: Option<Isometry3<f64>>,
    /// The IMU frame it was looked up from.
    pub imu_frame: String,
    /// The scan frame it was looked up to.
    pub scan_frame: String,
}

impl Mounting {
    /// `lidar_in_body_m` and `body_from_lidar_wxyz` as the estimator's configuration spells
    /// them.
    pub fn as_config(&self) -> Option<([f64; 3], [f64; 4])> {
        let m = self.body_from_lidar?;
        let t = m.translation.vector;
        let q = m.rotation.quaternion();
        Some(([t.x, t.y, t.z], [q.w, q.i, q.j, q.k]))
    }
}

impl std::fmt::Display for Mounting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let from = match &self.source {
            MountingSource::Urdf(p) => format!("from {}", p.display()),
            MountingSource::TfStatic => "from the bag's /tf_static".to_string(),
            MountingSource::Configured => {
                return write!(
                    f,
                    "LiDAR mounting: the configured body_from_lidar ([estimator.projection]; no --urdf and no /tf_static from {} to {})",
                    self.imu_frame, self.scan_frame
                );
            }
        };
        let (t, q) = self.as_config().unwrap_or_default();
        write!(
            f,
            "LiDAR mounting {from}, {} in {}: lidar_in_body_m = [{}, {}, {}], body_from_lidar_wxyz = [{}, {}, {}, {}]",
            self.scan_frame,
            self.imu_frame,
            round(t[0]),
            round(t[1]),
            round(t[2]),
            round(q[0]),
            round(q[1]),
            round(q[2]),
            round(q[3])
        )
    }
}

/// Printed to 9 digits, without the noise of a rotation's last bits.
fn round(v: f64) -> f64 {
    let r = (v * 1e9).round() / 1e9;
    if r == 0.0 { 0.0 } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn backpack() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data/cartographer_backpack_2d/backpack_2d.urdf")
    }

    #[test]
    fn the_backpack_urdf_puts_the_horizontal_laser_ahead_of_and_above_the_imu() {
        let tree = FrameTree::from_urdf(&backpack()).expect("parses");
        let imu_from_laser = tree.lookup("imu_link", "horizontal_laser_link").expect("connected");
        assert!((imu_from_laser.translation.vector - Vector3::new(0.1007, 0.0, 0.0558)).norm() < 1e-12);
        assert!(imu_from_laser.rotation.angle() < 1e-12);
        // The vertical laser is turned: its z axis points along the base's x.
        let base_from_vertical = tree.lookup("base_link", "vertical_laser_link").expect("connected");
        let z = base_from_vertical.rotation * Vector3::z();
        assert!((z - Vector3::x()).norm() < 1e-5, "{z}");
        let e = tree.lookup("imu_link", "laser").expect_err("no such link");
        assert!(e.contains("no frame laser") && e.contains("horizontal_laser_link"), "{e}");
    }

    #[test]
    fn a_chain_through_a_sibling_composes_both_ways() {
        let t = |parent: &str, child: &str, x: f64, yaw: f64| TransformMsg {
            parent: parent.into(),
            child: child.into(),
            translation: [x, 0.0, 0.0],
            rotation_wxyz: [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()],
        };
        let tree =
            FrameTree::from_tf(&[t("/base", "imu", 1.0, std::f64::consts::FRAC_PI_2), t("base", "laser", 2.0, 0.0)]);
        // The laser origin is 1 m ahead of the IMU in the base frame, which is the IMU's -y.
        let imu_from_laser = tree.lookup("imu", "laser").expect("connected");
        assert!((imu_from_laser.translation.vector - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        let laser_from_imu = tree.lookup("laser", "imu").expect("connected");
        assert!((laser_from_imu * imu_from_laser).translation.vector.norm() < 1e-12);
        assert!(tree.lookup("imu", "map").is_err());
    }
}
