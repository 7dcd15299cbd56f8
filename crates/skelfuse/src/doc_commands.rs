//! The `skelfuse ...` command lines of README.md and docs/, checked against the current
//! command line so that the documentation cannot drift from it (unit tests only).
//!
//! A line is a command line where it starts with `skelfuse ` inside a fenced code block, or is
//! an inline code span that does. A concrete line (`skelfuse train --config run.toml`) must
//! parse as it stands (clap's `try_parse_from`; nothing runs). A synopsis line, one with
//! `[optional]` parts, `a|b` alternatives or `...`, must name existing subcommands and only
//! flags that its command has.

use crate::cli::Cli;
use clap::CommandFactory;
use std::path::{Path, PathBuf};

/// One documented command line, where it is, and whether it is a mention in running text (an
/// inline code span, which may leave out what the command requires: `skelfuse hands`).
#[derive(Debug)]
pub struct DocLine {
    pub place: String,
    pub line: String,
    pub mention: bool,
}

/// The markdown files checked: README.md and every `.md` under docs/.
pub fn doc_files(root: &Path) -> Vec<PathBuf> {
    let mut files = vec![root.join("README.md")];
    if let Ok(entries) = std::fs::read_dir(root.join("docs")) {
        let mut docs: Vec<PathBuf> = entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "md")).collect();
        docs.sort();
        files.extend(docs);
    }
    files
}

/// The command lines of one markdown text (`name` for the places).
pub fn command_lines(name: &str, text: &str) -> Vec<DocLine> {
    let mut out = Vec::new();
    let mut fence = false;
    let mut pending: Option<(usize, String)> = None;
    let mut last_start = usize::MAX;
    for (n, raw) in text.lines().enumerate() {
        if raw.trim_start().starts_with("```") {
            fence = !fence;
            continue;
        }
        if fence {
            let line = strip_comment(raw.trim());
            // A synopsis continued on an indented line of options (`    [--batch B] ...`).
            if pending.is_none() && raw.starts_with(' ') && (line.starts_with('[') || line.starts_with("--")) {
                if let Some(last) = out.last_mut().filter(|l: &&mut DocLine| !l.mention && l.place == format!("{name}:{}", last_start + 1)) {
                    last.line.push(' ');
                    last.line.push_str(line);
                    continue;
                }
            }
            // Lines continued with a backslash are one command.
            let (start, mut joined) = pending.take().unwrap_or((n, String::new()));
            joined.push_str(line.trim_end_matches('\\').trim_end());
            if line.ends_with('\\') {
                joined.push(' ');
                pending = Some((start, joined));
                continue;
            }
            for part in commands_of(&joined) {
                if part.starts_with("skelfuse ") {
                    out.push(DocLine { place: format!("{name}:{}", start + 1), line: part, mention: false });
                    last_start = start;
                }
            }
        } else {
            for (i, span) in raw.split('`').enumerate() {
                if i % 2 == 1 && span.starts_with("skelfuse ") {
                    out.push(DocLine { place: format!("{name}:{}", n + 1), line: span.to_string(), mention: true });
                }
            }
        }
    }
    out
}

/// The commands of a shell line: split at `&&`, `;` and pipes, where a pipe is one (a ` | `
/// followed by an option is a synopsis's alternative: `--skeletons F | --video F`).
fn commands_of(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    for part in line.split("&&").flat_map(|p| p.split("; ")) {
        let mut cur = String::new();
        for (i, piece) in part.split(" | ").enumerate() {
            if i > 0 && !piece.trim_start().starts_with('-') && !piece.trim_start().starts_with('[') {
                out.push(std::mem::take(&mut cur).trim().to_string());
            } else if i > 0 {
                cur.push_str(" | ");
            }
            cur.push_str(piece);
        }
        out.push(cur.trim().to_string());
    }
    out
}

