//! The seed's Tables 2.1–2.4 computed on one of our DAGs (`vastworld stats --tables`).
//!
//! Sizes are bytes of the structures as we store them (the palette directory entry is 128
//! bits, materials 32 bits; see [`super::palette`]). Colors are measured against the
//! file's colors: for a lossless (24-bit) build those are the exact voxel colors.

use serde::Serialize;

use super::Dag;
use super::encode::{self, CdagOptions};
use super::palette;
use super::quantize::{self, ColorQuantizer, Quality};

#[derive(Clone, Debug, Serialize)]
pub struct Table21 {
    pub dag_voxels: u64,
    pub dag_bytes: u64,
    pub with_offsets_bytes: u64,
    pub svo_nodes_lambda_upper: u64,
    pub distinct_colors_lambda: u64,
    pub attribute_bytes: u64,
    pub material_indices_bytes: u64,
    pub palette_bytes: u64,
    /// PC / A.
    pub compression_rate: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct QuantRow {
    pub bits: u32,
    /// Palette-compressed size of the quantized array.
    pub palette_bytes: u64,
    /// PC / the 24-bit (colors) or 32-bit (normals) attribute array.
    pub compression_rate: f64,
    pub quality: Quality,
}

#[derive(Clone, Debug, Serialize)]
pub struct Table24Row {
    pub structure: String,
    pub nodes: u64,
    pub bytes: u64,
    pub bytes_per_svo_voxel: f64,
    /// Size relative to the SVO.
    pub rate_vs_svo: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Tables {
    pub levels: u32,
    pub table_2_1: Table21,
    pub table_2_2_colors: Vec<QuantRow>,
    pub table_2_2_normals: Vec<QuantRow>,
    pub table_2_3: Vec<(String, u64)>,
    pub table_2_4: Vec<Table24Row>,
}

fn pc_bytes(values: &[u32]) -> Result<u64, String> {
    palette::compress(values)
        .map(|p| p.size_bytes())
        .map_err(|e| e.to_string())
}

/// All four tables; `color_bits` / `normal_bits` are Table 2.2's rows (the seed: 24, 14, 12
/// and 32, 12), and "ours" in Table 2.4 uses all geometry compressions and `ours_color_bits`.
pub fn tables(dag: &Dag, color_bits: &[u32], normal_bits: &[u32], ours_color_bits: u32) -> Result<Tables, String> {
    let t = encode::table_2_1_sizes(dag, 24).map_err(|e| e.to_string())?;
    let colors = &dag.attributes.colors;
    let pc = pc_bytes(colors)?;
    let table_2_1 = Table21 {
        dag_voxels: t.dag_nodes,
        dag_bytes: t.dag_bytes,
        with_offsets_bytes: t.with_offsets_bytes,
        svo_nodes_lambda_upper: t.svo_nodes,
        distinct_colors_lambda: t.distinct_colors,
        attribute_bytes: t.attribute_bytes,
        material_indices_bytes: t.material_bytes,
        palette_bytes: pc,
        compression_rate: pc as f64 / t.attribute_bytes.max(1) as f64,
    };
    let hist = quantize::histogram(colors);
    let mut color_rows = Vec::new();
    let mut ours_colors = pc;
    for &bits in color_bits {
        let q = ColorQuantizer::from_histogram(&hist, bits)?;
        let quality = quantize::color_quality(&hist, &q);
        let quantized: Vec<u32> = colors.iter().map(|&c| q.apply(c)).collect();
        let bytes = pc_bytes(&quantized)?;
        if bits == ours_color_bits {
            ours_colors = bytes;
        }
        color_rows.push(QuantRow {
            bits,
            palette_bytes: bytes,
            compression_rate: bytes as f64 / t.attribute_bytes.max(1) as f64,
            quality,
        });
    }
    let normals = &dag.attributes.normals;
    let mut normal_rows = Vec::new();
    for &bits in normal_bits {
        quantize::check_normal_bits(bits)?;
        let quantized: Vec<u32> = normals.iter().map(|&n| quantize::quantize_normal(n, bits)).collect();
        let quality = quantize::quality(&[], &[], normals, &quantized);
        let bytes = pc_bytes(&quantized)?;
        normal_rows.push(QuantRow {
            bits,
            palette_bytes: bytes,
            compression_rate: bytes as f64 / (4 * normals.len()).max(1) as f64,
            quality,
        });
    }
    let table_2_3 = encode::table_2_3(dag).map_err(|e| e.to_string())?;
    let cmp = encode::comparison_sizes(dag, &CdagOptions::default()).map_err(|e| e.to_string())?;
    let voxels = dag.svo_node_count().max(1) as f64;
    let svo = cmp.svo_bytes.max(1) as f64;
    let row = |name: &str, nodes: u64, bytes: u64| Table24Row {
        structure: name.to_string(),
        nodes,
        bytes,
        bytes_per_svo_voxel: bytes as f64 / voxels,
        rate_vs_svo: bytes as f64 / svo,
    };
    let table_2_4 = vec![
        row("SVO (24-bit colors)", cmp.svo_nodes, cmp.svo_bytes),
        row("PSVO (24-bit colors)", cmp.svo_nodes, cmp.psvo_bytes),
        row("CDAG (24-bit colors)", cmp.cdag.node_count(), cmp.cdag.bytes),
        row(
            &format!("ours (all geometry + {ours_color_bits}-bit PC colors)"),
            cmp.dag_nodes,
            cmp.geometry_bytes + ours_colors,
        ),
    ];
    Ok(Tables {
        levels: dag.levels,
        table_2_1,
        table_2_2_colors: color_rows,
        table_2_2_normals: normal_rows,
        table_2_3,
        table_2_4,
    })
}

fn mb(b: u64) -> String {
    format!("{:.3} MB", b as f64 / 1e6)
}

/// The tables as text.
pub fn print(t: &Tables) {
    let a = &t.table_2_1;
    println!(
        "Table 2.1 — decoupling and palette compression (24-bit colors), L = {}",
        t.levels
    );
    println!("  DAG voxels (nodes)  {}", a.dag_voxels);
    println!("  DAG size            {}", mb(a.dag_bytes));
    println!("  with offsets        {}", mb(a.with_offsets_bytes));
    println!("  Λ                   {}", a.svo_nodes_lambda_upper);
    println!("  λ                   {}", a.distinct_colors_lambda);
    println!("  A                   {}", mb(a.attribute_bytes));
    println!("  Ã + M               {}", mb(a.material_indices_bytes));
    println!("  PC                  {}", mb(a.palette_bytes));
    println!("  compression rate    {:.1}%", 100.0 * a.compression_rate);
    println!("Table 2.2 — quantization (palette-compressed sizes and errors)");
    for r in &t.table_2_2_colors {
        let q = &r.quality;
        println!(
            "  {:>2}-bit colors   {:>14}  {:>5.1}%  RGB mean {:.2}/{:.2}/{:.2} max {}/{}/{}  ΔE94 mean {:.3} max {:.3}",
            r.bits,
            mb(r.palette_bytes),
            100.0 * r.compression_rate,
            q.rgb_mean[0],
            q.rgb_mean[1],
            q.rgb_mean[2],
            q.rgb_max[0],
            q.rgb_max[1],
            q.rgb_max[2],
            q.delta_e94_mean,
            q.delta_e94_max
        );
    }
    for r in &t.table_2_2_normals {
        println!(
            "  {:>2}-bit normals  {:>14}  {:>5.1}%  mean {:.4}° max {:.4}°",
            r.bits,
            mb(r.palette_bytes),
            100.0 * r.compression_rate,
            r.quality.normal_deg_mean,
            r.quality.normal_deg_max
        );
    }
    println!("Table 2.3 — offset and pointer compression");
    let plain = t.table_2_3.first().map_or(1, |r| r.1).max(1);
    for (name, bytes) in &t.table_2_3 {
        println!(
            "  {name:<28} {:>14}  {:>5.1}%",
            mb(*bytes),
            100.0 * *bytes as f64 / plain as f64
        );
    }
    println!("Table 2.4 — comparison (Λ = {} SVO voxels)", a.svo_nodes_lambda_upper);
    for r in &t.table_2_4 {
        println!(
            "  {:<44} nodes {:>12}  {:>14}  {:>7.3} B/voxel  {:>6.2}% of SVO ({:.1}× smaller)",
            r.structure,
            r.nodes,
            mb(r.bytes),
            r.bytes_per_svo_voxel,
            100.0 * r.rate_vs_svo,
            1.0 / r.rate_vs_svo.max(1e-12)
        );
    }
}
