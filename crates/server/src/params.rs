//! A job's parameters, from the query string and the upload's text fields, each checked
//! against the server's [`Limits`] with an error that names it.

use std::collections::BTreeMap;
use std::sync::Arc;

use choreo::output::Format;
use choreo::{DanceOptions, PathMode};

use crate::Limits;
use crate::error::ApiError;

/// The parameters a job may carry, for the OpenAPI document and the "unknown parameter"
/// message.
pub const NAMES: [&str; 10] = [
    "seconds",
    "from",
    "dancers",
    "seed",
    "temperature",
    "format",
    "music_guidance",
    "beat_sync",
    "path",
    "smooth",
];

/// What to dance and how to write it.
#[derive(Clone, Debug)]
pub struct JobSpec {
    pub options: DanceOptions,
    pub format: Format,
    /// Whether `seconds` came from the request (else it is the server's limit, and a longer
    /// song is cut to it).
    pub seconds_asked: bool,
    /// Seconds into the song where the dance starts.
    pub from_s: f64,
}

/// The latest start (`from`) a request may ask for: a day of audio.
pub const MAX_FROM_S: f64 = 86_400.0;

impl JobSpec {
    /// Seconds of the song to analyse: up to the end of the dance.
    pub fn analysed_seconds(&self) -> Option<f64> {
        self.options.seconds.map(|s| s + self.from_s)
    }

    /// The song's features from `from` on (the same features when it is 0), or why the song
    /// ends before it.
    pub fn joined_song(
        &self,
        features: &Arc<choreo_audio::SongFeatures>,
    ) -> Result<Arc<choreo_audio::SongFeatures>, String> {
        if self.from_s == 0.0 {
            return Ok(Arc::clone(features));
        }
        let start = (self.from_s * features.fps).round() as usize;
        if start + 2 > features.num_frames {
            return Err(format!(
                "parameter `from`: the song lasts {:.1} s, so a dance cannot start {} s in",
                features.num_frames as f64 / features.fps,
                self.from_s
            ));
        }
        Ok(Arc::new(features.from_frame(start)))
    }
}

