//! Checkpoints: the head's tensors in safetensors (bf16 or f32), under GR00T's names, and
//! parameter counts per module.

use std::collections::BTreeMap;
use std::path::Path;

use tch::Tensor;

use crate::{ActionHead, PolicyError};

/// Writes every parameter of `head` to `path` (safetensors, the head's own element type).
pub fn save(head: &ActionHead, path: &Path) -> Result<(), PolicyError> {
    let vars = head.var_store().variables();
    let mut named: Vec<(String, Tensor)> = vars.into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    Tensor::write_safetensors(&named, path).map_err(|e| PolicyError::Checkpoint {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// What [`load`] did.
#[derive(Debug, Default, PartialEq)]
pub struct LoadReport {
    /// Parameters read from the file.
    pub loaded: usize,
    /// Gaze-branch parameters the file lacks (a GR00T checkpoint has none): left as
    /// initialised, which for the zero-initialised output makes the head the checkpoint's own.
    pub gaze_initialised: Vec<String>,
    /// Parameters outside `action_head.` (the built-in backbone and object encoder a policy
    /// keeps in the same store) the file lacks: left as initialised. A GR00T checkpoint has
    /// none; [`crate::Policy::load`] refuses a checkpoint that misses any.
    pub others_initialised: Vec<String>,
    /// Tensors in the file that the head has no use for (a full GR00T checkpoint's backbone).
    pub unused: usize,
}

/// Loads `path` (safetensors, bf16/f16/f32) into `head`, converting to the head's element type.
/// Every non-gaze parameter must be in the file with the right shape; the error lists what is
/// missing or mismatched.
pub fn load(head: &mut ActionHead, path: &Path) -> Result<LoadReport, PolicyError> {
    let fail = |reason: String| PolicyError::Checkpoint {
        path: path.display().to_string(),
        reason,
    };
    let file: BTreeMap<String, Tensor> = Tensor::read_safetensors(path)
        .map_err(|e| fail(e.to_string()))?
        .into_iter()
        .collect();
    let vars = head.var_store().variables();
    let head_prefix = format!("{}.", crate::PREFIX);
    let mut report = LoadReport::default();
    let (mut missing, mut mismatched) = (Vec::new(), Vec::new());
    for (name, var) in &vars {
        match file.get(name) {
            Some(src) if src.size() != var.size() => mismatched.push(format!(
                "{name}: file {:?}, head {:?}",
                src.size(),
                var.size()
            )),
            Some(_) => {}
            None if ActionHead::is_gaze_parameter(name) => {
                report.gaze_initialised.push(name.clone())
            }
            None if !name.starts_with(&head_prefix) => report.others_initialised.push(name.clone()),
            None => missing.push(name.clone()),
        }
    }
    if !missing.is_empty() || !mismatched.is_empty() {
        missing.sort();
        let shown: Vec<&String> = missing.iter().take(8).collect();
        return Err(fail(format!(
            "{} parameters missing (e.g. {shown:?}), {} of the wrong shape {mismatched:?}: is it a checkpoint of this config?",
            missing.len(),
            mismatched.len()
        )));
    }
    let kind = head.kind();
    tch::no_grad(|| {
        for (name, var) in &vars {
            if let Some(src) = file.get(name) {
                let mut var = var.shallow_clone();
                var.copy_(&src.to_kind(kind).to_device(var.device()));
                report.loaded += 1;
            }
        }
    });
    report.unused = file.keys().filter(|k| !vars.contains_key(*k)).count();
    report.gaze_initialised.sort();
    report.others_initialised.sort();
    Ok(report)
}

/// Parameter counts by module: the first two name components under `action_head.`
/// (`model.transformer_blocks`, `action_encoder.W2`, …), plus `total` and `gaze_branch`.
pub fn parameter_counts(head: &ActionHead) -> BTreeMap<String, i64> {
    let mut counts = BTreeMap::new();
    for (name, var) in head.var_store().variables() {
        let n = var.numel() as i64;
        let rest = name
            .strip_prefix(&format!("{}.", crate::PREFIX))
            .unwrap_or(&name);
        let module: Vec<&str> = rest.split('.').take(2).collect();
        *counts.entry(module.join(".")).or_insert(0) += n;
        *counts.entry("total".to_owned()).or_insert(0) += n;
        if ActionHead::is_gaze_parameter(&name) {
            *counts.entry("gaze_branch".to_owned()).or_insert(0) += n;
        }
    }
    counts
}