/// The line without a trailing `# comment` (a `#` after white space, outside quotes).
fn strip_comment(line: &str) -> &str {
    let mut quote = None;
    let mut prev_space = true;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '\'' | '"') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '#') if prev_space => return line[..i].trim_end(),
            _ => {}
        }
        prev_space = c.is_whitespace();
    }
    line
}

/// Shell words: white space separates, single and double quotes group.
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quote = None;
    let mut any = false;
    for c in line.chars() {
        match (quote, c) {
            (None, '\'' | '"') => {
                quote = Some(c);
                any = true;
            }
            (Some(q), c) if c == q => quote = None,
            (None, c) if c.is_whitespace() => {
                if any {
                    out.push(std::mem::take(&mut cur));
                    any = false;
                }
            }
            (_, c) => {
                cur.push(c);
                any = true;
            }
        }
    }
    if any {
        out.push(cur);
    }
    out
}

fn is_synopsis(words: &[String]) -> bool {
    words.iter().any(|w| w.contains('[') || w.contains(']') || w.contains('|') || w.contains("...") || w == "…")
        // A placeholder where a subcommand goes (`import F --input PATH`).
        || words.get(1).is_some_and(|w| w == "import") && words.get(2).is_some_and(|w| is_placeholder(w))
}

/// A word that stands for a value (`RUN`, `DIR`, `FILE.jsonl`, `N`).
fn is_placeholder(w: &str) -> bool {
    let stem = w.split('.').next().unwrap_or_default();
    !stem.is_empty() && stem.chars().all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
}