/// Parses `pairs` (each name at most once) into a job for a model whose recommended music
/// guidance is `default_guidance`.
pub fn parse(
    pairs: &[(String, String)],
    limits: &Limits,
    default_guidance: f32,
) -> Result<JobSpec, ApiError> {
    let mut by_name = BTreeMap::new();
    for (name, value) in pairs {
        if !NAMES.contains(&name.as_str()) {
            return Err(ApiError::bad_request(format!(
                "unknown parameter `{name}`: the parameters are {}",
                NAMES.join(", ")
            )));
        }
        if by_name.insert(name.as_str(), value.as_str()).is_some() {
            return Err(ApiError::bad_request(format!(
                "parameter `{name}` is given twice"
            )));
        }
    }
    let get = |name: &str| by_name.get(name).copied();
    let number = |name: &str, what: &str| -> Result<Option<f64>, ApiError> {
        get(name)
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        ApiError::bad_request(format!("parameter `{name}`: `{v}` is not {what}"))
                    })
            })
            .transpose()
    };
    let out_of = |name: &str, v: f64, range: &str| {
        ApiError::bad_request(format!("parameter `{name}`: {v} is out of range ({range})"))
    };
    let defaults = DanceOptions::default();

    let seconds = number("seconds", "a number of seconds")?;
    if let Some(s) = seconds
        && !(s > 0.0 && s <= limits.max_seconds)
    {
        return Err(out_of(
            "seconds",
            s,
            &format!("above 0, at most {} on this server", limits.max_seconds),
        ));
    }
    let dancers = match get("dancers") {
        None => 1,
        Some(v) => v
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|&d| (1..=limits.max_dancers).contains(&d))
            .ok_or_else(|| {
                ApiError::bad_request(format!(
                    "parameter `dancers`: `{v}` is not a whole number from 1 to {} (this \
                     server's limit)",
                    limits.max_dancers
                ))
            })?,
    };
    let seed = match get("seed") {
        None => 0,
        Some(v) => v.trim().parse::<u64>().map_err(|_| {
            ApiError::bad_request(format!(
                "parameter `seed`: `{v}` is not a whole number from 0 to {}",
                u64::MAX
            ))
        })?,
    };
    let temperature = number("temperature", "a number")?.unwrap_or(0.7);
    if !(temperature > 0.0 && temperature <= 10.0) {
        return Err(out_of("temperature", temperature, "above 0, at most 10"));
    }
    let guidance = number("music_guidance", "a number")?.unwrap_or(f64::from(default_guidance));
    if !(0.0..=10.0).contains(&guidance) {
        return Err(out_of("music_guidance", guidance, "0 to 10"));
    }
    let smooth = number("smooth", "a number")?.unwrap_or(1.0);
    if !(0.0..=1e6).contains(&smooth) {
        return Err(out_of("smooth", smooth, "0 to 1e6"));
    }
    let beat_sync = match get("beat_sync") {
        None | Some("true") => true,
        Some("false") => false,
        Some(v) => {
            return Err(ApiError::bad_request(format!(
                "parameter `beat_sync`: `{v}` is not true or false"
            )));
        }
    };
    let path = match get("path") {
        None | Some("anchored") => PathMode::Anchored,
        Some("fixed") => PathMode::Fixed,
        Some(v) => {
            return Err(ApiError::bad_request(format!(
                "parameter `path`: `{v}` is not anchored or fixed"
            )));
        }
    };
    let format = match get("format") {
        None => Format::Bvh,
        Some(v) => Format::from_ext(&v.to_ascii_lowercase()).ok_or_else(|| {
            let names: Vec<&str> = Format::ALL.iter().map(|f| f.ext()).collect();
            ApiError::new(
                axum::http::StatusCode::BAD_REQUEST,
                "unsupported_format",
                format!(
                    "parameter `format`: cannot write `{v}`; the formats are {}",
                    names.join(", ")
                ),
            )
        })?,
    };
    let from_s = number("from", "a number of seconds")?.unwrap_or(0.0);
    if !(0.0..=MAX_FROM_S).contains(&from_s) {
        return Err(out_of("from", from_s, &format!("0 to {MAX_FROM_S}")));
    }
    let options = DanceOptions {
        dancers,
        seed,
        temperature: temperature as f32,
        seconds: Some(seconds.unwrap_or(limits.max_seconds)),
        smooth,
        beat_sync,
        music_guidance: guidance as f32,
        path,
        ..defaults
    };
    options
        .validate()
        .map_err(|e| ApiError::bad_request(e.to_string()))?;
    Ok(JobSpec {
        options,
        format,
        seconds_asked: seconds.is_some(),
        from_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pairs(list: &[(&str, &str)]) -> Vec<(String, String)> {
        list.iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect()
    }

    #[test]
    fn parameters_are_checked_by_name_against_the_limits() {
        let limits = Limits {
            max_dancers: 8,
            max_seconds: 60.0,
            ..Limits::default()
        };
        let spec = parse(
            &pairs(&[("dancers", "3"), ("format", "GLB"), ("seed", "9")]),
            &limits,
            3.0,
        )
        .unwrap();
        assert_eq!(spec.options.dancers, 3);
        assert_eq!(spec.options.seed, 9);
        assert_eq!(spec.format, Format::Glb);
        assert_eq!(spec.options.music_guidance, 3.0);
        assert_eq!(spec.options.seconds, Some(60.0));
        assert!(!spec.seconds_asked);

        let message =
            |list: &[(&str, &str)]| parse(&pairs(list), &limits, 1.0).unwrap_err().message;
        assert!(message(&[("dancers", "9")]).contains("`dancers`"));
        assert!(message(&[("dancers", "-1")]).contains("from 1 to 8"));
        assert!(message(&[("seconds", "61")]).contains("at most 60"));
        assert!(message(&[("seconds", "NaN")]).contains("`seconds`"));
        assert!(message(&[("temperature", "0")]).contains("`temperature`"));
        assert!(message(&[("music_guidance", "11")]).contains("`music_guidance`"));
        assert!(message(&[("format", "mp4")]).contains("bvh, npz, json, glb, vrma, vmd"));
        assert!(message(&[("colour", "red")]).contains("unknown parameter `colour`"));
        assert!(message(&[("seed", "1"), ("seed", "2")]).contains("twice"));
        assert!(message(&[("beat_sync", "yes")]).contains("true or false"));
        assert!(message(&[("from", "-1")]).contains("`from`"));
        let late = parse(&pairs(&[("from", "12.5"), ("seconds", "10")]), &limits, 1.0).unwrap();
        assert_eq!(late.analysed_seconds(), Some(22.5));
        let err = parse(&pairs(&[("format", "mp4")]), &limits, 1.0).unwrap_err();
        assert_eq!(err.code, "unsupported_format");
    }
}
