//! Graph-based segmentation (Felzenszwalb & Huttenlocher 2004) at several thresholds, giving
//! candidates at several granularities the way SAM's automatic mode does.
//!
//! The edge list is sorted once (a counting sort on quantised weights) and reused for every
//! threshold, which keeps three granularities of a 320×240 frame at a few milliseconds each.

use gaze2act_messages::PixelPoint;
use image::RgbImage;
use serde::{Deserialize, Serialize};

use super::Segmenter;
use super::labels::{Component, LabelMap};
use crate::{Mask, PerceptionError};

/// Configuration of [`GraphSegmenter`] (`segmenter: { backend: graph, … }`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraphSegmenterConfig {
    /// Working resolution: the image (or prompt crop) is resized so its longest side is at most
    /// this before segmenting; masks come back at full resolution. Default 320.
    pub max_side: u32,
    /// Gaussian smoothing before building the graph, working pixels. Default 0.8.
    pub sigma: f32,
    /// Felzenszwalb thresholds `k` (larger → bigger segments), one granularity each, in RGB units
    /// at the working resolution. Default `[100, 300]` (a third at 1000 found no more objects on the
    /// grounding suites and cost a third of the segmentation time).
    pub thresholds: Vec<f32>,
    /// Segments smaller than this (working pixels) are merged into a neighbour. Default 20.
    pub min_segment_px: u32,
    /// Candidates smaller than this fraction of the image are dropped. Default 0.002.
    pub min_area_frac: f32,
    /// Candidates larger than this fraction of the image (table, wall, floor) are dropped.
    /// Default 0.25.
    pub max_area_frac: f32,
    /// Candidates overlapping an earlier one by IoU above this are duplicates. Default 0.85.
    pub dedupe_iou: f32,
    /// Point prompts segment a square crop around the point of this fraction of the image's
    /// longest side (at least 64 px). Default 0.35.
    pub prompt_crop_frac: f32,
    /// Point-prompt masks larger than this fraction of the crop are background. Default 0.4.
    pub prompt_max_area_frac: f32,
    /// Segments covering at least this fraction of the segmented region are background (table,
    /// wall, floor). Each connected region of the rest is offered as an object candidate too:
    /// a cup's rim, body and handle differ in colour but together sit on the table. 0 turns
    /// this off. Default 0.1.
    pub background_frac: f32,
    /// A whole object (`Segmenter::objects`) is a region whose boundary lies at least this
    /// fraction on one background segment (the rest on the image border). Default 0.8.
    pub min_enclosure: f32,
    /// Neighbouring segments whose shared boundary has a mean colour step below this (RGB units
    /// per pixel, after smoothing) are one surface: shading bands on a lit table, the sides of
    /// a cup. 0 turns it off. Default 4.
    pub merge_soft_edges: f32,
}

impl Default for GraphSegmenterConfig {
    fn default() -> Self {
        Self {
            max_side: 320,
            sigma: 0.8,
            thresholds: vec![100.0, 300.0],
            min_segment_px: 20,
            min_area_frac: 0.002,
            max_area_frac: 0.25,
            dedupe_iou: 0.85,
            prompt_crop_frac: 0.35,
            prompt_max_area_frac: 0.4,
            background_frac: 0.1,
            min_enclosure: 0.45,
            merge_soft_edges: 4.0,
        }
    }
}

/// Multi-threshold graph-based segmenter.
pub struct GraphSegmenter {
    config: GraphSegmenterConfig,
}

impl GraphSegmenter {
    pub fn new(config: GraphSegmenterConfig) -> Result<Self, PerceptionError> {
        let bad = |reason: String| Err(PerceptionError::Config(format!("segmenter: {reason}")));
        if config.max_side < 16 {
            return bad(format!("max_side = {} must be ≥ 16", config.max_side));
        }
        if config.thresholds.is_empty() || config.thresholds.iter().any(|k| k.is_nan() || *k <= 0.0)
        {
            return bad(format!(
                "thresholds = {:?} must be positive",
                config.thresholds
            ));
        }
        let areas_ok = (0.0..1.0).contains(&config.min_area_frac)
            && config.min_area_frac < config.max_area_frac
            && config.max_area_frac <= 1.0;
        if !areas_ok {
            return bad(format!(
                "need 0 ≤ min_area_frac ({}) < max_area_frac ({}) ≤ 1",
                config.min_area_frac, config.max_area_frac
            ));
        }
        if config.sigma.is_nan()
            || config.sigma < 0.0
            || config.prompt_crop_frac.is_nan()
            || config.prompt_crop_frac <= 0.0
        {
            return bad("sigma and prompt_crop_frac must be ≥ 0 and > 0".into());
        }
        Ok(Self { config })
    }

    pub fn config(&self) -> &GraphSegmenterConfig {
        &self.config
    }

    /// Label maps of a region of `image`, one per threshold, plus the object-blob map (last,
    /// its `background` set) when `background_frac` > 0.
    pub fn label_maps(
        &self,
        image: &RgbImage,
        offset: (u32, u32),
        region: (u32, u32),
    ) -> Result<Vec<LabelMap>, PerceptionError> {
        self.label_maps_with(image, offset, region, true)
    }