/// What is wrong with a documented command line (a mention: only its names and flags), if
/// anything.
pub fn check(line: &str, mention: bool) -> Result<(), String> {
    let mut args: Vec<std::ffi::OsString> = words(line).into_iter().map(Into::into).collect();
    args = crate::cli::rewrite_import_format(args);
    let words: Vec<String> = args.iter().map(|a| a.to_string_lossy().into_owned()).collect();
    if !mention && !is_synopsis(&words) {
        use clap::error::{ContextKind, ContextValue, ErrorKind};
        return match Cli::command().try_get_matches_from(&words) {
            Ok(_) => Ok(()),
            Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => Ok(()),
            // A placeholder, or a file the example names, that a value parser reads.
            Err(e)
                if matches!(e.kind(), ErrorKind::InvalidValue | ErrorKind::ValueValidation)
                    && (matches!(e.get(ContextKind::InvalidValue), Some(ContextValue::String(v)) if is_placeholder(v))
                        || e.to_string().contains("No such file")) =>
            {
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        };
    }
    // Synopsis: the subcommands (each of `a|b`), then every flag named.
    let mut commands = vec![Cli::command()];
    let mut rest = &words[1..];
    if words.get(1).is_some_and(|w| w == "..." || w == "…") {
        return Ok(());
    }
    loop {
        if commands.iter().all(|c| c.get_subcommands().next().is_none()) {
            break;
        }
        let Some(w) = rest.first() else { break };
        if w.starts_with('-') || w.starts_with('[') {
            // Flags of a command of subcommands (`import --hands`): those of any of them.
            if w != "--help" && w != "--version" {
                commands = commands.iter().flat_map(|c| c.get_subcommands().cloned().collect::<Vec<_>>()).collect();
            }
            break;
        }
        let mut next = Vec::new();
        for c in &commands {
            let subs: Vec<&clap::Command> = c.get_subcommands().collect();
            if w.chars().all(|ch| ch.is_ascii_uppercase() || ch == '_') {
                // A placeholder (`import F ...`): any of them.
                next.extend(subs.into_iter().cloned());
                continue;
            }
            for name in w.split('|') {
                match subs.iter().find(|s| s.get_name() == name) {
                    Some(s) => next.push((*s).clone()),
                    None => return Err(format!("no subcommand {name:?} of `{}`", c.get_name())),
                }
            }
        }
        commands = next;
        rest = &rest[1..];
    }
    for w in rest {
        for piece in w.split(['[', ']', '|']) {
            let Some(flag) = piece.strip_prefix("--") else { continue };
            let flag = flag.split('=').next().unwrap_or_default();
            if flag.is_empty() || flag == "help" || flag == "version" {
                continue;
            }
            let known =
                commands.iter().any(|c| c.get_arguments().any(|a| a.get_long() == Some(flag) || a.get_all_aliases().is_some_and(|al| al.contains(&flag))));
            if !known {
                let names: Vec<&str> = commands.iter().map(|c| c.get_name()).collect();
                return Err(format!("--{flag} is no flag of {names:?}"));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    #[test]
    fn every_documented_command_line_parses() {
        let mut lines = Vec::new();
        for f in doc_files(&root()) {
            let text = std::fs::read_to_string(&f).unwrap();
            lines.extend(command_lines(&f.strip_prefix(root()).unwrap().display().to_string(), &text));
        }
        assert!(lines.len() > 100, "{} command lines", lines.len());
        let bad: Vec<String> = lines
            .iter()
            .filter_map(|l| check(&l.line, l.mention).err().map(|e| format!("{}: {}\n    {}", l.place, l.line, e.lines().next().unwrap_or(""))))
            .collect();
        assert!(bad.is_empty(), "{} of {} documented command lines do not parse:\n{}", bad.len(), lines.len(), bad.join("\n"));
    }

    fn check_line(line: &str) -> Result<(), String> {
        check(line, false)
    }

    #[test]
    fn the_checker_finds_what_drifted() {
        assert!(check_line("skelfuse train --config run.toml --out runs/a").is_ok());
        assert!(check_line("skelfuse train --config run.toml --no-such-flag").is_err());
        assert!(check_line("skelfuse trian --config run.toml").is_err());
        assert!(check_line("skelfuse predict --run RUN --data DIR --clip '#0' --model-runtime tract").is_ok());
        assert!(check_line("skelfuse predict --run RUN --data DIR --clip '#0' --runtime tract").is_err());
        // Synopsis lines: flags of their command, each subcommand of `a|b`.
        assert!(check_line("skelfuse pose|holistic --frames DIR|VIDEO --out FILE.jsonl [--no-tracking]").is_ok());
        assert!(check_line("skelfuse pose|holistic --frames DIR [--no-such]").is_err());
        assert!(check_line("skelfuse eval --run RUN [--model-runtime auto|torch|ort|tract]").is_ok());
        assert!(check_line("skelfuse import F --input PATH --out DIR [--skip-bad]").is_ok());
        assert!(check_line("skelfuse --version").is_ok());
        // Mentions in running text: names and flags only; placeholders stand for values.
        assert!(check("skelfuse hands", true).is_ok() && check_line("skelfuse hands").is_err());
        assert!(check("skelfuse import --hands", true).is_ok() && check("skelfuse import --no-such", true).is_err());
        assert!(check_line("skelfuse bench-model --run RUN --model-runtime R").is_ok());
        assert!(check_line("skelfuse bench-model --run RUN --model-runtime fast").is_err());
        // Comments, continuations and pipes.
        let text = "```sh\nskelfuse replay --data D --clip '#0' | skelfuse stream --run R   # a comment\nskelfuse train \\\n  --config run.toml\n```\n`skelfuse inspect DIR` inline\n";
        let found: Vec<String> = command_lines("t.md", text).into_iter().map(|l| l.line).collect();
        assert!(command_lines("t.md", text).iter().map(|l| l.mention).eq([false, false, false, true]));
        assert_eq!(found, ["skelfuse replay --data D --clip '#0'", "skelfuse stream --run R", "skelfuse train --config run.toml", "skelfuse inspect DIR"]);
        // A synopsis's alternatives and its indented continuation are one line.
        let text = "```\nskelfuse segment --run RUN --skeletons F | --video F [--labels L]\n     [--no-such N]\n```\n";
        let found = command_lines("t.md", text);
        assert_eq!(found.len(), 1, "{found:?}");
        assert!(found[0].line.ends_with("[--no-such N]") && check_line(&found[0].line).is_err(), "{found:?}");
    }
}
