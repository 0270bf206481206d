//! One frame: a sky-to-floor backdrop, a floor grid, soft contact shadows, then every dancer's
//! bones as shaded capsules and the head as a ball, drawn far to near.

use choreo_motion::Skeleton;
use tiny_skia::{
    Color, FillRule, LineCap, Paint, PathBuilder, Pixmap, Rect, Shader, Stroke, Transform,
};

use crate::camera::Camera;

/// An sRGB colour.
pub type Rgb = [u8; 3];

/// Which side of the body a bone belongs to, which sets its colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
    Centre,
}

/// The colours of the picture.
pub mod palette {
    use super::Rgb;
    pub const SKY_TOP: Rgb = [24, 27, 38];
    pub const SKY_BOTTOM: Rgb = [52, 57, 74];
    pub const FLOOR: Rgb = [66, 70, 82];
    pub const GRID: Rgb = [120, 126, 142];
    pub const LEFT: Rgb = [58, 134, 230];
    pub const RIGHT: Rgb = [236, 128, 52];
    pub const CENTRE: Rgb = [214, 216, 222];
    pub const HEAD: Rgb = [236, 196, 160];
    pub const OUTLINE: Rgb = [16, 18, 24];
}

/// Radii (metres) of the drawn body parts.
const LIMB_RADIUS: f32 = 0.045;
const TORSO_RADIUS: f32 = 0.075;
pub(crate) const HEAD_RADIUS: f32 = 0.11;
/// Bones shorter than this (end sites, finger stubs) are not drawn.
const MIN_BONE_M: f32 = 0.01;
/// Floor grid spacing and reach around the dance (metres).
const GRID_STEP: f32 = 0.5;
const GRID_REACH: f32 = 12.0;

/// Name parts that make a joint part of the trunk (drawn thick, in the centre colour).
const TRUNK: [&str; 9] = [
    "hip", "spine", "thorax", "chest", "neck", "shoulder", "clav", "collar", "pelvis",
];
/// Name parts that follow a leading `l`/`r` in side-coded joint names (`lknee`, `RHipJoint`).
const SIDED: [&str; 22] = [
    "hip", "knee", "ankle", "foot", "toe", "shoulder", "elbow", "wrist", "hand", "arm", "leg",
    "up", "fore", "collar", "clav", "humerus", "radius", "femur", "tibia", "thumb", "finger",
    "thigh",
];

/// The side a joint's name says it is on.
pub fn side_of(name: &str) -> Side {
    let n = name.to_ascii_lowercase();
    let sided = |rest: &str| SIDED.iter().any(|p| rest.starts_with(p));
    if n.starts_with("left") || (n.starts_with('l') && sided(&n[1..])) {
        Side::Left
    } else if n.starts_with("right") || (n.starts_with('r') && sided(&n[1..])) {
        Side::Right
    } else {
        Side::Centre
    }
}

/// What to draw of a skeleton: its bones (parent, child, side, radius) and its head.
#[derive(Clone, Debug)]
pub struct Figure {
    bones: Vec<(usize, usize, Side, f32)>,
    head: Option<usize>,
}

impl Figure {
    pub fn of(skeleton: &Skeleton) -> Figure {
        let head =
            (0..skeleton.len()).find(|&j| skeleton.name(j).to_ascii_lowercase().contains("head"));
        let bones = (0..skeleton.len())
            .filter_map(|j| {
                let parent = skeleton.parent(j)?;
                let name = skeleton.name(j).to_ascii_lowercase();
                let trunk = TRUNK.iter().any(|t| name.contains(t)) && !name.contains("hand");
                let (side, radius) = if trunk {
                    (Side::Centre, TORSO_RADIUS)
                } else {
                    (side_of(&name), LIMB_RADIUS)
                };
                Some((parent, j, side, radius))
            })
            .collect();
        Figure { bones, head }
    }

