//! Streaming sample-rate conversion for microphones that cannot deliver 16 kHz themselves
//! (USB microphones often offer 44.1/48 kHz only).
//!
//! Downsampling low-pass filters first (a Blackman-windowed sinc cut at 45 % of the output rate,
//! so 7.2 kHz for 16 kHz): without it, energy above 8 kHz (fans, keyboard clicks, sibilants)
//! would fold into the speech band the acoustic model listens to. Then output samples are
//! linearly interpolated between filtered input samples. Upsampling (an 8 kHz headset)
//! interpolates only: there is nothing above the input's band to remove.

/// Converts a stream of mono samples from one rate to another, chunk by chunk; the result does
/// not depend on how the input is chunked.
#[derive(Debug, Clone)]
pub struct Resampler {
    /// Input samples per output sample.
    step: f64,
    /// Low-pass filter taps (symmetric, sum 1); `[1.0]` when no filter is needed.
    taps: Vec<f32>,
    /// The last `taps.len() - 1` raw inputs, then the ones not yet filtered.
    raw: Vec<f32>,
    /// Filtered samples not yet consumed; `filtered[0]` has index `filtered_base`.
    filtered: Vec<f32>,
    filtered_base: u64,
    /// Position (in filtered samples) of the next output sample.
    pos: f64,
}

impl Resampler {
    /// A converter from `from_hz` to `to_hz` (both > 0).
    pub fn new(from_hz: u32, to_hz: u32) -> Self {
        let (from, to) = (f64::from(from_hz.max(1)), f64::from(to_hz.max(1)));
        let taps = if from > to {
            low_pass(0.45 * to / from, 32 * (from / to).ceil() as usize + 1)
        } else {
            vec![1.0]
        };
        Self {
            step: from / to,
            raw: vec![0.0; taps.len() - 1],
            taps,
            filtered: Vec::new(),
            filtered_base: 0,
            pos: 0.0,
        }
    }

    /// Whether this converter changes anything (rates differ).
    pub fn is_identity(&self) -> bool {
        self.step == 1.0
    }

    /// Converts `input`, appending the output samples that are complete to `out`.
    pub fn process(&mut self, input: &[f32], out: &mut Vec<f32>) {
        if self.is_identity() {
            out.extend_from_slice(input);
            return;
        }
        let n = self.taps.len();
        self.raw.extend_from_slice(input);
        if self.raw.len() >= n {
            for window in self.raw.windows(n) {
                let y: f32 = window.iter().zip(&self.taps).map(|(x, h)| x * h).sum();
                self.filtered.push(y);
            }
            self.raw.drain(..self.raw.len() + 1 - n);
        }
        let available = self.filtered_base + self.filtered.len() as u64;
        while self.pos + 1.0 < available as f64 {
            let whole = self.pos.floor();
            let i = (whole as u64 - self.filtered_base) as usize;
            let frac = (self.pos - whole) as f32;
            out.push(self.filtered[i] * (1.0 - frac) + self.filtered[i + 1] * frac);
            self.pos += self.step;
        }
        let consumed = (self.pos.floor() as u64)
            .saturating_sub(self.filtered_base)
            .min(self.filtered.len() as u64);
        self.filtered.drain(..consumed as usize);
        self.filtered_base += consumed;
    }
}

/// Blackman-windowed sinc low-pass: `cutoff` in cycles per input sample (< 0.5), `len` odd.
fn low_pass(cutoff: f64, len: usize) -> Vec<f32> {
    let m = (len - 1) as f64;
    let taps: Vec<f64> = (0..len)
        .map(|i| {
            let x = i as f64 - m / 2.0;
            let sinc = if x == 0.0 {
                2.0 * cutoff
            } else {
                (2.0 * std::f64::consts::PI * cutoff * x).sin() / (std::f64::consts::PI * x)
            };
            let phase = 2.0 * std::f64::consts::PI * i as f64 / m;
            let window = 0.42 - 0.5 * phase.cos() + 0.08 * (2.0 * phase).cos();
            sinc * window
        })
        .collect();
    let sum: f64 = taps.iter().sum();
    taps.iter().map(|t| (t / sum) as f32).collect()
}

