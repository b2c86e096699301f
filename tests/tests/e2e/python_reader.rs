//! A log written by durian is decoded by Python's generic `mcap` +
//! `mcap-protobuf-support` readers, with no durian code, to the same values.

use durian_schema::mcap_log::{Compression, LogMessage, LogWriter, WriterOptions};
use durian_schema::testing::SyntheticRun;
use durian_tests::{python, python_dir, scratch};
use serde_json::Value;
use std::process::Command;

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn python_decodes_every_compression() {
    let dir = scratch("python-reader");
    let messages = SyntheticRun::new("py-run", 250, 1e-3, 11).messages(12);
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let path = dir.join(format!("{compression}.mcap"));
        let mut w = LogWriter::create(
            &path,
            WriterOptions {
                compression,
                chunk_size: 32 << 10,
                ..Default::default()
            },
        )
        .unwrap();
        for m in &messages {
            w.send(m.clone()).unwrap();
        }
        w.finish().unwrap();

        let out = Command::new(python())
            .arg(python_dir().join("read_log.py"))
            .arg(&path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let lines: Vec<Value> = String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let (decoded, metadata): (Vec<&Value>, Vec<&Value>) =
            lines.iter().partition(|v| v.get("schema").is_some());
        assert_eq!(decoded.len(), messages.len(), "{compression}");
        for (m, py) in messages.iter().zip(&decoded) {
            let f = &py["fields"];
            match m {
                LogMessage::Run(run) => {
                    assert_eq!(py["schema"], "durian.v1.RunInfo");
                    assert_eq!(py["topic"], "/durian/run");
                    assert_eq!(f["run_id"], "py-run");
                    assert_eq!(f["n"].as_u64().unwrap(), run.n);
                    assert_eq!(f["lx"].as_f64().unwrap(), run.lx);
                    assert_eq!(f["shear_rate"].as_f64().unwrap(), run.shear_rate);
                    assert_eq!(f["drag"], "mean");
                    assert_eq!(f64s(&f["radii"]), run.radii);
                }
                LogMessage::Observables(o) => {
                    assert_eq!(py["schema"], "durian.v1.Observables");
                    assert_eq!(f["step"].as_u64().unwrap(), o.step);
                    assert_eq!(f["sigma_xy"].as_f64().unwrap(), o.sigma_xy);
                    assert_eq!(f["gamma"].as_f64().unwrap(), o.gamma);
                    assert_eq!(f["contacts"].as_u64().unwrap(), o.contacts);
                }
                LogMessage::Frame(fr) => {
                    assert_eq!(py["schema"], "durian.v1.Frame");
                    assert_eq!(py["topic"], "/durian/frames");
                    assert_eq!(f["strain"].as_f64().unwrap(), fr.strain);
                    assert_eq!(f["tilt"].as_f64().unwrap(), fr.tilt);
                    assert_eq!(f64s(&f["x"]), fr.x);
                    assert_eq!(f64s(&f["y"]), fr.y);
                    assert_eq!(f64s(&f["vx"]), fr.vx);
                    assert_eq!(f64s(&f["vy"]), fr.vy);
                    assert_eq!(f64s(&f["ux"]), fr.ux);
                    assert_eq!(f64s(&f["uy"]), fr.uy);
                    assert_eq!(f64s(&f["radius"]), fr.radius);
                    assert_eq!(
                        py["log_time"].as_u64().unwrap(),
                        (fr.time * 1e9).round() as u64
                    );
                }
                LogMessage::End(e) => {
                    assert_eq!(py["schema"], "durian.v1.RunEnd");
                    assert_eq!(f["reason"], "completed");
                    assert_eq!(f["strain"].as_f64().unwrap(), e.strain);
                }
                LogMessage::Result(_) => unreachable!(),
            }
        }
        assert_eq!(metadata.len(), 1);
        assert_eq!(metadata[0]["metadata"], "durian.run");
        assert_eq!(metadata[0]["values"]["run_id"], "py-run");
    }
}