    fn label_maps_with(
        &self,
        image: &RgbImage,
        offset: (u32, u32),
        region: (u32, u32),
        blobs: bool,
    ) -> Result<Vec<LabelMap>, PerceptionError> {
        let (rw, rh) = region;
        if rw == 0 || rh == 0 {
            return Err(PerceptionError::EmptyImage {
                what: "segmenter input",
                width: rw,
                height: rh,
            });
        }
        let crop = image::imageops::crop_imm(image, offset.0, offset.1, rw, rh).to_image();
        let scale = (self.config.max_side as f32 / rw.max(rh) as f32).min(1.0);
        let (w, h) = (
            ((rw as f32 * scale).round() as u32).max(1),
            ((rh as f32 * scale).round() as u32).max(1),
        );
        let work = if (w, h) == (rw, rh) {
            crop
        } else {
            crate::resample::resize_rgb(&crop, w, h)
        };
        let work = if self.config.sigma > 0.0 {
            imageproc::filter::gaussian_blur_f32(&work, self.config.sigma)
        } else {
            work
        };
        let started = std::time::Instant::now();
        let edges = SortedEdges::new(&work);
        let mut maps: Vec<LabelMap> = self
            .config
            .thresholds
            .iter()
            .map(|&k| {
                let (mut labels, _) =
                    edges.segment(w as usize * h as usize, k, self.config.min_segment_px);
                let count = absorb_thin(&mut labels, &work);
                let count = if self.config.merge_soft_edges > 0.0 {
                    merge_soft_boundaries(&mut labels, count, &work, self.config.merge_soft_edges)
                } else {
                    count
                };
                let mean_rgb = mean_colours(&labels, count, &work);
                LabelMap {
                    width: w as usize,
                    height: h as usize,
                    full_width: image.width(),
                    full_height: image.height(),
                    offset,
                    region,
                    labels,
                    count,
                    background: None,
                    mean_rgb,
                }
            })
            .collect();
        if blobs
            && self.config.background_frac > 0.0
            && let Some(blobs) = foreground_blobs(&maps, self.config.background_frac)
        {
            maps.push(blobs);
        }
        tracing::trace!("label maps of {w}x{h}: {:.1?}", started.elapsed());
        Ok(maps)
    }

    /// Components of every granularity, filtered by size (fractions of the labelled region) and
    /// `keep`, minus background pieces, de-duplicated at the working resolution, then turned
    /// into full-resolution masks.
    fn filtered(
        &self,
        maps: &[LabelMap],
        min_frac: f32,
        max_frac: f32,
        keep: impl Fn(&LabelMap, &Component) -> bool,
    ) -> Vec<Mask> {
        self.filtered_with(
            maps,
            maps.last().filter(|m| m.background.is_some()),
            min_frac,
            max_frac,
            keep,
        )
    }

    /// [`Self::filtered`] with an explicit blob map whose background removes table pieces.
    fn filtered_with(
        &self,
        maps: &[LabelMap],
        background: Option<&LabelMap>,
        min_frac: f32,
        max_frac: f32,
        keep: impl Fn(&LabelMap, &Component) -> bool,
    ) -> Vec<Mask> {
        let mut kept: Vec<(&LabelMap, Component)> = Vec::new();
        for map in maps {
            let total = (map.width * map.height) as f32;
            for c in map.components() {
                if map.background == Some(c.label) {
                    continue;
                }
                let frac = c.area as f32 / total;
                if frac < min_frac || frac > max_frac || !keep(map, &c) {
                    continue;
                }
                // A piece of the table or wall is not an object.
                // (A segment that is itself background-sized stays: it may be a close-up object.)
                if let Some(bg) = background
                    && !std::ptr::eq(bg, map)
                    && frac < self.config.background_frac
                    && overlap(map, &c, bg, 0) as f32 > 0.7 * c.area as f32
                {
                    continue;
                }
                let duplicate = kept.iter().any(|(m2, c2)| {
                    // IoU > t needs similar areas and overlapping boxes: test those first.
                    let ratio = c.area.min(c2.area) as f32 / c.area.max(c2.area) as f32;
                    let (a, b) = (c.bbox, c2.bbox);
                    if ratio <= self.config.dedupe_iou
                        || a.0 >= b.2
                        || b.0 >= a.2
                        || a.1 >= b.3
                        || b.1 >= a.3
                    {
                        return false;
                    }
                    let inter = overlap(map, &c, m2, c2.label) as f32;
                    inter / (c.area + c2.area) as f32 * 2.0
                        > 2.0 * self.config.dedupe_iou / (1.0 + self.config.dedupe_iou)
                });
                if !duplicate {
                    kept.push((map, c));
                }
            }
        }
        kept.iter()
            .map(|(map, c)| map.mask(c))
            .filter(|m| !m.is_empty())
            .collect()
    }
}

/// Pixels of component `c` of `a` that carry `label` in `b` (same working grid), visiting
/// only `c`'s box.
fn overlap(a: &LabelMap, c: &Component, b: &LabelMap, label: u32) -> usize {
    let (x0, y0, x1, y1) = c.bbox;
    let mut n = 0;
    for y in y0..y1 {
        let row = y * a.width;
        for x in x0..x1 {
            n += usize::from(a.labels[row + x] == c.label && b.labels[row + x] == label);
        }
    }
    n
}

impl Segmenter for GraphSegmenter {
    fn name(&self) -> &str {
        "graph"
    }

    fn candidates(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        let maps = self.label_maps(image, (0, 0), image.dimensions())?;
        Ok(self.filtered(
            &maps,
            self.config.min_area_frac,
            self.config.max_area_frac,
            |_, _| true,
        ))
    }

    fn objects(&self, image: &RgbImage) -> Result<Vec<Mask>, PerceptionError> {
        // Holes need the plain segmentations only.
        let maps = self.label_maps_with(image, (0, 0), image.dimensions(), false)?;
        Ok(self.holes(&maps))
    }

    fn automatic(&self, image: &RgbImage) -> Result<super::AutomaticMasks, PerceptionError> {
        let started = std::time::Instant::now();
        let maps = self.label_maps(image, (0, 0), image.dimensions())?;
        let t_maps = started.elapsed();
        let candidates = self.filtered(
            &maps,
            self.config.min_area_frac,
            self.config.max_area_frac,
            |_, _| true,
        );
        let t_candidates = started.elapsed();
        let objects = self.holes(&maps);
        tracing::trace!(
            "automatic: label maps {t_maps:.1?}, {} candidates {:.1?}, {} objects {:.1?}",
            candidates.len(),
            t_candidates - t_maps,
            objects.len(),
            started.elapsed() - t_candidates
        );
        Ok(super::AutomaticMasks {
            candidates,
            objects,
        })
    }

