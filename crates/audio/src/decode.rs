//! Decoding any audio file (wav, mp3, flac, ogg/vorbis, m4a/AAC-LC, aiff, caf, and the audio
//! track of mp4/mkv/webm video) to mono `f32` at its native sample rate, with symphonia 0.6.
//!
//! [`AudioStream`] decodes packet by packet so a 2-hour file never has to sit in memory;
//! [`load`] collects the whole stream for callers that want an [`Audio`] buffer.
//!
//! Downmix: the arithmetic mean of all channels, as `librosa.to_mono` (so `librosa.load(path,
//! sr=None, mono=True)` is the equivalent call). The container is chosen from the file's content;
//! the extension is only a hint, so a misnamed file still decodes and a non-audio file gets
//! [`AudioError::UnknownFormat`].

use std::fs::File;
use std::path::{Path, PathBuf};

use symphonia::core::codecs::audio::{AudioDecoder, AudioDecoderOptions};
use symphonia::core::errors::Error as SymError;
use symphonia::core::formats::probe::Hint;
use symphonia::core::formats::{FormatOptions, FormatReader, TrackType};
use symphonia::core::io::{MediaSource, MediaSourceStream, ReadOnlySource};
use symphonia::core::meta::MetadataOptions;

use crate::AudioError;

/// Mono audio samples at a sample rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Audio {
    /// Mono samples, nominally in [-1, 1].
    pub samples: Vec<f32>,
    /// Samples per second (Hz).
    pub sample_rate: u32,
}

impl Audio {
    /// Duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 / f64::from(self.sample_rate.max(1))
    }
}

/// What a file contains, as far as the container and codec headers say.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamInfo {
    /// Container short name (e.g. `ogg`, `wave`, `isomp4`).
    pub container: String,
    /// Codec short name (e.g. `vorbis`, `mp3`, `aac`).
    pub codec: String,
    /// Native sample rate (Hz).
    pub sample_rate: u32,
    /// Channels in the file (before the mono downmix).
    pub channels: usize,
    /// Duration announced by the container in seconds, when it announces one.
    pub duration_s: Option<f64>,
}

/// A packet-by-packet decoder that yields mono samples.
pub struct AudioStream {
    path: PathBuf,
    format: Box<dyn FormatReader>,
    decoder: Box<dyn AudioDecoder>,
    track_id: u32,
    info: StreamInfo,
    interleaved: Vec<f32>,
    decoded_frames: u64,
    skipped_packets: usize,
    truncated: bool,
    done: bool,
}

/// Consecutive undecodable packets tolerated before the stream is declared corrupt: decoders
/// skip a damaged packet or two (as every player does), but garbage must not loop forever.
const MAX_CONSECUTIVE_BAD_PACKETS: usize = 64;

