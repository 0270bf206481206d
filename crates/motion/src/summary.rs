//! A motion file at a glance: skeleton, joints, frames, frame rate, duration, bounding box,
//! bone lengths and what its feet do (what `choreo motion info` prints, as text or JSON).

use std::fmt;
use std::path::{Path, PathBuf};

use crate::contact::{FootStats, foot_stats};
use crate::{Motion, retarget};

/// One joint of a [`MotionSummary`].
#[derive(Debug, Clone, PartialEq)]
pub struct JointSummary {
    pub name: String,
    /// The parent joint's name; `None` for the root.
    pub parent: Option<String>,
    /// Median over frames of the distance to the parent (m); 0 for the root.
    pub median_bone_length_m: f32,
}

/// Facts about one motion, computed once by [`MotionSummary::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct MotionSummary {
    /// The file the motion was read from (as given).
    pub file: PathBuf,
    /// What the skeleton is: H36M, a known retargetable layout, or custom.
    pub skeleton: String,
    pub num_joints: usize,
    pub num_frames: usize,
    /// Frames per second.
    pub fps: f64,
    pub duration_s: f64,
    /// Smallest x, y, z over all joints and frames (m, y up).
    pub bbox_min_m: [f32; 3],
    /// Largest x, y, z over all joints and frames (m, y up).
    pub bbox_max_m: [f32; 3],
    /// Every joint in skeleton order.
    pub joints: Vec<JointSummary>,
    /// Foot skating, root travel and jumps ([`crate::contact`]), on the H36M skeleton (after
    /// retargeting where the skeleton is not H36M); `None` where it cannot be retargeted.
    pub feet: Option<FootStats>,
}

/// How the skeleton relates to the canonical H36M layout.
pub fn skeleton_label(m: &Motion) -> String {
    if m.skeleton().is_h36m() {
        "H36M 17-joint (canonical)".to_string()
    } else if let Some(t) = retarget::table_for(m.skeleton()) {
        format!("{} (retargetable to H36M)", t.skeleton)
    } else {
        "custom (no H36M retargeting table)".to_string()
    }
}

/// Per-axis minimum and maximum of every joint position (m); infinities for an empty motion.
pub fn bounding_box(m: &Motion) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in m.positions() {
        for c in 0..3 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    (lo, hi)
}

impl MotionSummary {
    /// Summarises `motion`, read from `file`.
    pub fn new(file: &Path, motion: &Motion) -> Self {
        let (lo, hi) = bounding_box(motion);
        let sk = motion.skeleton();
        let joints = retarget::median_bone_lengths(motion)
            .into_iter()
            .enumerate()
            .map(|(j, len)| JointSummary {
                name: sk.name(j).to_string(),
                parent: sk.parent(j).map(|p| sk.name(p).to_string()),
                median_bone_length_m: len,
            })
            .collect();
        Self {
            file: file.to_path_buf(),
            skeleton: skeleton_label(motion),
            num_joints: motion.num_joints(),
            num_frames: motion.num_frames(),
            fps: motion.fps().get(),
            duration_s: motion.duration_seconds(),
            bbox_min_m: lo,
            bbox_max_m: hi,
            joints,
            feet: feet(motion),
        }
    }

    /// The summary as JSON; `joint_list` is null unless `with_joints`.
    pub fn to_json(&self, with_joints: bool) -> serde_json::Value {
        let joint_list = if with_joints {
            serde_json::Value::from(
                self.joints
                    .iter()
                    .map(|j| {
                        serde_json::json!({
                            "name": j.name,
                            "parent": j.parent,
                            "median_bone_length_m": j.median_bone_length_m,
                        })
                    })
                    .collect::<Vec<_>>(),
            )
        } else {
            serde_json::Value::Null
        };
        serde_json::json!({
            "file": self.file.display().to_string(),
            "skeleton": self.skeleton,
            "joints": self.num_joints,
            "frames": self.num_frames,
            "fps": self.fps,
            "duration_s": self.duration_s,
            "bbox_min_m": self.bbox_min_m,
            "bbox_max_m": self.bbox_max_m,
            "joint_list": joint_list,
            "feet": self.feet.map(|s| serde_json::json!({
                "foot_skating_m_per_s": s.foot_skating,
                "root_travel_m_per_min": s.root_travel_per_min,
                "jumps_per_min": s.jumps_per_min,
            })),
        })
    }

    /// A table of every joint: index, name, parent and median bone length (m).
    pub fn joint_table(&self) -> JointTable<'_> {
        JointTable(self)
    }
}

/// Labelled lines: file, skeleton, joints, frames, fps, duration and bounding box.
impl fmt::Display for MotionSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (lo, hi) = (self.bbox_min_m, self.bbox_max_m);
        writeln!(f, "file:     {}", self.file.display())?;
        writeln!(f, "skeleton: {}", self.skeleton)?;
        writeln!(f, "joints:   {}", self.num_joints)?;
        writeln!(f, "frames:   {}", self.num_frames)?;
        writeln!(f, "fps:      {:.3}", self.fps)?;
        writeln!(f, "duration: {:.2} s", self.duration_s)?;
        writeln!(
            f,
            "bbox:     x {:.3}..{:.3}  y {:.3}..{:.3}  z {:.3}..{:.3} m (y up)",
            lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
        )?;
        if let Some(s) = self.feet {
            writeln!(
                f,
                "feet:     planted feet slide at {:.3} m/s, the root travels {:.1} m/min, {:.1} jumps/min",
                s.foot_skating, s.root_travel_per_min, s.jumps_per_min
            )?;
        }
        Ok(())
    }
}

fn feet(motion: &Motion) -> Option<FootStats> {
    if motion.num_frames() < 2 {
        return None;
    }
    if motion.skeleton().is_h36m() {
        return foot_stats(motion).ok();
    }
    foot_stats(&retarget::to_h36m(motion).ok()?).ok()
}

/// See [`MotionSummary::joint_table`].
pub struct JointTable<'a>(&'a MotionSummary);

impl fmt::Display for JointTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:>3}  {:<20} {:<20} {:>8}",
            "#", "joint", "parent", "bone m"
        )?;
        for (j, joint) in self.0.joints.iter().enumerate() {
            writeln!(
                f,
                "{j:>3}  {:<20} {:<20} {:>8.3}",
                joint.name,
                joint.parent.as_deref().unwrap_or("-"),
                joint.median_bone_length_m
            )?;
        }
        Ok(())
    }
}
