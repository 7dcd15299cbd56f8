//! Importers on real output of the field's tools (`../shared/data/real_formats/`; skipped with
//! a message where absent, failing under CI).

use skelfuse_core::Part;
use skelfuse_data::dataset::ViewKey;
use skelfuse_data::import::{finish, openpose, ImportOptions};
use std::path::{Path, PathBuf};

fn real() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real_formats");
    if p.is_dir() {
        Some(p)
    } else {
        skelfuse_core::testing::skip(&format!("{} is absent (the real tool outputs are not here)", p.display()));
        None
    }
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("skelfuse-real-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Six 50-frame clips of the badminton recording, two labels, one person each.
fn badminton_clip_list(dir: &Path) -> PathBuf {
    let list = dir.join("clips.csv");
    let rows: String = (0..6).map(|k| format!("badminton,{},{},{},p{k}\n", k * 50, k * 50 + 49, if k % 2 == 0 { "serve" } else { "rally" })).collect();
    std::fs::write(&list, rows).unwrap();
    list
}

#[test]
fn openpose_body25_without_hands_imports_body_only() {
    let Some(real) = real() else { return };
    let dir = temp("op-nohands");
    let opts = openpose::OpenPoseOptions { clip_list: badminton_clip_list(&dir), classes: None, image_size: (1280, 720) };
    let parsed = openpose::import(&real.join("openpose_body25_nohands"), &opts).unwrap();
    assert!(parsed.errors.is_empty(), "{:?}", parsed.errors);
    let imported = finish(parsed, &ImportOptions::default()).unwrap();
    let views: Vec<ViewKey> = imported.dataset.manifest.views.keys().copied().collect();
    assert_eq!(views, vec![ViewKey::new(Part::Body, 2)], "no all-missing hand views");
    assert_eq!(imported.absent_views, vec![ViewKey::new(Part::LeftHand, 2), ViewKey::new(Part::RightHand, 2)]);
    assert_eq!(imported.dataset.len(), 6);
    let norm = imported.dataset.manifest.normalization.as_ref().unwrap();
    assert_eq!(norm.stats.keys().map(|s| s.to_string()).collect::<Vec<_>>(), vec!["body2d"]);
    // Streamed to shards, the same.
    let out = dir.join("ds");
    let streamed = skelfuse_data::import::import_streaming(&out, false, &ImportOptions::default(), None, None, None, &mut |sink| {
        openpose::import_into(&real.join("openpose_body25_nohands"), &opts, sink)
    })
    .unwrap();
    assert_eq!(streamed.dataset.manifest.views.keys().copied().collect::<Vec<_>>(), vec![ViewKey::new(Part::Body, 2)]);
    let reopened = skelfuse_data::Dataset::open(&out).unwrap();
    let sel = reopened.default_selection(false).unwrap();
    let clip = reopened.clip(3, sel).unwrap();
    assert_eq!(clip.body.frames(), 50);
    assert!(clip.left_hand.is_none() && clip.right_hand.is_none());
}
