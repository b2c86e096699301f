//! The reports committed under `studies/` are what the committed digests
//! give: each is made again from its runs' digests and compared byte for
//! byte (report.md and report.json; the plots are drawn from the same
//! numbers). A change to the report's code or to a study's digests that
//! is not followed by `durian report DIR --out REPORT` fails here.

use std::path::Path;

/// (the runs' directory, the committed report), as `durian report` was
/// called from the repository's root.
const REPORTS: [(&str, &str); 3] = [
    ("studies/runs/thesis", "studies/thesis-report-1st"),
    (
        "studies/runs/thesis-protocol",
        "studies/thesis-protocol-report",
    ),
    ("studies/runs/thesis-2", "studies/thesis-report"),
];

#[test]
fn each_committed_report_is_what_its_digests_give() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    // The report names its runs' directory as it was given: relative to
    // the root. This test binary holds this one test, so the working
    // directory is its own.
    std::env::set_current_dir(&root).unwrap();
    let scratch = std::env::temp_dir().join(format!("durian-committed-{}", std::process::id()));
    let mut checked = 0;
    for (runs, committed) in REPORTS {
        if !Path::new(committed).join("report.md").exists() {
            // A study still running has no committed report yet.
            continue;
        }
        let out = scratch.join(Path::new(committed).file_name().unwrap());
        durian_report::document::report(Path::new(runs), &out)
            .unwrap_or_else(|e| panic!("{runs}: {e}"));
        for file in ["report.md", "report.json"] {
            let (a, b) = (
                std::fs::read_to_string(Path::new(committed).join(file)).unwrap(),
                std::fs::read_to_string(out.join(file)).unwrap(),
            );
            if a != b {
                let line = a.lines().zip(b.lines()).position(|(x, y)| x != y);
                panic!(
                    "{committed}/{file} is not what {runs}'s digests give (first difference at line {:?}: {:?} vs {:?}); run `durian report {runs} --out {committed}` and commit it",
                    line.map(|l| l + 1),
                    line.and_then(|l| a.lines().nth(l)),
                    line.and_then(|l| b.lines().nth(l)),
                );
            }
        }
        checked += 1;
    }
    assert!(checked >= 2, "only {checked} committed reports found");
    let _ = std::fs::remove_dir_all(&scratch);
}