    fn at_point(&self, image: &RgbImage, point: PixelPoint) -> Result<Vec<Mask>, PerceptionError> {
        let (w, h) = image.dimensions();
        let Some((px, py)) = point.pixel_in(w, h) else {
            return Err(PerceptionError::GazeOutside {
                u: point.u,
                v: point.v,
                width: w,
                height: h,
            });
        };
        // Grow the crop until the point's segments lie inside it: a segment cut by the crop
        // border is a piece of something bigger than the crop.
        let mut side = ((w.max(h) as f32 * self.config.prompt_crop_frac) as u32).max(64);
        let mut fallback = Vec::new();
        loop {
            let (cw, ch) = (side.min(w), side.min(h));
            let x0 = px.saturating_sub(cw / 2).min(w - cw);
            let y0 = py.saturating_sub(ch / 2).min(h - ch);
            let maps = self.label_maps(image, (x0, y0), (cw, ch))?;
            let whole = (cw, ch) == (w, h);
            let max_area = self.config.prompt_max_area_frac * (cw as f32 * ch as f32);
            let mut masks = self.filtered(&maps, 0.0, 1.0, |map, c| {
                map.label_at(px, py) == Some(c.label)
            });
            masks.retain(|m| (m.area() as f32) <= max_area);
            masks.sort_by_key(Mask::area);
            let inside: Vec<Mask> = masks
                .iter()
                .filter(|m| whole || !touches_crop_border(m, (x0, y0), (cw, ch), (w, h)))
                .cloned()
                .collect();
            if !inside.is_empty() {
                let mut inside = inside;
                if let Some(object) = self.local_object(image, &inside[0], (px, py))?
                    && inside
                        .iter()
                        .all(|m| m.iou(&object) <= self.config.dedupe_iou)
                {
                    inside.push(object);
                    inside.sort_by_key(Mask::area);
                }
                return Ok(inside);
            }
            if fallback.is_empty() {
                fallback = masks;
            }
            if whole {
                return Ok(fallback);
            }
            side = side.saturating_mul(2);
        }
    }
}

impl GraphSegmenter {
    /// Whole objects of segmented `maps`: holes in their supporting surfaces, size-filtered and
    /// de-duplicated across granularities.
    fn holes(&self, maps: &[LabelMap]) -> Vec<Mask> {
        let holes: Vec<LabelMap> = maps
            .iter()
            .filter(|m| m.background.is_none())
            .flat_map(|m| support_holes(m, self.config.background_frac, self.config.min_enclosure))
            .collect();
        self.filtered_with(
            &holes,
            None,
            self.config.min_area_frac,
            self.config.max_area_frac,
            |_, _| true,
        )
    }

    /// The whole object around a seed segment: in a window a few times the seed's size, the
    /// surface it stands on is the dominant segment, so the connected non-background region at
    /// the point is the object (rim, body and handle together).
    fn local_object(
        &self,
        image: &RgbImage,
        seed: &Mask,
        (px, py): (u32, u32),
    ) -> Result<Option<Mask>, PerceptionError> {
        if self.config.background_frac <= 0.0 {
            return Ok(None);
        }
        let Some(b) = seed.bbox() else {
            return Ok(None);
        };
        let (w, h) = image.dimensions();
        let side = (b.width().max(b.height()) * 5).max(48);
        let (cw, ch) = (side.min(w), side.min(h));
        let cx = (b.x0 + b.x1) / 2;
        let cy = (b.y0 + b.y1) / 2;
        let x0 = cx.saturating_sub(cw / 2).min(w - cw);
        let y0 = cy.saturating_sub(ch / 2).min(h - ch);
        let maps = self.label_maps(image, (x0, y0), (cw, ch))?;
        let Some(blobs) = maps.last().filter(|m| m.background.is_some()) else {
            return Ok(None);
        };
        let Some(label) = blobs
            .label_at(px, py)
            .filter(|&l| Some(l) != blobs.background)
        else {
            return Ok(None);
        };
        let Some(c) = blobs.components().into_iter().find(|c| c.label == label) else {
            return Ok(None);
        };
        let mask = blobs.mask(&c);
        let too_big = mask.area() as f32 > self.config.prompt_max_area_frac * (cw * ch) as f32;
        if too_big
            || mask.area() < seed.area()
            || touches_crop_border(&mask, (x0, y0), (cw, ch), (w, h))
        {
            return Ok(None);
        }
        Ok(Some(mask))
    }
}

/// Whether `mask` reaches a side of the crop that is not also a side of the image.
fn touches_crop_border(
    mask: &Mask,
    (x0, y0): (u32, u32),
    (cw, ch): (u32, u32),
    (w, h): (u32, u32),
) -> bool {
    let Some(b) = mask.bbox() else {
        return false;
    };
    (b.x0 <= x0 && x0 > 0)
        || (b.y0 <= y0 && y0 > 0)
        || (b.x1 >= x0 + cw && x0 + cw < w)
        || (b.y1 >= y0 + ch && y0 + ch < h)
}

/// The 4-connected pixel graph with edges in ascending order of colour distance (8-connected
/// found no better objects on the grounding suites and costs twice the edges).
struct SortedEdges {
    /// (pixel a, pixel b) in ascending weight order.
    pairs: Vec<(u32, u32)>,
    weights: Vec<f32>,
}

/// Weights are quantised to 1/4 RGB unit for the counting sort.
const QUANT: f32 = 4.0;

