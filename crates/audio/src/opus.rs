//! Opus decoding for symphonia: what most downloaded and streamed music is (`.opus`, Opus in
//! `.ogg`, `.webm` audio). symphonia 0.6 demuxes Opus in Ogg and Matroska but ships no decoder,
//! so this adapts the pure-Rust `opus-rs` crate (a port of libopus 1.6, as fast as it, no C
//! library to install) to symphonia's decoder interface.
//!
//! Output is always 48 kHz (Opus's own rate). The identification header (`OpusHead`, the
//! codec's extra data in both containers) gives the channel layout, the pre-skip (encoder delay,
//! dropped from the start as every player does) and the output gain.

use std::sync::OnceLock;

use opus_rs::OpusDecoder;
use opus_rs::multistream::{ChannelMappingTable, MultistreamDecoder};
use symphonia::core::audio::{
    AsGenericAudioBufferRef, AudioBuffer, AudioMut, AudioSpec, Channels, GenericAudioBufferRef,
};
use symphonia::core::codecs::CodecInfo;
use symphonia::core::codecs::audio::well_known::CODEC_ID_OPUS;
use symphonia::core::codecs::audio::{
    AudioCodecParameters, AudioDecoder, AudioDecoderOptions, FinalizeResult,
};
use symphonia::core::codecs::registry::{
    CodecRegistry, RegisterableAudioDecoder, SupportedAudioCodec,
};
use symphonia::core::errors::{Error, Result, decode_error, unsupported_error};
use symphonia::core::packet::PacketRef;

/// Opus always decodes at 48 kHz.
const RATE: u32 = 48_000;
/// The longest Opus packet: 120 ms at 48 kHz, per channel.
const MAX_FRAMES: usize = 5760;

/// symphonia's codecs plus Opus.
pub(crate) fn codecs() -> &'static CodecRegistry {
    static REGISTRY: OnceLock<CodecRegistry> = OnceLock::new();
    REGISTRY.get_or_init(|| {
        let mut r = CodecRegistry::new();
        symphonia::default::register_enabled_codecs(&mut r);
        r.register_audio_decoder::<OpusAdapter>();
        r
    })
}

/// What `OpusHead` (RFC 7845, section 5.1) says.
#[derive(Debug, Clone, PartialEq)]
struct Head {
    channels: usize,
    pre_skip: usize,
    /// Linear output gain (the header's Q7.8 dB).
    gain: f32,
    /// Mapping family 0: one stream, mono or stereo. Otherwise streams, coupled streams and the
    /// channel mapping.
    multistream: Option<(u8, u8, Vec<u8>)>,
}

fn parse_head(b: &[u8]) -> Option<Head> {
    if b.len() < 19 || &b[..8] != b"OpusHead" {
        return None;
    }
    let channels = usize::from(b[9]);
    let pre_skip = usize::from(u16::from_le_bytes([b[10], b[11]]));
    let gain_q8 = i16::from_le_bytes([b[16], b[17]]);
    let gain = 10f32.powf(f32::from(gain_q8) / (20.0 * 256.0));
    let multistream = match b[18] {
        0 => None,
        _ => {
            let streams = *b.get(19)?;
            let coupled = *b.get(20)?;
            let mapping = b.get(21..21 + channels)?.to_vec();
            Some((streams, coupled, mapping))
        }
    };
    (channels > 0).then_some(Head {
        channels,
        pre_skip,
        gain,
        multistream,
    })
}

enum Inner {
    Single(Box<OpusDecoder>),
    Multi(Box<MultistreamDecoder>),
}

/// An Opus stream's decoder behind symphonia's `AudioDecoder`.
pub(crate) struct OpusAdapter {
    params: AudioCodecParameters,
    inner: Inner,
    head: Head,
    /// Pre-skip frames still to drop.
    skip: usize,
    pcm: Vec<f32>,
    buf: AudioBuffer<f32>,
}

