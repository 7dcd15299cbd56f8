//! The flag that answers a library error, for the command that ran. The libraries state what
//! went wrong and name no flags; this maps their typed errors to the running command's own
//! flags (a flag the command lacks is never named) and to what this build has (a runtime the
//! build leaves out is never offered).

use clap::{ArgMatches, CommandFactory};
use skelfuse_data::DataError;
use skelfuse_hands::HandsError;
use skelfuse_nn::NnError;

/// What this build can run: ONNX Runtime and tract are optional features.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Built {
    pub ort: bool,
    pub tract: bool,
}

impl Built {
    pub const THIS: Built = Built { ort: cfg!(feature = "ort"), tract: cfg!(feature = "tract") };
}

/// The definition of the command that ran (`import openpose`, not `import`).
pub struct Ran {
    command: clap::Command,
}

impl Ran {
    /// The command at `path` under the top-level parser (None where there is none).
    pub fn at(path: &[&str]) -> Option<Ran> {
        let mut command = crate::cli::Cli::command();
        for name in path {
            command = command.find_subcommand(name)?.clone();
        }
        Some(Ran { command })
    }

    /// The subcommand path (`["import", "openpose"]`) that `matches` (the top-level parser's)
    /// ran: all that start-up keeps, the definition is built by [`Ran::at`] only for a hint.
    pub fn path_of(matches: &ArgMatches) -> Vec<String> {
        let mut path = Vec::new();
        let mut m = matches;
        while let Some((name, sub)) = m.subcommand() {
            path.push(name.to_string());
            m = sub;
        }
        path
    }

    /// Whether the command takes `--flag` (given with its dashes).
    pub fn has(&self, flag: &str) -> bool {
        let long = flag.trim_start_matches("--");
        self.command.get_arguments().any(|a| a.get_long() == Some(long))
    }
}

/// The hint for `err` in the command `ran` on a build with `built`, where there is one.
pub fn hint(err: &anyhow::Error, ran: &Ran, built: Built) -> Option<String> {
    let has = |f: &str| ran.has(f);
    let flag = |f: &str, text: String| has(f).then_some(text);
    for cause in err.chain() {
        if let Some(e) = cause.downcast_ref::<DataError>() {
            let h = match e {
                DataError::Exists(_) => flag("--force", "pass --force to replace it".into()),
                DataError::BadFiles(_) => flag("--skip-bad", "pass --skip-bad to import the rest".into()),
                DataError::SelectionWithoutHands(_) => {
                    flag("--select", "pass a fusion without hands, or a selection with hands (+hands2d or +hands3d) as --select".into())
                }
                DataError::SelectionUnavailable { .. } => flag("--select", "pass one of the dataset's selections as --select".into()),
                DataError::UnnamedLayout { .. } => flag("--layout", "name the layout with --layout NAME or --layout FILE.toml".into()),
                _ => None,
            };
            if h.is_some() {
                return h;
            }
        }
        if let Some(e) = cause.downcast_ref::<NnError>() {
            let h = match e {
                NnError::RunExists(_) => match (has("--resume"), has("--out")) {
                    (true, true) => Some("use --resume to continue it, or another --out".into()),
                    (true, false) => Some("use --resume to continue it".into()),
                    (false, true) => Some("pass another --out".into()),
                    (false, false) => None,
                },
                NnError::NoTrainingSplit { .. } => Some(
                    "evaluate it with a run trained elsewhere: `skelfuse eval --run RUN --data DIR --split test`, or `skelfuse predict --run RUN --data DIR --clip #0`".into(),
                ),
                NnError::NoCuda => flag("--device", "--device cuda needs a libtorch that sees a GPU; use --device cpu or --device auto".into()),
                NnError::NotExported(_) => Some("write it on the training machine first: `skelfuse export --run RUN --format onnx`".into()),
                NnError::StaleExport { .. } => Some("export it again: `skelfuse export --run RUN --format onnx`".into()),
                NnError::OnnxOnCuda => flag("--device", "pass --device cpu (or --device auto) for an exported model".into()),
                // The model's runtime failed: its flag is --model-runtime, whatever the error
                // below says of the hand runtimes it shares.
                NnError::Runtime { source, .. } => runtime_hint(source, "--model-runtime", ran, built),
                _ => None,
            };
            if h.is_some() || matches!(e, NnError::Runtime { .. }) {
                return h;
            }
        }
        if let Some(skelfuse_nn::infer::stream::StreamError::ZeroWindow) = cause.downcast_ref() {
            return (has("--window") && has("--stride")).then(|| "pass --window and --stride of at least 1".into());
        }
        if let Some(e) = cause.downcast_ref::<HandsError>() {
            let h = match e {
                HandsError::MissingModels { .. } => flag("--models", "--models DIR names another folder of the converted models".into()),
                e => runtime_hint(e, "--runtime", ran, built),
            };
            if h.is_some() {
                return h;
            }
        }
    }
    None
}

