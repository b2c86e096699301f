//! Analyzers on synthetic streams with known answers.

use durian_analyzers::framework;
use durian_schema::rng::Rng;
use durian_schema::source::{FrameSource, Item, SourceError};
use durian_schema::v1::{Frame, RunEnd, RunInfo};
use std::collections::VecDeque;

struct VecSource {
    info: RunInfo,
    items: VecDeque<Item>,
}

impl FrameSource for VecSource {
    fn run_info(&self) -> &RunInfo {
        &self.info
    }
    fn next_item(&mut self) -> Result<Option<Item>, SourceError> {
        Ok(self.items.pop_front())
    }
}

/// `frames` frames, one `frame_strain` apart, with uy from `uy(frame, particle)`.
fn stream(
    n: usize,
    frames: usize,
    frame_strain: f64,
    uy: impl FnMut(usize, usize) -> f64,
) -> VecSource {
    stream_with(n, frames, frame_strain, uy, |_, _| 0.0)
}

/// Likewise with the non-affine velocity vy from `vy(frame, particle)`.
fn stream_with(
    n: usize,
    frames: usize,
    frame_strain: f64,
    mut uy: impl FnMut(usize, usize) -> f64,
    mut vy: impl FnMut(usize, usize) -> f64,
) -> VecSource {
    let info = RunInfo {
        run_id: "synthetic".into(),
        n: n as u64,
        lx: 40.0,
        ly: 40.0,
        shear_rate: 1e-3,
        dt: 0.1,
        frame_strain,
        frame_interval: (frame_strain / 1e-4).round() as u64,
        ..Default::default()
    };
    let mut items = VecDeque::new();
    for t in 0..frames {
        let strain = t as f64 * frame_strain;
        items.push_back(Item::Frame(Frame {
            step: t as u64,
            strain,
            time: strain / 1e-3,
            uy: (0..n).map(|i| uy(t, i)).collect(),
            vy: (0..n).map(|i| vy(t, i)).collect(),
            ..Default::default()
        }));
    }
    items.push_back(Item::End(RunEnd {
        reason: "completed".into(),
        ..Default::default()
    }));
    VecSource { info, items }
}

fn diffusion(source: &mut VecSource, name: &str) -> serde_json::Value {
    let mut p = toml::Table::new();
    p.insert("from".into(), 0.0.into());
    p.insert("plateau_from".into(), 0.05.into());
    p.insert("max_window".into(), 1.0.into());
    analyze("diffusion", p, source, name)
}

