//! The memory of a MegaViews frame per component, as stacked bars (seed Fig. 3.14): pair
//! queue, node maps, fused maps, scene hierarchy, view hierarchy; one bar per run.

use std::path::Path;

use anyhow::Result;
use vastworld::image_text;
use vastworld::passes::megaviews::gpu_traverse::MemoryReport;

/// Component names and colors, in stacking order.
const PARTS: [(&str, [u8; 3]); 5] = [
    ("pair queue", [31, 119, 180]),
    ("node maps", [255, 127, 14]),
    ("fused maps", [44, 160, 44]),
    ("scene", [214, 39, 40]),
    ("view hierarchy", [148, 103, 189]),
];

fn parts(m: &MemoryReport) -> [u64; 5] {
    [m.pair_queue, m.maps, m.fused, m.scene, m.views]
}

/// Writes the bars of `runs` (label, memory) as a PNG; labels use image_text's glyphs.
pub fn memory_plot(path: &Path, runs: &[(String, MemoryReport)]) -> Result<()> {
    if runs.is_empty() {
        return Ok(());
    }
    let (w, bar, gap, ml, mt) = (960u32, 28u32, 14u32, 320i64, 70i64);
    let h = mt as u32 + runs.len() as u32 * (bar + gap) + 60;
    let mut img = vec![255u8; (w * h * 4) as usize];
    let most = runs
        .iter()
        .map(|r| parts(&r.1).iter().sum::<u64>())
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let mib = most / (1u64 << 20) as f64;
    let span = (w as i64 - ml - 140) as f64;
    let ink = [40u8, 40, 40];
    let fill = |img: &mut [u8], x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]| {
        for y in y0.max(0)..y1.min(h as i64) {
            for x in x0.max(0)..x1.min(w as i64) {
                let i = ((y as u32 * w + x as u32) * 4) as usize;
                img[i..i + 3].copy_from_slice(&c);
            }
        }
    };
    // Legend on top.
    let mut lx = 10i64;
    for (name, c) in PARTS {
        fill(&mut img, lx, 12, lx + 20, 26, c);
        image_text::draw(&mut img, w, h, lx + 26, 12, 2, ink, name);
        lx += 26 + image_text::width(name, 2) as i64 + 24;
    }
    for (i, (label, m)) in runs.iter().enumerate() {
        let y = mt + (i as u32 * (bar + gap)) as i64;
        image_text::draw(&mut img, w, h, 10, y + 7, 2, ink, label);
        let mut x = ml as f64;
        for (k, v) in parts(m).iter().enumerate() {
            let dx = *v as f64 / most * span;
            fill(
                &mut img,
                x as i64,
                y,
                (x + dx).ceil() as i64,
                y + bar as i64,
                PARTS[k].1,
            );
            x += dx;
        }
        let total = format!("{:.0} MiB", parts(m).iter().sum::<u64>() as f64 / (1u64 << 20) as f64);
        image_text::draw(
            &mut img,
            w,
            h,
            (x as i64 + 8).min(w as i64 - 120),
            y + 7,
            2,
            ink,
            &total,
        );
    }
    let axis = format!("0 - {mib:.0} MiB");
    image_text::draw(&mut img, w, h, ml, h as i64 - 40, 2, ink, &axis);
    vastworld::image_io::write_png_rgba8(path, w, h, &img)?;
    Ok(())
}
