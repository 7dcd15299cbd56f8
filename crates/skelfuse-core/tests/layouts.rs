//! User-defined layouts: TOML files, checks with errors that name the key, registration, and
//! serialization as a whole definition.

use proptest::prelude::*;
use skelfuse_core::layout::{LayoutDef, LayoutId, LayoutKind, Side};

const UPPER: &str = r#"
name = "test_upper_7"
joints = ["pelvis", "spine", "neck", "shoulder_left", "wrist_left", "shoulder_right", "wrist_right"]
parents = ["", "pelvis", "spine", "neck", "shoulder_left", "neck", "shoulder_right"]
wrists = { left = "wrist_left", right = "wrist_right" }
"#;

fn with(find: &str, replace: &str) -> String {
    assert!(UPPER.contains(find), "{find}");
    UPPER.replace(find, replace)
}

fn err(text: &str) -> String {
    LayoutDef::from_toml(text).and_then(LayoutId::define).unwrap_err()
}

#[test]
fn a_layout_file_defines_a_layout_like_a_built_in_one() {
    let id = LayoutId::define(LayoutDef::from_toml(UPPER).unwrap()).unwrap();
    assert!(!id.is_builtin());
    assert_eq!(id.as_str(), "test_upper_7");
    assert_eq!("test_upper_7".parse::<LayoutId>().unwrap(), id);
    let l = id.layout();
    assert_eq!(l.num_joints(), 7);
    assert_eq!(l.kind, LayoutKind::Body);
    assert_eq!(l.root(), 0);
    assert_eq!(l.parent(4), Some(3));
    assert_eq!(l.wrist(Side::Left), Some(4));
    assert_eq!(l.wrist(Side::Right), Some(6));
    assert_eq!(l.bones().len(), 6);
    assert_eq!(l.mirror_map(), vec![0, 1, 2, 5, 6, 3, 4]);
    // The same definition again is the same layout.
    assert_eq!(LayoutId::define(LayoutDef::from_toml(UPPER).unwrap()).unwrap(), id);
}

#[test]
fn a_custom_layout_serializes_as_its_definition_and_reads_back() {
    let id = LayoutId::define(LayoutDef::from_toml(&with("test_upper_7", "test_serde_7")).unwrap()).unwrap();
    let json = serde_json::to_value(id).unwrap();
    assert_eq!(json["name"], "test_serde_7");
    assert_eq!(json["joints"][3], "shoulder_left");
    assert_eq!(json["wrists"]["right"], "wrist_right");
    let back: LayoutId = serde_json::from_value(json.clone()).unwrap();
    assert_eq!(back, id);
    // A definition read where it was not yet registered registers it.
    let mut other = json;
    other["name"] = "test_serde_fresh".into();
    let fresh: LayoutId = serde_json::from_value(other).unwrap();
    assert_eq!(fresh.as_str(), "test_serde_fresh");
    assert_eq!(fresh.num_joints(), 7);
    // Built-in layouts stay names.
    assert_eq!(serde_json::to_string(&LayoutId::Ntu25).unwrap(), "\"ntu_25\"");
}

#[test]
fn every_built_in_layout_round_trips_through_its_toml() {
    for id in LayoutId::ALL {
        let def = id.def();
        let text = def.to_toml();
        let back = LayoutDef::from_toml(&text).unwrap_or_else(|e| panic!("{id}: {e}\n{text}"));
        assert_eq!(back, def, "{id}");
        // Under another name it defines the same structure.
        let mut renamed = back;
        renamed.name = format!("copy_of_{}", id.as_str());
        let copy = LayoutId::define(renamed).unwrap();
        let (a, b) = (id.layout(), copy.layout());
        assert_eq!(a.names().collect::<Vec<_>>(), b.names().collect::<Vec<_>>(), "{id}");
        assert_eq!(a.bones(), b.bones(), "{id}");
        assert_eq!((a.kind, a.wrists, a.hand_wrist), (b.kind, b.wrists, b.hand_wrist), "{id}");
    }
}

