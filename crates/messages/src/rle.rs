//! Run-length encoded binary masks.

use crate::PixelBox;

/// A binary mask of `width × height` pixels as run lengths over the row-major pixel order,
/// alternating background and foreground and starting with background (so a mask whose first
/// pixel is set starts with a 0-length run). The runs always cover the image exactly.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RleMask {
    width: u32,
    height: u32,
    counts: Vec<u32>,
}

/// Why a list of runs is not a mask of the stated size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RleError {
    #[error("mask size {width}×{height} is empty")]
    EmptySize { width: u32, height: u32 },
    #[error("runs cover {covered} pixels but the mask has {width}×{height} = {expected}")]
    WrongCoverage {
        width: u32,
        height: u32,
        expected: u64,
        covered: u64,
    },
}

impl RleMask {
    /// Checks that `counts` covers `width × height` exactly.
    pub fn from_counts(width: u32, height: u32, counts: Vec<u32>) -> Result<Self, RleError> {
        if width == 0 || height == 0 {
            return Err(RleError::EmptySize { width, height });
        }
        let expected = u64::from(width) * u64::from(height);
        let covered: u64 = counts.iter().map(|&c| u64::from(c)).sum();
        if covered != expected {
            return Err(RleError::WrongCoverage {
                width,
                height,
                expected,
                covered,
            });
        }
        Ok(Self {
            width,
            height,
            counts,
        })
    }

    /// Encodes a row-major bitmap where any non-zero byte is foreground.
    pub fn from_bitmap(width: u32, height: u32, pixels: &[u8]) -> Result<Self, RleError> {
        let mut counts = Vec::new();
        let mut current = false;
        let mut run = 0u32;
        for &p in pixels {
            let on = p != 0;
            if on != current {
                counts.push(run);
                run = 0;
                current = on;
            }
            run += 1;
        }
        counts.push(run);
        Self::from_counts(width, height, counts)
    }

    /// An all-background mask.
    pub fn empty(width: u32, height: u32) -> Result<Self, RleError> {
        Self::from_counts(width, height, vec![width.saturating_mul(height)])
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn counts(&self) -> &[u32] {
        &self.counts
    }

    /// Row-major bitmap, 255 inside the mask and 0 outside (the CLI's mask PNG convention).
    pub fn to_bitmap(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.width as usize * self.height as usize);
        for (i, &c) in self.counts.iter().enumerate() {
            let value = if i % 2 == 1 { 255 } else { 0 };
            out.extend(std::iter::repeat_n(value, c as usize));
        }
        out
    }

    /// Foreground runs as `(start, length)` over the row-major pixel index.
    fn foreground_runs(&self) -> impl Iterator<Item = (u64, u64)> + '_ {
        let mut pos = 0u64;
        self.counts.iter().enumerate().filter_map(move |(i, &c)| {
            let start = pos;
            pos += u64::from(c);
            (i % 2 == 1 && c > 0).then_some((start, u64::from(c)))
        })
    }

    /// Number of foreground pixels.
    pub fn area(&self) -> u64 {
        self.foreground_runs().map(|(_, len)| len).sum()
    }

    /// The mean of the foreground pixels' centres `(x + 0.5, y + 0.5)`, `None` when empty.
    /// Summed run by run (each split at row ends), without expanding the mask.
    pub fn centroid(&self) -> Option<(f32, f32)> {
        let w = u64::from(self.width);
        let (mut n, mut sx, mut sy) = (0u64, 0f64, 0f64);
        for (start, len) in self.foreground_runs() {
            let mut at = start;
            let end = start + len;
            while at < end {
                let (row, col) = (at / w, at % w);
                let take = (w - col).min(end - at);
                // Columns col..col+take of one row: their centres sum to take·(col + take/2).
                sx += take as f64 * (col as f64 + take as f64 / 2.0);
                sy += take as f64 * (row as f64 + 0.5);
                n += take;
                at += take;
            }
        }
        (n > 0).then(|| ((sx / n as f64) as f32, (sy / n as f64) as f32))
    }

    /// Whether pixel `(x, y)` is foreground; outside the image is background.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        if x >= self.width || y >= self.height {
            return false;
        }
        let idx = u64::from(y) * u64::from(self.width) + u64::from(x);
        self.foreground_runs()
            .any(|(s, len)| idx >= s && idx < s + len)
    }

    /// The tight bounding box of the foreground, `None` when the mask is empty.
    pub fn bbox(&self) -> Option<PixelBox> {
        let w = u64::from(self.width);
        let mut b: Option<PixelBox> = None;
        for (start, len) in self.foreground_runs() {
            let end = start + len - 1;
            let (y0, y1) = ((start / w) as u32, (end / w) as u32);
            // A run that wraps a row spans every column in between.
            let (x0, x1) = if y0 == y1 {
                ((start % w) as u32, (end % w) as u32)
            } else {
                (0, self.width - 1)
            };
            b = Some(match b {
                None => PixelBox {
                    x0,
                    y0,
                    x1: x1 + 1,
                    y1: y1 + 1,
                },
                Some(p) => PixelBox {
                    x0: p.x0.min(x0),
                    y0: p.y0.min(y0),
                    x1: p.x1.max(x1 + 1),
                    y1: p.y1.max(y1 + 1),
                },
            });
        }
        b
    }
}
