//! Corpus windows as the model reads them: quantized poses, normalised MFCCs, beat flags. The
//! one conversion that training, the music gain and every other corpus-to-model path share.

use choreo_data::Window;
use choreo_data::prep::Preprocessing;
use choreo_model::Sequence;

use crate::ChoreoError;

/// Encodes each window with the model's preprocessing.
pub fn sequences<'a>(
    prep: &Preprocessing,
    windows: impl Iterator<Item = &'a Window>,
) -> Result<Vec<Sequence>, ChoreoError> {
    windows
        .map(|w| {
            let e = prep.encode(w)?;
            Ok(Sequence {
                tokens: e.tokens,
                mfcc: e.mfcc,
                beats: e.beats,
            })
        })
        .collect()
}