#[test]
fn malformed_layout_files_are_refused_naming_the_key() {
    let cases: Vec<(String, &str)> = vec![
        (
            with("\"shoulder_left\", \"neck\", \"shoulder_right\"]", "\"shoulder_left\", \"nekc\", \"shoulder_right\"]"),
            "parents[5] (of \"shoulder_right\"): unknown joint \"nekc\"",
        ),
        (with("parents = [\"\", \"pelvis\"", "parents = [\"neck\", \"pelvis\""), "no root"),
        (with("parents = [\"\", \"pelvis\", \"spine\"", "parents = [\"\", \"neck\", \"spine\""), "cycle"),
        (
            with("\"wrist_left\", \"shoulder_right\", \"wrist_right\"]", "\"wrist_left\", \"neck\", \"wrist_right\"]"),
            "joints[5]: \"neck\" occurs twice (also joints[2])",
        ),
        (with("right = \"wrist_right\"", "right = \"wrist_rihgt\""), "wrists.right: \"wrist_rihgt\" is not a joint"),
        (with("right = \"wrist_right\"", "right = \"wrist_left\""), "same joint"),
        (with("\"neck\", \"shoulder_right\"]", "\"neck\"]"), "parents: 6 entries for 7 joints"),
        (with("parents = [\"\", \"pelvis\"", "parents = [\"\", \"\""), "a layout has one root"),
        (with("parents = [\"\", \"pelvis\",", "parents = [\"\", \"spine\","), "\"spine\" is its own parent"),
        (with("name = \"test_upper_7\"", "name = \"ntu_25\""), "built-in layout"),
        (with("name = \"test_upper_7\"", "name = \"has space\""), "name \"has space\""),
        (with("wrists = {", "wirsts = {"), "unknown field `wirsts`"),
        (format!("kind = \"hand\"\n{}", UPPER), "a hand layout has one `wrist"),
        (with("joints = [", "joints = 3\nxjoints = ["), "joints"),
        ("name = \"x\"\njoints = []\nparents = []".to_string(), "joints: the list is empty"),
    ];
    for (text, want) in cases {
        let e = err(&text);
        assert!(e.contains(want), "want {want:?} in {e:?}");
    }
    // One name, one definition.
    LayoutId::define(LayoutDef::from_toml(&with("test_upper_7", "test_taken_7")).unwrap()).unwrap();
    let other = with("test_upper_7", "test_taken_7").replace("wrists = { left = \"wrist_left\", right = \"wrist_right\" }", "");
    assert!(err(&other).contains("a different layout named \"test_taken_7\""));
}

#[test]
fn a_toml_syntax_error_names_the_line() {
    let e = err("name = \"x\"\njoints = [\"a\",\nparents = [\"\"]\n");
    assert!(e.contains("line"), "{e}");
}

#[test]
fn a_layout_file_error_names_the_file() {
    let dir = std::env::temp_dir().join(format!("skelfuse-layouts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, UPPER.replace("right = \"wrist_right\"", "right = \"nope\"")).unwrap();
    let e = LayoutId::resolve(path.to_str().unwrap()).unwrap_err();
    assert!(e.contains("bad.toml") && e.contains("wrists.right"), "{e}");
    let e = LayoutId::resolve(dir.join("missing.toml").to_str().unwrap()).unwrap_err();
    assert!(e.contains("missing.toml"), "{e}");
    let e = LayoutId::resolve("kinect").unwrap_err();
    assert!(e.contains("unknown layout") && e.contains("ntu_25"), "{e}");
}

#[test]
fn a_hand_layout_wrist_defaults_to_the_root() {
    let text = "name = \"test_hand_4\"\nkind = \"hand\"\njoints = [\"palm\", \"a\", \"b\", \"c\"]\nparents = [\"\", \"palm\", \"a\", \"palm\"]\n";
    let id = LayoutId::define(LayoutDef::from_toml(text).unwrap()).unwrap();
    assert_eq!(id.layout().hand_wrist, Some(0));
    let text = text.replace("test_hand_4", "test_hand_4b") + "wrist = \"c\"\n";
    let id = LayoutId::define(LayoutDef::from_toml(&text).unwrap()).unwrap();
    assert_eq!(id.layout().hand_wrist, Some(3));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Fuzz: arbitrary text never panics the layout reader.
    #[test]
    fn layout_files_never_panic_on_arbitrary_text(text in ".{0,300}") {
        let _ = LayoutDef::from_toml(&text);
    }

    /// Fuzz near the format: joint and parent lists drawn from a few names.
    #[test]
    fn layout_files_never_panic_near_valid(
        joints in prop::collection::vec("[a-c]{0,2}", 0..6),
        parents in prop::collection::vec("[a-c]{0,2}", 0..6),
        kind in prop::sample::select(vec!["body", "hand", "x"]),
        wrists in prop::option::of(("[a-c]{0,2}", "[a-c]{0,2}")),
    ) {
        let q = |v: &[String]| v.iter().map(|s| format!("{s:?}")).collect::<Vec<_>>().join(", ");
        let mut text = format!("name = \"fz\"\nkind = \"{kind}\"\njoints = [{}]\nparents = [{}]\n", q(&joints), q(&parents));
        if let Some((l, r)) = wrists {
            text += &format!("wrists = {{ left = {l:?}, right = {r:?} }}\n");
        }
        if let Ok(def) = LayoutDef::from_toml(&text) {
            // A definition that passes the checks is a tree over its joints.
            prop_assert_eq!(def.joints.len(), def.parents.len());
            prop_assert_eq!(def.parents.iter().filter(|p| p.is_empty()).count(), 1);
        }
    }
}
