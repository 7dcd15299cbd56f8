//! `skelfuse import`: recordings in one of the field's formats into a dataset directory.

use crate::cli::{ImportArgs, ImportFormat, ProtocolArg};
use anyhow::{bail, Result};
use skelfuse_data::import::{self, ImportOptions};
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
    let mut relabel = false;
    let (mut parsed, hands) = match f {
        ImportFormat::MsrAction3d(_) => {
            relabel = true;
            (import::msr::import(&c.input)?, None)
        }
        ImportFormat::MediapipeNpy(_) => {
            relabel = true;
            (import::mediapipe_npy::import(&c.input)?, None)
        }
        ImportFormat::Sfinge3d(_) => {
            relabel = true;
            (import::sfinge::import(&c.input)?, None)
        }
        ImportFormat::AzureKinectJson(o) => {
            let opts = import::azure::AzureOptions { clip_list: o.clip_list.clone(), classes, camera: o.camera_params.clone() };
            (import::azure::import(&c.input, &opts)?, o.hands.hands.as_ref())
        }
        ImportFormat::Openpose(o) => {
            let opts = import::openpose::OpenPoseOptions { clip_list: o.clip_list.clone(), classes, image_size: o.image_size };
            (import::openpose::import(&c.input, &opts)?, o.hands.hands.as_ref())
        }
        ImportFormat::IkeaAsm(o) => {
            let opts = import::ikea::IkeaOptions { segments: o.segments.clone(), classes, camera: o.camera.clone(), method: o.pose_method.clone() };
            (import::ikea::import(&c.input, &opts)?, o.hands.hands.as_ref())
        }
        ImportFormat::Ntu(o) => {
            relabel = true;
            let protocol = match o.protocol {
                ProtocolArg::Xsub => import::ntu::Protocol::CrossSubject,
                ProtocolArg::Xview => import::ntu::Protocol::CrossView,
            };
            (import::ntu::import(&c.input, protocol)?, o.hands.hands.as_ref())
        }
        ImportFormat::Pyskl(o) => {
            let opts = import::pyskl::PysklOptions { layout: o.layout, split_prefix: o.pyskl_split.clone(), classes };
            (import::pyskl::import(&c.input, &opts)?, None)
        }
    };
    if relabel {
        if let Some(path) = &c.classes {
            import::apply_class_list(&mut parsed, path)?;
        }
    }
    if let Some(hands) = hands {
        import::hands::attach(&mut parsed, hands)?;
    }
    let opts = ImportOptions { skip_bad: c.skip_bad, split_file: c.split_file.clone(), seed: c.seed, val_fraction: c.val_fraction };
    let imported = import::finish(parsed, &opts)?;
    import::write_new(&imported.dataset, &c.out, c.force)?;
    let s = summarize(&imported.dataset);
    println!("imported {} clips, {} classes, {} persons into {} in {:.1}s", s.clips, s.classes.len(), s.persons.len(), c.out.display(), t0.elapsed().as_secs_f64());
    println!("split: {}", imported.split_note);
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