impl SortedEdges {
    fn new(img: &RgbImage) -> Self {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let px = img.as_raw();
        let dist = |a: usize, b: usize| {
            let (pa, pb) = (&px[a * 3..a * 3 + 3], &px[b * 3..b * 3 + 3]);
            let d: i32 = (0..3)
                .map(|i| (i32::from(pa[i]) - i32::from(pb[i])).pow(2))
                .sum();
            (d as f32).sqrt()
        };
        let mut raw: Vec<(u32, u32, u16)> = Vec::with_capacity(w * h * 2);
        for y in 0..h {
            for x in 0..w {
                let a = y * w + x;
                let mut push =
                    |b: usize| raw.push((a as u32, b as u32, (dist(a, b) * QUANT) as u16));
                if x + 1 < w {
                    push(a + 1);
                }
                if y + 1 < h {
                    push(a + w);
                }
            }
        }
        let buckets = (442.0 * QUANT) as usize + 1;
        let mut start = vec![0usize; buckets + 1];
        for e in &raw {
            start[e.2 as usize + 1] += 1;
        }
        for i in 0..buckets {
            start[i + 1] += start[i];
        }
        let mut pairs = vec![(0u32, 0u32); raw.len()];
        let mut weights = vec![0f32; raw.len()];
        for e in &raw {
            let slot = &mut start[e.2 as usize];
            pairs[*slot] = (e.0, e.1);
            weights[*slot] = f32::from(e.2) / QUANT;
            *slot += 1;
        }
        Self { pairs, weights }
    }

    /// Felzenszwalb–Huttenlocher merging with threshold `k`, then small segments merged away.
    /// Returns labels `0..count` per pixel.
    fn segment(&self, n: usize, k: f32, min_size: u32) -> (Vec<u32>, usize) {
        let mut sets = DisjointSets::new(n);
        let mut internal = vec![0f32; n];
        for (&(a, b), &w) in self.pairs.iter().zip(&self.weights) {
            let (ra, rb) = (sets.find(a), sets.find(b));
            if ra == rb {
                continue;
            }
            let ta = internal[ra as usize] + k / sets.size(ra) as f32;
            let tb = internal[rb as usize] + k / sets.size(rb) as f32;
            if w <= ta.min(tb) {
                let r = sets.union(ra, rb);
                internal[r as usize] = w;
            }
        }
        for &(a, b) in &self.pairs {
            let (ra, rb) = (sets.find(a), sets.find(b));
            if ra != rb && (sets.size(ra) < min_size || sets.size(rb) < min_size) {
                sets.union(ra, rb);
            }
        }
        let mut ids = vec![u32::MAX; n];
        let mut labels = vec![0u32; n];
        let mut count = 0u32;
        for (i, label) in labels.iter_mut().enumerate() {
            let r = sets.find(i as u32) as usize;
            if ids[r] == u32::MAX {
                ids[r] = count;
                count += 1;
            }
            *label = ids[r];
        }
        (labels, count as usize)
    }
}

