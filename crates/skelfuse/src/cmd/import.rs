//! `skelfuse import`: recordings in one of the field's formats into a dataset directory.

use crate::cli::{BvhUnitArg, ImportArgs, ImportFormat, ProtocolArg, SpaceArg, UnitArg};
use anyhow::{bail, Result};
use skelfuse_data::import::{self, ClipSink, ImportOptions};
use skelfuse_data::summary::summarize;
use std::time::Instant;

pub fn run(a: ImportArgs) -> Result<()> {
    let f = &a.format;
    let c = f.common();
    if !(0.0..1.0).contains(&c.val_fraction) {
        bail!("--val-fraction {} is not in [0, 1)", c.val_fraction);
    }
    // Refuse an occupied --out before reading anything.
    import::check_out(&c.out, c.force)?;
    let t0 = Instant::now();
    eprintln!("reading {} as {}", c.input.display(), f.name());
    let classes = c.classes.clone();
    // Formats whose class list comes from the files take --classes afterwards.
    let relabel = matches!(f, ImportFormat::MsrAction3d(_) | ImportFormat::MediapipeNpy(_) | ImportFormat::Sfinge3d(_) | ImportFormat::Ntu(_) | ImportFormat::Arrays(_) | ImportFormat::Bvh(_));
    let arrays = match f {
        ImportFormat::Arrays(o) => Some(arrays_options(o)?),
        _ => None,
    };
    let hands = match f {
        ImportFormat::AzureKinectJson(o) => o.hands.hands.as_ref(),
        ImportFormat::Openpose(o) => o.hands.hands.as_ref(),
        ImportFormat::IkeaAsm(o) => o.hands.hands.as_ref(),
        ImportFormat::Ntu(o) => o.hands.hands.as_ref(),
        _ => None,
    };
    let input = c.input.clone();
    // Each clip goes to the dataset's shard files as soon as it is parsed: memory holds one
    // recording (or file) at a time, not the recording set.
    let mut parse = |sink: &mut dyn ClipSink| -> skelfuse_data::Result<import::Parsed> {
        match f {
            ImportFormat::MsrAction3d(_) => import::msr::import_into(&input, sink),
            ImportFormat::MediapipeNpy(_) => import::mediapipe_npy::import_into(&input, sink),
            ImportFormat::Sfinge3d(_) => import::sfinge::import_into(&input, sink),
            ImportFormat::AzureKinectJson(o) => {
                let opts = import::azure::AzureOptions { clip_list: o.clip_list.clone(), classes: classes.clone(), camera: o.camera_params.clone() };
                import::azure::import_into(&input, &opts, sink)
            }
            ImportFormat::Openpose(o) => {
                let opts = import::openpose::OpenPoseOptions { clip_list: o.clip_list.clone(), classes: classes.clone(), image_size: o.image_size, image_sizes: o.image_sizes.clone(), person_rule: o.person_rule };
                import::openpose::import_into(&input, &opts, sink)
            }
            ImportFormat::IkeaAsm(o) => {
                let opts = import::ikea::IkeaOptions { segments: o.segments.clone(), classes: classes.clone(), camera: o.camera.clone(), method: o.pose_method.clone(), person_rule: o.person_rule };
                import::ikea::import_into(&input, &opts, sink)
            }
            ImportFormat::Ntu(o) => {
                let protocol = match o.protocol {
                    ProtocolArg::Xsub => import::ntu::Protocol::CrossSubject,
                    ProtocolArg::Xview => import::ntu::Protocol::CrossView,
                };
                import::ntu::import_into(&input, protocol, sink)
            }
            ImportFormat::Pyskl(o) => {
                let opts = import::pyskl::PysklOptions { layout: o.layout, split_prefix: o.pyskl_split.clone(), classes: classes.clone() };
                import::pyskl::import_into(&input, &opts, sink)
            }
            ImportFormat::Arrays(_) => import::arrays::import_into(&input, arrays.as_ref().expect("built above"), sink),
            ImportFormat::Bvh(o) => {
                let unit = match o.unit {
                    BvhUnitArg::Cm => import::bvh::BvhUnit::Cm,
                    BvhUnitArg::Mm => import::bvh::BvhUnit::Mm,
                    BvhUnitArg::M => import::bvh::BvhUnit::M,
                    BvhUnitArg::Inch => import::bvh::BvhUnit::Inch,
                };
                let opts = import::bvh::BvhOptions { body: o.layout, left_hand: o.left_hand_layout, right_hand: o.right_hand_layout, unit, labelling: o.labelling.labelling() };
                import::bvh::import_into(&input, &opts, sink)
            }
        }
    };
    let opts = ImportOptions { skip_bad: c.skip_bad, split_file: c.split_file.clone(), seed: c.seed, val_fraction: c.val_fraction, ..ImportOptions::default() };
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(indicatif::ProgressStyle::with_template("{spinner} {pos} clips written ({per_sec})  {elapsed}").expect("valid template"));
    let tick = bar.clone();
    let progress: Box<dyn FnMut(usize)> = Box::new(move |n| tick.set_position(n as u64));
    let relabel_with = if relabel { c.classes.as_deref() } else { None };
    let imported = import::import_streaming(&c.out, c.force, &opts, hands.map(|p| p.as_path()), relabel_with, Some(progress), &mut parse);
    bar.finish_and_clear();
    let imported = imported?;
    let s = summarize(&imported.dataset);
    println!("imported {} clips, {} classes, {} persons into {} in {:.1}s", s.clips, s.classes.len(), s.persons.len(), c.out.display(), t0.elapsed().as_secs_f64());
    println!("split: {}", imported.split_note);
    if !imported.absent_views.is_empty() {
        let names: Vec<String> = imported.absent_views.iter().map(|k| k.to_string()).collect();
        println!("left out (no present joint in any clip): {}", names.join(", "));
    }
    for (split, persons) in &s.splits {
        println!("  {split:5} {:5} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    if !imported.skipped.is_empty() {
        println!("skipped {} bad file(s):", imported.skipped.len());
        for sk in &imported.skipped {
            println!("  {}", sk.reason);
        }
    }
    Ok(())
}

fn arrays_options(o: &crate::cli::ArraysArgs) -> Result<import::arrays::ArraysOptions> {
    use import::arrays::Unit;
    let unit = match (o.unit, o.image_size) {
        (UnitArg::Px, Some((width, height))) => Unit::Px { width, height },
        (UnitArg::Px, None) => bail!("--unit px needs --image-size WIDTHxHEIGHT"),
        (_, Some(_)) => bail!("--image-size goes with --unit px"),
        (UnitArg::Mm, None) => Unit::Mm,
        (UnitArg::M, None) => Unit::M,
        (UnitArg::Normalized, None) => Unit::Normalized,
    };
    if !(o.fps > 0.0 && o.fps.is_finite()) {
        bail!("--fps {} is not a positive frame rate", o.fps);
    }
    Ok(import::arrays::ArraysOptions {
        layout: o.layout,
        axes: o.array_axes,
        unit,
        world: o.space == SpaceArg::World,
        labelling: o.labelling.labelling(),
        fps: o.fps,
    })
}