fn analyze(
    analyzer: &str,
    p: toml::Table,
    source: &mut VecSource,
    name: &str,
) -> serde_json::Value {
    let reg = durian_analyzers::find(analyzer).unwrap();
    let mut a = (reg.build)(&p).unwrap();
    let dir = std::env::temp_dir().join(format!("durian-synthetic-{name}-{}", std::process::id()));
    let options = framework::RunOptions {
        report_strain: 0.5,
        publish: false,
    };
    let out = framework::run(a.as_mut(), source, &dir, &options).unwrap();
    assert!(out.error.is_none());
    out.summary
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn a_gaussian_random_walk_gives_its_diffusion_constant_and_alpha_one() {
    let (n, frames, frame_strain, d) = (400, 1500, 1e-3, 0.25f64);
    let mut rng = Rng::new(7);
    let mut pos = vec![0.0; n];
    let step = (2.0 * d * frame_strain).sqrt();
    let mut src = stream(n, frames, frame_strain, |t, i| {
        if t > 0 {
            pos[i] += step * rng.normal();
        }
        pos[i]
    });
    let s = diffusion(&mut src, "walk");
    let de = s["d_e"].as_f64().unwrap();
    assert!((de / d - 1.0).abs() < 0.05, "D_e = {de}, expected {d}");
    for (w, (m, a)) in floats(&s["windows"]).iter().zip(
        floats(&s["msd_over_2dgamma"])
            .iter()
            .zip(floats(&s["alpha"])),
    ) {
        assert!(
            (m / d - 1.0).abs() < 0.1,
            "window {w}: <dy^2>/(2 dgamma) = {m}"
        );
        assert!((a - 1.0).abs() < 0.1, "window {w}: alpha = {a}");
    }
}

#[test]
fn ballistic_motion_gives_a_squared_window() {
    let (n, frames, frame_strain) = (300, 800, 1e-3);
    let mut rng = Rng::new(3);
    let v: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
    let mut src = stream(n, frames, frame_strain, |t, i| {
        v[i] * t as f64 * frame_strain
    });
    let s = diffusion(&mut src, "ballistic");
    let w = floats(&s["windows"]);
    let m = floats(&s["msd_over_2dgamma"]);
    // <dy^2> = <v^2> dgamma^2 exactly, so <dy^2>/(2 dgamma) = <v^2> dgamma / 2.
    let v2 = v.iter().map(|x| x * x).sum::<f64>() / n as f64;
    for (w, m) in w.iter().zip(&m) {
        assert!((m / (v2 * w / 2.0) - 1.0).abs() < 1e-9, "window {w}: {m}");
    }
    assert!(w.len() > 20 && *w.last().unwrap() >= 0.5);
}

#[test]
fn an_exponentially_correlated_velocity_gives_its_correlation_strain() {
    // AR(1) per particle: C(lag) = a^lag, so C = 1/e at lag tau = -1/ln a frames.
    let (n, frames, frame_strain, tau) = (300, 2000, 1e-3, 12.0f64);
    let a = (-1.0 / tau).exp();
    let s = (1.0 - a * a).sqrt();
    let mut rng = Rng::new(11);
    let mut v: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
    let mut src = stream_with(
        n,
        frames,
        frame_strain,
        |_, _| 0.0,
        |t, i| {
            if t > 0 {
                v[i] = a * v[i] + s * rng.normal();
            }
            v[i]
        },
    );
    let mut p = toml::Table::new();
    p.insert("from".into(), 0.0.into());
    let out = analyze("vacf", p, &mut src, "vacf");
    let star = out["dgamma_star"].as_f64().unwrap();
    assert!(
        (star / (tau * frame_strain) - 1.0).abs() < 0.1,
        "dgamma* = {star}, expected {}",
        tau * frame_strain
    );
    let c = floats(&out["c_vy"]);
    assert_eq!(c[0], 1.0);
}

/// The keys of `v` and of the objects inside it, by their own names; the
/// entries of `grid` and `fields` are described by those keys' texts.
fn keys(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, v) in m {
                out.push(k.clone());
                if k != "grid" && k != "fields" {
                    keys(v, out);
                }
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|v| keys(v, out)),
        _ => {}
    }
}

#[test]
fn every_summary_says_what_its_numbers_are() {
    let (n, frames, frame_strain) = (50, 300, 5e-3);
    let mut rng = Rng::new(5);
    for reg in durian_analyzers::REGISTRY {
        let mut src = stream_with(
            n,
            frames,
            frame_strain,
            |t, i| (t * i) as f64 * 1e-4,
            |_, _| rng.normal(),
        );
        // Observables between the frames, for the analyzers that read them.
        let items: Vec<Item> = src.items.drain(..).collect();
        for item in items {
            if let Item::Frame(f) = &item {
                src.items
                    .push_back(Item::Observables(durian_schema::v1::Observables {
                        step: f.step,
                        strain: f.strain,
                        sigma_xy: 1e-3 + 1e-4 * rng.normal(),
                        gamma: 1.6 + 0.1 * rng.normal(),
                        energy: 0.1,
                        ..Default::default()
                    }));
            }
            src.items.push_back(item);
        }
        let s = analyze(reg.name, toml::Table::new(), &mut src, reg.name);
        let units = s["units"]
            .as_object()
            .unwrap_or_else(|| panic!("{}: no units: {s}", reg.name));
        let mut found = Vec::new();
        keys(&s, &mut found);
        for k in found {
            if ["analyzer", "run_id", "units"].contains(&k.as_str()) {
                continue;
            }
            assert!(
                units.get(&k).is_some_and(|u| u.is_string()),
                "{}: key {k:?} has no units entry: {}",
                reg.name,
                s["units"]
            );
        }
    }
    // What a sample of a block-averaged mean is, per analyzer.
    let mut src = stream(n, frames, frame_strain, |_, _| 0.0);
    let s = analyze("rheology", toml::Table::new(), &mut src, "rheology-units");
    assert!(
        s["units"]["tau"]
            .as_str()
            .unwrap()
            .contains("observable_interval")
    );
    assert!(
        s["units"]["sigma_xy"]
            .as_str()
            .unwrap()
            .contains("k per unit area")
    );
    let mut src = stream(n, frames, frame_strain, |_, _| 0.0);
    let s = analyze("velocity", toml::Table::new(), &mut src, "velocity-units");
    assert!(
        s["units"]["tau"]
            .as_str()
            .unwrap()
            .contains("frame_interval")
    );
}