/// Regions enclosed by a supporting surface: for every segment covering at least `support_frac`
/// of the map (a table top, the floor), the connected pieces of everything else whose boundary
/// lies at least `min_enclosure` on that segment (the rest on the image border). An object on a
/// table is such a hole, whatever colours its parts have; the wall around the table is not (it
/// reaches the image border). One label map per support, label 0 not a hole.
fn support_holes(map: &LabelMap, support_frac: f32, min_enclosure: f32) -> Vec<LabelMap> {
    let (w, h) = (map.width, map.height);
    let n = w * h;
    let mut area = vec![0usize; map.count];
    for &l in &map.labels {
        area[l as usize] += 1;
    }
    let min_support = (support_frac * n as f32).ceil() as usize;
    let mut out = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    for support in (0..map.count as u32).filter(|&l| area[l as usize] >= min_support) {
        // Objects near the surface's far edge hide part of that edge and join what lies beyond;
        // within the surface's convex hull they are holes again.
        let span = hull_rows(map, support);
        let in_hull = |i: usize| {
            let (x, y) = (i % w, i / w);
            span[y].is_some_and(|(a, b)| (a..=b).contains(&x))
        };
        // A segment the hull only cuts a corner off (the floor beyond the table's edge) stays
        // outside: the hull closes the surface's outline, it does not make new objects.
        let mut in_hull_area = vec![0usize; map.count];
        for i in 0..n {
            if in_hull(i) {
                in_hull_area[map.labels[i] as usize] += 1;
            }
        }
        let mostly_in_hull: Vec<bool> = (0..map.count)
            .map(|l| in_hull_area[l] as f32 >= HULL_MIN_INSIDE * area[l] as f32)
            .collect();
        let inside = |i: usize| in_hull(i) && mostly_in_hull[map.labels[i] as usize];
        // The surface in shadow (under the arm) or in a spotlight is still the surface: the
        // same chromaticity, darker or brighter.
        let surface: Vec<bool> = (0..map.count as u32)
            .map(|l| {
                l == support
                    || (!map.mean_rgb.is_empty()
                        && lit_alike(map.mean_rgb[support as usize], map.mean_rgb[l as usize]))
            })
            .collect();
        let on_surface = |i: usize| surface[map.labels[i] as usize];
        // Component id per pixel (0 = support, outside the hull or not yet visited); per
        // component, boundary edges on the support and elsewhere (hull, image border).
        let mut comp = vec![0u32; n];
        let mut edges: Vec<(u32, u32)> = vec![(0, 0)];
        for start in 0..n {
            if comp[start] != 0 || on_surface(start) || !inside(start) {
                continue;
            }
            let id = edges.len() as u32;
            let (mut on_support, mut open) = (0u32, 0u32);
            comp[start] = id;
            stack.push(start);
            while let Some(i) = stack.pop() {
                for j in neighbours4(i, w, h) {
                    match j {
                        Some(j) if on_surface(j) => on_support += 1,
                        Some(j) if !inside(j) => open += 1,
                        None => open += 1,
                        Some(j) if comp[j] == 0 => {
                            comp[j] = id;
                            stack.push(j);
                        }
                        Some(_) => {}
                    }
                }
            }
            edges.push((on_support, open));
        }
        // Box per component: a band a pixel or two thick along the surface's edge is blur,
        // not an object.
        let mut boxes = vec![(usize::MAX, usize::MAX, 0usize, 0usize); edges.len()];
        for (i, &c) in comp.iter().enumerate() {
            if c != 0 {
                let b = &mut boxes[c as usize];
                let (x, y) = (i % w, i / w);
                *b = (b.0.min(x), b.1.min(y), b.2.max(x + 1), b.3.max(y + 1));
            }
        }
        let thick = |id: usize| {
            let b = boxes[id];
            b.2 - b.0 >= MIN_OBJECT_SIDE && b.3 - b.1 >= MIN_OBJECT_SIDE
        };
        let mut relabel = vec![0u32; edges.len()];
        let mut count = 1u32;
        for (id, &(s, o)) in edges.iter().enumerate().skip(1) {
            if thick(id) && s as f32 >= min_enclosure * (s + o) as f32 {
                relabel[id] = count;
                count += 1;
            }
        }
        let labels: Vec<u32> = comp.iter().map(|&c| relabel[c as usize]).collect();
        let (mut sub_labels, mut sub_count) = (vec![0u32; n], 1u32);
        // An object touching something that enters from outside (the robot's own arm, reaching
        // over the table) joins it; without the segments that reach outside, it stands alone.
        let reaching: Vec<bool> = {
            let mut r = vec![false; map.count];
            for i in 0..n {
                if comp[i] == 0 {
                    continue;
                }
                let open_side = neighbours4(i, w, h)
                    .iter()
                    .any(|j| j.is_none_or(|j| !inside(j)));
                if open_side {
                    r[map.labels[i] as usize] = true;
                }
            }
            // The reaching body continues through neighbouring segments of its own colour (a
            // hand at the end of an arm), not through an object it touches.
            if !map.mean_rgb.is_empty() {
                let mut pairs: Vec<(u32, u32)> = Vec::new();
                for i in 0..n {
                    if comp[i] == 0 {
                        continue;
                    }
                    let (x, y) = (i % w, i / w);
                    for j in [(x + 1 < w).then(|| i + 1), (y + 1 < h).then(|| i + w)]
                        .into_iter()
                        .flatten()
                    {
                        let (a, b) = (map.labels[i], map.labels[j]);
                        if a != b && comp[j] == comp[i] {
                            pairs.push((a.min(b), a.max(b)));
                        }
                    }
                }
                pairs.sort_unstable();
                pairs.dedup();
                let close = |a: u32, b: u32| {
                    let (ma, mb) = (map.mean_rgb[a as usize], map.mean_rgb[b as usize]);
                    let d2: f32 = (0..3).map(|c| (ma[c] - mb[c]).powi(2)).sum();
                    d2 <= REACH_COLOUR_STEP * REACH_COLOUR_STEP
                };
                loop {
                    let mut grew = false;
                    for &(a, b) in &pairs {
                        let (ra, rb) = (r[a as usize], r[b as usize]);
                        if ra != rb && close(a, b) {
                            r[a as usize] = true;
                            r[b as usize] = true;
                            grew = true;
                        }
                    }
                    if !grew {
                        break;
                    }
                }
            }
            r
        };
        let mut sub = vec![0u32; n];
        let mut next = 1u32;
        for start in 0..n {
            if comp[start] == 0
                || edges[comp[start] as usize].1 == 0
                || sub[start] != 0
                || reaching[map.labels[start] as usize]
            {
                continue;
            }
            let parent = comp[start];
            let (mut on_support, mut on_reach, mut other) = (0u32, 0u32, 0u32);
            let mut pixels = Vec::new();
            sub[start] = next;
            stack.push(start);
            while let Some(i) = stack.pop() {
                pixels.push(i);
                for j in neighbours4(i, w, h) {
                    match j {
                        Some(j) if on_surface(j) => on_support += 1,
                        Some(j) if comp[j] == parent && reaching[map.labels[j] as usize] => {
                            on_reach += 1
                        }
                        Some(j) if comp[j] == parent => {
                            if sub[j] == 0 {
                                sub[j] = next;
                                stack.push(j);
                            }
                        }
                        _ => other += 1,
                    }
                }
            }
            next += 1;
            let total = (on_support + on_reach + other) as f32;
            // It must rest on the surface, not just hang off the arm (a finger).
            if (on_support + on_reach) as f32 >= min_enclosure * total
                && on_support as f32 >= 0.5 * total
            {
                for i in pixels {
                    sub_labels[i] = sub_count;
                }
                sub_count += 1;
            }
        }
        let as_map = |labels: Vec<u32>, count: u32| LabelMap {
            width: w,
            height: h,
            full_width: map.full_width,
            full_height: map.full_height,
            offset: map.offset,
            region: map.region,
            labels,
            count: count as usize,
            background: Some(0),
            mean_rgb: Vec::new(),
        };
        if sub_count > 1 {
            out.push(as_map(sub_labels, sub_count));
        }
        if count > 1 {
            out.push(as_map(labels, count));
        }
    }
    out
}

/// A segment joins a body reaching in from outside when its mean colour is this close (RGB
/// distance) to a neighbouring segment of that body.
const REACH_COLOUR_STEP: f32 = 45.0;

/// Whether a segment of mean colour `b` is the surface of mean colour `a` under other light:
/// the same chromaticity (rgb normalised by its sum, within `SHADOW_CHROMA`) at
/// `SHADOW_BRIGHTNESS` times the brightness.
fn lit_alike(a: [f32; 3], b: [f32; 3]) -> bool {
    let (sa, sb) = (a.iter().sum::<f32>(), b.iter().sum::<f32>());
    if sa <= 0.0 || sb <= 0.0 {
        return false;
    }
    let ratio = sb / sa;
    SHADOW_BRIGHTNESS.contains(&ratio)
        && (0..3).all(|c| (a[c] / sa - b[c] / sb).abs() <= SHADOW_CHROMA)
}

