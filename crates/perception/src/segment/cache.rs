//! A segmenter that remembers its answers on disk, for sweeps over grounding parameters: the
//! same cases grounded again with another `scene:` or `correspondence:` setting ask the same
//! images the same questions, and a learned segmenter spends most of a grounding answering
//! them. `gaze2act ground --batch … --segment-cache DIR`.
//!
//! An answer is keyed by the segmenter's own configuration, the question (automatic mode or a
//! point) and the image's pixels, so a changed model file or a re-rendered case is a miss, never
//! a stale hit. Files are run lengths (`RleMask`); an unreadable one is recomputed and rewritten.
//! Mask prompts (tracking) are not cached: each frame asks once.

use std::hash::{Hash, Hasher};
use std::path::PathBuf;

use gaze2act_messages::{PixelPoint, RleMask};
use image::RgbImage;

use super::{AutomaticMasks, Segmenter};
use crate::{Mask, PerceptionError};

/// `inner`, with its automatic and point-prompt answers kept under `dir`.
pub struct CachedSegmenter {
    inner: Box<dyn Segmenter>,
    dir: PathBuf,
    /// What makes two segmenters answer alike: their serialised configuration.
    identity: String,
}

impl CachedSegmenter {
    /// `identity` must change whenever `inner` would answer differently (its configuration,
    /// serialised, with the model's path).
    pub fn new(
        inner: Box<dyn Segmenter>,
        dir: impl Into<PathBuf>,
        identity: String,
    ) -> Result<Self, PerceptionError> {
        let dir = dir.into();
        std::fs::create_dir_all(&dir).map_err(|e| {
            PerceptionError::Config(format!(
                "segment cache {}: cannot create it ({e}); pass a writable folder",
                dir.display()
            ))
        })?;
        Ok(Self {
            inner,
            dir,
            identity,
        })
    }

    fn path(&self, question: &str, image: &RgbImage) -> PathBuf {
        // SipHash of a fixed key: stable for one build, which is all a sweep needs.
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.identity.hash(&mut h);
        question.hash(&mut h);
        image.dimensions().hash(&mut h);
        image.as_raw().hash(&mut h);
        self.dir.join(format!("{:016x}.masks", h.finish()))
    }

    fn remembered(
        &self,
        question: &str,
        image: &RgbImage,
        answer: impl FnOnce() -> Result<Vec<Vec<Mask>>, PerceptionError>,
    ) -> Result<Vec<Vec<Mask>>, PerceptionError> {
        let path = self.path(question, image);
        if let Some(lists) = std::fs::read(&path).ok().and_then(|b| decode(&b)) {
            return Ok(lists);
        }
        let lists = answer()?;
        // Written aside and renamed: a run beside this one never reads half a file.
        let partial = path.with_extension(format!("part{}", std::process::id()));
        if let Err(e) = std::fs::write(&partial, encode(&lists)?)
            .and_then(|()| std::fs::rename(&partial, &path))
        {
            tracing::warn!("segment cache: cannot write {}: {e}", path.display());
        }
        Ok(lists)
    }
}

/// `[lists][masks per list]` then per mask width, height, run count and runs, all u32 LE.
fn encode(lists: &[Vec<Mask>]) -> Result<Vec<u8>, PerceptionError> {
    let mut out = Vec::new();
    let mut put = |v: u32| out.extend_from_slice(&v.to_le_bytes());
    put(lists.len() as u32);
    for list in lists {
        put(list.len() as u32);
        for mask in list {
            let rle = mask.to_rle()?;
            put(rle.width());
            put(rle.height());
            put(rle.counts().len() as u32);
            rle.counts().iter().for_each(|&c| put(c));
        }
    }
    Ok(out)
}

/// `None` for anything truncated or inconsistent (the answer is then recomputed).
fn decode(bytes: &[u8]) -> Option<Vec<Vec<Mask>>> {
    let mut words = bytes
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]));
    let mut lists = Vec::new();
    for _ in 0..words.next()? {
        let mut list = Vec::new();
        for _ in 0..words.next()? {
            let (w, h, n) = (words.next()?, words.next()?, words.next()?);
            let counts: Vec<u32> = (0..n).map(|_| words.next()).collect::<Option<_>>()?;
            list.push(Mask::from_rle(&RleMask::from_counts(w, h, counts).ok()?));
        }
        lists.push(list);
    }
    (words.next().is_none() && bytes.len().is_multiple_of(4)).then_some(lists)
}

impl Segmenter for CachedSegmenter {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn candidates(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        Ok(self.automatic(image)?.candidates)
    }

    fn objects(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        Ok(self.automatic(image)?.objects)
    }

