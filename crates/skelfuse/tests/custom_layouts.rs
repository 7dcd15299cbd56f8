//! A lab's own sensor as a user meets it: a 23-joint Azure Kinect upper-body export (a
//! Fortran-order `[69, T]` array in mm, x of all joints then y then z) with a label per frame,
//! imported with a layout file that is then deleted; the dataset trains, streams, exports and
//! reports like any other.

use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;
use common::{fails, ok, with_stdin};

const JOINTS: [(&str, &str); 23] = [
    ("pelvis", ""),
    ("spine_navel", "pelvis"),
    ("spine_chest", "spine_navel"),
    ("neck", "spine_chest"),
    ("clavicle_left", "spine_chest"),
    ("shoulder_left", "clavicle_left"),
    ("elbow_left", "shoulder_left"),
    ("wrist_left", "elbow_left"),
    ("hand_left", "wrist_left"),
    ("handtip_left", "hand_left"),
    ("thumb_left", "wrist_left"),
    ("clavicle_right", "spine_chest"),
    ("shoulder_right", "clavicle_right"),
    ("elbow_right", "shoulder_right"),
    ("wrist_right", "elbow_right"),
    ("hand_right", "wrist_right"),
    ("handtip_right", "hand_right"),
    ("thumb_right", "wrist_right"),
    ("head", "neck"),
    ("eye_left", "head"),
    ("ear_left", "head"),
    ("eye_right", "head"),
    ("ear_right", "head"),
];

fn layout_toml() -> String {
    let q = |v: Vec<&str>| v.iter().map(|s| format!("{s:?}")).collect::<Vec<_>>().join(", ");
    format!(
        "name = \"azure_upper_23\"\njoints = [{}]\nparents = [{}]\nwrists = {{ left = \"wrist_left\", right = \"wrist_right\" }}\n",
        q(JOINTS.iter().map(|j| j.0).collect()),
        q(JOINTS.iter().map(|j| j.1).collect())
    )
}

/// A deterministic pseudo-random value in [-1, 1).
fn noise(k: u64) -> f64 {
    skelfuse_core::testing::noise(0xD1B5_4A32_D192_ED03, k)
}

const CLASSES: [&str; 3] = ["reach", "screw", "lift"];

/// Joint positions (mm, camera frame) of person `p` at phase `s` in [0, 1] of an action.
fn pose(p: usize, class: Option<usize>, s: f64, k: u64) -> Vec<[f64; 3]> {
    let height = 1.0 + 0.05 * p as f64;
    let mut out: Vec<[f64; 3]> = JOINTS
        .iter()
        .enumerate()
        .map(|(j, _)| {
            let side = if (11..=17).contains(&j) {
                1.0
            } else if (4..=10).contains(&j) {
                -1.0
            } else {
                0.0
            };
            let up = [
                0.0, 150.0, 300.0, 450.0, 420.0, 420.0, 150.0, -50.0, -120.0, -180.0, -80.0, 420.0, 420.0, 150.0, -50.0, -120.0, -180.0, -80.0, 600.0, 650.0,
                630.0, 650.0, 630.0,
            ][j];
            let x = side
                * [
                    0.0, 0.0, 0.0, 0.0, 60.0, 180.0, 220.0, 240.0, 250.0, 260.0, 230.0, 60.0, 180.0, 220.0, 240.0, 250.0, 260.0, 230.0, 0.0, 30.0, 70.0, 30.0,
                    70.0,
                ][j];
            [x, -up * height, 2200.0]
        })
        .collect();
    let tau = std::f64::consts::TAU;
    // The action moves the right forearm (13..=17) or both arms.
    for j in 0..JOINTS.len() {
        let arm = if (13..=17).contains(&j) {
            1.0
        } else if j == 12 {
            0.3
        } else {
            0.0
        };
        let d = match class {
            Some(0) => [0.0, -150.0 * s, -450.0 * s],
            Some(1) => [80.0 * (tau * 3.0 * s).cos(), 80.0 * (tau * 3.0 * s).sin(), -200.0],
            Some(2) => [0.0, -500.0 * (std::f64::consts::PI * s).sin(), -100.0],
            _ => [0.0; 3],
        };
        let both = if class == Some(2) && (6..=10).contains(&j) { 1.0 } else { arm };
        for c in 0..3 {
            out[j][c] += both * d[c] + 8.0 * noise(k * 101 + (j * 3 + c) as u64);
        }
    }
    out
}