const SHADOW_CHROMA: f32 = 0.01;
const SHADOW_BRIGHTNESS: std::ops::RangeInclusive<f32> = 0.35..=1.6;

/// A segment belongs inside a surface's convex hull when at least this fraction of it lies there.
const HULL_MIN_INSIDE: f32 = 0.5;

/// Objects are at least this many working pixels across either way.
const MIN_OBJECT_SIDE: usize = 3;

/// The 4-neighbours of pixel `i` in a `w × h` grid, `None` where one would be off the grid.
fn neighbours4(i: usize, w: usize, h: usize) -> [Option<usize>; 4] {
    let (x, y) = (i % w, i / w);
    [
        (x > 0).then(|| i - 1),
        (x + 1 < w).then(|| i + 1),
        (y > 0).then(|| i - w),
        (y + 1 < h).then(|| i + w),
    ]
}

/// Per row, the span `[x0, x1]` of the convex hull of the pixels labelled `label`.
fn hull_rows(map: &LabelMap, label: u32) -> Vec<Option<(usize, usize)>> {
    let (w, h) = (map.width, map.height);
    // The extreme pixels of each row are enough for the hull.
    let mut points = Vec::new();
    for y in 0..h {
        let row = &map.labels[y * w..(y + 1) * w];
        if let (Some(a), Some(b)) = (
            row.iter().position(|&l| l == label),
            row.iter().rposition(|&l| l == label),
        ) {
            points.push(imageproc::point::Point::new(a as f32, y as f32));
            points.push(imageproc::point::Point::new(b as f32, y as f32));
        }
    }
    let hull = imageproc::geometry::convex_hull(points);
    let mut spans = vec![None; h];
    if hull.is_empty() {
        return spans;
    }
    for (y, span) in spans.iter_mut().enumerate() {
        let yf = y as f32;
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for k in 0..hull.len() {
            let (p, q) = (hull[k], hull[(k + 1) % hull.len()]);
            if (p.y - yf) * (q.y - yf) > 0.0 {
                continue;
            }
            let xs = if (q.y - p.y).abs() < 1e-6 {
                [p.x, q.x]
            } else {
                let x = p.x + (yf - p.y) / (q.y - p.y) * (q.x - p.x);
                [x, x]
            };
            for x in xs {
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        if lo <= hi {
            *span = Some((
                lo.max(0.0).round() as usize,
                (hi.round() as usize).min(w - 1),
            ));
        }
    }
    spans
}

/// The connected regions left when the background (pixels whose segment covers at least
/// `background_frac` of the region at any granularity) is removed, as a label map whose label 0
/// is that background; `None` when there is no background.
fn foreground_blobs(maps: &[LabelMap], background_frac: f32) -> Option<LabelMap> {
    let first = maps.first()?;
    let n = first.labels.len();
    let min_bg = (background_frac * n as f32).ceil() as usize;
    let mut is_bg = vec![false; n];
    for map in maps {
        let mut area = vec![0usize; map.count];
        for &l in &map.labels {
            area[l as usize] += 1;
        }
        for (b, &l) in is_bg.iter_mut().zip(&map.labels) {
            *b |= area[l as usize] >= min_bg;
        }
    }
    if !is_bg.iter().any(|&b| b) {
        return None;
    }
    let fg = image::GrayImage::from_fn(first.width as u32, first.height as u32, |x, y| {
        image::Luma([if is_bg[y as usize * first.width + x as usize] {
            0
        } else {
            255
        }])
    });
    let blobs = imageproc::region_labelling::connected_components(
        &fg,
        imageproc::region_labelling::Connectivity::Four,
        image::Luma([0u8]),
    );
    let labels = blobs.into_raw();
    let count = labels.iter().copied().max().map_or(1, |m| m as usize + 1);
    Some(LabelMap {
        labels,
        count,
        background: Some(0),
        mean_rgb: Vec::new(),
        ..first.clone()
    })
}

/// Blur turns a sharp edge into a 1–2 px band of in-between colours that becomes a thin ring
/// segment of its own. Hand each pixel of such a band (area / boundary length < 1.6) to the
/// neighbouring non-thin segment it resembles most, then renumber labels `0..count`.
fn absorb_thin(labels: &mut [u32], img: &RgbImage) -> usize {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let n_labels = labels.iter().copied().max().map_or(0, |m| m as usize + 1);
    let mut area = vec![0u32; n_labels];
    let mut boundary = vec![0u32; n_labels];
    for y in 0..h {
        for x in 0..w {
            let l = labels[y * w + x];
            area[l as usize] += 1;
            let edge = (x > 0 && labels[y * w + x - 1] != l)
                || (x + 1 < w && labels[y * w + x + 1] != l)
                || (y > 0 && labels[(y - 1) * w + x] != l)
                || (y + 1 < h && labels[(y + 1) * w + x] != l);
            boundary[l as usize] += u32::from(edge);
        }
    }
    let thin: Vec<bool> = area
        .iter()
        .zip(&boundary)
        .map(|(&a, &b)| b > 0 && (a as f32) < 1.6 * b as f32)
        .collect();
    if thin.iter().all(|t| !t) || thin.iter().all(|&t| t) {
        return renumber(labels);
    }
    let px = img.as_raw();
    let dist = |a: usize, b: usize| -> i32 {
        (0..3)
            .map(|i| (i32::from(px[a * 3 + i]) - i32::from(px[b * 3 + i])).pow(2))
            .sum()
    };
    // A few passes fill bands up to ~3 px wide from both sides.
    for _ in 0..3 {
        let snapshot = labels.to_vec();
        let mut changed = false;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if !thin[snapshot[i] as usize] {
                    continue;
                }
                let mut best: Option<(i32, u32)> = None;
                for (dx, dy) in [
                    (-1i64, 0i64),
                    (1, 0),
                    (0, -1),
                    (0, 1),
                    (-1, -1),
                    (1, -1),
                    (-1, 1),
                    (1, 1),
                ] {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    let l = snapshot[j];
                    if thin[l as usize] {
                        continue;
                    }
                    let d = dist(i, j);
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, l));
                    }
                }
                if let Some((_, l)) = best {
                    labels[i] = l;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    renumber(labels)
}

/// Neighbouring shading bands merged over a soft boundary may differ in mean colour by at most
/// this many times the boundary step.
const SOFT_MEAN_FACTOR: f32 = 4.0;

/// Merges neighbouring segments separated only by a soft boundary (mean colour step across it
/// below `max_step`): a smooth shading gradient cut into bands, not an object edge. Returns the
/// new label count (labels renumbered `0..count`).
fn merge_soft_boundaries(labels: &mut [u32], count: usize, img: &RgbImage, max_step: f32) -> usize {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let px = img.as_raw();
    let step = |a: usize, b: usize| -> f32 {
        let d: i32 = (0..3)
            .map(|i| (i32::from(px[a * 3 + i]) - i32::from(px[b * 3 + i])).pow(2))
            .sum();
        (d as f32).sqrt()
    };
    // (label pair) → (sum of steps, pixel pairs) along their shared boundary.
    let mut boundary: std::collections::HashMap<(u32, u32), (f32, u32)> =
        std::collections::HashMap::new();
    let mut add = |a: usize, b: usize| {
        let (la, lb) = (labels[a], labels[b]);
        if la != lb {
            let e = boundary.entry((la.min(lb), la.max(lb))).or_insert((0.0, 0));
            e.0 += step(a, b);
            e.1 += 1;
        }
    };
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if x + 1 < w {
                add(i, i + 1);
            }
            if y + 1 < h {
                add(i, i + w);
            }
        }
    }
    // Mean colour per segment: neighbouring shading bands differ little, an object seen
    // through a blurred edge a lot, however soft that edge is.
    let mean = mean_colours(labels, count, img);
    let mean_diff = |a: u32, b: u32| -> f32 {
        let (ma, mb) = (mean[a as usize], mean[b as usize]);
        (0..3).map(|c| (ma[c] - mb[c]).powi(2)).sum::<f32>().sqrt()
    };
    let mut sets = DisjointSets::new(count);
    for (&(a, b), &(sum, n)) in &boundary {
        // Very short contacts say little about the boundary.
        if n >= 4 && sum / n as f32 <= max_step && mean_diff(a, b) <= SOFT_MEAN_FACTOR * max_step {
            let (ra, rb) = (sets.find(a), sets.find(b));
            if ra != rb {
                sets.union(ra, rb);
            }
        }
    }
    for l in labels.iter_mut() {
        *l = sets.find(*l);
    }
    renumber(labels)
}

