//! LAMMPS in, OVITO out: `durian import lammps` on a durian run written as a
//! LAMMPS would write it and on a real LAMMPS run of the same model, and
//! `durian export extxyz` read back by ASE.

use durian_schema::mcap_log::{LogMessage, LogReader};
use durian_schema::v1::{Frame, Observables, RunInfo};
use durian_tests::{assert_success, durian_bin, lammps_python, python, python_dir, scratch};
use std::path::Path;
use std::process::Command;

fn durian(args: &[&str]) -> std::process::Output {
    let out = Command::new(durian_bin()).args(args).output().unwrap();
    assert_success(&out);
    out
}

fn log(path: &Path) -> (RunInfo, Vec<Frame>) {
    let (info, frames, _) = log_with_observables(path);
    (info, frames)
}

fn log_with_observables(path: &Path) -> (RunInfo, Vec<Frame>, Vec<Observables>) {
    let mut reader = LogReader::open(path).unwrap();
    let info = reader.run_info().unwrap().clone();
    let (mut frames, mut observables) = (Vec::new(), Vec::new());
    while let Some(e) = reader.next_entry() {
        match e.unwrap().message {
            LogMessage::Frame(f) => frames.push(f),
            LogMessage::Observables(o) => observables.push(o),
            _ => {}
        }
    }
    assert!(reader.is_complete(), "{} is not complete", path.display());
    (info, frames, observables)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The npz of the appendix-A rule on the log's own frames: u[frame][0|1][particle].
fn rule(python: &Path, npz: &Path) -> Vec<Vec<Vec<f64>>> {
    let out = Command::new(python)
        .args([
            "-c",
            "import json, sys, numpy; print(json.dumps(numpy.load(sys.argv[1])['u'].tolist()))",
        ])
        .arg(npz)
        .output()
        .unwrap();
    assert_success(&out);
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A run and its import: the log's frames, the import's, and the
/// appendix-A rule applied to the log's own frames (u[frame][0|1][particle]).
struct RoundTrip {
    info: RunInfo,
    frames: Vec<Frame>,
    back: RunInfo,
    got: Vec<Frame>,
    u_rule: Vec<Vec<Vec<f64>>>,
}

/// A durian log written as a LAMMPS dump by the independent numpy writer
/// (gzipped, atoms shuffled, velocities total, LAMMPS's box and flow
/// frame), then imported: the log's frames, the import's, and the
/// appendix-A rule applied to the log's own frames.
fn through_a_dump(dir: &Path, run: &Path, model: &[&str]) -> RoundTrip {
    let (info, frames) = log(&run.join("frames.mcap"));
    let dump = dir.join("dump.lammpstrj.gz");
    let npz = dir.join("rule.npz");
    let py = python();
    let out = Command::new(&py)
        .arg(python_dir().join("durian_to_dump.py"))
        .args([
            s(&run.join("frames.mcap")),
            s(&dump),
            s(&npz),
            "--total-velocities",
            "--shuffle",
            "--gzip",
        ])
        .output()
        .unwrap();
    assert_success(&out);
    let imported = dir.join("imported");
    let (dt, gdot) = (format!("{}", info.dt), format!("{}", info.shear_rate));
    let mut args = vec![
        "import",
        "lammps",
        s(&dump),
        "--out",
        s(&imported),
        "--radius",
        "1=0.7",
        "--radius",
        "2=0.5",
        "--shear-rate",
        &gdot,
        "--dt",
        &dt,
    ];
    args.extend(model);
    let out = durian(&args);
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        said.contains("velocities total, the streaming velocity removed"),
        "{said}"
    );
    assert!(said.contains("(1 flips of the box)"), "{said}");
    let (back, got) = log(&imported.join("frames.mcap"));
    assert_eq!(got.len(), frames.len());
    RoundTrip {
        info,
        frames,
        back,
        got,
        u_rule: rule(&py, &npz),
    }
}

#[test]
fn a_durian_run_written_as_a_lammps_dump_imports_back_to_the_same_run() {
    // 300 disks sheared to strain 0.8: through the flip at 1/2 and across
    // the boundaries, in frames 20 steps apart.
    let dir = scratch("lammps-roundtrip");
    let run = dir.join("run");
    durian(&[
        "sim",
        "--quiet",
        "--n",
        "300",
        "--shear-rate",
        "1e-2",
        "--strain",
        "0.8",
        "--frame-strain",
        "2e-3",
        "--out",
        s(&run),
    ]);
    let RoundTrip {
        info,
        frames,
        back,
        got,
        u_rule,
    } = through_a_dump(&dir, &run, &[]);
    assert_eq!(back.n, info.n);
    assert_eq!(back.particle_ids, (1..=info.n).collect::<Vec<_>>());
    assert_eq!(back.radii, info.radii);
    assert!((back.lx - info.lx).abs() < 1e-12 && (back.phi - info.phi).abs() < 1e-12);
    let (mut worst_u_vs_durian, mut worst) = (0f64, [0f64; 4]);
    for (k, (a, b)) in frames.iter().zip(&got).enumerate() {
        assert!(
            (a.strain - b.strain).abs() < 1e-12 && (a.tilt - b.tilt).abs() < 1e-9,
            "frame {k}"
        );
        assert_eq!(a.step, b.step);
        let (rule_x, rule_y) = (&u_rule[k][0], &u_rule[k][1]);
        for i in 0..a.x.len() {
            // The same point of the same cell (an atom on the edge may come
            // back as its image on the other side).
            let (mut dx, mut dy) = (b.x[i] - a.x[i], b.y[i] - a.y[i]);
            let n2 = (dy / a.ly).round();
            (dx, dy) = (dx - n2 * a.tilt, dy - n2 * a.ly);
            dx -= a.lx * (dx / a.lx).round();
            worst[0] = worst[0].max(dx.hypot(dy));
            worst[1] = worst[1].max((b.vx[i] - a.vx[i]).abs().max((b.vy[i] - a.vy[i]).abs()));
            let (rx, ry) = (rule_x[i], rule_y[i]);
            worst[2] = worst[2].max((b.ux[i] - rx).abs().max((b.uy[i] - ry).abs()));
            worst_u_vs_durian =
                worst_u_vs_durian.max((b.ux[i] - a.ux[i]).abs().max((b.uy[i] - a.uy[i]).abs()));
        }
        // The stress the importer computes from the stated model is the
        // simulator's own at that configuration.
        worst[3] = worst[3].max((b.sigma_xy - a.sigma_xy).abs() / a.sigma_xy.abs());
    }
    eprintln!(
        "round trip: positions {:.1e}, velocities {:.1e}, u against the rule {:.1e}, u against durian's integrated u {:.1e}, sigma_xy {:.1e} relative",
        worst[0], worst[1], worst[2], worst_u_vs_durian, worst[3]
    );
    assert!(worst[0] < 1e-9 && worst[1] < 1e-9, "{worst:?}");
    assert!(
        worst[2] < 1e-9,
        "u rebuilt from the dump vs the rule on the log: {}",
        worst[2]
    );
    assert!(worst[3] < 1e-9, "sigma_xy {}", worst[3]);
    // Frames 20 steps apart: the rule's trapezoid for the affine part over
    // a frame interval is not the sum of the simulator's steps, an error
    // of second order in the interval (about 1e-6 here after 0.8 of strain,
    // for displacements of order 1). Frames every step: the next test.
    assert!(
        worst_u_vs_durian < 1e-5,
        "u vs durian's: {worst_u_vs_durian}"
    );
}

#[test]
fn the_displacement_rebuilt_from_a_dump_of_every_step_is_the_one_durian_integrates() {
    // The simulator's u is the appendix-A rule summed over its steps, so a
    // dump of every step gives it back to rounding, across the flip.
    let dir = scratch("lammps-every-step");
    let (before, run) = (dir.join("before"), dir.join("run"));
    durian(&[
        "sim",
        "--quiet",
        "--n",
        "300",
        "--shear-rate",
        "1e-2",
        "--strain",
        "0.47",
        "--frame-strain",
        "0.47",
        "--out",
        s(&before),
    ]);
    // 300 steps from strain 0.47 to 0.53, one frame each.
    durian(&[
        "sim",
        "--quiet",
        "--packing",
        s(&before.join("frames.mcap")),
        "--shear-rate",
        "1e-2",
        "--dt",
        "0.02",
        "--strain",
        "0.06",
        "--frame-strain",
        "2e-4",
        "--out",
        s(&run),
    ]);
    let RoundTrip { frames, got, .. } = through_a_dump(&dir, &run, &[]);
    assert_eq!(frames.len(), 301);
    assert!(frames.windows(2).all(|w| w[1].step == w[0].step + 1));
    let (a0, b0) = (&frames[0], &got[0]);
    let (mut worst, mut largest) = (0f64, 0f64);
    for (a, b) in frames.iter().zip(&got) {
        for i in 0..a.x.len() {
            let (ux, uy) = (a.ux[i] - a0.ux[i], a.uy[i] - a0.uy[i]);
            let (bx, by) = (b.ux[i] - b0.ux[i], b.uy[i] - b0.uy[i]);
            worst = worst.max((bx - ux).abs()).max((by - uy).abs());
            largest = largest.max(ux.hypot(uy));
        }
    }
    eprintln!("every step: rebuilt u against durian's {worst:.1e} (|u| up to {largest:.1e})");
    assert!(largest > 1e-3, "nothing moved: {largest}");
    assert!(worst < 1e-9, "rebuilt u against durian's: {worst:e}");
}

#[test]
fn a_pair_drag_run_imported_from_a_dump_has_the_simulators_dissipation() {
    // Pair drag dissipates in the contacts' relative velocities, image
    // velocities across the sheared boundary included: the importer
    // computes it from the dumped velocities, and must get the simulator's.
    let dir = scratch("lammps-pair-drag");
    let run = dir.join("run");
    durian(&[
        "sim",
        "--quiet",
        "--drag",
        "pair",
        "--n",
        "300",
        "--shear-rate",
        "1e-2",
        "--strain",
        "0.6",
        "--frame-strain",
        "5e-3",
        "--out",
        s(&run),
    ]);
    let RoundTrip { frames, got, .. } = through_a_dump(&dir, &run, &["--drag", "pair"]);
    let relative = |a: f64, b: f64| (a - b).abs() / a.abs().max(1e-300);
    let mut worst = [0f64; 3];
    for (a, b) in frames.iter().zip(&got).skip(1) {
        worst[0] = worst[0].max(relative(a.dissipation, b.dissipation));
        worst[1] = worst[1].max(relative(a.sigma_xy, b.sigma_xy));
    }
    // The drag stress is in the observables.
    let (_, _, ours) = log_with_observables(&run.join("frames.mcap"));
    let (_, _, theirs) = log_with_observables(&dir.join("imported/frames.mcap"));
    for o in theirs.iter().skip(1) {
        let a = ours.iter().find(|a| a.step == o.step).unwrap();
        worst[2] = worst[2].max(relative(a.sigma_drag_xy, o.sigma_drag_xy));
    }
    eprintln!(
        "pair drag through a dump: dissipation {:.1e}, sigma_xy {:.1e}, sigma_drag_xy {:.1e} relative",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|w| *w < 1e-9), "{worst:?}");
}

