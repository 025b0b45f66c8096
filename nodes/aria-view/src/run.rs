//! The event loop, and [`ViewStage`]: what one input turns into, without dora.

use std::collections::VecDeque;

use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream};
use gaze2act_aria::{AriaCalibration, EyeGaze, FrameAligner, GazeProjector};
use gaze2act_messages::{Encoded, Gaze, Image, Message};
use gaze2act_node_env::events::{Next, next_in_arrival_order};

use crate::config::ViewConfig;

pub const IMAGE: &str = "image";
pub const RAW_GAZE: &str = "raw_gaze";
pub const CALIBRATION: &str = "calibration";
pub const EGO_IMAGE: &str = "ego_image";
pub const GAZE: &str = "gaze";

/// What is held while no calibration has come: dora keeps order per output, not across them,
/// so the first frames and samples can overtake the calibration sent before them.
const MAX_EARLY: usize = 300;

/// A message to send.
#[derive(Debug)]
pub enum Out {
    EgoImage(Image),
    Gaze(Gaze),
}

#[derive(Debug)]
enum Early {
    Frame(Image),
    Gaze(EyeGaze),
}

/// Counts for the closing log line.
#[derive(Debug, Default, Clone, Copy)]
pub struct Counts {
    pub frames: u64,
    pub gaze: u64,
    /// Gaze outside the camera's valid image circle (the user looked past the RGB view).
    pub gaze_out_of_view: u64,
    pub gaze_without_frame: u64,
    pub dropped: u64,
}

pub struct ViewStage {
    config: ViewConfig,
    projector: Option<GazeProjector>,
    aligner: FrameAligner<Gaze>,
    early: VecDeque<Early>,
    /// The ego frames' `frame_id`, which gaze samples name.
    frame_id: String,
    pub counts: Counts,
}

impl ViewStage {
    pub fn new(config: ViewConfig) -> anyhow::Result<Self> {
        let aligner = FrameAligner::new(config.max_skew.as_nanos() as u64);
        let mut stage = Self {
            projector: None,
            aligner,
            early: VecDeque::new(),
            frame_id: "aria/camera-rgb".into(),
            counts: Counts::default(),
            config,
        };
        if let Some((path, calibration)) = stage.config.calibration.clone() {
            tracing::info!(path = %path.display(), "calibration from env CALIB; the calibration topic is ignored");
            stage.projector = Some(stage.projector_for(calibration)?);
        }
        Ok(stage)
    }

    fn projector_for(&self, calibration: AriaCalibration) -> anyhow::Result<GazeProjector> {
        Ok(GazeProjector::new(
            calibration,
            self.config.orientation,
            self.config.default_depth_m,
        )?)
    }

    pub fn on_calibration(&mut self, calibration: AriaCalibration) -> anyhow::Result<Vec<Out>> {
        if self.config.calibration.is_some() {
            return Ok(Vec::new());
        }
        let unchanged = self
            .projector
            .as_ref()
            .is_some_and(|p| p.calibration() == &calibration);
        if unchanged {
            return Ok(Vec::new());
        }
        tracing::info!(
            device = calibration.device.as_deref().unwrap_or("unknown"),
            width = calibration.rgb.width,
            height = calibration.rgb.height,
            orientation = ?self.config.orientation,
            "calibration received"
        );
        self.projector = Some(self.projector_for(calibration)?);
        let mut out = Vec::new();
        for early in std::mem::take(&mut self.early) {
            match early {
                Early::Frame(frame) => out.extend(self.on_frame(frame)),
                Early::Gaze(gaze) => out.extend(self.on_gaze(gaze)),
            }
        }
        Ok(out)
    }

    pub fn on_frame(&mut self, frame: Image) -> Vec<Out> {
        let Some(projector) = &self.projector else {
            self.hold(Early::Frame(frame));
            return Vec::new();
        };
        let (stamp_ns, seq) = (frame.stamp_ns, frame.seq);
        let turned = match projector.view().frame(frame) {
            Ok(f) => f,
            Err(e) => {
                self.counts.dropped += 1;
                tracing::warn!(error = %e, "ego frame dropped");
                return Vec::new();
            }
        };
        let turned = match self.config.jpeg_quality {
            None => turned,
            Some(q) => match Image::jpeg_from_rgb8(
                turned.width,
                turned.height,
                &turned.data,
                q,
                turned.frame_id.clone(),
                stamp_ns,
                seq,
            ) {
                Ok(jpeg) => jpeg,
                Err(e) => {
                    self.counts.dropped += 1;
                    tracing::warn!(error = %e, seq, "ego frame dropped (JPEG needs rgb8 frames)");
                    return Vec::new();
                }
            },
        };
        self.frame_id.clone_from(&turned.frame_id);
        self.counts.frames += 1;
        let mut out = vec![Out::EgoImage(turned)];
        let released = self.aligner.push_frame(stamp_ns, seq);
        out.extend(self.release(released));
        out
    }