/// Mean colour of each label `0..count`.
fn mean_colours(labels: &[u32], count: usize, img: &RgbImage) -> Vec<[f32; 3]> {
    let px = img.as_raw();
    let mut sums = vec![[0f64; 4]; count];
    for (i, &l) in labels.iter().enumerate() {
        let s = &mut sums[l as usize];
        for c in 0..3 {
            s[c] += f64::from(px[i * 3 + c]);
        }
        s[3] += 1.0;
    }
    sums.iter()
        .map(|s| {
            let n = s[3].max(1.0);
            [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]
        })
        .collect()
}

/// Renumbers labels to `0..count` in order of first appearance; returns `count`.
fn renumber(labels: &mut [u32]) -> usize {
    let n = labels.iter().copied().max().map_or(0, |m| m as usize + 1);
    let mut ids = vec![u32::MAX; n];
    let mut count = 0u32;
    for l in labels.iter_mut() {
        if ids[*l as usize] == u32::MAX {
            ids[*l as usize] = count;
            count += 1;
        }
        *l = ids[*l as usize];
    }
    count as usize
}

/// Union–find with path halving and union by size.
struct DisjointSets {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl DisjointSets {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
            size: vec![1; n],
        }
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[x as usize];
            self.parent[x as usize] = self.parent[p as usize];
            x = self.parent[x as usize];
        }
        x
    }

    fn size(&self, root: u32) -> u32 {
        self.size[root as usize]
    }

    fn union(&mut self, a: u32, b: u32) -> u32 {
        let (big, small) = if self.size[a as usize] >= self.size[b as usize] {
            (a, b)
        } else {
            (b, a)
        };
        self.parent[small as usize] = big;
        self.size[big as usize] += self.size[small as usize];
        big
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Grey background with a red disc and a blue square.
    fn scene() -> RgbImage {
        RgbImage::from_fn(200, 150, |x, y| {
            let (dx, dy) = (x as f32 - 60.0, y as f32 - 70.0);
            if dx * dx + dy * dy < 25.0 * 25.0 {
                image::Rgb([200, 30, 30])
            } else if (120..170).contains(&x) && (40..100).contains(&y) {
                image::Rgb([30, 40, 200])
            } else {
                image::Rgb([128, 128, 128])
            }
        })
    }

    fn square() -> Mask {
        Mask::from_fn(200, 150, |x, y| {
            (120..170).contains(&x) && (40..100).contains(&y)
        })
    }

    #[test]
    fn finds_both_objects_as_candidates() {
        let seg = GraphSegmenter::new(GraphSegmenterConfig::default()).unwrap();
        let cands = seg.candidates(&scene()).unwrap();
        let disc = Mask::from_fn(200, 150, |x, y| {
            let (dx, dy) = (x as f32 + 0.5 - 60.0, y as f32 + 0.5 - 70.0);
            dx * dx + dy * dy < 25.0 * 25.0
        });
        let best = |gt: &Mask| cands.iter().map(|c| c.iou(gt)).fold(0.0, f32::max);

        assert!(best(&disc) > 0.9, "disc IoU {}", best(&disc));
        assert!(best(&square()) > 0.9, "square IoU {}", best(&square()));
        // The background is larger than max_area_frac.
        assert!(cands.iter().all(|c| c.area() < 200 * 150 / 4));
    }

    #[test]
    fn point_prompt_returns_the_object_under_the_point() {
        let seg = GraphSegmenter::new(GraphSegmenterConfig::default()).unwrap();
        let masks = seg
            .at_point(&scene(), PixelPoint::new(140.0, 70.0))
            .unwrap();
        assert!(!masks.is_empty());
        assert!(masks.iter().all(|m| m.get(140, 70)));
        assert!(
            masks[0].iou(&square()) > 0.9,
            "IoU {}",
            masks[0].iou(&square())
        );
        assert!(seg.at_point(&scene(), PixelPoint::new(-1.0, 3.0)).is_err());
        assert!(
            seg.at_point(&scene(), PixelPoint::new(f32::NAN, 3.0))
                .is_err()
        );
    }

    /// A lit table (a smooth gradient the segmenter must not cut into bands) holding a
    /// two-colour cup seen from above, and an arm reaching in from the bottom edge that touches
    /// a ball.
    fn table_scene() -> RgbImage {
        RgbImage::from_fn(320, 240, |x, y| {
            let (fx, fy) = (x as f32, y as f32);
            let in_table = (20..300).contains(&x) && (30..230).contains(&y);
            let d_rim = ((fx - 100.0).powi(2) + (fy - 90.0).powi(2)).sqrt();
            let d_ball = ((fx - 200.0).powi(2) + (fy - 150.0).powi(2)).sqrt();
            let arm = (170..190).contains(&x) && y >= 160;
            if d_rim < 12.0 {
                image::Rgb([240, 240, 240])
            } else if (88..112).contains(&x) && (90..125).contains(&y) {
                image::Rgb([30, 50, 190])
            } else if d_ball < 14.0 {
                image::Rgb([200, 40, 40])
            } else if arm {
                image::Rgb([150, 150, 155])
            } else if in_table {
                // Spot-lit: brighter in the middle.
                let l = 1.0 - ((fx - 160.0).powi(2) + (fy - 130.0).powi(2)).sqrt() / 400.0;
                image::Rgb([(150.0 * l) as u8, (95.0 * l) as u8, (50.0 * l) as u8])
            } else {
                image::Rgb([90, 90, 95])
            }
        })
    }

    #[test]
    fn objects_are_whole_holes_in_the_table() {
        let seg = GraphSegmenter::new(GraphSegmenterConfig::default()).unwrap();
        let objects = seg.objects(&table_scene()).unwrap();
        let cup = Mask::from_fn(320, 240, |x, y| {
            let d = ((x as f32 + 0.5 - 100.0).powi(2) + (y as f32 + 0.5 - 90.0).powi(2)).sqrt();
            d < 12.0 || ((88..112).contains(&x) && (90..125).contains(&y))
        });
        let ball = Mask::from_fn(320, 240, |x, y| {
            ((x as f32 + 0.5 - 200.0).powi(2) + (y as f32 + 0.5 - 150.0).powi(2)).sqrt() < 14.0
        });
        let best = |gt: &Mask| objects.iter().map(|m| m.iou(gt)).fold(0.0, f32::max);
        // Rim and body together, though they differ in colour.
        assert!(best(&cup) > 0.8, "cup IoU {:.2}", best(&cup));
        // The ball without the arm it touches.
        assert!(best(&ball) > 0.8, "ball IoU {:.2}", best(&ball));
        // No piece of the lit table is an object.
        let table_only = objects
            .iter()
            .filter(|m| m.iou(&cup) < 0.3 && m.iou(&ball) < 0.3)
            // The arm reaching in (alone or with the ball it touches) is a region too.
            .filter(|m| !m.get(180, 200))
            .count();
        assert_eq!(
            table_only,
            0,
            "table pieces among {:?}",
            objects
                .iter()
                .map(|m| (m.bbox(), m.area()))
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_shadow_on_the_table_is_the_table() {
        // A flat table with a cup, and the shadow of something above it: the same colour at
        // half the brightness, a band beside the cup.
        let img = RgbImage::from_fn(320, 240, |x, y| {
            let in_table = (20..300).contains(&x) && (30..230).contains(&y);
            if (100..124).contains(&x) && (90..125).contains(&y) {
                image::Rgb([30, 50, 190])
            } else if in_table && (130..220).contains(&x) && (80..140).contains(&y) {
                image::Rgb([75, 48, 25])
            } else if in_table {
                image::Rgb([150, 96, 50])
            } else {
                image::Rgb([90, 90, 95])
            }
        });
        let seg = GraphSegmenter::new(GraphSegmenterConfig::default()).unwrap();
        let objects = seg.objects(&img).unwrap();
        let shadow = Mask::from_fn(320, 240, |x, y| {
            (130..220).contains(&x) && (80..140).contains(&y)
        });
        assert!(
            objects.iter().all(|m| m.iou(&shadow) < 0.3),
            "the shadow is an object: {:?}",
            objects.iter().map(|m| m.bbox()).collect::<Vec<_>>()
        );
        let cup = Mask::from_fn(320, 240, |x, y| {
            (100..124).contains(&x) && (90..125).contains(&y)
        });
        assert!(objects.iter().any(|m| m.iou(&cup) > 0.8));
        assert!(lit_alike([150.0, 96.0, 50.0], [75.0, 48.0, 25.0]));
        assert!(!lit_alike([150.0, 96.0, 50.0], [75.0, 60.0, 25.0]));
    }

    #[test]
    fn rejects_bad_config() {
        let bad = GraphSegmenterConfig {
            thresholds: vec![],
            ..GraphSegmenterConfig::default()
        };
        assert!(GraphSegmenter::new(bad).is_err());
    }
}