    /// The drawn bones: (parent, child, side, radius in metres).
    pub fn bones(&self) -> &[(usize, usize, Side, f32)] {
        &self.bones
    }

    /// The head joint, if the skeleton names one.
    pub fn head(&self) -> Option<usize> {
        self.head
    }
}

/// Paints frames of one dance: the figures of its dancers and where its floor is.
#[derive(Clone, Debug)]
pub struct Painter {
    figures: Vec<Figure>,
    floor: f32,
    grid_centre: [f32; 2],
}

enum Shape {
    Capsule {
        a: [f32; 2],
        b: [f32; 2],
        width: f32,
        colour: Rgb,
    },
    Ball {
        c: [f32; 2],
        radius: f32,
        colour: Rgb,
    },
}

fn paint_of(c: Rgb, alpha: f32) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(
        c[0],
        c[1],
        c[2],
        (alpha.clamp(0.0, 1.0) * 255.0) as u8,
    ));
    p.anti_alias = true;
    p
}

fn mix(a: Rgb, b: Rgb, f: f32) -> Rgb {
    let m = |x: u8, y: u8| (f32::from(x) + (f32::from(y) - f32::from(x)) * f).round() as u8;
    [m(a[0], b[0]), m(a[1], b[1]), m(a[2], b[2])]
}

impl Painter {
    /// A painter for dancers with these figures; `floor` is the floor height and `grid_centre`
    /// the (x, z) the grid is laid around.
    pub fn new(figures: Vec<Figure>, floor: f32, grid_centre: [f32; 2]) -> Painter {
        Painter {
            figures,
            floor,
            grid_centre,
        }
    }

    /// Paints one frame of every dancer (`poses[i]` holds dancer i's joint positions) seen by
    /// `camera`; `flash` in `[0, 1]` lights a beat border.
    pub fn paint(&self, pixmap: &mut Pixmap, poses: &[&[[f32; 3]]], camera: &Camera, flash: f32) {
        self.backdrop(pixmap, camera);
        for pose in poses {
            self.shadows(pixmap, pose, camera);
        }
        let mut shapes: Vec<(f32, Shape)> = Vec::new();
        for (figure, pose) in self.figures.iter().zip(poses) {
            for &(p, c, side, radius) in &figure.bones {
                let (a, b) = (pose[p], pose[c]);
                let len =
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
                if len < MIN_BONE_M || Some(c) == figure.head {
                    continue;
                }
                let (Some(pa), Some(pb)) = (camera.project(a), camera.project(b)) else {
                    continue;
                };
                let depth = 0.5 * (pa.depth + pb.depth);
                let colour = match side {
                    Side::Left => palette::LEFT,
                    Side::Right => palette::RIGHT,
                    Side::Centre => palette::CENTRE,
                };
                shapes.push((
                    depth,
                    Shape::Capsule {
                        a: [pa.x, pa.y],
                        b: [pb.x, pb.y],
                        width: 2.0 * radius * camera.scale_at(depth),
                        colour,
                    },
                ));
            }
            if let Some(h) = figure.head
                && let Some(ph) = camera.project(pose[h])
            {
                shapes.push((
                    ph.depth,
                    Shape::Ball {
                        c: [ph.x, ph.y],
                        radius: HEAD_RADIUS * camera.scale_at(ph.depth),
                        colour: palette::HEAD,
                    },
                ));
            }
        }
        // Far to near, so nearer limbs cover farther ones.
        shapes.sort_by(|x, y| y.0.total_cmp(&x.0));
        for (_, shape) in &shapes {
            draw_shape(pixmap, shape);
        }
        if flash > 0.0 {
            let (w, h) = (pixmap.width() as f32, pixmap.height() as f32);
            let border = 0.02 * h;
            if let Some(rect) = Rect::from_xywh(0.5 * border, 0.5 * border, w - border, h - border)
            {
                let stroke = Stroke {
                    width: border,
                    ..Stroke::default()
                };
                pixmap.stroke_path(
                    &PathBuilder::from_rect(rect),
                    &paint_of([255, 255, 255], 0.6 * flash),
                    &stroke,
                    Transform::identity(),
                    None,
                );
            }
        }
    }