/// Writes recording `p`: idle, then each class twice, 24 frames each, idle between.
fn write_recording(dir: &Path, p: usize) {
    let mut frames: Vec<Vec<[f64; 3]>> = Vec::new();
    let mut labels = Vec::new();
    let idle = |frames: &mut Vec<Vec<[f64; 3]>>, labels: &mut Vec<&str>, n: usize| {
        for _ in 0..n {
            frames.push(pose(p, None, 0.0, (p * 10_000 + frames.len()) as u64));
            labels.push("idle");
        }
    };
    idle(&mut frames, &mut labels, 6);
    for rep in 0..2 {
        for c in 0..3 {
            let class = (c + rep + p) % 3;
            for i in 0..24 {
                frames.push(pose(p, Some(class), i as f64 / 23.0, (p * 10_000 + frames.len()) as u64));
                labels.push(CLASSES[class]);
            }
            idle(&mut frames, &mut labels, 4);
        }
    }
    // [69, T] in Fortran order: column t holds x of every joint, then y, then z.
    let t = frames.len();
    let mut data = Vec::with_capacity(69 * t * 8);
    for f in &frames {
        for c in 0..3 {
            for j in f {
                data.extend(j[c].to_le_bytes());
            }
        }
    }
    let mut header = format!("{{'descr': '<f8', 'fortran_order': True, 'shape': (69, {t}), }}");
    while (11 + header.len()) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend((header.len() as u16).to_le_bytes());
    npy.extend(header.as_bytes());
    npy.extend(data);
    std::fs::write(dir.join(format!("worker{p}_take1.npy")), npy).unwrap();
    std::fs::write(dir.join(format!("worker{p}_take1.txt")), labels.iter().map(|l| format!("{l}\n")).collect::<String>()).unwrap();
}

fn scratch() -> PathBuf {
    common::scratch("custom-layouts")
}