/// Averages interleaved frames of `channels` samples to one mono sample each.
pub fn mix_to_mono(interleaved: &[f32], channels: usize) -> Vec<f32> {
    if channels <= 1 {
        return interleaved.to_vec();
    }
    interleaved
        .chunks_exact(channels)
        .map(|frame| frame.iter().sum::<f32>() / channels as f32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(hz: f64, rate: u32, seconds: f64, amplitude: f32) -> Vec<f32> {
        let n = (f64::from(rate) * seconds) as usize;
        (0..n)
            .map(|i| {
                amplitude
                    * (2.0 * std::f64::consts::PI * hz * i as f64 / f64::from(rate)).sin() as f32
            })
            .collect()
    }

    fn rms(x: &[f32]) -> f32 {
        (x.iter().map(|v| v * v).sum::<f32>() / x.len().max(1) as f32).sqrt()
    }

    fn rising_zero_crossings(x: &[f32]) -> usize {
        x.windows(2).filter(|w| w[0] < 0.0 && w[1] >= 0.0).count()
    }

    #[test]
    fn speech_band_tone_keeps_its_frequency_and_level() {
        let input = tone(1000.0, 48_000, 1.0, 0.5);
        let mut out = Vec::new();
        Resampler::new(48_000, 16_000).process(&input, &mut out);
        assert!((15_990..=16_000).contains(&out.len()), "{}", out.len());
        // Skip the filter's start-up (97 taps at 48 kHz ≈ 1 ms).
        let steady = &out[100..];
        let crossings = rising_zero_crossings(steady);
        assert!((990..=1000).contains(&crossings), "{crossings} cycles");
        let level = rms(steady) * std::f32::consts::SQRT_2;
        assert!((level - 0.5).abs() < 0.01, "amplitude {level}");
    }

    #[test]
    fn tones_above_the_output_band_are_removed_not_folded() {
        // 12 kHz at 48 kHz would alias to 4 kHz at 16 kHz without the low-pass.
        let input = tone(12_000.0, 48_000, 0.5, 0.5);
        let mut out = Vec::new();
        Resampler::new(48_000, 16_000).process(&input, &mut out);
        let ratio = rms(&out[100..]) / rms(&input);
        assert!(ratio < 0.01, "only {:.1} dB down", 20.0 * ratio.log10());
    }

    #[test]
    fn chunking_does_not_change_the_output() {
        let input = tone(440.0, 44_100, 0.3, 0.8);
        let mut whole = Vec::new();
        Resampler::new(44_100, 16_000).process(&input, &mut whole);
        let mut pieces = Vec::new();
        let mut r = Resampler::new(44_100, 16_000);
        for chunk in input.chunks(333) {
            r.process(chunk, &mut pieces);
        }
        assert_eq!(whole.len(), pieces.len());
        assert!(whole.iter().zip(&pieces).all(|(a, b)| (a - b).abs() < 1e-6));
    }

    #[test]
    fn same_rate_passes_through_and_upsampling_doubles() {
        let input = tone(300.0, 16_000, 0.1, 0.3);
        let mut out = Vec::new();
        let mut same = Resampler::new(16_000, 16_000);
        assert!(same.is_identity());
        same.process(&input, &mut out);
        assert_eq!(out, input);
        let mut up = Vec::new();
        Resampler::new(8_000, 16_000).process(&input[..800], &mut up);
        assert!((1597..=1600).contains(&up.len()), "{}", up.len());
        // Every second output sample is an input sample.
        assert!((0..700).all(|i| (up[2 * i] - input[i]).abs() < 1e-6));
    }

    #[test]
    fn stereo_is_averaged() {
        assert_eq!(
            mix_to_mono(&[1.0, 0.0, -0.5, -0.5, 0.25, 0.75], 2),
            vec![0.5, -0.5, 0.5]
        );
        assert_eq!(mix_to_mono(&[0.1, 0.2], 1), vec![0.1, 0.2]);
    }
}
