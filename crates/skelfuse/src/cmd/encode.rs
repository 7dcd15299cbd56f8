//! `skelfuse encode`: one clip into model input image(s), with PNG previews.

use crate::cli::{fusion, selection, RangeArg};
use crate::png;
use anyhow::{bail, Context, Result};
use clap::Args;
use skelfuse_core::encode::{encode, EncodeConfig, EncodedImage, Fusion};
use skelfuse_data::Selection;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct EncodeArgs {
    /// Dataset directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Clip id, or #N for the N-th clip (0-based).
    #[arg(long)]
    pub clip: String,
    /// Fusion variant; stacked-sN puts the hands below the body at N x 42 rows (stacked alone
    /// is stacked-s8, where each hand joint gets as many rows as a body joint at 256: 32 x 8).
    #[arg(long, value_parser = fusion())]
    pub fusion: Fusion,
    /// Hand scale s of a stacked fusion, 1..=8 (`--fusion stacked --scale 4` is
    /// `--fusion stacked-s4`).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=8))]
    pub scale: Option<u8>,
    /// Model input size N (images are N x N; stacked is (N + 42 s) x N).
    #[arg(long, default_value_t = 224)]
    pub size: usize,
    /// Which stored views to encode (default: 3D body where stored, hands of the same dims).
    #[arg(long, value_parser = selection())]
    pub select: Option<Selection>,
    /// Value range of the images.
    #[arg(long, value_enum, default_value_t = RangeArg::Byte)]
    pub range: RangeArg,
    /// Write the image(s) as PNG; multi variants write OUT-body.png, OUT-hands.png or
    /// OUT-body.png, OUT-left.png, OUT-right.png. 2-channel images get a zero blue channel.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Write the image(s) as float32 tensors `[C, H, W]` to a safetensors file (named `image`;
    /// `body`, `hands`; or `body`, `left`, `right`), the values exactly as the model receives
    /// them (no PNG rounding).
    #[arg(long, value_name = "FILE.safetensors")]
    pub save: Option<PathBuf>,
    /// Print {"images": [{"channels", "height", "width"}, ...]} as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `--fusion` with `--scale` applied: `--fusion stacked --scale 4` is `stacked-s4`.
pub fn with_scale(fusion: Fusion, scale: Option<u8>) -> Result<Fusion> {
    match (fusion, scale) {
        (Fusion::Stacked { .. }, Some(scale)) => Ok(Fusion::Stacked { scale }),
        (f, Some(_)) => bail!("--scale applies to a stacked fusion, not --fusion {f}"),
        (f, None) => Ok(f),
    }
}

pub fn run(a: EncodeArgs) -> Result<()> {
    let fusion = with_scale(a.fusion, a.scale)?;
    let cfg = EncodeConfig::new(fusion, a.size, a.range.into())?;
    let ds = super::open(&a.data)?;
    let sel = ds.resolve_selection(a.select, fusion.uses_hands())?;
    let index = ds.find_clip(&a.clip)?;
    let clip = ds.clip(index, sel)?;
    let images = encode(&clip, ds.stats(sel)?, &cfg).with_context(|| format!("encoding clip {}", clip.id))?;
    let mut written = Vec::new();
    if let Some(out) = &a.png {
        written = write_pngs(out, &images, cfg.range.max())?;
    }
    if let Some(out) = &a.save {
        super::write_atomic(out, &skelfuse_data::encoding::images_safetensors(&images)?)?;
    }
    if a.json {
        let imgs: Vec<_> = images.iter().map(|i| serde_json::json!({"name": i.name, "channels": i.channels, "height": i.height, "width": i.width})).collect();
        let files: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
        println!("{}", serde_json::json!({"clip": clip.id, "selection": sel, "fusion": fusion, "images": imgs, "png": files, "saved": a.save}));
    } else {
        println!("clip {} ({} frames, class {}), {sel}, fusion {fusion}:", clip.id, clip.frames(), ds.manifest.classes[clip.label]);
        for i in &images {
            println!("  {:6} {} x {} x {} channels", i.name, i.height, i.width, i.channels);
        }
        for p in written.iter().chain(&a.save) {
            println!("  wrote {}", p.display());
        }
    }
    Ok(())
}

/// Writes one PNG per image: `OUT` for single-image variants, `OUT` with `-body`, `-hands`,
/// `-left`, `-right` before the extension for multi-image ones.
pub fn write_pngs(out: &Path, images: &[EncodedImage], max: f32) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    for img in images {
        let path = if images.len() == 1 { out.to_path_buf() } else { png::suffixed(out, img.name) };
        png::write(&path, img, max).with_context(|| format!("writing {}", path.display()))?;
        paths.push(path);
    }
    Ok(paths)
}
