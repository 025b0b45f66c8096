//! The object library: look-alikes of the paper's task objects, one MJCF template each
//! (`assets/objects/<kind>.xml`).

use serde::{Deserialize, Serialize};

/// Which look-alike model an object uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// Cup with a rim and a handle (parts: body, rim, handle).
    Cup,
    /// Translucent drinking glass (parts: body, base).
    Glass,
    /// Bottle (parts: body, neck, cap).
    Bottle,
    /// Round bread bun (parts: top).
    Bun,
    /// Croissant.
    Croissant,
    /// Round fruit (parts: body, stem).
    Fruit,
    /// Crumpled paper ball.
    PaperBall,
    /// Hammer lying on the table (parts: handle, neck, head).
    Hammer,
    /// Bowl, a placement target (parts: inside).
    Bowl,
    /// Open-top bin, a placement target (parts: inside).
    Bin,
}

impl ObjectKind {
    /// The YAML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Cup => "cup",
            Self::Glass => "glass",
            Self::Bottle => "bottle",
            Self::Bun => "bun",
            Self::Croissant => "croissant",
            Self::Fruit => "fruit",
            Self::PaperBall => "paper_ball",
            Self::Hammer => "hammer",
            Self::Bowl => "bowl",
            Self::Bin => "bin",
        }
    }

    /// Named parts, as they appear in labels (`<object>/<part>`) and gaze targets.
    pub fn parts(self) -> &'static [&'static str] {
        match self {
            Self::Cup => &["body", "rim", "handle"],
            Self::Glass => &["body", "base"],
            Self::Bottle => &["body", "neck", "cap"],
            Self::Bun => &["top"],
            Self::Croissant | Self::PaperBall => &[],
            Self::Fruit => &["body", "stem"],
            Self::Hammer => &["handle", "neck", "head"],
            Self::Bowl | Self::Bin => &["inside"],
        }
    }

    /// The part the gaze goes to when a target names only the object; `None`: the object's
    /// first geom.
    pub fn main_part(self) -> Option<&'static str> {
        match self {
            Self::Cup | Self::Glass | Self::Bottle | Self::Fruit => Some("body"),
            Self::Hammer => Some("handle"),
            Self::Bowl | Self::Bin => Some("inside"),
            Self::Bun | Self::Croissant | Self::PaperBall => None,
        }
    }

    /// Default main and secondary colours.
    pub fn default_colours(self) -> ([f32; 4], [f32; 4]) {
        match self {
            Self::Cup => ([0.20, 0.35, 0.80, 1.0], [0.95, 0.95, 0.95, 1.0]),
            Self::Glass => ([0.80, 0.90, 0.95, 0.30], [0.80, 0.90, 0.95, 0.50]),
            Self::Bottle => ([0.75, 0.90, 0.85, 0.35], [0.15, 0.45, 0.80, 1.0]),
            Self::Bun => ([0.85, 0.62, 0.32, 1.0], [0.96, 0.88, 0.66, 1.0]),
            Self::Croissant => ([0.80, 0.55, 0.25, 1.0], [0.68, 0.43, 0.18, 1.0]),
            Self::Fruit => ([0.70, 0.10, 0.12, 1.0], [0.30, 0.25, 0.10, 1.0]),
            Self::PaperBall => ([0.95, 0.95, 0.92, 1.0], [0.86, 0.86, 0.82, 1.0]),
            Self::Hammer => ([0.60, 0.40, 0.20, 1.0], [0.50, 0.50, 0.55, 1.0]),
            Self::Bowl => ([0.92, 0.92, 0.90, 1.0], [0.80, 0.80, 0.78, 1.0]),
            Self::Bin => ([0.20, 0.60, 0.30, 1.0], [0.15, 0.45, 0.22, 1.0]),
        }
    }

    /// The MJCF template with `{name}`, `{pos}`, `{euler}`, `{rgba}`, `{rgba2}`, `{mat}` markers.
    pub(crate) fn template(self) -> &'static str {
        match self {
            Self::Cup => include_str!("../assets/objects/cup.xml"),
            Self::Glass => include_str!("../assets/objects/glass.xml"),
            Self::Bottle => include_str!("../assets/objects/bottle.xml"),
            Self::Bun => include_str!("../assets/objects/bun.xml"),
            Self::Croissant => include_str!("../assets/objects/croissant.xml"),
            Self::Fruit => include_str!("../assets/objects/fruit.xml"),
            Self::PaperBall => include_str!("../assets/objects/paper_ball.xml"),
            Self::Hammer => include_str!("../assets/objects/hammer.xml"),
            Self::Bowl => include_str!("../assets/objects/bowl.xml"),
            Self::Bin => include_str!("../assets/objects/bin.xml"),
        }
    }

    /// Every kind, for tests and docs.
    pub const ALL: [ObjectKind; 10] = [
        Self::Cup,
        Self::Glass,
        Self::Bottle,
        Self::Bun,
        Self::Croissant,
        Self::Fruit,
        Self::PaperBall,
        Self::Hammer,
        Self::Bowl,
        Self::Bin,
    ];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn templates_name_every_declared_part() {
        for kind in ObjectKind::ALL {
            let template = kind.template();
            for part in kind.parts() {
                assert!(
                    template.contains(&format!("\"{{name}}/{part}\""))
                        || template.contains(&format!("\"{{name}}/{part}#")),
                    "{} template lacks part {part}",
                    kind.as_str()
                );
            }
            if let Some(main) = kind.main_part() {
                assert!(kind.parts().contains(&main));
            }
        }
    }
}
