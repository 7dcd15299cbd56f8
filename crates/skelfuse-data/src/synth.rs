//! Turns the core's synthetic assembly clips into a dataset with a person-disjoint split and
//! fitted normalization statistics.

use crate::dataset::{ClipData, ClipInfo, Dataset, Manifest, RecordingInfo, ViewInfo, ViewKey};
use crate::error::{DataError, Result};
use crate::split::{person_split, SplitFractions};
use skelfuse_core::normalize::NormMode;
use skelfuse_core::synth::{generate, SynthConfig, CLASSES};
use skelfuse_core::Part;
use std::collections::BTreeMap;

/// The generator's config for `seed`, `persons` and `clips_per_class` (the rest default);
/// errors where the split cannot have a person in each of train, val and test, or where there
/// would be no clips.
pub fn checked_config(seed: u64, persons: usize, clips_per_class: usize) -> Result<SynthConfig> {
    if persons < 3 {
        return Err(DataError::Selection("persons must be at least 3 (train, val and test need one person each)".into()));
    }
    if clips_per_class == 0 {
        return Err(DataError::Selection("clips per class must be at least 1".into()));
    }
    Ok(SynthConfig { seed, persons, clips_per_class, ..SynthConfig::default() })
}

/// Generates the synthetic dataset (split seeded by the same seed, statistics fitted on train).
pub fn synthetic_dataset(cfg: &SynthConfig) -> Result<Dataset> {
    let out = generate(cfg).map_err(|e| DataError::Core { context: "synthetic data".into(), source: e })?;
    let persons: Vec<String> = out.persons.iter().map(|p| p.id.clone()).collect();
    let split = person_split(&persons, cfg.seed, SplitFractions::default());
    let first = out.clips.first().ok_or_else(|| DataError::Selection("no clips generated".into()))?;
    let mut views = BTreeMap::new();
    let view = |s: &skelfuse_core::Sequence| ViewInfo { layout: s.layout, space: s.space };
    views.insert(ViewKey::new(Part::Body, 3), view(&first.body_3d));
    views.insert(ViewKey::new(Part::Body, 2), view(&first.body_2d));
    views.insert(ViewKey::new(Part::LeftHand, 3), view(&first.left_3d));
    views.insert(ViewKey::new(Part::LeftHand, 2), view(&first.left_2d));
    views.insert(ViewKey::new(Part::RightHand, 3), view(&first.right_3d));
    views.insert(ViewKey::new(Part::RightHand, 2), view(&first.right_2d));
    let mut infos = Vec::with_capacity(out.clips.len());
    let mut data = Vec::with_capacity(out.clips.len());
    for c in out.clips {
        infos.push(ClipInfo {
            id: c.id,
            label: c.label,
            split: split[&c.person].clone(),
            person: c.person,
            frames: c.body_3d.frames(),
            source: format!("synth:seed={}", cfg.seed),
            recording: None,
            start_frame: None,
        });
        let v = views_of(c.body_3d, c.body_2d, c.left_3d, c.left_2d, c.right_3d, c.right_2d);
        data.push(ClipData { views: v });
    }
    let mut recordings = Vec::with_capacity(out.recordings.len());
    let mut recording_data = Vec::with_capacity(out.recordings.len());
    for r in out.recordings {
        let c = r.seq;
        recordings.push(RecordingInfo {
            id: c.id,
            split: split[&c.person].clone(),
            person: c.person,
            frames: c.body_3d.frames(),
            source: format!("synth:seed={}", cfg.seed),
            labels: RecordingInfo::runs_of(&r.labels),
        });
        recording_data.push(ClipData { views: views_of(c.body_3d, c.body_2d, c.left_3d, c.left_2d, c.right_3d, c.right_2d) });
    }
    let manifest = Manifest {
        format: String::new(),
        version: 0,
        name: "synthetic-assembly".into(),
        description: format!(
            "skelfuse synthetic assembly dataset: Azure Kinect 32-joint bodies (3D mm and 2D pixels), MediaPipe 21-joint hands (3D hand-centred m and 2D pixels); seed {}, {} persons, {} clips per class and person, {} continuous recordings per person",
            cfg.seed, cfg.persons, cfg.clips_per_class, cfg.recordings_per_person
        ),
        fps: cfg.fps,
        classes: CLASSES.iter().map(|s| s.to_string()).collect(),
        persons,
        views,
        camera: Some(cfg.intrinsics),
        clips: infos,
        data_file: None,
        shards: Vec::new(),
        normalization: None,
        recordings,
        recording_shards: Vec::new(),
        background: None,
    };
    let mut ds = Dataset::with_recordings(manifest, data, recording_data)?;
    ds.fit_normalization(NormMode::PerChannel, "train")?;
    Ok(ds)
}

/// The six stored views of a synthetic clip or recording.
fn views_of(
    body_3d: skelfuse_core::Sequence,
    body_2d: skelfuse_core::Sequence,
    left_3d: skelfuse_core::Sequence,
    left_2d: skelfuse_core::Sequence,
    right_3d: skelfuse_core::Sequence,
    right_2d: skelfuse_core::Sequence,
) -> BTreeMap<ViewKey, skelfuse_core::Sequence> {
    let mut v = BTreeMap::new();
    v.insert(ViewKey::new(Part::Body, 3), body_3d);
    v.insert(ViewKey::new(Part::Body, 2), body_2d);
    v.insert(ViewKey::new(Part::LeftHand, 3), left_3d);
    v.insert(ViewKey::new(Part::LeftHand, 2), left_2d);
    v.insert(ViewKey::new(Part::RightHand, 3), right_3d);
    v.insert(ViewKey::new(Part::RightHand, 2), right_2d);
    v
}
