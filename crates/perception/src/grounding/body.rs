//! The robot's own arms in its head camera's view, which are never the gazed object.
//!
//! A head camera looking down at the table sees the robot's forearms enter from the bottom of
//! the frame, and the automatic segmenter cuts them into pieces (upper arm, forearm, hand).
//! Their grey, smooth pieces look like a white cup or a paper ball. So the body is found first:
//! every object reaching the frame's bottom edge, then every object touching the body that
//! looks like the piece it touches. An object held in the hand touches it but does not look
//! like it, and stays. The pieces stay context for scene matching: the robot's hands at the
//! table, seen by the wearer from across it, are true pairs (leaving them out lost 3 of 56).

use super::RobotView;
use crate::Mask;
use crate::features::{cosine, histogram_similarity};

/// How far apart (pixels) two pieces may be and still touch: the segmenter leaves a seam.
const SEAM_PX: u32 = 2;

/// Per entry of `objects` (indices into `view.candidates`): whether it is part of the robot's
/// body. `min_similarity` is what a touching piece needs to join it (colour and feature, the
/// scene's `colour_weight` between them).
pub(crate) fn own_body(
    view: &RobotView,
    objects: &[usize],
    colour_weight: f32,
    min_similarity: f32,
) -> Vec<bool> {
    let mut body: Vec<bool> = objects
        .iter()
        .map(|&i| {
            view.candidates[i]
                .mask
                .bbox()
                .is_some_and(|b| b.y1 >= view.height)
        })
        .collect();
    let alike = |a: usize, b: usize| {
        let (ca, cb) = (&view.candidates[a], &view.candidates[b]);
        let (Some(ha), Some(hb)) = (&ca.colour, &cb.colour) else {
            return false;
        };
        colour_weight * histogram_similarity(ha, hb)
            + (1.0 - colour_weight) * cosine(view.feature(a), view.feature(b))
            >= min_similarity
    };
    // Grown piece by piece until nothing joins: an arm is a chain.
    loop {
        let mut grown = false;
        for k in 0..objects.len() {
            if body[k] {
                continue;
            }
            let joins = (0..objects.len()).any(|m| {
                body[m]
                    && touches(
                        &view.candidates[objects[m]].mask,
                        &view.candidates[objects[k]].mask,
                    )
                    && alike(objects[m], objects[k])
            });
            if joins {
                body[k] = true;
                grown = true;
            }
        }
        if !grown {
            return body;
        }
    }
}

/// Whether some pixel of `b` lies within [`SEAM_PX`] of a pixel of `a` (or inside it).
fn touches(a: &Mask, b: &Mask) -> bool {
    let (Some(ba), Some(bb)) = (a.bbox(), b.bbox()) else {
        return false;
    };
    if ba.x0 > bb.x1 + SEAM_PX
        || bb.x0 > ba.x1 + SEAM_PX
        || ba.y0 > bb.y1 + SEAM_PX
        || bb.y0 > ba.y1 + SEAM_PX
    {
        return false;
    }
    let s = SEAM_PX as i64;
    for y in bb.y0..bb.y1 {
        for x in bb.x0..bb.x1 {
            if !b.get(x, y) {
                continue;
            }
            for dy in -s..=s {
                for dx in -s..=s {
                    let (u, v) = (x as i64 + dx, y as i64 + dy);
                    if u >= 0 && v >= 0 && a.get(u as u32, v as u32) {
                        return true;
                    }
                }
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grounding::{Grounder, GroundingConfig};
    use crate::segment::Segmenter;
    use image::{Rgb, RgbImage};

    /// Answers the same masks for every image.
    struct Scripted(Vec<Mask>);

    impl Segmenter for Scripted {
        fn name(&self) -> &str {
            "scripted"
        }

        fn candidates(&self, _: &RgbImage) -> Result<Vec<Mask>, crate::PerceptionError> {
            Ok(self.0.clone())
        }

        fn at_point(
            &self,
            _: &RgbImage,
            _: gaze2act_messages::PixelPoint,
        ) -> Result<Vec<Mask>, crate::PerceptionError> {
            Ok(Vec::new())
        }
    }

    #[test]
    fn an_arm_is_the_chain_from_the_bottom_edge_and_what_it_holds_is_not() {
        let (w, h) = (160, 120);
        let rect = |x0: u32, y0: u32, x1: u32, y1: u32| {
            Mask::from_fn(w, h, move |x, y| {
                (x0..x1).contains(&x) && (y0..y1).contains(&y)
            })
        };
        // Forearm from the bottom edge, a hand above it, a red cup in the hand, a white cup
        // alone on the table.
        let masks = vec![
            rect(60, 80, 80, 120),
            rect(58, 55, 82, 80),
            rect(50, 35, 70, 55),
            rect(120, 20, 140, 40),
        ];
        let grey = Rgb([200, 200, 205]);
        let colours = [grey, grey, Rgb([200, 30, 40]), Rgb([205, 205, 205])];
        let image = RgbImage::from_fn(w, h, |x, y| {
            masks
                .iter()
                .zip(colours)
                .find(|(m, _)| m.get(x, y))
                .map_or(Rgb([120, 80, 40]), |(_, c)| c)
        });
        let g = Grounder::with_segmenter(GroundingConfig::default(), Box::new(Scripted(masks)))
            .unwrap();
        let view = g.prepare_robot(&image).unwrap();
        let objects: Vec<usize> = (0..view.candidates.len())
            .filter(|&i| view.candidates[i].object)
            .collect();
        assert_eq!(objects.len(), 4);
        // Forearm and hand are the body; the cup it holds and the white cup alone are not.
        assert_eq!(
            own_body(&view, &objects, 0.5, 0.85),
            [true, true, false, false]
        );
    }

    #[test]
    fn pieces_touch_across_a_seam_and_not_beyond() {
        let a = Mask::from_fn(20, 10, |x, _| x < 5);
        let seam = Mask::from_fn(20, 10, |x, _| (6..8).contains(&x));
        let apart = Mask::from_fn(20, 10, |x, _| x >= 9);
        assert!(touches(&a, &seam) && touches(&seam, &a));
        assert!(!touches(&a, &apart));
    }
}
