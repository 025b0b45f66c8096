# configs/perception-sim-sam.yml with a coarse second automatic pass (crates/perception/src/segment/sim_sam.rs,
# `coarse_input_size`): the robot frame embedded again at 480 px, 12 clicks along its longer side,
# for objects wider than a decoder window at 576 px (placement bowls), clicking only where the
# first pass found nothing. Over the object-level suite's three draws a candidate of IoU ≥ 0.5
# exists for 162 of 168 gazed objects (hand contact 18/18) against 157 (16/18), but the
# automatic call takes ~335 ms against ~220 ms, and selection is 137 correct, 18 wrong against
# 139 and 15: the `scene:` settings were fitted to the one-pass candidates. README, "Learned
# segmentation".
extends: perception-sim-sam.yml
grounding:
  segmenter: { backend: sim_sam, model: models/sim-sam, coarse_input_size: 480 }