    fn backdrop(&self, pixmap: &mut Pixmap, camera: &Camera) {
        let (w, h) = (pixmap.width() as f32, pixmap.height() as f32);
        let sky = tiny_skia::LinearGradient::new(
            tiny_skia::Point::from_xy(0.0, 0.0),
            tiny_skia::Point::from_xy(0.0, h),
            vec![
                tiny_skia::GradientStop::new(0.0, rgb(palette::SKY_TOP)),
                tiny_skia::GradientStop::new(1.0, rgb(palette::SKY_BOTTOM)),
            ],
            tiny_skia::SpreadMode::Pad,
            Transform::identity(),
        );
        let mut paint = Paint::default();
        match sky {
            Some(shader) => paint.shader = shader,
            None => paint.shader = Shader::SolidColor(rgb(palette::SKY_BOTTOM)),
        }
        if let Some(rect) = Rect::from_xywh(0.0, 0.0, w, h) {
            pixmap.fill_rect(rect, &paint, Transform::identity(), None);
        }
        // The floor: a square around the dance, cut off just in front of the camera.
        let [gx, gz] = self.grid_centre;
        let (x0, x1) = (gx - GRID_REACH, gx + GRID_REACH);
        let (z0, z1) = (gz - GRID_REACH, gz + GRID_REACH);
        let y = self.floor;
        let floor = camera.clip_polygon(&[[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]]);
        let mut pb = PathBuilder::new();
        for (i, p) in floor.iter().filter_map(|&c| camera.project(c)).enumerate() {
            if i == 0 {
                pb.move_to(p.x, p.y);
            } else {
                pb.line_to(p.x, p.y);
            }
        }
        pb.close();
        if let Some(path) = pb.finish() {
            pixmap.fill_path(
                &path,
                &paint_of(palette::FLOOR, 1.0),
                FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
        let mut grid = PathBuilder::new();
        let steps = (2.0 * GRID_REACH / GRID_STEP).round() as usize;
        for i in 0..=steps {
            let x = x0 + i as f32 * GRID_STEP;
            let z = z0 + i as f32 * GRID_STEP;
            for (a, b) in [([x, y, z0], [x, y, z1]), ([x0, y, z], [x1, y, z])] {
                let Some((a, b)) = camera.clip_segment(a, b) else {
                    continue;
                };
                if let (Some(p), Some(q)) = (camera.project(a), camera.project(b)) {
                    grid.move_to(p.x, p.y);
                    grid.line_to(q.x, q.y);
                }
            }
        }
        if let Some(path) = grid.finish() {
            let stroke = Stroke {
                width: 1.0,
                ..Stroke::default()
            };
            pixmap.stroke_path(
                &path,
                &paint_of(palette::GRID, 0.5),
                &stroke,
                Transform::identity(),
                None,
            );
        }
    }

    /// A wide soft shadow under the body and a darker one under every joint near the floor.
    fn shadows(&self, pixmap: &mut Pixmap, pose: &[[f32; 3]], camera: &Camera) {
        let squash = camera.floor_squash();
        let mut blob = |p: [f32; 3], radius: f32, alpha: f32| {
            let Some(c) = camera.project([p[0], self.floor, p[2]]) else {
                return;
            };
            let rx = radius * camera.scale_at(c.depth);
            // Three nested ellipses: a soft edge without a blur pass.
            for k in [1.0f32, 0.72, 0.45] {
                let (ex, ey) = (rx * k, rx * k * squash);
                if let Some(rect) = Rect::from_xywh(c.x - ex, c.y - ey, 2.0 * ex, 2.0 * ey) {
                    let path = PathBuilder::from_oval(rect);
                    if let Some(path) = path {
                        pixmap.fill_path(
                            &path,
                            &paint_of([0, 0, 0], alpha / 3.0),
                            FillRule::Winding,
                            Transform::identity(),
                            None,
                        );
                    }
                }
            }
        };
        let (mut cx, mut cz) = (0.0, 0.0);
        for p in pose {
            cx += p[0];
            cz += p[2];
        }
        let n = pose.len().max(1) as f32;
        blob([cx / n, self.floor, cz / n], 0.4, 0.35);
        for p in pose {
            let height = p[1] - self.floor;
            if height < 0.3 {
                blob(*p, 0.09, 0.5 * (1.0 - height.max(0.0) / 0.3));
            }
        }
    }
}

fn rgb(c: Rgb) -> Color {
    Color::from_rgba8(c[0], c[1], c[2], 255)
}

/// An outline, the base colour, and a highlight towards the light (upper left): a lit tube.
fn draw_shape(pixmap: &mut Pixmap, shape: &Shape) {
    let identity = Transform::identity();
    match *shape {
        Shape::Capsule {
            a,
            b,
            width,
            colour,
        } => {
            let mut line = |off: f32, w: f32, c: Rgb, alpha: f32| {
                let mut pb = PathBuilder::new();
                pb.move_to(a[0] + off, a[1] + off);
                pb.line_to(b[0] + off, b[1] + off);
                if let Some(path) = pb.finish() {
                    let stroke = Stroke {
                        width: w.max(1.0),
                        line_cap: LineCap::Round,
                        ..Stroke::default()
                    };
                    pixmap.stroke_path(&path, &paint_of(c, alpha), &stroke, identity, None);
                }
            };
            line(0.0, width + 2.0, palette::OUTLINE, 1.0);
            line(0.0, width, mix(colour, [0, 0, 0], 0.25), 1.0);
            line(-0.12 * width, 0.55 * width, colour, 1.0);
            line(
                -0.2 * width,
                0.2 * width,
                mix(colour, [255, 255, 255], 0.45),
                0.8,
            );
        }
        Shape::Ball { c, radius, colour } => {
            let mut disc = |off: f32, r: f32, col: Rgb, alpha: f32| {
                if let Some(path) = PathBuilder::from_circle(c[0] + off, c[1] + off, r.max(0.5)) {
                    pixmap.fill_path(
                        &path,
                        &paint_of(col, alpha),
                        FillRule::Winding,
                        identity,
                        None,
                    );
                }
            };
            disc(0.0, radius + 1.0, palette::OUTLINE, 1.0);
            disc(0.0, radius, mix(colour, [0, 0, 0], 0.25), 1.0);
            disc(-0.12 * radius, 0.75 * radius, colour, 1.0);
            disc(
                -0.3 * radius,
                0.3 * radius,
                mix(colour, [255, 255, 255], 0.45),
                0.8,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sides_come_from_joint_names() {
        for (name, side) in [
            ("lknee", Side::Left),
            ("rwrist", Side::Right),
            ("LeftUpLeg", Side::Left),
            ("RHipJoint", Side::Right),
            ("lhumerus", Side::Left),
            ("spine", Side::Centre),
            ("LowerBack", Side::Centre),
            ("head", Side::Centre),
            ("root", Side::Centre),
        ] {
            assert_eq!(side_of(name), side, "{name}");
        }
    }

    #[test]
    fn the_h36m_figure_has_sixteen_bones_and_a_head() {
        let f = Figure::of(&Skeleton::h36m());
        assert_eq!(f.bones.len(), 16);
        assert_eq!(f.head(), Some(choreo_motion::h36m::HEAD));
        let lefts = f.bones.iter().filter(|b| b.2 == Side::Left).count();
        let rights = f.bones.iter().filter(|b| b.2 == Side::Right).count();
        assert_eq!(
            (lefts, rights),
            (4, 4),
            "knee, ankle, elbow, wrist on each side"
        );
    }
}