#[test]
fn an_azure_upper_body_export_imports_trains_streams_exports_and_reports() {
    let d = scratch();
    let rec = d.join("export");
    let _ = std::fs::remove_dir_all(&rec);
    std::fs::create_dir_all(&rec).unwrap();
    for p in 0..6 {
        write_recording(&rec, p);
    }
    let layout = d.join("azure_upper_23.toml");
    std::fs::write(&layout, layout_toml()).unwrap();
    let shown = ok(&["layouts", "--show", layout.to_str().unwrap()]);
    assert!(shown.contains("name = \"azure_upper_23\"") && shown.contains("wrist_right"), "{shown}");
    let data = d.join("data");
    let _ = std::fs::remove_dir_all(&data);
    let (i, o, l) = (rec.to_str().unwrap(), data.to_str().unwrap(), layout.to_str().unwrap());
    let out = ok(&["import", "arrays", "--input", i, "--out", o, "--layout", l, "--array-axes", "cj,t", "--unit", "mm", "--background", "idle"]);
    assert!(out.contains("imported 36 clips, 3 classes, 6 persons"), "{out}");
    // The dataset carries its layout: it works after the layout file is gone.
    std::fs::remove_file(&layout).unwrap();
    let info: Value = serde_json::from_str(&ok(&["inspect", o, "--json"])).unwrap();
    assert_eq!(info["layouts"]["body"], "azure_upper_23", "{info}");

    let cfg = d.join("tiny.toml");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    let text = text
        .replace("fusion = \"stacked-s4\"", "fusion = \"body\"")
        .replace("size = 64", "size = 32")
        .replace("epochs = 24", "epochs = 12")
        .replace("batch_size = 16", "batch_size = 4")
        .replace("max_lr = 0.001", "max_lr = 0.002")
        .replace("device = \"auto\"", "device = \"cpu\"");
    std::fs::write(&cfg, text).unwrap();
    let runs = d.join("runs");
    let _ = std::fs::remove_dir_all(&runs);
    let run = runs.join("azure-upper");
    let r = run.to_str().unwrap();
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", o, "--out", r, "--quiet"]);
    let results: Value = serde_json::from_str(&std::fs::read_to_string(run.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["status"], "ok");
    let macc = results["test"]["macc"].as_f64().unwrap();
    assert!(macc > 1.0 / 3.0, "test mAcc {macc} should beat chance (1/3) on three clearly different motions");

    // Stream: replayed frames in the custom layout give predictions with the dataset's classes.
    let frames = ok(&["replay", "--data", o, "--clip", "#0", "--run", r, "--fps", "0"]);
    assert!(frames.lines().count() >= 20);
    let streamed = with_stdin(&["stream", "--run", r, "--window", "12", "--stride", "6", "--no-drop"], &frames);
    assert!(streamed.status.success(), "{}", String::from_utf8_lossy(&streamed.stderr));
    let preds: Vec<Value> = String::from_utf8_lossy(&streamed.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(!preds.is_empty());
    assert!(CLASSES.contains(&preds[0]["top"][0]["class"].as_str().unwrap()), "{}", preds[0]);

    // Export and report.
    let pkl = d.join("upper.pkl");
    ok(&["export", "--data", o, "--out", pkl.to_str().unwrap()]);
    assert!(std::fs::metadata(&pkl).unwrap().len() > 1000);
    let rep = d.join("report");
    let table = ok(&["report", "--runs", runs.to_str().unwrap(), "--out", rep.to_str().unwrap()]);
    assert!(table.contains("resnet18 body"), "{table}");
    assert!(rep.join("table.json").exists());
}

#[test]
fn a_bad_layout_file_or_array_stops_the_import_before_anything_is_written() {
    let d = scratch().join("bad");
    let _ = std::fs::remove_dir_all(&d);
    let rec = d.join("export");
    std::fs::create_dir_all(&rec).unwrap();
    write_recording(&rec, 0);
    let out = d.join("data");
    let (i, o) = (rec.to_str().unwrap(), out.to_str().unwrap());
    let bad = d.join("cycle.toml");
    std::fs::write(&bad, layout_toml().replace("[\"\", \"pelvis\"", "[\"\", \"spine_chest\"")).unwrap();
    let err = fails(&["import", "arrays", "--input", i, "--out", o, "--layout", bad.to_str().unwrap(), "--unit", "mm"]);
    assert!(err.contains("cycle.toml") && err.contains("cycle"), "{err}");
    assert!(!out.exists());
    // A layout of the wrong joint count: the array's file and shape are named.
    let err = fails(&["import", "arrays", "--input", i, "--out", o, "--layout", "ntu_25", "--array-axes", "cj,t", "--unit", "mm"]);
    assert!(
        err.contains("worker0_take1.npy") && err.contains("69 rows is not a multiple of layout ntu_25's 25 joints") && err.contains("nothing was written"),
        "{err}"
    );
    assert!(!out.exists());
    let err = fails(&["import", "arrays", "--input", i, "--out", o, "--layout", "ntu_25", "--unit", "px"]);
    assert!(err.contains("--image-size"), "{err}");
}

#[test]
fn a_bvh_take_imports_through_the_cli_with_its_frame_rate() {
    let d = scratch().join("bvh");
    let _ = std::fs::remove_dir_all(&d);
    let rec = d.join("takes");
    std::fs::create_dir_all(&rec).unwrap();
    let header = "HIERARCHY\nROOT hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT arm_left\n {\n  OFFSET 10 40 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 25 0 0\n  }\n }\n JOINT arm_right\n {\n  OFFSET -10 40 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET -25 0 0\n  }\n }\n}\nMOTION\n";
    for take in 0..3 {
        let mut text = format!("{header}Frames: 40\nFrame Time: 0.016667\n");
        let mut labels = String::new();
        for f in 0..40 {
            let a = (f * (take + 1)) as f64;
            text += &format!("0 90 0 0 0 0 {a} 0 0 {} 0 0\n", -a);
            labels += if f < 20 { "raise\n" } else { "lower\n" };
        }
        std::fs::write(rec.join(format!("take{take}.bvh")), text).unwrap();
        std::fs::write(rec.join(format!("take{take}.txt")), labels).unwrap();
    }
    let layout = d.join("arms.toml");
    std::fs::write(&layout, "name = \"bvh_arms_5\"\njoints = [\"hips\", \"arm_left\", \"arm_left_end\", \"arm_right\", \"arm_right_end\"]\nparents = [\"\", \"hips\", \"arm_left\", \"hips\", \"arm_right\"]\nwrists = { left = \"arm_left_end\", right = \"arm_right_end\" }\n").unwrap();
    let data = d.join("data");
    let out = ok(&["import", "bvh", "--input", rec.to_str().unwrap(), "--out", data.to_str().unwrap(), "--layout", layout.to_str().unwrap(), "--unit", "cm"]);
    assert!(out.contains("imported 6 clips, 2 classes, 3 persons"), "{out}");
    let info: Value = serde_json::from_str(&ok(&["inspect", data.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(info["layouts"]["body"], "bvh_arms_5", "{info}");
    let manifest: Value = serde_json::from_str(&std::fs::read_to_string(data.join("manifest.json")).unwrap()).unwrap();
    assert!((manifest["fps"].as_f64().unwrap() - 60.0).abs() < 0.01, "{}", manifest["fps"]);
    assert_eq!(manifest["views"]["body_3d"]["space"], serde_json::json!({"frame": "world", "unit": "mm"}));
}
