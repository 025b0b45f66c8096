//! `report.png`: the loss curves (training and held-out) and the held-out mask IoU by category.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, Result, bail};
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::report::Report;

/// Debian's fonts-dejavu-core (scripts/setup.sh installs it).
const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

fn register_font() -> Result<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let bytes = std::fs::read(FONT).map_err(|e| {
            format!("{FONT}: {e} (install Debian's fonts-dejavu-core; scripts/setup.sh does)")
        })?;
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            Box::leak(bytes.into_boxed_slice()),
        )
        .map_err(|_| format!("{FONT} is not a usable font"))
    })
    .clone()
    .map_err(anyhow::Error::msg)
}

pub fn draw(report: &Report, path: &Path) -> Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(700);
    let train: Vec<(f64, f64)> = report
        .curve
        .train
        .iter()
        .map(|(s, l)| (*s as f64, l.total.max(1e-4)))
        .collect();
    let held: Vec<(f64, f64)> = report
        .curve
        .held_out
        .iter()
        .map(|(s, l)| (*s as f64, l.total.max(1e-4)))
        .collect();
    if train.is_empty() {
        bail!("no training steps to plot");
    }
    let x_max = train.last().map_or(1.0, |p| p.0).max(1.0);
    let y_max = train.iter().chain(&held).map(|p| p.1).fold(0.0, f64::max) * 1.1;
    let y_min = train
        .iter()
        .chain(&held)
        .map(|p| p.1)
        .fold(f64::MAX, f64::min)
        * 0.9;
    let mut chart = ChartBuilder::on(&left)
        .caption(
            "SimSam training loss (the configured mask loss + IoU MSE)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..x_max, (y_min..y_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc("loss")
        .label_style(("sans-serif", 14))
        .draw()?;
    chart
        .draw_series(LineSeries::new(train, &BLUE))?
        .label("training (25-step means)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart
        .draw_series(LineSeries::new(held.clone(), RED.stroke_width(2)))?
        .label("held-out")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart.draw_series(held.iter().map(|p| Circle::new(*p, 3, RED.filled())))?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;

    // Held-out IoU by category: robot candidates ≥ 0.5 (fraction) and ego click median IoU.
    let rows: Vec<(String, f64, f64)> = report
        .held_out
        .iter()
        .map(|(k, s)| {
            (
                format!("{k} ({})", s.objects),
                s.candidate_at_05.unwrap_or(0.0),
                f64::from(s.point_iou_median.unwrap_or(0.0)),
            )
        })
        .collect();
    let n = rows.len().max(1);
    let mut bars = ChartBuilder::on(&right)
        .caption(
            "held-out: robot candidate IoU≥0.5 | ego click median IoU",
            ("sans-serif", 16),
        )
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(150)
        .build_cartesian_2d(0f64..1f64, 0f64..n as f64)?;
    bars.configure_mesh()
        .disable_y_mesh()
        .y_labels(0)
        .label_style(("sans-serif", 12))
        .draw()?;
    for (i, (label, robot, ego)) in rows.iter().enumerate() {
        let y = (n - 1 - i) as f64;
        bars.draw_series(std::iter::once(Rectangle::new(
            [(0.0, y + 0.52), (*robot, y + 0.9)],
            BLUE.filled(),
        )))?;
        bars.draw_series(std::iter::once(Rectangle::new(
            [(0.0, y + 0.1), (*ego, y + 0.48)],
            GREEN.filled(),
        )))?;
        bars.draw_series(std::iter::once(Text::new(
            label.clone(),
            (-0.02, y + 0.7),
            ("sans-serif", 12).into_font().color(&BLACK).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Right,
                    plotters::style::text_anchor::VPos::Center,
                ),
            ),
        )))?;
    }
    root.present().context("writing the plot")?;
    Ok(())
}
