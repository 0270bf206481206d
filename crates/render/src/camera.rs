//! A perspective camera that frames every dancer and follows the group.
//!
//! The camera looks at the dancers from the front (+z, where H36M dancers face), a little to
//! their left and a little above. Its distance is fixed for the whole dance, from the widest the group ever gets, so the
//! picture never pumps; its target follows the group's centre, smoothed over about a second.

/// Vertical field of view (radians): a 50 mm lens on full frame.
const FOV_Y: f32 = 0.47;
/// Camera elevation above the horizontal (radians).
const ELEVATION: f32 = 0.22;
/// Camera azimuth from straight ahead towards the dancers' left (radians): a three-quarter
/// view, so dancers standing one behind the other stay apart.
const AZIMUTH: f32 = 0.4;
/// Room left around the dancers (1 = touching the edge).
const MARGIN: f32 = 1.25;
/// Standard deviation, in frames, of the smoothing of the camera's target (1 s at 24 fps).
const FOLLOW_SIGMA_FRAMES: f32 = 24.0;
/// Nearest depth drawn (metres).
pub const NEAR: f32 = 0.05;

/// A point projected to the image: pixel coordinates and depth along the view axis (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projected {
    pub x: f32,
    pub y: f32,
    pub depth: f32,
}

/// One frame's view.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    eye: [f32; 3],
    right: [f32; 3],
    up: [f32; 3],
    forward: [f32; 3],
    focal: f32,
    center: [f32; 2],
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: [f32; 3]) -> [f32; 3] {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

impl Camera {
    /// A camera at `eye` looking at `target` (y up) for an image of `width x height` pixels.
    pub fn look_at(eye: [f32; 3], target: [f32; 3], width: u32, height: u32) -> Camera {
        let forward = normalize(sub(target, eye));
        let right = normalize(cross(forward, [0.0, 1.0, 0.0]));
        let up = cross(right, forward);
        Camera {
            eye,
            right,
            up,
            forward,
            focal: 0.5 * height as f32 / (0.5 * FOV_Y).tan(),
            center: [0.5 * width as f32, 0.5 * height as f32],
        }
    }

    /// Pixel position and depth of a world point; `None` behind the near plane.
    pub fn project(&self, p: [f32; 3]) -> Option<Projected> {
        let d = sub(p, self.eye);
        let depth = dot(d, self.forward);
        if depth < NEAR {
            return None;
        }
        Some(Projected {
            x: self.center[0] + self.focal * dot(d, self.right) / depth,
            y: self.center[1] - self.focal * dot(d, self.up) / depth,
            depth,
        })
    }

    /// The same view for an image of `width x height` instead of `size` (contact-sheet tiles).
    pub fn resized(&self, size: crate::Size, width: u32, height: u32) -> Camera {
        Camera {
            focal: self.focal * height as f32 / size.height as f32,
            center: [0.5 * width as f32, 0.5 * height as f32],
            ..*self
        }
    }

    /// Where the camera is.
    pub fn eye(&self) -> [f32; 3] {
        self.eye
    }

    /// Depth of a world point along the view axis (metres; negative behind the camera).
    pub fn depth(&self, p: [f32; 3]) -> f32 {
        dot(sub(p, self.eye), self.forward)
    }

    /// The part of segment `a`-`b` in front of the near plane, or `None`.
    pub fn clip_segment(&self, a: [f32; 3], b: [f32; 3]) -> Option<([f32; 3], [f32; 3])> {
        let near = 2.0 * NEAR;
        let (da, db) = (self.depth(a) - near, self.depth(b) - near);
        let cut = |p: [f32; 3], q: [f32; 3], dp: f32, dq: f32| {
            let f = dp / (dp - dq);
            [
                p[0] + f * (q[0] - p[0]),
                p[1] + f * (q[1] - p[1]),
                p[2] + f * (q[2] - p[2]),
            ]
        };
        match (da >= 0.0, db >= 0.0) {
            (true, true) => Some((a, b)),
            (false, false) => None,
            (true, false) => Some((a, cut(a, b, da, db))),
            (false, true) => Some((cut(a, b, da, db), b)),
        }
    }

    /// The part of a convex polygon in front of the near plane (Sutherland-Hodgman, one plane).
    pub fn clip_polygon(&self, polygon: &[[f32; 3]]) -> Vec<[f32; 3]> {
        let mut out = Vec::with_capacity(polygon.len() + 1);
        for (i, &a) in polygon.iter().enumerate() {
            let b = polygon[(i + 1) % polygon.len()];
            if let Some((p, q)) = self.clip_segment(a, b) {
                if p != a || out.is_empty() {
                    out.push(p);
                }
                out.push(q);
            }
        }
        out.dedup();
        if out.len() > 1 && out.first() == out.last() {
            out.pop();
        }
        out
    }

    /// Pixels per metre at `depth`.
    pub fn scale_at(&self, depth: f32) -> f32 {
        self.focal / depth
    }

    /// Sine of the angle between the view axis and the floor (how much floor circles flatten).
    pub fn floor_squash(&self) -> f32 {
        self.forward[1].abs().max(0.05)
    }
}

/// The camera path of a whole dance: one camera per frame.
#[derive(Clone, Debug)]
pub struct CameraPath {
    cameras: Vec<Camera>,
}

impl CameraPath {
    /// Frames `frames` poses (each a list of joint positions of every dancer) on a floor at
    /// height `floor`, for images of `width x height` pixels.
    pub fn framing(
        frames: usize,
        pose_at: impl Fn(usize) -> Vec<Vec<[f32; 3]>>,
        floor: f32,
        width: u32,
        height: u32,
    ) -> CameraPath {
        // Per-frame centre of the group (x, z) and how far it reaches from it.
        let mut centres = Vec::with_capacity(frames);
        let mut top = floor + 1.8f32;
        for t in 0..frames {
            let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
            for pose in pose_at(t) {
                for p in &pose {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
            }
            top = top.max(hi[1]);
            centres.push(([0.5 * (lo[0] + hi[0]), 0.5 * (lo[2] + hi[2])], lo, hi));
        }
        let smooth = smooth_path(&centres.iter().map(|c| c.0).collect::<Vec<_>>());
        // Half-width and half-depth the group ever needs around the smoothed centre.
        let (mut half_w, mut half_d) = (0.6f32, 0.6f32);
        for ((_, lo, hi), c) in centres.iter().zip(&smooth) {
            half_w = half_w.max((hi[0] - c[0]).max(c[0] - lo[0]));
            half_d = half_d.max((hi[2] - c[1]).max(c[1] - lo[2]));
        }
        let aspect = width as f32 / height as f32;
        let tan_y = (0.5 * FOV_Y).tan();
        let half_h = 0.5 * (top - floor);
        // Far enough that the height and the width both fit, measured from the group's front;
        // seen from the side, the group's depth widens it.
        let across = half_w * AZIMUTH.cos() + half_d * AZIMUTH.sin();
        let dist = MARGIN * (half_h / tan_y).max(across / (tan_y * aspect)) + half_d.max(half_w);
        let cameras = smooth
            .iter()
            .map(|c| {
                let target = [c[0], floor + half_h, c[1]];
                let ground = dist * ELEVATION.cos();
                let eye = [
                    target[0] + ground * AZIMUTH.sin(),
                    target[1] + dist * ELEVATION.sin(),
                    target[2] + ground * AZIMUTH.cos(),
                ];
                Camera::look_at(eye, target, width, height)
            })
            .collect();
        CameraPath { cameras }
    }

    /// The camera of frame `t` (the last one past the end).
    pub fn at(&self, t: usize) -> &Camera {
        &self.cameras[t.min(self.cameras.len() - 1)]
    }
}

/// Gaussian smoothing of a 2D path (edges clamped), so the camera glides.
fn smooth_path(path: &[[f32; 2]]) -> Vec<[f32; 2]> {
    let reach = (3.0 * FOLLOW_SIGMA_FRAMES) as isize;
    let weights: Vec<f32> = (-reach..=reach)
        .map(|k| (-0.5 * (k as f32 / FOLLOW_SIGMA_FRAMES).powi(2)).exp())
        .collect();
    let last = path.len() as isize - 1;
    (0..path.len() as isize)
        .map(|t| {
            let (mut sum, mut total) = ([0.0f32; 2], 0.0f32);
            for (k, w) in (-reach..=reach).zip(&weights) {
                let p = path[(t + k).clamp(0, last) as usize];
                sum[0] += w * p[0];
                sum[1] += w * p[1];
                total += w;
            }
            [sum[0] / total, sum[1] / total]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_image_centre_and_up_is_up() {
        let cam = Camera::look_at([0.0, 1.5, 5.0], [0.0, 1.0, 0.0], 640, 360);
        let c = cam.project([0.0, 1.0, 0.0]).unwrap();
        assert!((c.x - 320.0).abs() < 1e-3 && (c.y - 180.0).abs() < 1e-3);
        let above = cam.project([0.0, 2.0, 0.0]).unwrap();
        assert!(above.y < c.y);
        // +x is the left of a dancer who faces the camera: the viewer sees it on the right.
        let left = cam.project([1.0, 1.0, 0.0]).unwrap();
        assert!(left.x > c.x);
        assert!(cam.project([0.0, 1.0, 6.0]).is_none(), "behind the camera");
    }

    #[test]
    fn clipping_keeps_what_is_in_front_of_the_camera() {
        let cam = Camera::look_at([0.0, 1.5, 5.0], [0.0, 1.0, 0.0], 640, 360);
        let (a, b) = cam.clip_segment([0.0, 0.0, 0.0], [0.0, 0.0, 10.0]).unwrap();
        assert_eq!(a, [0.0, 0.0, 0.0]);
        assert!((cam.depth(b) - 2.0 * NEAR).abs() < 1e-4 && b[2] < 10.0);
        assert!(cam.clip_segment([0.0, 0.0, 8.0], [1.0, 0.0, 9.0]).is_none());
        let floor = [
            [-9.0, 0.0, -9.0],
            [9.0, 0.0, -9.0],
            [9.0, 0.0, 9.0],
            [-9.0, 0.0, 9.0],
        ];
        let clipped = cam.clip_polygon(&floor);
        assert!(clipped.len() >= 4);
        assert!(clipped.iter().all(|&p| cam.project(p).is_some()));
    }

    #[test]
    fn every_joint_of_a_wandering_group_stays_in_the_picture() {
        // Two dancers 3 m apart walking 4 m sideways over 100 frames.
        let poses: Vec<Vec<[f32; 3]>> = (0..100)
            .map(|t| {
                let x = 4.0 * t as f32 / 99.0;
                let mut v = Vec::new();
                for dx in [-1.5f32, 1.5] {
                    v.push([x + dx, 0.0, 0.0]);
                    v.push([x + dx + 0.3, 1.8, 0.2]);
                }
                v
            })
            .collect();
        let path = CameraPath::framing(100, |t| vec![poses[t].clone()], 0.0, 1280, 720);
        for (t, pose) in poses.iter().enumerate() {
            for &p in pose {
                let q = path.at(t).project(p).unwrap();
                assert!(
                    (0.0..1280.0).contains(&q.x) && (0.0..720.0).contains(&q.y),
                    "{t}: {q:?}"
                );
            }
        }
    }
}