#[test]
fn malformed_dumps_and_impossible_statements_are_refused_by_name() {
    let dir = scratch("lammps-malformed");
    let frame = |step: u64, xy: f64| {
        format!(
            "ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS xy xz yz pp pp pp\n{} {} {xy}\n-5 5 0\n-0.5 0.5 0\nITEM: ATOMS id type x y\n1 1 0.0 0.0\n2 2 2.0 1.0\n",
            -5.0 + xy.min(0.0),
            5.0 + xy.max(0.0)
        )
    };
    let try_import = |text: &str, extra: &[&str]| {
        let path = dir.join("d.lammpstrj");
        std::fs::write(&path, text).unwrap();
        let out = Command::new(durian_bin())
            .args([
                "import",
                "lammps",
                s(&path),
                "--out",
                s(&dir.join("o")),
                "--radius",
                "1=0.7",
                "--radius",
                "2=0.5",
            ])
            .args(["--shear-rate", "1e-3", "--dt", "0.1"])
            .args(extra)
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // 100 steps at 1e-3 x 0.1 move the tilt by 0.1; here it jumps by 1.
    let e = try_import(&(frame(0, 0.0) + &frame(100, 1.0)), &[]);
    assert!(
        e.contains("d.lammpstrj:12:") && e.contains("a box that jumps"),
        "{e}"
    );
    let e = try_import(&(frame(100, 0.1) + &frame(0, 0.0)), &[]);
    assert!(e.contains(":12:") && e.contains("time order"), "{e}");
    let e = try_import(&frame(0, 0.0).replace("2 2 2.0", "2 3 2.0"), &[]);
    assert!(
        e.contains(":1:") && e.contains("atom type 3 has no radius"),
        "{e}"
    );
    let e = try_import(&frame(0, 0.0).replace("2 2 2.0", "1 2 2.0"), &[]);
    assert!(
        e.contains(":11:") && e.contains("atom id 1 appears twice"),
        "{e}"
    );
    let e = try_import(&frame(0, 0.0).replace("id type x y", "id type q"), &[]);
    assert!(e.contains(":9:") && e.contains("no positions"), "{e}");
    let e = try_import(&frame(0, 0.0), &["--drag", "viscous"]);
    assert!(e.contains("viscous"), "{e}");
    let e = try_import(
        &(frame(0, 0.0) + &frame(100, 0.1).replace("-5 5 0", "-5 6 0")),
        &[],
    );
    assert!(
        e.contains(":12:") && e.contains("durian's cell is fixed"),
        "{e}"
    );
}

/// `lmp` of the LAMMPS venv, running bench/lammps/in.bubble in `work`.
fn lammps(python: &Path, work: &Path, vars: &[(&str, &str)]) {
    let lmp = python.parent().unwrap().join("lmp");
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/lammps/in.bubble");
    let mut cmd = Command::new(lmp);
    cmd.current_dir(work).args([
        "-in",
        s(&input),
        "-log",
        "log.lammps",
        "-screen",
        "none",
        "-nocite",
    ]);
    for (k, v) in vars {
        cmd.args(["-var", k, v]);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "LAMMPS failed: {}{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
        std::fs::read_to_string(work.join("log.lammps")).unwrap_or_default()
    );
}

#[test]
fn a_lammps_run_imported_gives_lammps_stress_and_runs_every_analysis() {
    let Some(py) = lammps_python() else { return };
    let dir = scratch("lammps-run");
    // in.bubble at N = 1240, gdot = 1e-3, dt = 0.1 to strain 1.5, a dump
    // every 1e-2 of strain, and LAMMPS's own average of the stress over
    // strain 0.5 .. 1.5 (steps 5001 .. 15000).
    lammps(
        &py,
        &dir,
        &[
            ("N", "1240"),
            ("GDOT", "1e-3"),
            ("STEPS", "15000"),
            ("SEED", "3"),
            ("DUMP", "dump.lammpstrj"),
            ("DUMPEVERY", "100"),
            ("AVG", "10000"),
            ("AVGFILE", "average.txt"),
            ("STRESS", "stress.txt"),
        ],
    );
    let imported = dir.join("imported");
    let common = [
        "--radius",
        "1=0.7",
        "--radius",
        "2=0.5",
        "--shear-rate",
        "1e-3",
        "--dt",
        "0.1",
    ];
    let mut args = vec!["import", "lammps", "--thermo"];
    let (dump, stress) = (dir.join("dump.lammpstrj"), dir.join("stress.txt"));
    args.extend([s(&stress), s(&dump), "--out", s(&imported)]);
    args.extend(common);
    durian(&args);
    let log_path = imported.join("frames.mcap");
    durian(&[
        "analyze",
        "rheology",
        "--log",
        s(&log_path),
        "--no-publish",
        "--param",
        "from=0.50005",
        "--param",
        "to=1.50005",
    ]);
    let ours = json(&imported.join("rheology.json"))["sigma_xy"]["mean"]
        .as_f64()
        .unwrap();
    let avg = std::fs::read_to_string(dir.join("average.txt")).unwrap();
    let row: Vec<f64> = avg
        .lines()
        .rfind(|l| !l.starts_with('#'))
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(row[0], 15000.0, "{avg}");
    let theirs = -row[3];
    eprintln!(
        "steady sigma_xy: durian over the imported table {ours}, LAMMPS's own average {theirs}"
    );
    assert!(
        (ours - theirs).abs() < 1e-9 * theirs.abs(),
        "{ours} vs {theirs}"
    );

    // Without the table, the observables come from the model at each frame.
    // LAMMPS evaluates its pressure during the force pass, before fix deform
    // adds the step's affine shear to the positions it then dumps, so no
    // row is at a dumped configuration: the model's stress there sits about
    // G gdot dt above LAMMPS's neighbouring rows (0.6% here). What this
    // checks is the contact law, its factor, the area and the sign.
    let from_model = dir.join("from-model");
    let mut args = vec!["import", "lammps", s(&dump), "--out", s(&from_model)];
    args.extend(common);
    durian(&args);
    let (_, frames) = log(&from_model.join("frames.mcap"));
    let rows = stress_rows(&stress);
    let (mut ours, mut theirs, mut worst) = (0.0, 0.0, 0f64);
    for f in frames.iter().filter(|f| (0.5..1.49).contains(&f.strain)) {
        let lammps = -rows
            .iter()
            .find(|r| r.0 == f.step + 1)
            .expect("the next row")
            .1;
        (ours, theirs) = (ours + f.sigma_xy, theirs + lammps);
        worst = worst.max((f.sigma_xy / lammps - 1.0).abs());
    }
    eprintln!(
        "the model's stress at the dumped configurations / LAMMPS's next rows: {:.4} on average, {worst:.3} apart at worst",
        ours / theirs
    );
    assert!(
        (ours / theirs - 1.0).abs() < 0.02 && worst < 0.05,
        "{} {worst}",
        ours / theirs
    );

    for name in [
        "velocity_field",
        "diffusion",
        "dissipation",
        "displacement_field",
    ] {
        durian(&["analyze", name, "--log", s(&log_path), "--no-publish"]);
    }
    let xi = json(&imported.join("velocity_field.json"))["xi"]
        .as_f64()
        .unwrap();
    let d_e = json(&imported.join("diffusion.json"))["d_e"]
        .as_f64()
        .unwrap();
    eprintln!("LAMMPS run through durian's analyzers: xi = {xi}, D_e = {d_e}");
    assert!(xi.is_finite() && xi > 0.0 && d_e.is_finite() && d_e > 0.0);
}

/// (timestep, pxy) of a fix ave/time file.
fn stress_rows(path: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let v: Vec<&str> = l.split_whitespace().collect();
            (v[0].parse().unwrap(), v[3].parse().unwrap())
        })
        .collect()
}

