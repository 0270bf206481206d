//! Arguments and progress bars shared by several subcommands.

use choreo::output::Format;
use choreo::{BoneOptions, Precision, PrecisionPolicy};
use indicatif::{ProgressBar, ProgressStyle};

/// `--precision` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PrecisionArg {
    /// The fastest format for this CPU whose quality gates pass for the model.
    Auto,
    F32,
    F16,
    Int8,
}

impl PrecisionArg {
    /// What to ask the library for.
    pub fn policy(self) -> PrecisionPolicy {
        match self {
            PrecisionArg::Auto => PrecisionPolicy::Auto,
            PrecisionArg::F32 => Precision::F32.into(),
            PrecisionArg::F16 => Precision::F16.into(),
            PrecisionArg::Int8 => Precision::Int8.into(),
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
/// `--format` values.
pub enum FormatArg {
    Bvh,
    Npz,
    Json,
    /// glTF 2.0 binary: a skinned, animated rig with a simple body.
    Glb,
    /// VRM Animation (glTF with VRMC_vrm_animation) for VRM avatars.
    Vrma,
    /// MikuMikuDance motion (VMD) on MMD's standard bones.
    Vmd,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Bvh => Format::Bvh,
            FormatArg::Npz => Format::Npz,
            FormatArg::Json => Format::Json,
            FormatArg::Glb => Format::Glb,
            FormatArg::Vrma => Format::Vrma,
            FormatArg::Vmd => Format::Vmd,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
/// `--rig` values.
pub enum RigArg {
    /// choreo's H36M joint names.
    Choreo,
    /// Mixamo's skeleton and names.
    Mixamo,
}

impl From<RigArg> for choreo_motion::io::bvh_write::BoneNames {
    fn from(r: RigArg) -> Self {
        match r {
            RigArg::Choreo => Self::Choreo,
            RigArg::Mixamo => Self::Mixamo,
        }
    }
}

/// The sampler's bone-length constraint, shared by `generate` and `eval`.
#[derive(Clone, Debug, clap::Args)]
pub struct BoneArgs {
    /// Redraw a sampled joint whose bone to its parent is longer or shorter than the model's
    /// reference length (the median over its real seed poses) by more than this fraction.
    /// Each coordinate is sampled on its own, so an unlikely draw can stretch a limb; the
    /// redraws come from the same distributions. 0 turns the constraint off. Default: 0.05 for
    /// `generate`, off for `eval` (which scores the model's own samples unless asked).
    #[arg(long, allow_negative_numbers = true, value_parser = fraction)]
    pub bone_tolerance: Option<f32>,
    /// Redraws of a joint before the draw closest to the reference length is kept.
    #[arg(long, default_value_t = 8)]
    pub bone_redraws: usize,
}

impl BoneArgs {
    /// The options, with `default` as the tolerance when none was given.
    pub fn options(&self, default: f32) -> BoneOptions {
        BoneOptions {
            tolerance: self.bone_tolerance.unwrap_or(default),
            redraws: self.bone_redraws,
        }
    }
}

/// A finite number >= 0.
pub fn non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a non-negative number")),
    }
}

/// A finite number > 0.
pub fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

/// A fraction >= 0 (0: off).
fn fraction(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("`{s}` must be a positive fraction (or 0 for none)")),
    }
}

/// A progress bar with a template (falling back to the plain bar if the template is
/// rejected) and, when given, its fill characters.
pub fn bar(len: u64, template: &str, chars: Option<&str>) -> ProgressBar {
    let b = ProgressBar::new(len);
    let style =
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar());
    b.set_style(match chars {
        Some(c) => style.progress_chars(c),
        None => style,
    });
    b
}