#[test]
fn a_velocity_pattern_fixed_in_space_decorrelates_along_particles_but_not_at_fixed_points() {
    // vy = sin(k x) at every particle's current x, k = 8 pi / L, while the
    // particles move with the affine flow x = x0 + gamma y. At fixed points
    // the field never changes (C' = 1); along a particle C' =
    // sinc(k dgamma L / 2), which is 1/e at k dgamma L / 2 = 2.21.
    let (n, l, frame_strain) = (1600, 40.0, 1e-2);
    let k = std::f64::consts::TAU * 4.0 / l;
    let mut rng = Rng::new(7);
    let start: Vec<(f64, f64)> = (0..n)
        .map(|_| ((rng.uniform() - 0.5) * l, (rng.uniform() - 0.5) * l))
        .collect();
    let frames = 70;
    let mut items = VecDeque::new();
    for t in 0..frames {
        let gamma = t as f64 * frame_strain;
        let x: Vec<f64> = start.iter().map(|&(x0, y)| x0 + gamma * y).collect();
        let tilt = gamma * l - (gamma * l / l).round() * l;
        items.push_back(Item::Frame(Frame {
            step: t as u64,
            strain: gamma,
            time: gamma / 1e-3,
            lx: l,
            tilt,
            vy: x.iter().map(|&x| (k * x).sin()).collect(),
            vx: vec![0.0; n],
            y: start.iter().map(|p| p.1).collect(),
            x,
            ..Default::default()
        }));
    }
    items.push_back(Item::End(RunEnd {
        reason: "completed".into(),
        ..Default::default()
    }));
    let info = RunInfo {
        run_id: "synthetic".into(),
        n: n as u64,
        lx: l,
        ly: l,
        shear_rate: 1e-3,
        dt: 0.1,
        frame_strain,
        frame_interval: 100,
        ..Default::default()
    };
    let mut p = toml::Table::new();
    p.insert("from".into(), 0.0.into());
    let lagrangian = analyze(
        "vacf",
        p.clone(),
        &mut VecSource {
            info: info.clone(),
            items: items.clone(),
        },
        "vacf-fixed-pattern",
    );
    let eulerian = analyze(
        "velocity_field",
        p,
        &mut VecSource { info, items },
        "velocity-field-fixed-pattern",
    );
    let star = lagrangian["dgamma_star"].as_f64().unwrap();
    let want = 2.21 * 2.0 / (k * l);
    assert!((star / want - 1.0).abs() < 0.1, "{star} against {want}");
    let c = &eulerian["c_prime_vy_eulerian"];
    let worst = c
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p[1].as_f64().unwrap())
        .fold(1.0, f64::min);
    // The grid interpolates a wave of 10 particle spacings from random
    // positions: a few per cent of noise, never the particles' decay.
    assert!(worst > 0.95, "{c}");
    assert!(eulerian["dgamma_star_eulerian"].is_null());
    let last = c.as_array().unwrap().last().unwrap()[0].as_f64().unwrap();
    assert!(last > 0.5, "windows up to {last}");
}
