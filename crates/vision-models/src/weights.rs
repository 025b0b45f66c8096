//! Checkpoints: safetensors files whose key tree is the model's struct tree.
//!
//! `scripts/setup.sh` converts the wheels' PyTorch state dicts into `weights_dir()` with their
//! key names unchanged (`scripts/convert_weights.py`). A model builds its variables under a
//! [`tch::nn::Path`] named like the checkpoint's keys, then [`Checkpoint::load_into`] copies the
//! tensors in, strictly: a missing key or a shape that differs is an error naming it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use tch::Tensor;
use tch::nn::VarStore;

use crate::error::{Result, VisionError};

/// Where converted weights live: `$GAZE2ACT_WEIGHTS`, else `$GAZE2ACT_DEPS/weights`, else
/// `~/.cache/gaze2act/deps/weights` (scripts/env.sh's default deps folder).
pub fn weights_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("GAZE2ACT_WEIGHTS") {
        return PathBuf::from(dir);
    }
    if let Some(deps) = std::env::var_os("GAZE2ACT_DEPS") {
        return PathBuf::from(deps).join("weights");
    }
    // scripts/env.sh's default for GAZE2ACT_DEPS.
    let cache = std::env::var_os("XDG_CACHE_HOME").map_or_else(
        || {
            std::env::var_os("HOME")
                .map_or_else(|| PathBuf::from("."), PathBuf::from)
                .join(".cache")
        },
        PathBuf::from,
    );
    cache.join("gaze2act/deps/weights")
}

/// A config's `weights` value: an absolute path as it is, a relative one under [`weights_dir`].
pub fn resolve(file: &Path) -> PathBuf {
    if file.is_absolute() || file.starts_with(".") || file.starts_with("..") {
        file.to_path_buf()
    } else {
        weights_dir().join(file)
    }
}

/// The tensors of one safetensors file, by key.
pub struct Checkpoint {
    pub path: PathBuf,
    pub tensors: HashMap<String, Tensor>,
}

impl Checkpoint {
    /// Reads `path` (see [`resolve`]); a missing file is [`VisionError::WeightsMissing`].
    pub fn open(model: &'static str, path: &Path, hint: &str) -> Result<Self> {
        let path = resolve(path);
        if !path.is_file() {
            return Err(VisionError::WeightsMissing {
                model,
                path,
                hint: hint.to_string(),
            });
        }
        let tensors =
            Tensor::read_safetensors(&path).map_err(|e| VisionError::WeightsMismatch {
                model,
                path: path.clone(),
                detail: format!("not a readable safetensors file ({e})"),
            })?;
        Ok(Checkpoint {
            path,
            tensors: tensors.into_iter().collect(),
        })
    }

    /// Renames keys (`f` returns the new name), for checkpoints saved under older layouts.
    pub fn rename(mut self, f: impl Fn(&str) -> String) -> Self {
        self.tensors = self.tensors.into_iter().map(|(k, v)| (f(&k), v)).collect();
        self
    }

    /// Copies a tensor into every variable of `vs`. Every variable must have a key of its shape;
    /// keys no variable uses are returned (a model may ignore parts of a checkpoint, such as a
    /// training-only head), so the caller can decide.
    pub fn load_into(&self, model: &'static str, vs: &mut VarStore) -> Result<Vec<String>> {
        let loaded = self.copy_into(model, vs, false)?;
        Ok(loaded.unused)
    }

    /// A warm start: copies the tensors that `vs` has a variable for; variables without a key
    /// keep their fresh values (a changed part of a model, trained anew). A key whose shape
    /// differs from its variable's is still an error: it means a different layout, not a part
    /// that is new.
    pub fn warm_start_into(&self, model: &'static str, vs: &mut VarStore) -> Result<WarmStart> {
        self.copy_into(model, vs, true)
    }

    fn copy_into(
        &self,
        model: &'static str,
        vs: &mut VarStore,
        allow_missing: bool,
    ) -> Result<WarmStart> {
        let mut missing = Vec::new();
        let mut wrong_shape = Vec::new();
        let variables = vs.variables();
        tch::no_grad(|| {
            for (name, var) in &variables {
                match self.tensors.get(name) {
                    None => missing.push(name.clone()),
                    Some(t) if t.size() != var.size() => wrong_shape.push(format!(
                        "{name}: file {:?}, model {:?}",
                        t.size(),
                        var.size()
                    )),
                    Some(t) => var
                        .shallow_clone()
                        .copy_(&t.to_kind(var.kind()).to_device(var.device())),
                }
            }
        });
        missing.sort();
        wrong_shape.sort();
        if (!allow_missing && !missing.is_empty()) || !wrong_shape.is_empty() {
            let mut problems = Vec::new();
            if !allow_missing && !missing.is_empty() {
                problems.push(format!(
                    "{} keys missing ({})",
                    missing.len(),
                    preview(&missing)
                ));
            }
            if !wrong_shape.is_empty() {
                problems.push(format!(
                    "{} shapes differ ({})",
                    wrong_shape.len(),
                    preview(&wrong_shape)
                ));
            }
            return Err(VisionError::WeightsMismatch {
                model,
                path: self.path.clone(),
                detail: problems.join("; "),
            });
        }
        let mut unused: Vec<String> = self
            .tensors
            .keys()
            .filter(|k| !variables.contains_key(*k))
            .cloned()
            .collect();
        unused.sort();
        Ok(WarmStart {
            fresh: missing,
            unused,
        })
    }
}

/// What [`Checkpoint::warm_start_into`] did besides copying.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct WarmStart {
    /// Variables the checkpoint has no key for: they keep their fresh values.
    pub fresh: Vec<String>,
    /// Keys no variable uses (a part of the old model that the new one dropped).
    pub unused: Vec<String>,
}

fn preview(names: &[String]) -> String {
    let shown: Vec<&str> = names.iter().take(4).map(String::as_str).collect();
    if names.len() > shown.len() {
        format!("{}, …", shown.join(", "))
    } else {
        shown.join(", ")
    }
}
