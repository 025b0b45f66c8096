//! Offscreen rendering of one camera (RGB) through MuJoCo's EGL renderer.

use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;

use crate::error::SimError;

/// A row-major RGB8 image (3 bytes per pixel, top-left first).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// Saves the image as PNG (for inspection).
    pub fn save_png(&self, path: impl AsRef<std::path::Path>) -> Result<(), image::ImageError> {
        image::save_buffer(
            path,
            &self.data,
            self.width,
            self.height,
            image::ExtendedColorType::Rgb8,
        )
    }
}

/// The geom group of the G1's collision meshes, which duplicate its visual meshes; never drawn.
const COLLISION_GROUP: usize = 0;

/// The geom group the G1's torso, pelvis and legs are moved to: drawn by the ego camera only.
/// They lie outside the robot head camera's view cone (below and behind it), and skipping their
/// ~210k triangles roughly halves the robot render on a CPU rasteriser.
pub(crate) const BODY_GROUP: usize = 3;

/// Which camera a renderer serves (decides the drawn geom groups).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CameraKind {
    Ego,
    Robot,
}

impl CameraKind {
    fn name(self) -> &'static str {
        match self {
            Self::Ego => "ego",
            Self::Robot => "robot",
        }
    }
}

/// Renders one fixed model camera at a fixed size.
pub(crate) struct CameraRenderer {
    renderer: MjRenderer,
    camera: &'static str,
    width: u32,
    height: u32,
}

impl std::fmt::Debug for CameraRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraRenderer")
            .field("camera", &self.camera)
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

impl CameraRenderer {
    /// A renderer for the model camera `camera_id`.
    pub(crate) fn new(
        model: &MjModel,
        kind: CameraKind,
        camera_id: usize,
        width: u32,
        height: u32,
    ) -> Result<Self, SimError> {
        let camera = kind.name();
        let mut renderer = MjRenderer::builder()
            .width(width)
            .height(height)
            .rgb(true)
            .depth(false)
            .camera(MjvCamera::new_fixed(camera_id))
            .build(model)
            .map_err(|e| renderer_error(camera, &e))?;
        let groups = &mut renderer.opts_mut().geomgroup;
        groups[COLLISION_GROUP] = 0;
        groups[BODY_GROUP] = u8::from(kind == CameraKind::Ego);
        Ok(Self {
            renderer,
            camera,
            width,
            height,
        })
    }

    /// Renders the current state of `data` (after `forward`).
    pub(crate) fn render(&mut self, data: &mut MjData<Box<MjModel>>) -> Result<RgbImage, SimError> {
        self.renderer
            .sync_data(data)
            .map_err(|e| renderer_error(self.camera, &e))?;
        self.renderer
            .render()
            .map_err(|e| renderer_error(self.camera, &e))?;
        let rgb = self.renderer.rgb_flat().ok_or_else(|| SimError::Renderer {
            camera: self.camera,
            message: "RGB rendering is disabled".into(),
        })?;
        Ok(RgbImage {
            width: self.width,
            height: self.height,
            data: rgb.to_vec(),
        })
    }
}

fn renderer_error(camera: &'static str, error: &RendererError) -> SimError {
    let mut message = error.to_string();
    let mut source = std::error::Error::source(error);
    while let Some(inner) = source {
        message.push_str(": ");
        message.push_str(&inner.to_string());
        source = inner.source();
    }
    SimError::Renderer { camera, message }
}
