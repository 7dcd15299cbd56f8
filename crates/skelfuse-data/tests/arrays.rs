//! `import arrays`: array recordings in a custom layout, cut by per-frame labels or segments;
//! axes and orders, dtypes, tables, bad input, and fuzzing of the parsers.

use proptest::prelude::*;
use skelfuse_core::layout::{LayoutDef, LayoutId};
use skelfuse_core::Part;
use skelfuse_data::dataset::ViewKey;
use skelfuse_data::import::arrays::{self, ArraysOptions, Axes, Unit};
use skelfuse_data::import::labelled::{self, Labelling};
use skelfuse_data::import::{finish, ImportOptions};
use skelfuse_data::Dataset;
use std::path::{Path, PathBuf};

fn temp(name: &str) -> PathBuf {
    skelfuse_core::testing::fresh_scratch(&format!("arrays-{name}"))
}

/// A 5-joint layout: a tiny arm chain with both wrists.
fn layout() -> LayoutId {
    LayoutId::define(
        LayoutDef::from_toml(
            "name = \"test_arms_5\"\njoints = [\"chest\", \"elbow_left\", \"wrist_left\", \"elbow_right\", \"wrist_right\"]\n\
             parents = [\"\", \"chest\", \"elbow_left\", \"chest\", \"elbow_right\"]\nwrists = { left = \"wrist_left\", right = \"wrist_right\" }\n",
        )
        .unwrap(),
    )
    .unwrap()
}

const J: usize = 5;

/// The test's ground truth: coordinate `c` of joint `j` at frame `t` (mm, never 0).
fn value(rec: usize, t: usize, j: usize, c: usize) -> f64 {
    1000.0 * (c as f64 + 1.0) + 100.0 * j as f64 + t as f64 + 0.25 * rec as f64
}

/// A `.npy` file with the given descriptor, order and shape around raw little-endian data.
fn npy(descr: &str, fortran: bool, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}", if fortran { "True" } else { "False" });
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(data);
    out
}