    fn automatic(&self, image: &RgbImage) -> Result<AutomaticMasks, PerceptionError> {
        let mut lists = self.remembered("automatic", image, || {
            let a = self.inner.automatic(image)?;
            Ok(vec![a.candidates, a.objects])
        })?;
        let objects = lists.pop().unwrap_or_default();
        let candidates = lists.pop().unwrap_or_default();
        Ok(AutomaticMasks {
            candidates,
            objects,
        })
    }

    fn at_point(&self, image: &RgbImage, point: PixelPoint) -> Result<Vec<Mask>, PerceptionError> {
        let question = format!("point {:08x} {:08x}", point.u.to_bits(), point.v.to_bits());
        let mut lists = self.remembered(&question, image, || {
            Ok(vec![self.inner.at_point(image, point)?])
        })?;
        Ok(lists.pop().unwrap_or_default())
    }

    fn at_mask(&self, image: &RgbImage, prior: &Mask) -> Result<Option<Mask>, PerceptionError> {
        self.inner.at_mask(image, prior)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Answers fixed masks and counts the questions it was asked.
    struct Counting(Arc<AtomicUsize>);

    impl Segmenter for Counting {
        fn name(&self) -> &str {
            "counting"
        }

        fn candidates(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
            self.0.fetch_add(1, Ordering::SeqCst);
            let (w, h) = image.dimensions();
            Ok(vec![
                Mask::from_fn(w, h, |x, y| x < 3 && y < 2),
                Mask::new(w, h),
            ])
        }

        fn at_point(
            &self,
            image: &RgbImage,
            point: PixelPoint,
        ) -> Result<Vec<Mask>, PerceptionError> {
            self.0.fetch_add(1, Ordering::SeqCst);
            let (w, h) = image.dimensions();
            Ok(vec![Mask::from_fn(w, h, |x, _| x as f32 <= point.u)])
        }
    }

    #[test]
    fn a_second_asking_is_answered_from_disk_and_alike() {
        let dir = tempfile::tempdir().unwrap();
        let asked = Arc::new(AtomicUsize::new(0));
        let counting = || Box::new(Counting(asked.clone()));
        let image = RgbImage::from_pixel(8, 6, image::Rgb([10, 20, 30]));
        let at = PixelPoint { u: 4.0, v: 1.0 };
        let first = CachedSegmenter::new(counting(), dir.path(), "a".into()).unwrap();
        let auto = first.automatic(&image).unwrap();
        let click = first.at_point(&image, at).unwrap();
        // The default `automatic` asks for candidates and objects: two questions.
        assert_eq!(asked.swap(0, Ordering::SeqCst), 3);
        // A fresh process: nothing asked of the inner segmenter, the same masks back.
        let again = CachedSegmenter::new(counting(), dir.path(), "a".into()).unwrap();
        assert_eq!(again.candidates(&image).unwrap(), auto.candidates);
        assert_eq!(again.objects(&image).unwrap(), auto.objects);
        assert_eq!(again.at_point(&image, at).unwrap(), click);
        assert_eq!(asked.load(Ordering::SeqCst), 0);
        // Another image, point or identity is another question.
        let other = RgbImage::from_pixel(8, 6, image::Rgb([10, 20, 31]));
        again.automatic(&other).unwrap();
        again
            .at_point(&image, PixelPoint { u: 2.0, v: 1.0 })
            .unwrap();
        assert_eq!(asked.swap(0, Ordering::SeqCst), 3);
        let renamed = CachedSegmenter::new(counting(), dir.path(), "b".into()).unwrap();
        renamed.automatic(&image).unwrap();
        assert_eq!(asked.load(Ordering::SeqCst), 2);
    }

    #[test]
    fn a_truncated_answer_is_recomputed() {
        let dir = tempfile::tempdir().unwrap();
        let image = RgbImage::from_pixel(8, 6, image::Rgb([1, 2, 3]));
        let inner = Box::new(Counting(Arc::new(AtomicUsize::new(0))));
        let s = CachedSegmenter::new(inner, dir.path(), "a".into()).unwrap();
        let masks = s.candidates(&image).unwrap();
        for entry in std::fs::read_dir(dir.path()).unwrap() {
            let path = entry.unwrap().path();
            let bytes = std::fs::read(&path).unwrap();
            std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        }
        assert_eq!(s.candidates(&image).unwrap(), masks);
        let bytes = encode(std::slice::from_ref(&masks)).unwrap();
        assert_eq!(decode(&bytes).unwrap(), vec![masks]);
        assert!(decode(&bytes[..bytes.len() - 4]).is_none());
    }
}
