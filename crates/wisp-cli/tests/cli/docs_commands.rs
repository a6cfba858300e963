//! Every `wisp` command the README and docs/*.md show is one the CLI takes:
//! command lines in code blocks parse as they are written, and every
//! subcommand and `--flag` named in inline code exists (synopses with
//! placeholders such as `SCENE` or `[--frames a..b]` are left out).
#![allow(clippy::unwrap_used)]

use crate::common::root;
use clap::{CommandFactory, Parser};
use wisp_cli::Cli;

/// A documented command: where it is, its words, and whether it is a whole
/// runnable line (a code block) or a mention (inline code).
struct Shown {
    at: String,
    words: Vec<String>,
    whole: bool,
}

fn is_placeholder(s: &str) -> bool {
    s.contains(['[', ']', '|', '…', '<'])
        || s.contains("...")
        || s.split(|c: char| !c.is_ascii_alphanumeric() && c != '_')
            .any(|w| {
                w.len() > 1
                    && w.chars()
                        .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit())
                    && w.chars().any(|c| c.is_ascii_uppercase())
            })
        || s.contains("WxH")
}

/// `wisp …` words of a line, without a prompt, `cargo run … --` prefix or comment.
fn command_words(line: &str) -> Option<Vec<String>> {
    let mut s = line.trim().trim_start_matches("$ ");
    if let Some(rest) = s.strip_prefix("cargo run") {
        s = rest.split_once(" -- ")?.1;
        return command_words(&format!("wisp {s}"));
    }
    let s = s.split(" #").next().unwrap().trim();
    let words: Vec<String> = s
        .split_whitespace()
        .map(|w| w.trim_matches(|c| c == '"' || c == '\'').to_string())
        .collect();
    let second = words.get(1)?;
    (words[0] == "wisp" && !second.ends_with(':') && !is_placeholder(s)).then_some(words)
}

fn shown_commands() -> Vec<Shown> {
    let mut files = vec![root().join("README.md")];
    let mut docs: Vec<_> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let (mut fenced, mut pending) = (false, String::new());
        for (i, line) in text.lines().enumerate() {
            let at = format!("{name}:{}", i + 1);
            if line.trim_start().starts_with("```") {
                fenced = !fenced;
                continue;
            }
            if fenced {
                let joined = format!("{pending} {}", line.trim());
                if let Some(rest) = joined.strip_suffix('\\') {
                    pending = rest.to_string();
                    continue;
                }
                pending.clear();
                if let Some(words) = command_words(&joined) {
                    out.push(Shown {
                        at,
                        words,
                        whole: true,
                    });
                }
                continue;
            }
            for span in line.split('`').skip(1).step_by(2) {
                if let Some(words) = command_words(span) {
                    out.push(Shown {
                        at: at.clone(),
                        words,
                        whole: false,
                    });
                }
            }
        }
    }
    out
}

/// The subcommand `words` name and the flags that follow, checked against clap.
fn check_mention(s: &Shown) -> Result<(), String> {
    let mut cmd = Cli::command();
    let mut rest = &s.words[1..];
    while let Some(sub) = rest.first().and_then(|w| cmd.find_subcommand(w)).cloned() {
        cmd = sub;
        rest = &rest[1..];
    }
    if cmd.get_name() == Cli::command().get_name() {
        return Err(format!("`{}` is no subcommand", s.words[1]));
    }
    for w in rest.iter().filter(|w| w.starts_with('-') && w.len() > 1) {
        let flag = w.split('=').next().unwrap();
        let known = cmd.get_arguments().any(|a| {
            flag.strip_prefix("--")
                .is_some_and(|l| a.get_long() == Some(l))
                || (!flag.starts_with("--")
                    && flag
                        .chars()
                        .nth(1)
                        .is_some_and(|c| a.get_short() == Some(c)))
        }) || flag == "--help"
            || flag == "-h";
        if !known {
            return Err(format!("`wisp {}` has no {flag}", cmd.get_name()));
        }
    }
    Ok(())
}

#[test]
fn every_documented_command_is_one_the_cli_takes() {
    let shown = shown_commands();
    let whole = shown.iter().filter(|s| s.whole).count();
    assert!(
        shown.len() > 60 && whole >= 8,
        "{} commands found, {whole} whole",
        shown.len()
    );
    let mut wrong = Vec::new();
    for s in &shown {
        let result = check_mention(s).and_then(|()| match s.whole {
            true => Cli::try_parse_from(&s.words)
                .map(|_| ())
                .map_err(|e| e.to_string()),
            false => Ok(()),
        });
        if let Err(e) = result {
            let first = e.lines().next().unwrap_or_default().to_string();
            wrong.push(format!("{}: `{}`: {first}", s.at, s.words.join(" ")));
        }
    }
    assert!(
        wrong.is_empty(),
        "documented commands the CLI refuses:\n{}",
        wrong.join("\n")
    );
}