/// What to do where a runtime chosen by `flag` (`--runtime`, the pose and hand models';
/// `--model-runtime`, a run's model) is not there. Only runtimes this build has are offered.
fn runtime_hint(e: &HandsError, flag: &str, ran: &Ran, built: Built) -> Option<String> {
    let offer = |rt: &str, there: bool| if there && ran.has(flag) { format!(", or use {flag} {rt}") } else { String::new() };
    match e {
        HandsError::NoOrtLibrary => Some(format!(
            "ONNX Runtime is loaded at run time: set ORT_DYLIB_PATH to its libonnxruntime.so (the PyPI onnxruntime wheel's onnxruntime/capi/){}",
            offer("tract", built.tract)
        )),
        HandsError::OrtNotBuilt => {
            Some(format!("this build leaves out ONNX Runtime: rebuild with the default features (or `--features ort`){}", offer("tract", built.tract)))
        }
        HandsError::TractNotBuilt => {
            Some(format!("this build leaves out tract (an optional feature): rebuild with `--features tract`{}", offer("ort", built.ort)))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::Cli;
    use clap::error::ErrorKind;
    use clap::Parser;
    use std::path::PathBuf;

    /// Every leaf command's subcommand path.
    fn leaves(c: &clap::Command, path: Vec<String>, out: &mut Vec<Vec<String>>) {
        let subs: Vec<_> = c.get_subcommands().filter(|s| s.get_name() != "help").collect();
        if subs.is_empty() && !path.is_empty() {
            out.push(path);
            return;
        }
        for s in subs {
            let mut p = path.clone();
            p.push(s.get_name().to_string());
            leaves(s, p, out);
        }
    }

    /// One of each error a hint answers, the model runtime's wrapped as the classifier wraps it.
    fn errors() -> Vec<anyhow::Error> {
        let sel: skelfuse_data::Selection = skelfuse_data::Selection::NAMES[0].parse().unwrap();
        let runtime = |source| anyhow::Error::new(NnError::Runtime { what: "loading model.onnx".into(), source });
        vec![
            DataError::Exists(PathBuf::from("out")).into(),
            DataError::BadFiles(vec!["a.json: line 1".into()]).into(),
            DataError::SelectionWithoutHands(sel).into(),
            DataError::SelectionUnavailable { selection: sel, available: "body_2d".into() }.into(),
            DataError::UnnamedLayout { path: PathBuf::from("a.npy"), place: "header".into(), joints: 7 }.into(),
            NnError::RunExists(PathBuf::from("run")).into(),
            NnError::NoTrainingSplit { dataset: PathBuf::from("d"), splits: vec!["test".into()] }.into(),
            NnError::NoCuda.into(),
            NnError::NotExported(PathBuf::from("run/model.onnx")).into(),
            NnError::StaleExport { path: PathBuf::from("run/model.onnx"), why: "weights".into() }.into(),
            NnError::OnnxOnCuda.into(),
            skelfuse_nn::infer::stream::StreamError::ZeroWindow.into(),
            HandsError::MissingModels { path: PathBuf::from("models") }.into(),
            HandsError::NoOrtLibrary.into(),
            HandsError::OrtNotBuilt.into(),
            HandsError::TractNotBuilt.into(),
            runtime(HandsError::NoOrtLibrary),
            runtime(HandsError::OrtNotBuilt),
            runtime(HandsError::TractNotBuilt),
        ]
    }

    /// The `--flag` tokens of a hint outside its backticked text, each with the word after it,
    /// and the backticked `skelfuse ...` command lines.
    fn flags_and_commands(hint: &str) -> (Vec<(String, Option<String>)>, Vec<String>) {
        let mut flags = Vec::new();
        let mut commands = Vec::new();
        for (i, part) in hint.split('`').enumerate() {
            if i % 2 == 1 {
                if let Some(c) = part.strip_prefix("skelfuse ") {
                    commands.push(c.to_string());
                }
                continue;
            }
            // A flag followed by punctuation, or last, is named without a value.
            let words: Vec<&str> = part.split_whitespace().map(|w| w.trim_start_matches('(')).collect();
            for (j, w) in words.iter().enumerate() {
                if let Some(name) = w.strip_prefix("--") {
                    let bare = name.trim_end_matches([',', '.', ';', ':', ')']);
                    let value = (bare.len() == name.len()).then(|| words.get(j + 1)).flatten();
                    flags.push((format!("--{bare}"), value.map(|v| v.trim_end_matches([',', '.', ';', ':', ')']).to_string())));
                }
            }
        }
        (flags, commands)
    }

    #[test]
    fn every_hint_names_flags_that_its_command_parses() {
        let mut paths = Vec::new();
        leaves(&Cli::command(), Vec::new(), &mut paths);
        assert!(paths.len() > 20, "{paths:?}");
        let mut checked = 0;
        for built in [Built { ort: true, tract: true }, Built { ort: true, tract: false }, Built { ort: false, tract: true }] {
            for path in &paths {
                let p: Vec<&str> = path.iter().map(String::as_str).collect();
                let ran = Ran::at(&p).unwrap();
                for err in errors() {
                    let Some(h) = hint(&err, &ran, built) else { continue };
                    let (flags, commands) = flags_and_commands(&h);
                    for (flag, next) in flags {
                        assert!(ran.has(&flag), "skelfuse {}: the hint names {flag}, which it lacks: {h}", p.join(" "));
                        // A flag of named values followed by a word: the word is one, and parses.
                        let arg = ran.command.get_arguments().find(|a| a.get_long() == Some(&flag[2..])).unwrap();
                        let named: Vec<String> = if arg.get_action().takes_values() {
                            arg.get_possible_values().iter().map(|v| v.get_name().to_string()).collect()
                        } else {
                            Vec::new()
                        };
                        if let (false, Some(v)) = (named.is_empty(), next) {
                            assert!(named.contains(&v), "skelfuse {}: the hint's {flag} {v:?} is none of {named:?}: {h}", p.join(" "));
                            let mut args = vec!["skelfuse"];
                            args.extend(&p);
                            args.extend([flag.as_str(), v.as_str()]);
                            if let Err(e) = Cli::try_parse_from(&args) {
                                assert!(
                                    !matches!(e.kind(), ErrorKind::UnknownArgument | ErrorKind::InvalidValue | ErrorKind::ValueValidation),
                                    "{args:?} (the hint {h:?}) does not parse: {e}"
                                );
                            }
                        }
                        checked += 1;
                    }
                    for c in commands {
                        let args: Vec<&str> = std::iter::once("skelfuse").chain(c.split_whitespace()).collect();
                        Cli::try_parse_from(&args).unwrap_or_else(|e| panic!("the hint's command {c:?} does not parse: {e}"));
                        checked += 1;
                    }
                    // A runtime the build leaves out is never offered.
                    if !built.tract {
                        assert!(!h.contains("runtime tract"), "{h}");
                    }
                    if !built.ort {
                        assert!(!h.contains("runtime ort"), "{h}");
                    }
                }
            }
        }
        assert!(checked > 100, "{checked}");
    }

    #[test]
    fn a_model_runtime_error_names_the_model_runtime_flag() {
        let predict = Ran::at(&["predict"]).unwrap();
        let err = anyhow::Error::new(NnError::Runtime { what: "model.onnx".into(), source: HandsError::NoOrtLibrary });
        // The deploy build: ONNX Runtime without tract.
        let deploy = Built { ort: true, tract: false };
        let h = hint(&err, &predict, deploy).unwrap();
        assert!(h.contains("ORT_DYLIB_PATH") && !h.contains("--runtime") && !h.contains("tract"), "{h}");
        let h = hint(&err, &predict, Built { ort: true, tract: true }).unwrap();
        assert!(h.contains("--model-runtime tract") && !h.contains("--runtime "), "{h}");
        // recognize has both flags: the model's error names the model's, the pose model's the other.
        let recognize = Ran::at(&["recognize"]).unwrap();
        assert!(hint(&err, &recognize, deploy).is_some_and(|h| !h.contains("--runtime")));
        let tract = anyhow::Error::new(NnError::Runtime { what: "model.onnx".into(), source: HandsError::TractNotBuilt });
        assert_eq!(
            hint(&tract, &recognize, deploy).as_deref(),
            Some("this build leaves out tract (an optional feature): rebuild with `--features tract`, or use --model-runtime ort")
        );
        let pose = anyhow::Error::new(HandsError::TractNotBuilt);
        assert!(hint(&pose, &recognize, deploy).is_some_and(|h| h.ends_with("or use --runtime ort")));
        // A flag the command lacks is not named.
        let layouts = Ran::at(&["layouts"]).unwrap();
        assert_eq!(hint(&anyhow::Error::new(DataError::Exists("x".into())), &layouts, deploy), None);
    }
}
