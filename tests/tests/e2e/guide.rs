//! The guide (`docs/`): it builds with mdBook, every link inside it and in
//! the README resolves, its generated pages are this build's, and every
//! command block marked `runnable` runs.
//!
//! The book needs `mdbook` (DURIAN_MDBOOK, ~/.cache/durian/tools/bin/mdbook
//! where `.ci/run` installs it, or on PATH); without it the build test says
//! so and is skipped, unless DURIAN_REQUIRE_MDBOOK=1 (CI sets it).

use durian_tests::{assert_success, durian_bin, repo, scratch};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn mdbook() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DURIAN_MDBOOK") {
        return Some(p.into());
    }
    let cached = PathBuf::from(std::env::var_os("HOME")?).join(".cache/durian/tools/bin/mdbook");
    if cached.is_file() {
        return Some(cached);
    }
    let on_path = Command::new("mdbook").arg("--version").output();
    on_path
        .is_ok_and(|o| o.status.success())
        .then(|| "mdbook".into())
}

/// The values of attribute `attr` (`href`, `id`) in an HTML page.
fn attributes<'a>(html: &'a str, attr: &str) -> Vec<&'a str> {
    let needle = format!(" {attr}=\"");
    html.match_indices(&needle)
        .filter_map(|(at, _)| {
            let rest = &html[at + needle.len()..];
            rest.find('"').map(|end| &rest[..end])
        })
        .collect()
}

/// Links of a page that lead nowhere: a file that does not exist, or an
/// anchor that the target page does not have.
fn broken_links(book: &Path) -> Vec<String> {
    let book = book.canonicalize().unwrap();
    // Pages by their canonical path, as links are resolved to.
    let pages: BTreeMap<PathBuf, String> = walk(&book)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "html"))
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p.canonicalize().unwrap(), text)
        })
        .collect();
    let ids: BTreeMap<&PathBuf, BTreeSet<&str>> = pages
        .iter()
        .map(|(p, t)| (p, attributes(t, "id").into_iter().collect()))
        .collect();
    let mut broken = Vec::new();
    for (page, text) in &pages {
        // The print page repeats every chapter with its links rewritten.
        if page
            .file_name()
            .is_some_and(|n| n == "print.html" || n == "404.html")
        {
            continue;
        }
        let sources = attributes(text, "src");
        for href in attributes(text, "href").into_iter().chain(sources) {
            if href.contains("://") || href.starts_with("mailto:") {
                continue;
            }
            let (file, anchor) = href.split_once('#').unwrap_or((href, ""));
            let target = if file.is_empty() {
                page.clone()
            } else {
                page.parent().unwrap().join(file)
            };
            let Ok(target) = target.canonicalize() else {
                broken.push(format!("{}: {href} (no such file)", page.display()));
                continue;
            };
            if !target.starts_with(&book) {
                broken.push(format!("{}: {href} (outside the book)", page.display()));
                continue;
            }
            if !anchor.is_empty() && !ids.get(&target).is_some_and(|ids| ids.contains(anchor)) {
                broken.push(format!("{}: {href} (no such anchor)", page.display()));
            }
        }
    }
    broken
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(walk(&path));
        } else {
            out.push(path);
        }
    }
    out
}

#[test]
fn the_guide_builds_and_every_link_in_it_resolves() {
    let Some(mdbook) = mdbook() else {
        assert!(
            std::env::var_os("DURIAN_REQUIRE_MDBOOK").is_none(),
            "DURIAN_REQUIRE_MDBOOK is set but no mdbook was found"
        );
        eprintln!("guide build skipped: no mdbook (cargo install mdbook --version 0.5.4 --locked)");
        return;
    };
    let dir = scratch("guide");
    let out = Command::new(&mdbook)
        .arg("build")
        .arg(repo().join("docs"))
        .arg("--dest-dir")
        .arg(dir.join("book"))
        .output()
        .expect("start mdbook");
    assert_success(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("WARN") || l.contains("ERROR"))
        .collect();
    assert!(
        warnings.is_empty(),
        "mdbook warned:\n{}",
        warnings.join("\n")
    );
    let broken = broken_links(&dir.join("book"));
    assert!(
        broken.is_empty(),
        "broken links in the guide:\n{}",
        broken.join("\n")
    );
}

/// Markdown links `[text](target)` of a page, outside code.
fn markdown_links(text: &str) -> Vec<String> {
    let mut links = Vec::new();
    let mut in_fence = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
        }
        if in_fence || line.starts_with("    ") {
            continue;
        }
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let Some(end) = after.find(')') else { break };
            links.push(after[..end].to_owned());
            rest = &after[end..];
        }
    }
    links
}