#[test]
fn an_extxyz_export_reads_back_in_ase_field_by_field() {
    let Some(py) = lammps_python() else { return };
    let dir = scratch("extxyz");
    let run = dir.join("run");
    durian(&[
        "sim",
        "--quiet",
        "--n",
        "200",
        "--shear-rate",
        "1e-2",
        "--strain",
        "0.7",
        "--frame-strain",
        "5e-2",
        "--out",
        s(&run),
    ]);
    let xyz = dir.join("run.xyz");
    durian(&[
        "export",
        "extxyz",
        s(&run.join("frames.mcap")),
        "--strain",
        "0.3..0.7",
        "--out",
        s(&xyz),
    ]);
    let (_, frames) = log(&run.join("frames.mcap"));
    let frames: Vec<&Frame> = frames
        .iter()
        .filter(|f| (0.3..=0.7).contains(&f.strain))
        .collect();
    let script = r#"
import json, sys
import ase.io
out = []
for a in ase.io.read(sys.argv[1], index=":", format="extxyz"):
    out.append({
        "cell": a.cell.array.tolist(), "pbc": a.pbc.tolist(),
        "pos": a.positions.tolist(), "radius": a.arrays["radius"].tolist(),
        "velo": a.arrays["velo"].tolist(), "u": a.arrays["nonaffine_displacement"].tolist(),
        "id": a.arrays["id"].tolist(), "strain": a.info["Strain"], "time": a.info["Time"],
    })
print(json.dumps(out))
"#;
    let out = Command::new(&py)
        .args(["-c", script, s(&xyz)])
        .output()
        .unwrap();
    assert_success(&out);
    let read: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(read.len(), frames.len());
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    for (a, f) in read.iter().zip(&frames) {
        assert_eq!(num(&a["strain"]), f.strain);
        assert_eq!(num(&a["time"]), f.time);
        let cell = &a["cell"];
        assert_eq!(
            [num(&cell[0][0]), num(&cell[1][0]), num(&cell[1][1])],
            [f.lx, f.tilt, f.ly]
        );
        assert_eq!(a["pbc"], serde_json::json!([true, true, false]));
        for i in 0..f.x.len() {
            assert_eq!(a["id"][i].as_u64().unwrap(), i as u64 + 1);
            assert_eq!(
                [
                    num(&a["pos"][i][0]),
                    num(&a["pos"][i][1]),
                    num(&a["pos"][i][2])
                ],
                [f.x[i], f.y[i], 0.0]
            );
            assert_eq!(num(&a["radius"][i]), f.radius[i]);
            assert_eq!(
                [num(&a["velo"][i][0]), num(&a["velo"][i][1])],
                [f.vx[i], f.vy[i]]
            );
            assert_eq!([num(&a["u"][i][0]), num(&a["u"][i][1])], [f.ux[i], f.uy[i]]);
        }
    }
    // A window with no frame is an error that says what the log spans.
    let out = Command::new(durian_bin())
        .args([
            "export",
            "extxyz",
            s(&run.join("frames.mcap")),
            "--strain",
            "2..3",
            "--out",
            s(&dir.join("none.xyz")),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("holds no frame") && e.contains("0.7"), "{e}");
}
