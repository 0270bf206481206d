//! Skeletons: joint names, the parent tree and rest offsets, plus the canonical 17-joint layout.

use crate::MotionError;

/// One joint of a [`Skeleton`].
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// Index of the parent joint; `None` for the root. Parents always come before children.
    pub parent: Option<usize>,
    /// Rest offset from the parent joint in metres (y-up); the root's offset is its rest position.
    pub offset: [f32; 3],
}

/// A joint tree in topological order (every parent precedes its children).
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    joints: Vec<Joint>,
}

impl Skeleton {
    /// Builds a skeleton, checking that it has one root first and parents before children.
    pub fn new(joints: Vec<Joint>) -> Result<Self, MotionError> {
        if joints.is_empty() {
            return Err(MotionError::InvalidSkeleton("no joints".into()));
        }
        choreo_limits::at_most("the joint count", joints.len(), choreo_limits::MAX_JOINTS)?;
        for (i, j) in joints.iter().enumerate() {
            match (i, j.parent) {
                (0, None) => {}
                (0, Some(_)) => {
                    return Err(MotionError::InvalidSkeleton(format!(
                        "first joint `{}` must be the root",
                        j.name
                    )));
                }
                (_, None) => {
                    return Err(MotionError::InvalidSkeleton(format!(
                        "joint `{}` has no parent (only one root is allowed)",
                        j.name
                    )));
                }
                (_, Some(p)) if p >= i => {
                    return Err(MotionError::InvalidSkeleton(format!(
                        "joint `{}` comes before its parent",
                        j.name
                    )));
                }
                _ => {}
            }
        }
        Ok(Self { joints })
    }

    /// The canonical 17-joint Human3.6M layout (VideoPose3D order) with a typical adult's
    /// rest offsets (1.7 m tall, metres, y-up, facing +z).
    pub fn h36m() -> Self {
        let joints = h36m::NAMES
            .iter()
            .zip(h36m::PARENTS)
            .zip(h36m::REST_OFFSETS)
            .map(|((name, parent), offset)| Joint {
                name: (*name).to_string(),
                parent,
                offset,
            })
            .collect();
        Self { joints }
    }

    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    pub fn len(&self) -> usize {
        self.joints.len()
    }

    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    pub fn parent(&self, joint: usize) -> Option<usize> {
        self.joints[joint].parent
    }

    pub fn name(&self, joint: usize) -> &str {
        &self.joints[joint].name
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Whether this is the canonical 17-joint layout (same names and parents, any offsets).
    pub fn is_h36m(&self) -> bool {
        self.joints.len() == h36m::NUM_JOINTS
            && self
                .joints
                .iter()
                .zip(h36m::NAMES.iter().zip(h36m::PARENTS))
                .all(|(j, (n, p))| j.name == *n && j.parent == p)
    }

    /// Children of each joint, in index order.
    pub fn children(&self) -> Vec<Vec<usize>> {
        let mut children = vec![Vec::new(); self.joints.len()];
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent {
                children[p].push(i);
            }
        }
        children
    }
}

/// The canonical skeleton: the 17-joint Human3.6M layout used by VideoPose3D (docs/ARCHITECTURE.md §3).
pub mod h36m {
    pub const NUM_JOINTS: usize = 17;
    pub const HIP: usize = 0;
    pub const RHIP: usize = 1;
    pub const RKNEE: usize = 2;
    pub const RANKLE: usize = 3;
    pub const LHIP: usize = 4;
    pub const LKNEE: usize = 5;
    pub const LANKLE: usize = 6;
    pub const SPINE: usize = 7;
    pub const THORAX: usize = 8;
    pub const NECK: usize = 9;
    pub const HEAD: usize = 10;
    pub const LSHOULDER: usize = 11;
    pub const LELBOW: usize = 12;
    pub const LWRIST: usize = 13;
    pub const RSHOULDER: usize = 14;
    pub const RELBOW: usize = 15;
    pub const RWRIST: usize = 16;

    pub const NAMES: [&str; NUM_JOINTS] = [
        "hip",
        "rhip",
        "rknee",
        "rankle",
        "lhip",
        "lknee",
        "lankle",
        "spine",
        "thorax",
        "neck",
        "head",
        "lshoulder",
        "lelbow",
        "lwrist",
        "rshoulder",
        "relbow",
        "rwrist",
    ];

    pub const PARENTS: [Option<usize>; NUM_JOINTS] = [
        None,
        Some(HIP),
        Some(RHIP),
        Some(RKNEE),
        Some(HIP),
        Some(LHIP),
        Some(LKNEE),
        Some(HIP),
        Some(SPINE),
        Some(THORAX),
        Some(NECK),
        Some(THORAX),
        Some(LSHOULDER),
        Some(LELBOW),
        Some(THORAX),
        Some(RSHOULDER),
        Some(RELBOW),
    ];

    /// Rest offsets (metres) of a 1.7 m adult standing in a T-pose, facing +z, y-up.
    /// The subject's left is +x.
    pub const REST_OFFSETS: [[f32; 3]; NUM_JOINTS] = [
        [0.0, 0.95, 0.0],
        [-0.13, 0.0, 0.0],
        [0.0, -0.42, 0.0],
        [0.0, -0.42, 0.0],
        [0.13, 0.0, 0.0],
        [0.0, -0.42, 0.0],
        [0.0, -0.42, 0.0],
        [0.0, 0.23, 0.0],
        [0.0, 0.25, 0.0],
        [0.0, 0.11, 0.0],
        [0.0, 0.12, 0.0],
        [0.16, -0.03, 0.0],
        [0.28, 0.0, 0.0],
        [0.25, 0.0, 0.0],
        [-0.16, -0.03, 0.0],
        [-0.28, 0.0, 0.0],
        [-0.25, 0.0, 0.0],
    ];

    /// Left/right partner of each joint (for mirroring augmentation).
    pub const MIRROR: [usize; NUM_JOINTS] = [
        HIP, LHIP, LKNEE, LANKLE, RHIP, RKNEE, RANKLE, SPINE, THORAX, NECK, HEAD, RSHOULDER,
        RELBOW, RWRIST, LSHOULDER, LELBOW, LWRIST,
    ];
}