#[test]
fn every_link_of_the_readme_resolves() {
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let broken: Vec<String> = markdown_links(&readme)
        .into_iter()
        .filter(|l| !l.contains("://"))
        .filter(|l| !repo().join(l.split('#').next().unwrap()).exists())
        .collect();
    assert!(
        broken.is_empty(),
        "README.md links to missing files: {broken:?}"
    );
}

/// The viewer's page of the command reference, which the CLI's unit test
/// cannot make (it needs the viewer's binary): what `durian reference`
/// writes with this build's viewer beside it.
#[test]
fn the_viewer_s_reference_page_is_this_build_s() {
    let dir = scratch("guide-reference");
    let out = Command::new(durian_bin())
        .arg("reference")
        .arg("--out")
        .arg(&*dir)
        .output()
        .unwrap();
    assert_success(&out);
    let page = repo().join("docs/src/reference/viewer.md");
    let checked_in = std::fs::read_to_string(&page).unwrap_or_default();
    let written = std::fs::read_to_string(dir.join("viewer.md")).unwrap();
    assert!(
        checked_in == written,
        "{} differs from what `durian reference` writes: run \
         `target/release/durian reference --out docs/src/reference` and commit it",
        page.display()
    );
}

/// The command blocks of a chapter marked runnable (```` ```sh,runnable ````).
fn runnable_blocks(text: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        let fence = line.trim_start().strip_prefix("```");
        match (&mut current, fence) {
            (None, Some(info)) if info.split([',', ' ']).any(|w| w == "runnable") => {
                current = Some(String::new());
            }
            (Some(block), Some(_)) => {
                blocks.push(std::mem::take(block));
                current = None;
            }
            (Some(block), None) => {
                block.push_str(line);
                block.push('\n');
            }
            (None, _) => {}
        }
    }
    blocks
}

/// Every runnable block of every chapter, in order, each chapter in a fresh
/// folder of its own with this build's `durian` first on PATH. A block is a
/// small case (seconds): one that fails or takes more than two minutes
/// fails the test with its chapter, its text and its output.
#[test]
fn the_guide_s_runnable_blocks_run() {
    let bin_dir = durian_bin().parent().unwrap().to_owned();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut chapters: Vec<PathBuf> = walk(&repo().join("docs/src"))
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    chapters.sort();
    let mut ran = 0;
    for chapter in chapters {
        let blocks = runnable_blocks(&std::fs::read_to_string(&chapter).unwrap());
        if blocks.is_empty() {
            continue;
        }
        let name = chapter.file_stem().unwrap().to_string_lossy().into_owned();
        let dir = scratch(&format!("guide-{name}"));
        for block in blocks {
            let start = Instant::now();
            let mut child = Command::new("bash")
                .args(["-euo", "pipefail", "-c", &block])
                .current_dir(&dir)
                .env("PATH", &path)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            while child.try_wait().unwrap().is_none() {
                if start.elapsed() > Duration::from_secs(120) {
                    let _ = child.kill();
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{}: this block failed ({}, {:.0} s):\n{block}\nstdout:\n{}\nstderr:\n{}",
                chapter.display(),
                out.status,
                start.elapsed().as_secs_f64(),
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            ran += 1;
        }
    }
    // The guide has runnable blocks in several chapters; none found means
    // the marker changed and nothing is tested.
    assert!(ran >= 5, "only {ran} runnable blocks found in docs/src");
}

/// The sweep file the README's tour runs is the one the guide's chapter on
/// sweeps shows (and runs): one cannot change without the other.
#[test]
fn the_quick_sweep_of_the_tour_is_the_guide_s() {
    let file = std::fs::read_to_string(repo().join("studies/quick.toml")).unwrap();
    let without_comments: String = file
        .lines()
        .skip_while(|l| l.starts_with('#') || l.is_empty())
        .map(|l| format!("{l}\n"))
        .collect();
    let chapter = std::fs::read_to_string(repo().join("docs/src/sweeps.md")).unwrap();
    let shown = chapter
        .split_once("cat > quick.toml <<'EOF'\n")
        .and_then(|(_, rest)| rest.split_once("EOF\n"))
        .map(|(body, _)| body)
        .expect("docs/src/sweeps.md shows quick.toml");
    assert_eq!(
        shown, without_comments,
        "studies/quick.toml against docs/src/sweeps.md"
    );
}
