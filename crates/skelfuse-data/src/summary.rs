//! The summary `skelfuse inspect` prints.

use crate::dataset::Dataset;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Serialize)]
pub struct ClassCount {
    pub name: String,
    pub clips: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct ViewSummary {
    pub view: String,
    pub layout: String,
    pub joints: usize,
    pub dims: usize,
    pub space: serde_json::Value,
}

/// Everything `inspect` reports. `classes` and `layouts` are the fields programs rely on.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub name: String,
    pub format_version: u32,
    pub clips: usize,
    pub classes: Vec<String>,
    pub class_counts: Vec<ClassCount>,
    pub persons: Vec<String>,
    /// Split name -> persons in that split.
    pub splits: BTreeMap<String, Vec<String>>,
    /// Split name -> number of clips.
    pub split_clips: BTreeMap<String, usize>,
    pub frames: FrameRange,
    pub fps: f32,
    /// Part -> layout name.
    pub layouts: BTreeMap<String, String>,
    pub views: Vec<ViewSummary>,
    pub selections: Vec<String>,
    pub normalization: Option<String>,
    /// The continuous recordings, where the dataset has them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recordings: Option<RecordingsSummary>,
}

/// What a dataset's recordings hold.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingsSummary {
    pub count: usize,
    pub frames: usize,
    /// The background class's name and its share of the frames.
    pub background: String,
    pub background_fraction: f64,
    /// Split name -> number of recordings.
    pub split_recordings: BTreeMap<String, usize>,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrameRange {
    pub min: usize,
    pub max: usize,
    pub mean: f64,
}

pub fn summarize(ds: &Dataset) -> Summary {
    let m = &ds.manifest;
    let mut counts = vec![0usize; m.classes.len()];
    let mut split_clips = BTreeMap::new();
    for c in &m.clips {
        counts[c.label] += 1;
        *split_clips.entry(c.split.clone()).or_insert(0) += 1;
    }
    let frames: Vec<usize> = m.clips.iter().map(|c| c.frames).collect();
    let layouts = m.views.iter().map(|(k, v)| (k.part.as_str().to_string(), v.layout.to_string())).collect();
    Summary {
        name: m.name.clone(),
        format_version: m.version,
        clips: m.clips.len(),
        classes: m.classes.clone(),
        class_counts: m.classes.iter().zip(counts).map(|(n, c)| ClassCount { name: n.clone(), clips: c }).collect(),
        persons: m.persons.clone(),
        splits: m.split_persons(),
        split_clips,
        frames: FrameRange {
            min: frames.iter().copied().min().unwrap_or(0),
            max: frames.iter().copied().max().unwrap_or(0),
            mean: if frames.is_empty() { 0.0 } else { frames.iter().sum::<usize>() as f64 / frames.len() as f64 },
        },
        fps: m.fps,
        layouts,
        views: m
            .views
            .iter()
            .map(|(k, v)| ViewSummary {
                view: k.to_string(),
                layout: v.layout.to_string(),
                joints: v.layout.num_joints(),
                dims: v.space.dims(),
                space: serde_json::to_value(v.space).expect("space serializes"),
            })
            .collect(),
        selections: ds.selections().iter().map(|s| s.to_string()).collect(),
        normalization: m.normalization.as_ref().map(|n| format!("{:?} min/max per selection, fitted on {}", n.mode, n.fitted_on)),
        recordings: (!m.recordings.is_empty()).then(|| {
            let frames: usize = m.recordings.iter().map(|r| r.frames).sum();
            let background: usize = m.recordings.iter().flat_map(|r| &r.labels).filter(|l| l.label.is_none()).map(|l| l.frames).sum();
            let mut split_recordings = BTreeMap::new();
            for r in &m.recordings {
                *split_recordings.entry(r.split.clone()).or_insert(0) += 1;
            }
            RecordingsSummary {
                count: m.recordings.len(),
                frames,
                background: m.background_name().to_string(),
                background_fraction: background as f64 / frames.max(1) as f64,
                split_recordings,
            }
        }),
    }
}
