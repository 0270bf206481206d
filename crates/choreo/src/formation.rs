//! Where several dancers stand, and how far each may travel from there.
//!
//! The dancers stand on a square-ish grid, `spacing` apart, the first row at z = 0 and the
//! others behind it (-z), centred on x = 0. Each dancer's root stays within a radius of its
//! grid place ([`choreo_motion::path::PathParams::radius_m`]): half of what the spacing leaves
//! above [`MIN_DISTANCE_M`], so two neighbours that both travel towards each other still end
//! at least [`MIN_DISTANCE_M`] apart, root to root. A stage (width along x, depth along z,
//! centred on the grid) shrinks the spacing where the grid would not fit and the radius so
//! that every root stays [`STAGE_MARGIN_M`] inside its edges.

use crate::ChoreoError;

/// The closest two dancers' roots (pelvises) ever come, metres: two shoulder widths.
pub const MIN_DISTANCE_M: f32 = 0.6;

/// How far every root stays inside a stage's edges, metres (about a foot's reach sideways).
pub const STAGE_MARGIN_M: f32 = 0.3;

/// The dancers' grid places `[x, z]` and the radius each root stays within.
#[derive(Debug, Clone, PartialEq)]
pub struct Formation {
    pub places: Vec<[f32; 2]>,
    /// Metres; infinite for one dancer without a stage.
    pub radius_m: f32,
    /// The spacing used, metres (smaller than asked where a stage needed it).
    pub spacing_m: f32,
}

/// The formation of `dancers` dancers `spacing` apart, on `stage` (`[width, depth]`, metres)
/// if given (see the module docs).
pub fn formation(
    dancers: usize,
    spacing: f32,
    stage: Option<[f32; 2]>,
) -> Result<Formation, ChoreoError> {
    let dancers = dancers.max(1);
    let cols = (dancers as f64).sqrt().ceil() as usize;
    let rows = dancers.div_ceil(cols);
    let mut spacing = spacing;
    if let Some([w, d]) = stage {
        if !(w.is_finite() && d.is_finite() && w > 2.0 * STAGE_MARGIN_M && d > 2.0 * STAGE_MARGIN_M)
        {
            return Err(ChoreoError::option(
                "stage",
                format!(
                    "must be wider and deeper than {} m (got {w} x {d} m)",
                    2.0 * STAGE_MARGIN_M
                ),
            ));
        }
        if dancers > 1 {
            // cols * s - MIN <= w - 2 * margin keeps the grid plus two radii on the stage.
            let fit =
                |n: usize, side: f32| (side - 2.0 * STAGE_MARGIN_M + MIN_DISTANCE_M) / n as f32;
            spacing = spacing.min(fit(cols, w)).min(fit(rows, d));
        }
    }
    if dancers > 1 && spacing < MIN_DISTANCE_M {
        let why = match stage {
            Some([w, d]) => format!(
                "of {w} x {d} m cannot hold {dancers} dancers ({cols} x {rows}) at least \
                 {MIN_DISTANCE_M} m apart and {STAGE_MARGIN_M} m inside its edges"
            ),
            None => {
                format!("must be at least {MIN_DISTANCE_M} m for several dancers (got {spacing})")
            }
        };
        return Err(ChoreoError::option(
            if stage.is_some() { "stage" } else { "spacing" },
            why,
        ));
    }
    let places: Vec<[f32; 2]> = (0..dancers)
        .map(|i| {
            let (row, col) = (i / cols, i % cols);
            [
                (col as f32 - (cols - 1) as f32 / 2.0) * spacing,
                -(row as f32) * spacing,
            ]
        })
        .collect();
    let mut radius_m = if dancers > 1 {
        (spacing - MIN_DISTANCE_M) / 2.0
    } else {
        f32::INFINITY
    };
    if let Some([w, d]) = stage {
        let centre_z = -((rows - 1) as f32) * spacing / 2.0;
        for p in &places {
            radius_m = radius_m
                .min(w / 2.0 - STAGE_MARGIN_M - p[0].abs())
                .min(d / 2.0 - STAGE_MARGIN_M - (p[1] - centre_z).abs());
        }
        radius_m = radius_m.max(0.0);
    }
    Ok(Formation {
        places,
        radius_m,
        spacing_m: spacing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_leave_room_for_both_radii() {
        let f = formation(4, 1.5, None).unwrap();
        assert_eq!(
            f.places,
            vec![[-0.75, 0.0], [0.75, 0.0], [-0.75, -1.5], [0.75, -1.5]]
        );
        assert!((f.radius_m - 0.45).abs() < 1e-6);
        assert!(formation(1, 1.5, None).unwrap().radius_m.is_infinite());
    }

    #[test]
    fn a_stage_shrinks_the_grid_and_keeps_every_disc_on_it() {
        let f = formation(9, 1.5, Some([3.0, 3.0])).unwrap();
        assert!(f.spacing_m < 1.5 && f.spacing_m >= MIN_DISTANCE_M, "{f:?}");
        let centre_z = -f.spacing_m;
        for p in &f.places {
            assert!(
                p[0].abs() + f.radius_m <= 1.5 - STAGE_MARGIN_M + 1e-5,
                "{f:?}"
            );
            assert!((p[1] - centre_z).abs() + f.radius_m <= 1.5 - STAGE_MARGIN_M + 1e-5);
        }
        let one = formation(1, 1.5, Some([2.0, 4.0])).unwrap();
        assert!((one.radius_m - 0.7).abs() < 1e-6);
    }

    #[test]
    fn a_stage_too_small_for_the_crowd_is_refused_by_name() {
        let e = formation(16, 1.5, Some([1.5, 1.5]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("stage") && e.contains("16 dancers"), "{e}");
        assert!(
            formation(2, 0.3, None)
                .unwrap_err()
                .to_string()
                .contains("spacing")
        );
        assert!(formation(1, 1.5, Some([0.5, 3.0])).is_err());
    }
}
