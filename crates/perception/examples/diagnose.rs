//! Stage-by-stage diagnosis of one grounding case (development aid).
use gaze2act_messages::PixelPoint;
use gaze2act_perception::features::{cosine, extract_region};
use gaze2act_perception::{Grounder, GroundingConfig, Mask};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let ego = image::open(&a[1]).unwrap().to_rgb8();
    let robot = image::open(&a[2]).unwrap().to_rgb8();
    let gt_ego = Mask::from_gray(&image::open(&a[3]).unwrap().to_luma8());
    let gt = Mask::from_gray(&image::open(&a[4]).unwrap().to_luma8());
    let gaze = PixelPoint::new(a[5].parse().unwrap(), a[6].parse().unwrap());
    let mut config = GroundingConfig::default();
    if let Ok(t) = std::env::var("THRESH") {
        let gaze2act_perception::segment::SegmenterConfig::Graph(ref mut s) = config.segmenter;
        s.thresholds = t.split(',').map(|v| v.parse().unwrap()).collect();
    }
    let g = Grounder::new(config.clone()).unwrap();
    let view = g.prepare_robot(&robot).unwrap();
    if let Ok(d) = std::env::var("DUMP") {
        dump(&robot, &d);
    }
    let best_iou = |maximal: bool| {
        view.candidates
            .iter()
            .filter(|c| !maximal || c.maximal)
            .map(|c| c.mask.iou(&gt))
            .fold(0.0f32, f32::max)
    };
    let seg = config.segmenter.build().unwrap();
    let feats = config.features.build().unwrap();
    let refs = seg.at_point(&ego, gaze).unwrap();
    let t = std::time::Instant::now();
    let objects = seg.objects(&robot).unwrap();
    let t_obj = t.elapsed();
    let obj_iou = objects.iter().map(|m| m.iou(&gt)).fold(0.0f32, f32::max);
    // Ego objects in a window around the gaze (half the image side).
    let side = ego.width().max(ego.height()) / 2;
    let (cw, ch) = (side.min(ego.width()), side.min(ego.height()));
    let (px, py) = (gaze.u as u32, gaze.v as u32);
    let x0 = px.saturating_sub(cw / 2).min(ego.width() - cw);
    let y0 = py.saturating_sub(ch / 2).min(ego.height() - ch);
    let crop = image::imageops::crop_imm(&ego, x0, y0, cw, ch).to_image();
    let ego_objects = seg.objects(&crop).unwrap();
    let gt_crop = Mask::from_fn(cw, ch, |x, y| gt_ego.get(x + x0, y + y0));
    let ego_iou = ego_objects.iter().map(|m| m.iou(&gt_crop)).fold(0.0f32, f32::max);
    print!(
        "objects {} ({:.0?}) IoU {:.2} | ego objects {} IoU {:.2} | ",
        objects.len(),
        t_obj,
        obj_iou,
        ego_objects.len(),
        ego_iou
    );
    let ref_ious: Vec<String> = refs.iter().map(|m| format!("{:.2}", m.iou(&gt_ego))).collect();
    let describe = |m: &Mask| {
        let b = m.bbox().unwrap();
        let pad = (b.width().max(b.height()) as f32 * 0.5).ceil() as u32;
        let region = gaze2act_messages::PixelBox {
            x0: b.x0.saturating_sub(pad),
            y0: b.y0.saturating_sub(pad),
            x1: (b.x1 + pad).min(ego.width()),
            y1: (b.y1 + pad).min(ego.height()),
        };
        let side = b.width().max(b.height()).max(1) as f32;
        let zoom = (config.ego_cells_across * feats.patch_px() as f32 / side).clamp(0.25, 8.0);
        let map = extract_region(feats.as_ref(), &ego, region, zoom).unwrap();
        map.masked_mean(m, config.min_cell_coverage)
    };
    // Oracle reference: the ground-truth ego mask; rank candidates (maximal) by cosine.
    let rank = |f: &[f32]| {
        let mut s: Vec<(f32, f32, bool)> = view
            .candidates
            .iter()
            .map(|c| (cosine(f, &c.feature), c.mask.iou(&gt), c.maximal))
            .collect();
        s.sort_by(|x, y| y.0.total_cmp(&x.0));
        let top: Vec<String> = s
            .iter()
            .filter(|x| x.2)
            .take(4)
            .map(|x| format!("{:.3}/{:.2}", x.0, x.1))
            .collect();
        top.join(" ")
    };
    let oracle = describe(&gt_ego).map(|f| rank(&f)).unwrap_or_default();
    println!(
        "cands {} maximal {} bestIoU {:.2} bestMaxIoU {:.2} | refs {:?} | oracle-ref top(cos/iou): {}",
        view.candidates.len(),
        view.candidates.iter().filter(|c| c.maximal).count(),
        best_iou(false),
        best_iou(true),
        ref_ious,
        oracle
    );
}

/// `DUMP=dir`: the label maps of the robot image as false-colour PNGs.
#[allow(dead_code)]
pub fn dump(robot: &image::RgbImage, dir: &str) {
    use gaze2act_perception::segment::{GraphSegmenter, GraphSegmenterConfig};
    let s = GraphSegmenter::new(GraphSegmenterConfig::default()).unwrap();
    let maps = s.label_maps(robot, (0, 0), robot.dimensions()).unwrap();
    for (i, m) in maps.iter().enumerate() {
        let img = image::RgbImage::from_fn(m.width as u32, m.height as u32, |x, y| {
            let l = m.labels[y as usize * m.width + x as usize];
            if Some(l) == m.background {
                return image::Rgb([0, 0, 0]);
            }
            let h = l.wrapping_mul(2654435761);
            image::Rgb([(h >> 8) as u8, (h >> 16) as u8, (h >> 24) as u8])
        });
        img.save(format!("{dir}/labels{i}.png")).unwrap();
    }
    let objects = gaze2act_perception::segment::Segmenter::objects(&s, robot).unwrap();
    let mut img = robot.clone();
    for (k, m) in objects.iter().enumerate() {
        let h = (k as u32 + 1).wrapping_mul(2654435761);
        for (x, y, p) in img.enumerate_pixels_mut() {
            if m.get(x, y) {
                *p = image::Rgb([(h >> 8) as u8, (h >> 16) as u8, (h >> 24) as u8]);
            }
        }
    }
    img.save(format!("{dir}/objects.png")).unwrap();
}