    pub fn on_gaze(&mut self, sample: EyeGaze) -> Vec<Out> {
        let Some(projector) = &self.projector else {
            self.hold(Early::Gaze(sample));
            return Vec::new();
        };
        let Some(point) = projector.pixel(&sample) else {
            self.counts.gaze_out_of_view += 1;
            tracing::debug!(?sample, "gaze outside the RGB camera's view");
            return Vec::new();
        };
        let gaze = Gaze {
            point,
            stamp_ns: sample.stamp_ns,
            confidence: sample.confidence,
            ego_seq: None,
            frame_id: Some(self.frame_id.clone()),
        };
        let released = self.aligner.push_gaze(sample.stamp_ns, gaze);
        self.release(released)
    }

    /// End of stream: what still waits for a later frame goes out against the frames known.
    pub fn flush(&mut self) -> Vec<Out> {
        let released = self.aligner.flush();
        self.release(released)
    }

    fn release(&mut self, aligned: Vec<gaze2act_aria::Aligned<Gaze>>) -> Vec<Out> {
        aligned
            .into_iter()
            .map(|a| {
                self.counts.gaze += 1;
                if a.ego_seq.is_none() {
                    self.counts.gaze_without_frame += 1;
                }
                Out::Gaze(Gaze {
                    ego_seq: a.ego_seq,
                    ..a.item
                })
            })
            .collect()
    }

    fn hold(&mut self, early: Early) {
        if self.early.is_empty() {
            tracing::info!("waiting for the calibration topic before sending the ego view");
        }
        self.early.push_back(early);
        if self.early.len() > MAX_EARLY {
            self.early.pop_front();
            self.counts.dropped += 1;
            if self.counts.dropped == 1 {
                tracing::warn!(
                    "no calibration after {MAX_EARLY} messages: dropping the oldest (connect \
                     aria-capture/calibration, or set CALIB to a calibration file)"
                );
            }
        }
    }
}

pub fn run(mut node: DoraNode, mut events: EventStream, config: &ViewConfig) -> anyhow::Result<()> {
    let mut stage = ViewStage::new(config.clone())?;
    let ego_out = DataId::from(EGO_IMAGE.to_owned());
    let gaze_out = DataId::from(GAZE.to_owned());
    let send = |node: &mut DoraNode, outs: Vec<Out>| -> anyhow::Result<()> {
        for out in outs {
            let (id, encoded): (&DataId, Result<Encoded, _>) = match &out {
                Out::EgoImage(frame) => (&ego_out, frame.encode()),
                Out::Gaze(gaze) => (&gaze_out, gaze.encode()),
            };
            match encoded {
                Ok(e) => gaze2act_node_env::send(node, id, e.parameters, e.array)?,
                Err(e) => tracing::warn!(error = %e, output = %id, "not sent"),
            }
        }
        Ok(())
    };
    tracing::info!(?config.orientation, default_depth_m = config.default_depth_m, "aria-view ready");
    let mut closed_frames = false;
    loop {
        let event = match next_in_arrival_order(&mut events, None) {
            Next::Event(event) => event,
            Next::TimedOut => continue,
            Next::Ended => break,
        };
        match event {
            Event::Input { id, metadata, data } => {
                let array = data.as_array().as_ref();
                let params = &metadata.parameters;
                let outs = match id.as_str() {
                    IMAGE => match Image::decode(IMAGE, array, params) {
                        Ok(frame) => stage.on_frame(frame),
                        Err(e) => {
                            tracing::warn!(error = %e, "frame dropped");
                            Vec::new()
                        }
                    },
                    RAW_GAZE => match EyeGaze::decode(RAW_GAZE, array, params) {
                        Ok(sample) => stage.on_gaze(sample),
                        Err(e) => {
                            tracing::warn!(error = %e, "gaze sample dropped");
                            Vec::new()
                        }
                    },
                    CALIBRATION => match AriaCalibration::decode(CALIBRATION, array, params) {
                        Ok(c) => stage.on_calibration(c).unwrap_or_else(|e| {
                            tracing::error!(error = %e, "calibration refused");
                            Vec::new()
                        }),
                        Err(e) => {
                            tracing::error!(error = %e, "calibration dropped");
                            Vec::new()
                        }
                    },
                    other => {
                        tracing::warn!(input = other, "ignoring unexpected input");
                        Vec::new()
                    }
                };
                send(&mut node, outs)?;
            }
            Event::InputClosed { id } => {
                tracing::debug!(input = %id, "input closed");
                if id.as_str() != CALIBRATION {
                    send(&mut node, stage.flush())?;
                }
                if id.as_str() == IMAGE {
                    closed_frames = true;
                }
            }
            Event::Stop(_) => break,
            Event::Error(e) => tracing::warn!(error = %e, "dora event error"),
            other => tracing::debug!(event = ?other, "ignoring event"),
        }
    }
    send(&mut node, stage.flush())?;
    if closed_frames {
        std::thread::sleep(config.linger);
    }
    let c = stage.counts;
    tracing::info!(
        frames = c.frames,
        gaze = c.gaze,
        gaze_out_of_view = c.gaze_out_of_view,
        gaze_without_frame = c.gaze_without_frame,
        dropped = c.dropped,
        "aria-view finished"
    );
    Ok(())
}