fn f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Recording `rec` of `t` frames as a `[C*J, T]` array in Fortran order (x of all joints, then
/// y, then z).
fn cj_t_fortran(rec: usize, t: usize) -> Vec<u8> {
    let mut data = Vec::new();
    for ti in 0..t {
        for c in 0..3 {
            for j in 0..J {
                data.push(value(rec, ti, j, c));
            }
        }
    }
    npy("<f8", true, &[3 * J, t], &f64s(&data))
}

fn labels(t: usize) -> String {
    // 4 idle frames, then "reach" and "screw" runs with a 2-frame flicker of "reach" inside.
    (0..t)
        .map(|i| match i {
            0..=3 => "idle",
            4..=13 => "reach",
            14..=15 => "screw",
            16..=17 => "reach",
            _ => "screw",
        })
        .map(|l| format!("{l}\n"))
        .collect()
}

fn options(axes: Axes) -> ArraysOptions {
    ArraysOptions {
        layout: layout(),
        axes,
        unit: Unit::Mm,
        world: false,
        labelling: Labelling { min_frames: 3, background: vec!["idle".into()], ..Labelling::default() },
        fps: 30.0,
    }
}

fn body(parsed: &skelfuse_data::import::Parsed, i: usize) -> &skelfuse_core::Sequence {
    &parsed.clips[i].views[&ViewKey::new(Part::Body, 3)]
}

#[test]
fn fortran_cj_t_recordings_are_cut_by_their_frame_labels() {
    let dir = temp("cut");
    for rec in 0..4 {
        std::fs::write(dir.join(format!("take{rec}.npy")), cj_t_fortran(rec, 30)).unwrap();
        std::fs::write(dir.join(format!("take{rec}.txt")), labels(30)).unwrap();
    }
    let parsed = arrays::import(&dir, &options(Axes::CjT)).unwrap();
    assert!(parsed.errors.is_empty(), "{:?}", parsed.errors);
    assert_eq!(parsed.classes, vec!["reach", "screw"]);
    // Per recording: reach 4..=13, screw 18..=29 (the 2-frame runs are too short, idle is background).
    assert_eq!(parsed.clips.len(), 8);
    let c = &parsed.clips[0];
    assert_eq!((c.id.as_str(), c.label.as_str(), c.person.as_deref()), ("take0_4-13", "reach", Some("take0")));
    assert_eq!(c.origin.as_ref().map(|o| (o.recording.as_str(), o.start)), Some(("take0", 4)));
    assert_eq!(parsed.clips[1].id, "take0_18-29");
    let s = body(&parsed, 1);
    assert_eq!(s.frames(), 12);
    for (t, j) in [(0, 0), (3, 2), (11, 4)] {
        let want: Vec<f32> = (0..3).map(|c| value(0, 18 + t, j, c) as f32).collect();
        assert_eq!(s.joint(t, j), &want[..], "frame {t} joint {j}");
    }
    assert_eq!(s.layout, layout());
    let imported = finish(parsed, &ImportOptions::default()).unwrap();
    assert!(imported.split_note.contains("person"), "{}", imported.split_note);
}

#[test]
fn every_axes_order_and_dtype_reads_the_same_coordinates() {
    let t = 6;
    let truth = |ti: usize, j: usize, c: usize| value(1, ti, j, c);
    let mut tjc_c = Vec::new();
    for ti in 0..t {
        for j in 0..J {
            for c in 0..3 {
                tjc_c.push(truth(ti, j, c));
            }
        }
    }
    let mut tjc_f = Vec::new();
    for c in 0..3 {
        for j in 0..J {
            for ti in 0..t {
                tjc_f.push(truth(ti, j, c));
            }
        }
    }
    let mut jc_t_c = Vec::new();
    for j in 0..J {
        for c in 0..3 {
            for ti in 0..t {
                jc_t_c.push(truth(ti, j, c) as i32);
            }
        }
    }
    let f32s: Vec<u8> = tjc_c.iter().flat_map(|x| (*x as f32).to_le_bytes()).collect();
    let i32s: Vec<u8> = jc_t_c.iter().flat_map(|x| x.to_le_bytes()).collect();
    let cases: Vec<(&str, Axes, Vec<u8>)> = vec![
        ("tjc C f8", Axes::Tjc, npy("<f8", false, &[t, J, 3], &f64s(&tjc_c))),
        ("tjc F f8", Axes::Tjc, npy("<f8", true, &[t, J, 3], &f64s(&tjc_f))),
        ("tjc C f4 2D", Axes::Tjc, npy("<f4", false, &[t, J * 3], &f32s)),
        ("jc,t C i4", Axes::JcT, npy("<i4", false, &[J * 3, t], &i32s)),
        ("cj,t F f8", Axes::CjT, cj_t_fortran(1, t)),
    ];
    for (name, axes, bytes) in cases {
        let p = Path::new(name);
        let a = arrays::parse_npy(p, &bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (tt, c, v) = arrays::frames_of(p, &a, axes, J, layout()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((tt, c), (t, 3), "{name}");
        for ti in 0..t {
            for j in 0..J {
                for ci in 0..3 {
                    let want = if name.contains("i4") { truth(ti, j, ci).trunc() } else { truth(ti, j, ci) };
                    let got = v[(ti * J + j) * 3 + ci];
                    let tol = if name.contains("f4") { 1e-3 } else { 0.0 };
                    assert!((got - want).abs() <= tol, "{name}: t {ti} j {j} c {ci}: {got} vs {want}");
                }
            }
        }
    }
    // A table with a header row reads as the C-order 2D array.
    let mut csv = String::from("x0,y0,z0,x1,y1,z1,x2,y2,z2,x3,y3,z3,x4,y4,z4\n");
    for ti in 0..t {
        let row: Vec<String> = (0..J * 3).map(|k| truth(ti, k / 3, k % 3).to_string()).collect();
        csv += &row.join(",");
        csv.push('\n');
    }
    let a = arrays::parse_table(Path::new("t.csv"), &csv).unwrap();
    let (_, _, v) = arrays::frames_of(Path::new("t.csv"), &a, Axes::Tjc, J, layout()).unwrap();
    assert_eq!(v, tjc_c);
}

#[test]
fn segments_persons_and_a_split_file_by_recording() {
    let dir = temp("segments");
    let data = dir.join("rec");
    std::fs::create_dir_all(&data).unwrap();
    for rec in 0..4 {
        std::fs::write(data.join(format!("r{rec}.npy")), cj_t_fortran(rec, 20)).unwrap();
    }
    let seg = dir.join("segments.csv");
    let mut text = String::from("recording,start,end,label\n");
    for rec in 0..4 {
        text += &format!("r{rec},0,9,lift\nr{rec},10,19,place\n");
    }
    std::fs::write(&seg, text).unwrap();
    let persons = dir.join("persons.csv");
    std::fs::write(&persons, "r0,anna\nr1,anna\nr2,ben\nr3,cleo\n").unwrap();
    let split = dir.join("split.csv");
    std::fs::write(&split, "r0,train\nr1,train\nr2,val\nr3,test\n").unwrap();
    let base = options(Axes::CjT);
    let opts = ArraysOptions { labelling: Labelling { segments: Some(seg.clone()), persons: Some(persons), ..base.labelling.clone() }, ..base };
    let parsed = arrays::import(&data, &opts).unwrap();
    assert_eq!(parsed.clips.len(), 8);
    assert_eq!(parsed.clips[2].person.as_deref(), Some("anna"));
    assert_eq!(parsed.clips[4].person.as_deref(), Some("ben"));
    let imported = finish(parsed, &ImportOptions { split_file: Some(split), ..ImportOptions::default() }).unwrap();
    let ds = &imported.dataset;
    let splits: Vec<(&str, &str)> = ds.manifest.clips.iter().map(|c| (c.id.as_str(), c.split.as_str())).collect();
    assert!(splits.contains(&("r1_10-19", "train")) && splits.contains(&("r2_0-9", "val")) && splits.contains(&("r3_10-19", "test")), "{splits:?}");
    // A segment past the recording's end names the segments file and its line.
    std::fs::write(&seg, "r0,0,9,lift\nr1,15,25,lift\n").unwrap();
    let base = options(Axes::CjT);
    let opts = ArraysOptions { labelling: Labelling { segments: Some(seg.clone()), ..base.labelling.clone() }, ..base };
    let parsed = arrays::import(&data, &opts).unwrap();
    let reason = &parsed.errors[0].reason;
    assert!(reason.contains("segments.csv") && reason.contains("line 2") && reason.contains("outside recording r1"), "{reason}");
}

#[test]
fn a_custom_layout_dataset_opens_without_its_layout_file() {
    let dir = temp("open");
    for rec in 0..4 {
        std::fs::write(dir.join(format!("take{rec}.npy")), cj_t_fortran(rec, 30)).unwrap();
        std::fs::write(dir.join(format!("take{rec}.txt")), labels(30)).unwrap();
    }
    let imported = finish(arrays::import(&dir, &options(Axes::CjT)).unwrap(), &ImportOptions::default()).unwrap();
    let out = dir.join("ds");
    imported.dataset.save(&out, false).unwrap();
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(manifest.contains("\"elbow_right\"") && manifest.contains("test_arms_5"), "the manifest holds the layout itself");
    let ds = Dataset::open(&out).unwrap();
    let s = ds.view(0, ViewKey::new(Part::Body, 3)).unwrap();
    assert_eq!(s.layout.as_str(), "test_arms_5");
    assert_eq!(s.joint(0, 4), &[value(0, 4, 4, 0) as f32, value(0, 4, 4, 1) as f32, value(0, 4, 4, 2) as f32][..]);
    // The manifest's definition registers on reading; a conflicting one under the same name is refused.
    let clash = manifest.replace("\"elbow_right\"", "\"elbow_r\"");
    std::fs::write(out.join("manifest.json"), clash).unwrap();
    let err = Dataset::open(&out).unwrap_err().to_string();
    assert!(err.contains("manifest.json") && err.contains("test_arms_5"), "{err}");
}

#[test]
fn bad_recordings_are_refused_naming_the_file_and_place() {
    let dir = temp("bad");
    let opts = options(Axes::CjT);
    // Joint count not the layout's.
    let data = vec![1.0; 3 * 4 * 10];
    std::fs::write(dir.join("joints.npy"), npy("<f8", true, &[12, 10], &f64s(&data))).unwrap();
    std::fs::write(dir.join("joints.txt"), "a\n".repeat(10)).unwrap();
    // Labels of another length.
    std::fs::write(dir.join("short.npy"), cj_t_fortran(0, 10)).unwrap();
    std::fs::write(dir.join("short.txt"), "a\n".repeat(9)).unwrap();
    // NaN at frame 2, joint 3 (y).
    let mut v: Vec<f64> = (0..3 * J * 10).map(|i| i as f64 + 1.0).collect();
    v[2 * 3 * J + J + 3] = f64::NAN;
    std::fs::write(dir.join("nan.npy"), npy("<f8", true, &[3 * J, 10], &f64s(&v))).unwrap();
    std::fs::write(dir.join("nan.txt"), "a\n".repeat(10)).unwrap();
    // Truncated data and a missing label file.
    let mut cut = cj_t_fortran(0, 10);
    cut.truncate(cut.len() - 40);
    std::fs::write(dir.join("trunc.npy"), cut).unwrap();
    std::fs::write(dir.join("trunc.txt"), "a\n".repeat(10)).unwrap();
    std::fs::write(dir.join("nolabels.npy"), cj_t_fortran(0, 10)).unwrap();
    let parsed = arrays::import(&dir, &opts).unwrap();
    let reason = |stem: &str| {
        parsed.errors.iter().find(|e| e.path.file_stem().unwrap() == stem).map(|e| e.reason.clone()).unwrap_or_else(|| panic!("{stem} not refused"))
    };
    let r = reason("joints");
    assert!(r.contains("joints.npy") && r.contains("12 rows is not a multiple of layout test_arms_5's 5 joints"), "{r}");
    let r = reason("short");
    assert!(r.contains("short.txt") && r.contains("9 labels") && r.contains("10 frames"), "{r}");
    let r = reason("nan");
    assert!(r.contains("nan.npy") && r.contains("frame 2, joint 3 (elbow_right)") && r.contains("NaN"), "{r}");
    let r = reason("trunc");
    assert!(r.contains("trunc.npy") && r.contains("truncated"), "{r}");
    let r = reason("nolabels");
    assert!(r.contains("nolabels.txt"), "{r}");
    assert!(parsed.clips.is_empty());
    let err = finish(parsed, &ImportOptions::default()).unwrap_err().to_string();
    assert!(err.contains("nothing was written"), "{err}");
    // A hand layout cannot be the body.
    let hand = ArraysOptions { layout: LayoutId::MediaPipeHand21, ..opts };
    assert!(arrays::import(&dir, &hand).unwrap_err().to_string().contains("hand layout"));
}

#[test]
fn frame_labels_cut_into_runs() {
    let l: Vec<String> = "a a a b b c c c c a".split(' ').map(String::from).collect();
    let (segs, short) = labelled::segments(&l, 3, &["c".into()]);
    assert_eq!(segs, vec![(0, 2, "a".to_string())]);
    assert_eq!(short, 2, "b (2 frames) and the last a (1 frame)");
    let (segs, _) = labelled::segments(&l, 1, &[]);
    assert_eq!(segs.len(), 4);
    assert_eq!(segs[3], (9, 9, "a".to_string()));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    /// Fuzz: the array, table and label parsers return errors, never panic.
    #[test]
    fn array_parsers_never_panic_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400), axes in 0..3usize) {
        let p = Path::new("fuzz");
        let axes = [Axes::Tjc, Axes::CjT, Axes::JcT][axes];
        let mut with_magic = b"\x93NUMPY\x01\x00".to_vec();
        with_magic.extend(&bytes);
        for b in [&bytes, &with_magic] {
            if let Ok(a) = arrays::parse_npy(p, b) {
                let _ = arrays::frames_of(p, &a, axes, 2, LayoutId::Coco17);
            }
        }
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(a) = arrays::parse_table(p, &text) {
            if let Ok((t, c, v)) = arrays::frames_of(p, &a, axes, 17, LayoutId::Coco17) {
                let _ = arrays::sequence_of(p, LayoutId::Coco17, skelfuse_core::CoordSpace::ImageNormalized, t, c, &v);
            }
        }
        let _ = labelled::parse_frame_labels(p, &text, 3, p);
    }

    /// Fuzz near the formats: headers with odd shapes and dtypes, number tables.
    #[test]
    fn array_parsers_never_panic_near_valid(
        descr in prop::sample::select(vec!["<f8", ">f4", "<i2", "|u1", "<f2", "<c8", "|b1", "<U3"]),
        fortran in any::<bool>(),
        shape in prop::collection::vec(0usize..40, 0..4),
        data in prop::collection::vec(any::<u8>(), 0..300),
        table in "([-0-9.e,; ]{0,16}\n){0,20}",
    ) {
        let p = Path::new("fuzz");
        let bytes = npy(descr, fortran, &shape, &data);
        if let Ok(a) = arrays::parse_npy(p, &bytes) {
            for axes in [Axes::Tjc, Axes::CjT, Axes::JcT] {
                if let Ok((t, c, v)) = arrays::frames_of(p, &a, axes, 1, LayoutId::Coco17) {
                    prop_assert_eq!(v.len(), t * c);
                }
            }
        }
        let _ = arrays::parse_table(p, &table);
    }
}

#[test]
fn a_streaming_import_keeps_each_recording_whole_with_its_frame_labels() {
    use skelfuse_data::import::import_streaming;
    let dir = temp("recordings");
    let rec = dir.join("rec");
    std::fs::create_dir_all(&rec).unwrap();
    for r in 0..4 {
        std::fs::write(rec.join(format!("take{r}.npy")), cj_t_fortran(r, 30)).unwrap();
        std::fs::write(rec.join(format!("take{r}.txt")), labels(30)).unwrap();
    }
    let out = dir.join("ds");
    let opts = options(Axes::CjT);
    import_streaming(&out, false, &ImportOptions::default(), None, None, None, &mut |s| arrays::import_into(&rec, &opts, s)).unwrap();
    let ds = Dataset::open(&out).unwrap();
    let m = &ds.manifest;
    assert_eq!(m.recordings.len(), 4);
    assert_eq!(m.background_name(), "idle", "the background keeps its name in the source");
    let (reach, screw) = (Some(m.classes.iter().position(|c| c == "reach").unwrap()), Some(m.classes.iter().position(|c| c == "screw").unwrap()));
    for (r, info) in m.recordings.iter().enumerate() {
        assert_eq!((info.id.as_str(), info.frames), (format!("take{r}").as_str(), 30));
        // Every frame keeps its label, the short runs the clips dropped too; idle is background.
        let want: Vec<Option<usize>> = (0..30)
            .map(|i| match i {
                0..=3 => None,
                4..=13 | 16..=17 => reach,
                _ => screw,
            })
            .collect();
        assert_eq!(info.frame_labels(), want, "{}", info.id);
        let clip_splits: Vec<&str> = m.clips.iter().filter(|c| c.recording.as_deref() == Some(info.id.as_str())).map(|c| c.split.as_str()).collect();
        assert!(clip_splits.iter().all(|s| *s == info.split), "{}: {} vs its clips' {clip_splits:?}", info.id, info.split);
        let whole = ds.recording_raw(r, "body3d".parse().unwrap(), 0..30).unwrap();
        for (t, j) in [(0, 0), (17, 3), (29, 4)] {
            let v: Vec<f32> = (0..3).map(|c| value(r, t, j, c) as f32).collect();
            assert_eq!(whole.body.joint(t, j), &v[..], "{} frame {t} joint {j}", info.id);
        }
    }

    // With a segments list, the frames no segment covers are the background.
    let seg = dir.join("segments.csv");
    std::fs::write(&seg, "recording,start,end,label\ntake0,2,9,lift\ntake1,0,29,place\ntake2,5,5,lift\ntake3,10,19,place\n").unwrap();
    let opts = ArraysOptions { labelling: Labelling { segments: Some(seg), ..Labelling::default() }, ..options(Axes::CjT) };
    let out = dir.join("ds-segments");
    import_streaming(&out, false, &ImportOptions::default(), None, None, None, &mut |s| arrays::import_into(&rec, &opts, s)).unwrap();
    let ds = Dataset::open(&out).unwrap();
    let m = &ds.manifest;
    assert_eq!(m.background_name(), "background");
    let lift = m.classes.iter().position(|c| c == "lift");
    let labels = m.recordings[0].frame_labels();
    assert!(labels[..2].iter().all(Option::is_none) && labels[2..10].iter().all(|l| *l == lift) && labels[10..].iter().all(Option::is_none), "{labels:?}");
    assert!(m.recordings[1].frame_labels().iter().all(Option::is_some));
}
