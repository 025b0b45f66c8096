//! `aria-view`: the Rust half of the Aria side. It takes what `nodes/aria-capture` measured —
//! RGB frames in the sensor's orientation, raw eye gaze, the RGB calibration — and sends the
//! ego view the rest of the pipeline reads: frames in the configured orientation (upright by
//! default) and gaze in those frames' pixels, each sample naming its frame (`ego_seq`).
//! See README.md; the geometry is `gaze2act_aria`.

mod config;
mod run;

fn main() -> anyhow::Result<()> {
    gaze2act_node_env::init_logging();
    let config = config::ViewConfig::from_env()?;
    let (node, events) = gaze2act_node_env::init_node()?;
    run::run(node, events, &config)
}