impl OpusAdapter {
    fn try_new(params: &AudioCodecParameters) -> Result<Self> {
        if params.codec != CODEC_ID_OPUS {
            return unsupported_error("opus: not an Opus stream");
        }
        let head = match params.extra_data.as_deref().and_then(parse_head) {
            Some(h) => h,
            // Without a header (rare in Matroska), assume one plain stream.
            None => Head {
                channels: params.channels.as_ref().map_or(2, Channels::count),
                pre_skip: 0,
                gain: 1.0,
                multistream: None,
            },
        };
        let failed = |_| Error::Unsupported("opus: the stream's channel layout");
        let inner = match &head.multistream {
            None if head.channels <= 2 => Inner::Single(Box::new(
                OpusDecoder::new(RATE as i32, head.channels).map_err(failed)?,
            )),
            None => return unsupported_error("opus: more than 2 channels in one stream"),
            Some((streams, coupled, mapping)) => {
                let table = ChannelMappingTable {
                    channels: u8::try_from(head.channels)
                        .map_err(|_| Error::Unsupported("opus: channel count"))?,
                    stream_count: *streams,
                    coupled_count: *coupled,
                    mapping: mapping.clone(),
                };
                Inner::Multi(Box::new(
                    MultistreamDecoder::new(RATE as i32, table).map_err(failed)?,
                ))
            }
        };
        let channels =
            u16::try_from(head.channels).map_err(|_| Error::Unsupported("opus: channel count"))?;
        let buf = AudioBuffer::new(
            AudioSpec::new(RATE, Channels::Discrete(channels)),
            MAX_FRAMES,
        );
        Ok(Self {
            params: params.clone(),
            inner,
            skip: head.pre_skip,
            pcm: vec![0.0; MAX_FRAMES * head.channels],
            head,
            buf,
        })
    }
}

fn info() -> CodecInfo {
    CodecInfo {
        short_name: "opus",
        long_name: "Opus (pure Rust decoder)",
        profiles: &[],
    }
}

impl AudioDecoder for OpusAdapter {
    fn reset(&mut self) {
        // A seek: fresh decoder state, as libopus's OPUS_RESET_STATE gives.
        if let Ok(fresh) = OpusAdapter::try_new(&self.params) {
            self.inner = fresh.inner;
        }
    }

    fn codec_info(&self) -> &CodecInfo {
        static INFO: OnceLock<CodecInfo> = OnceLock::new();
        INFO.get_or_init(info)
    }

    fn codec_params(&self) -> &AudioCodecParameters {
        &self.params
    }

    fn decode_ref(&mut self, packet: &PacketRef<'_>) -> Result<GenericAudioBufferRef<'_>> {
        self.buf.clear();
        let frames = match &mut self.inner {
            Inner::Single(d) => d.decode(packet.data, MAX_FRAMES, &mut self.pcm),
            Inner::Multi(d) => d.decode(packet.data, MAX_FRAMES, &mut self.pcm),
        };
        let Ok(frames) = frames else {
            return decode_error("opus: invalid packet");
        };
        let frames = frames.min(MAX_FRAMES);
        let dropped = self.skip.min(frames);
        self.skip -= dropped;
        let kept = frames - dropped;
        self.buf.render_uninit(Some(kept));
        let n = self.head.channels;
        for c in 0..n {
            if let Some(plane) = self.buf.plane_mut(c) {
                for (i, s) in plane.iter_mut().enumerate() {
                    *s = self.pcm[(dropped + i) * n + c] * self.head.gain;
                }
            }
        }
        Ok(self.buf.as_generic_audio_buffer_ref())
    }

    fn finalize(&mut self) -> FinalizeResult {
        FinalizeResult::default()
    }

    fn last_decoded(&self) -> GenericAudioBufferRef<'_> {
        self.buf.as_generic_audio_buffer_ref()
    }
}

impl RegisterableAudioDecoder for OpusAdapter {
    fn try_registry_new(
        params: &AudioCodecParameters,
        _opts: &AudioDecoderOptions,
    ) -> Result<Box<dyn AudioDecoder>> {
        Ok(Box::new(OpusAdapter::try_new(params)?))
    }

    fn supported_codecs() -> &'static [SupportedAudioCodec] {
        static CODECS: OnceLock<[SupportedAudioCodec; 1]> = OnceLock::new();
        CODECS.get_or_init(|| {
            [SupportedAudioCodec {
                id: CODEC_ID_OPUS,
                info: info(),
            }]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opus_heads_are_read_and_bad_ones_refused() {
        let mut h = b"OpusHead\x01\x02\x38\x01\x80\xbb\x00\x00\x00\x00\x00".to_vec();
        let head = parse_head(&h).unwrap();
        assert_eq!((head.channels, head.pre_skip), (2, 312));
        assert!((head.gain - 1.0).abs() < 1e-6 && head.multistream.is_none());
        // +6.02 dB of output gain (Q7.8) doubles the amplitude.
        h[16..18].copy_from_slice(&1541i16.to_le_bytes());
        assert!((parse_head(&h).unwrap().gain - 2.0).abs() < 1e-3);
        h[18] = 1;
        assert!(parse_head(&h).is_none(), "family 1 without its table");
        h.extend_from_slice(&[1, 1, 0, 1]);
        assert_eq!(
            parse_head(&h).unwrap().multistream,
            Some((1, 1, vec![0, 1]))
        );
        assert!(parse_head(b"OpusHead").is_none());
        assert!(parse_head(b"NotOpus\x00\x01\x02\x38\x01\x80\xbb\x00\x00\x00\x00\x00").is_none());
    }
}
