//! Ground-truth labels: which object (and part) every pixel shows.
//!
//! Label ids are `u8` (a mono8 image): 0 is background (floor, walls, camera mount), then one id per
//! label name in scene order. A name is `table`, `<object>`, `<object>/<part>` or `g1/<limb>`. The
//! segmentation render paints every geom in its label's colour ([`label_colour`]) and
//! [`LabelDecoder`] maps the colours back to ids.

use std::collections::HashMap;

use crate::camera::PixelPoint;

/// Name of label 0.
pub const BACKGROUND: &str = "background";

/// The names of the label ids of one scene.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelTable {
    names: Vec<String>,
}

impl LabelTable {
    /// A table with only the background label.
    pub(crate) fn new() -> Self {
        Self {
            names: vec![BACKGROUND.to_owned()],
        }
    }

    /// The id of `name`, adding it when new. `None` when the 255 ids are used up.
    pub(crate) fn intern(&mut self, name: &str) -> Option<u8> {
        if let Some(id) = self.id(name) {
            return Some(id);
        }
        let id = u8::try_from(self.names.len()).ok()?;
        self.names.push(name.to_owned());
        Some(id)
    }

    /// A table from label names in id order (e.g. a mask's `labels` metadata); `background` is
    /// prepended unless it is already first. `None` for duplicates or more than 256 names.
    pub fn from_names<I, S>(names: I) -> Option<Self>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut table = Self::new();
        for (i, name) in names.into_iter().enumerate() {
            let name = name.into();
            if i == 0 && name == BACKGROUND {
                continue;
            }
            if table.id(&name).is_some() {
                return None;
            }
            table.intern(&name)?;
        }
        Some(table)
    }

    /// All names, indexed by label id (`names()[0] == "background"`).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The name of label `id`.
    pub fn name(&self, id: u8) -> Option<&str> {
        self.names.get(usize::from(id)).map(String::as_str)
    }

    /// The id of an exact label name (`cup_a/handle`, `table`, …).
    pub fn id(&self, name: &str) -> Option<u8> {
        self.names
            .iter()
            .position(|n| n == name)
            .and_then(|i| u8::try_from(i).ok())
    }

    /// The object a label belongs to: the part before `/` (`cup_a` for `cup_a/handle`).
    pub fn object_of(&self, id: u8) -> Option<&str> {
        self.name(id).map(|n| n.split('/').next().unwrap_or(n))
    }

    /// The ids a target covers: for `object`, the object's own label and all its parts; for
    /// `object/part`, that part's label.
    pub fn ids_for(&self, target: &str) -> Vec<u8> {
        let prefix = format!("{target}/");
        self.names
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(_, n)| *n == target || (!target.contains('/') && n.starts_with(&prefix)))
            .filter_map(|(i, _)| u8::try_from(i).ok())
            .collect()
    }
}

/// A per-pixel label image (row-major, one `u8` label id per pixel, ids index a [`LabelTable`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` label ids, row-major from the top-left pixel.
    pub data: Vec<u8>,
}

impl LabelImage {
    /// The label at the pixel containing `point`, or `None` outside the image.
    pub fn at(&self, point: PixelPoint) -> Option<u8> {
        let (col, row) = point.pixel_in(self.width, self.height)?;
        self.data
            .get(row as usize * self.width as usize + col as usize)
            .copied()
    }

    /// How many pixels carry one of `ids`.
    pub fn count(&self, ids: &[u8]) -> usize {
        self.data.iter().filter(|l| ids.contains(l)).count()
    }

    /// A binary mask (`true` where the pixel carries one of `ids`).
    pub fn mask(&self, ids: &[u8]) -> Vec<bool> {
        self.data.iter().map(|l| ids.contains(l)).collect()
    }
}

/// The flat colour label `id` is painted with in the segmentation render; 0 is black (the clear
/// colour). The red channel alone is a bijection of the id (53 is odd), green and blue spread the
/// colours apart.
pub fn label_colour(id: u8) -> [u8; 3] {
    let i = u32::from(id);
    [
        ((i * 53) % 256) as u8,
        ((i * 101) % 256) as u8,
        ((i * 197) % 256) as u8,
    ]
}

/// Maps rendered label colours back to label ids.
#[derive(Debug, Clone)]
pub(crate) struct LabelDecoder {
    exact: HashMap<[u8; 3], u8>,
    palette: Vec<([u8; 3], u8)>,
}

/// Largest per-channel sum of differences accepted when a rendered colour is not exact.
const MAX_COLOUR_DISTANCE: u32 = 9;

impl LabelDecoder {
    pub(crate) fn new(table: &LabelTable) -> Self {
        let palette: Vec<([u8; 3], u8)> = (0..table.names().len())
            .filter_map(|i| u8::try_from(i).ok())
            .map(|id| (label_colour(id), id))
            .collect();
        Self {
            exact: palette.iter().copied().collect(),
            palette,
        }
    }

    /// Decodes a row-major RGB8 segmentation render.
    pub(crate) fn decode(&self, width: u32, height: u32, rgb: &[u8]) -> LabelImage {
        let data = rgb
            .chunks_exact(3)
            .map(|px| {
                let colour = [px[0], px[1], px[2]];
                self.exact
                    .get(&colour)
                    .copied()
                    .unwrap_or_else(|| self.nearest(colour))
            })
            .collect();
        LabelImage {
            width,
            height,
            data,
        }
    }

    fn nearest(&self, colour: [u8; 3]) -> u8 {
        let distance =
            |c: [u8; 3]| -> u32 { (0..3).map(|k| u32::from(c[k].abs_diff(colour[k]))).sum() };
        self.palette
            .iter()
            .map(|&(c, id)| (distance(c), id))
            .min()
            .filter(|&(d, _)| d <= MAX_COLOUR_DISTANCE)
            .map_or(0, |(_, id)| id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_are_unique_and_round_trip() {
        let mut table = LabelTable::new();
        for i in 1..=254 {
            table.intern(&format!("obj{i}"));
        }
        let mut seen = std::collections::HashSet::new();
        for id in 0..=254u8 {
            assert!(seen.insert(label_colour(id)));
        }
        let decoder = LabelDecoder::new(&table);
        let pixels: Vec<u8> = [label_colour(0), label_colour(7), label_colour(200)].concat();
        assert_eq!(decoder.decode(3, 1, &pixels).data, vec![0, 7, 200]);
        let mut off = label_colour(9);
        off[1] = off[1].wrapping_add(1);
        assert_eq!(decoder.decode(1, 1, &off).data, vec![9]);
    }

    #[test]
    fn target_ids_cover_parts() {
        let mut table = LabelTable::new();
        let body = table.intern("cup_a/body").expect("id");
        let handle = table.intern("cup_a/handle").expect("id");
        let other = table.intern("cup_ab").expect("id");
        assert_eq!(table.ids_for("cup_a"), vec![body, handle]);
        assert_eq!(table.ids_for("cup_a/handle"), vec![handle]);
        assert_eq!(table.ids_for("cup_ab"), vec![other]);
        assert_eq!(table.object_of(handle), Some("cup_a"));
        let names = table.names().to_vec();
        assert_eq!(LabelTable::from_names(names), Some(table.clone()));
        assert_eq!(LabelTable::from_names(["a", "a"]), None);
    }
}
