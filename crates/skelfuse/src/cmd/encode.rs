//! `skelfuse encode`: one clip into model input image(s), with PNG previews.

use crate::cli::EncodeArgs;
use crate::png;
use anyhow::{bail, Context, Result};
use skelfuse_core::encode::{encode, EncodeConfig, EncodedImage, Fusion};
use std::path::{Path, PathBuf};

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
        let imgs: Vec<_> = images
            .iter()
            .map(|i| serde_json::json!({"name": i.name, "channels": i.channels, "height": i.height, "width": i.width}))
            .collect();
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