impl AudioStream {
    /// Opens `path` and finds its first audio track.
    pub fn open(path: &Path) -> Result<Self, AudioError> {
        let io = |source| AudioError::Io {
            path: path.to_path_buf(),
            source,
        };
        // Asked before opening: opening a FIFO would wait for a writer forever.
        let meta = std::fs::metadata(path).map_err(io)?;
        if !meta.is_file() {
            let what = if meta.is_dir() {
                "a folder"
            } else {
                "a device, pipe or socket"
            };
            return Err(AudioError::NotAFile {
                path: path.to_path_buf(),
                what,
            });
        }
        if meta.len() == 0 {
            return Err(AudioError::Empty {
                path: path.to_path_buf(),
            });
        }
        let mut file = File::open(path).map_err(io)?;
        if let Some(channels) = wav_channel_count(&mut file).map_err(io)? {
            // symphonia's WAV reader multiplies this u16 unchecked.
            choreo_limits::at_most(
                "the WAV header's channel count",
                usize::from(channels),
                choreo_limits::MAX_CHANNELS,
            )
            .map_err(|source| AudioError::Limit {
                path: path.to_path_buf(),
                source: Box::new(source),
            })?;
        }
        let mut hint = Hint::new();
        if let Some(ext) = path.extension().and_then(|e| e.to_str()) {
            hint.with_extension(ext);
        }
        let probe = |source: Box<dyn MediaSource>| {
            symphonia::default::get_probe().probe(
                &hint,
                MediaSourceStream::new(source, Default::default()),
                FormatOptions::default(),
                MetadataOptions::default(),
            )
        };
        let format = match probe(Box::new(file)) {
            // A cut AIFF: its reader skips the sound chunk's declared length to look for
            // chunks after it and finds the end of the file. Read without seeking, it stops at
            // the sound chunk and decodes what is there, like a cut WAV or FLAC.
            Err(SymError::IoError(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                let file = File::open(path).map_err(io)?;
                probe(Box::new(ReadOnlySource::new(file)))
            }
            other => other,
        }
        .map_err(|e| AudioError::UnknownFormat {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let container = format.format_info().short_name.to_string();
        let no_track = |reason: &str| AudioError::NoAudioTrack {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        };
        let track = format
            .default_track(TrackType::Audio)
            .ok_or_else(|| no_track("the container lists no audio track"))?;
        let track_id = track.id;
        let params = track
            .codec_params
            .as_ref()
            .and_then(|p| p.audio())
            .ok_or_else(|| no_track("the audio track has no codec parameters"))?
            .clone();
        let duration_s = match (track.time_base, track.duration) {
            (Some(tb), Some(d)) => tb.calc_duration(d).map(|t| t.as_secs_f64()),
            _ => None,
        };
        let decoder = crate::opus::codecs()
            .make_audio_decoder(&params, &AudioDecoderOptions::default())
            .map_err(|e| no_track(&format!("unsupported codec: {e}")))?;
        let codec = decoder.codec_info().short_name.to_string();
        let sample_rate = params
            .sample_rate
            .ok_or_else(|| no_track("the audio track does not state its sample rate"))?;
        if sample_rate == 0 {
            return Err(no_track("the audio track states a sample rate of 0 Hz"));
        }
        let channels = params.channels.as_ref().map_or(0, |c| c.count());
        // Memory after resampling to 44.1 kHz scales with 44 100 / rate: a header's rate and
        // channel count are checked before a single sample is decoded.
        let limit = |source| AudioError::Limit {
            path: path.to_path_buf(),
            source: Box::new(source),
        };
        choreo_limits::within(
            "the audio track's sample rate (Hz)",
            sample_rate,
            &choreo_limits::SAMPLE_RATE_HZ,
        )
        .map_err(limit)?;
        choreo_limits::at_most(
            "the audio track's channel count",
            channels,
            choreo_limits::MAX_CHANNELS,
        )
        .map_err(limit)?;
        Ok(Self {
            path: path.to_path_buf(),
            format,
            decoder,
            track_id,
            info: StreamInfo {
                container,
                codec,
                sample_rate,
                channels,
                duration_s,
            },
            interleaved: Vec::new(),
            decoded_frames: 0,
            skipped_packets: 0,
            truncated: false,
            done: false,
        })
    }

    /// Container and codec facts.
    pub fn info(&self) -> &StreamInfo {
        &self.info
    }

    /// The file this stream reads.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// True when the stream ended in the middle of a packet (a truncated download, say); the
    /// samples before the cut were still delivered.
    pub fn truncated(&self) -> bool {
        self.truncated
    }

    /// Packets that failed to decode and were skipped.
    pub fn skipped_packets(&self) -> usize {
        self.skipped_packets
    }

    /// Mono frames delivered so far.
    pub fn decoded_frames(&self) -> u64 {
        self.decoded_frames
    }

    fn corrupt(&self, reason: String) -> AudioError {
        AudioError::Corrupt {
            path: self.path.clone(),
            reason,
        }
    }

    /// Appends the next packet's mono samples to `out`. Returns `Ok(false)` at the end of the
    /// stream (after which `out` is left untouched).
    pub fn next_chunk(&mut self, out: &mut Vec<f32>) -> Result<bool, AudioError> {
        let mut bad_in_a_row = 0usize;
        while !self.done {
            let packet = match self.format.next_packet() {
                Ok(Some(p)) => p,
                Ok(None) => {
                    self.done = true;
                    break;
                }
                Err(SymError::IoError(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                    // A cut-off file: keep what decoded, remember that it was cut.
                    self.truncated = true;
                    self.done = true;
                    break;
                }
                Err(SymError::ResetRequired) => {
                    // Chained OGG streams: symphonia would need a new decoder; the first
                    // logical stream is the song, so stop here.
                    self.done = true;
                    break;
                }
                Err(SymError::DecodeError(_)) if self.decoded_frames > 0 => {
                    // Demuxer lost sync after good audio: a damaged or cut tail.
                    self.truncated = true;
                    self.done = true;
                    break;
                }
                Err(e) => return Err(self.corrupt(e.to_string())),
            };
            if packet.track_id != self.track_id {
                continue;
            }
            match self.decoder.decode(&packet) {
                Ok(buf) => {
                    let spec = buf.spec();
                    let channels = spec.channels().count().max(1);
                    if spec.rate() != self.info.sample_rate {
                        let (a, b) = (spec.rate(), self.info.sample_rate);
                        return Err(self.corrupt(format!(
                            "sample rate changes mid-stream ({b} Hz -> {a} Hz)"
                        )));
                    }
                    if self.info.channels == 0 {
                        self.info.channels = channels;
                    }
                    buf.copy_to_vec_interleaved(&mut self.interleaved);
                    let frames = self.interleaved.len() / channels;
                    out.reserve(frames);
                    if channels == 1 {
                        out.extend_from_slice(&self.interleaved[..frames]);
                    } else {
                        let scale = 1.0 / channels as f32;
                        out.extend(
                            self.interleaved
                                .chunks_exact(channels)
                                .map(|f| f.iter().sum::<f32>() * scale),
                        );
                    }
                    self.decoded_frames += frames as u64;
                    return Ok(true);
                }
                Err(SymError::DecodeError(_)) | Err(SymError::IoError(_)) => {
                    self.skipped_packets += 1;
                    bad_in_a_row += 1;
                    if bad_in_a_row > MAX_CONSECUTIVE_BAD_PACKETS {
                        return Err(self.corrupt(format!(
                            "{bad_in_a_row} consecutive packets failed to decode"
                        )));
                    }
                }
                Err(e) => return Err(self.corrupt(e.to_string())),
            }
        }
        Ok(false)
    }
}

/// The channel count of a RIFF/WAVE file's `fmt ` chunk (found among the chunks of the first
/// 64 KiB), read before symphonia sees the header; `None` for other files. Leaves the file at
/// its start.
fn wav_channel_count(file: &mut File) -> std::io::Result<Option<u16>> {
    use std::io::{Read, Seek, SeekFrom};
    let mut head = Vec::new();
    file.by_ref().take(64 << 10).read_to_end(&mut head)?;
    file.seek(SeekFrom::Start(0))?;
    if head.len() < 12 || &head[..4] != b"RIFF" || &head[8..12] != b"WAVE" {
        return Ok(None);
    }
    let mut at = 12;
    while let Some(chunk) = head.get(at..at + 8) {
        let size = u32::from_le_bytes([chunk[4], chunk[5], chunk[6], chunk[7]]) as usize;
        if &chunk[..4] == b"fmt " {
            return Ok(head
                .get(at + 10..at + 12)
                .map(|c| u16::from_le_bytes([c[0], c[1]])));
        }
        // Chunks are padded to an even size.
        at = at
            .saturating_add(8)
            .saturating_add(size)
            .saturating_add(size & 1);
    }
    Ok(None)
}

/// Reads the container and codec headers of `path` without decoding the audio.
pub fn probe(path: &Path) -> Result<StreamInfo, AudioError> {
    Ok(AudioStream::open(path)?.info().clone())
}

/// Decodes the whole of `path` to mono at its native sample rate.
///
/// Equivalent: `librosa.load(path, sr=None, mono=True)`. Errors name the file: empty file,
/// unknown format, no audio track, corrupt stream, or a stream without a single sample.
pub fn load(path: &Path) -> Result<Audio, AudioError> {
    let mut stream = AudioStream::open(path)?;
    let mut samples = Vec::new();
    while stream.next_chunk(&mut samples)? {}
    if samples.is_empty() {
        return Err(AudioError::NoSamples {
            path: path.to_path_buf(),
        });
    }
    Ok(Audio {
        samples,
        sample_rate: stream.info().sample_rate,
    })
}
