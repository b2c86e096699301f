//! What readers take off the bus, fuzzed: protobuf payloads (the results
//! services' `Result`, the run's `RunInfo` and `RunEnd`) as random bytes
//! and as real messages with bytes or counts changed; the fixed-layout
//! frame and observables records with garbage in their values, counts and
//! lengths. No decode may panic or allocate beyond a bound tied to the
//! payload's size, and a record that no simulator writes is refused.

use crate::harness::{self, below};
use durian_schema::bus::check_result;
use durian_schema::rng::Rng;
use durian_schema::shm::{self, FrameHeader, MAX_NAME, ObservablesRecord, Particle};
use durian_schema::testing::SyntheticRun;
use durian_schema::v1;
use prost::Message;

/// What decoding `len` bytes of protobuf may allocate: each byte can open
/// at most one small struct (an empty sub-message is two bytes), doubled
/// by a growing Vec.
fn bound(len: u64) -> u64 {
    256 * len + (64 << 10)
}

/// A payload: random bytes, or a real message's encoding with bytes
/// flipped, cut, or a length written huge.
fn payload(rng: &mut Rng, what: &mut String) -> Vec<u8> {
    let results = crate::logs::results_of_every_kind("fuzz");
    let real = match below(rng, 4) {
        0 => {
            let n = below(rng, 512);
            *what = format!("{n} random bytes");
            return (0..n).map(|_| rng.next_u64() as u8).collect();
        }
        1 => SyntheticRun::new("bus", 1 + below(rng, 8), 1e-2, 2)
            .info
            .encode_to_vec(),
        2 => v1::RunEnd::with_reason(v1::EndReason::Failed).encode_to_vec(),
        _ => results[below(rng, results.len())].encode_to_vec(),
    };
    let mut b = real;
    let edits = 1 + below(rng, 4);
    for _ in 0..edits {
        let len = b.len().max(1);
        match below(rng, 4) {
            0 => {
                let at = below(rng, len);
                if let Some(x) = b.get_mut(at) {
                    *x ^= 1 << below(rng, 8);
                }
            }
            1 => b.truncate(below(rng, len + 1)),
            2 => {
                // A varint of 10 bytes (the largest length there is) in place.
                let at = below(rng, len);
                b.splice(at..at, [0xff; 9].into_iter().chain([0x01]));
            }
            _ => {
                let at = below(rng, len);
                let copy = b[at.min(b.len())..].to_vec();
                b.extend_from_slice(&copy);
            }
        }
    }
    *what = format!("a real message, {edits} edits, {} bytes", b.len());
    b
}

/// Random bytes and damaged messages through every protobuf decoder of the
/// bus; a `Result` that decodes is checked, and the check must agree with
/// the counts.
pub fn fuzz_payloads(target: &'static str, ci: u64) {
    let mut tally = harness::tally();
    for index in harness::cases(target, ci) {
        let mut rng = harness::rng(target, index);
        let mut what = String::new();
        let bytes = payload(&mut rng, &mut what);
        let bound = bound(bytes.len() as u64);
        let input = bytes.clone();
        harness::run_case(
            &mut tally,
            target,
            index,
            &what,
            (&input, "bin"),
            bound,
            move || {
                let _ = v1::RunInfo::decode(&bytes[..]);
                let _ = v1::RunEnd::decode(&bytes[..]);
                v1::Result::decode(&bytes[..])
                    .ok()
                    .and_then(|r| result_fault(&r))
            },
        );
    }
    tally.finish(target);
}

/// `Some` if `check_result` passed a result whose counts disagree with its
/// data, or refused one whose counts agree.
fn result_fault(r: &v1::Result) -> Option<String> {
    use v1::result::Value;
    let consistent = match &r.value {
        Some(Value::Field(f)) => u64::from(f.nx) * u64::from(f.ny) == f.values.len() as u64,
        Some(Value::Table(t)) => {
            (t.rows == 0 || !t.columns.is_empty())
                && t.columns.iter().all(|c| {
                    c.values.len() as u64 == u64::from(t.rows)
                        || c.text.len() as u64 == u64::from(t.rows)
                })
        }
        _ => true,
    };
    match (check_result(r), consistent) {
        (Ok(()), false) => Some(format!("an inconsistent result was passed: {r:?}")),
        (Err(e), true) => Some(format!("a consistent result was refused: {e}")),
        _ => None,
    }
}

/// Results with their counts set to garbage: refused, never drawn.
pub fn fuzz_result_counts(target: &'static str, ci: u64) {
    let mut tally = harness::tally();
    for index in harness::cases(target, ci) {
        let mut rng = harness::rng(target, index);
        let mut r = crate::logs::results_of_every_kind("fuzz")[3 + below(&mut rng, 2)].clone();
        let garbage = [u32::MAX, u32::MAX / 2 + 1, 1 << 16, 0, 1, 7][below(&mut rng, 6)];
        use v1::result::Value;
        let what = match &mut r.value {
            Some(Value::Field(f)) => {
                if below(&mut rng, 2) == 0 {
                    f.nx = garbage;
                } else {
                    f.ny = garbage;
                }
                format!("field {} x {} of {} values", f.nx, f.ny, f.values.len())
            }
            Some(Value::Table(t)) => {
                if below(&mut rng, 2) == 0 {
                    t.columns.clear();
                }
                t.rows = garbage;
                format!("table of {} rows, {} columns", t.rows, t.columns.len())
            }
            _ => unreachable!("a field and a table"),
        };
        let input = r.encode_to_vec();
        harness::run_case(
            &mut tally,
            target,
            index,
            &what,
            (&input, "bin"),
            1 << 20,
            move || result_fault(&r),
        );
    }
    tally.finish(target);
}

/// A float no simulator writes, or an ordinary one.
fn value(rng: &mut Rng) -> f64 {
    match below(rng, 8) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => f64::from_bits(rng.next_u64()),
        4 => -0.0,
        5 => 0.0,
        _ => rng.normal(),
    }
}

fn set_value(rng: &mut Rng, header: &mut FrameHeader, what: &mut String) {
    let v = value(rng);
    let field = below(rng, 11);
    let h = header;
    *[
        &mut h.time,
        &mut h.strain,
        &mut h.tilt,
        &mut h.lx,
        &mut h.ly,
        &mut h.shear_rate,
        &mut h.sigma_xx,
        &mut h.sigma_xy,
        &mut h.sigma_yy,
        &mut h.energy,
        &mut h.dissipation,
    ][field] = v;
    what.push_str(&format!("header field {field} = {v}; "));
}

/// A real frame's record with garbage put in: a value (NaN, infinities,
/// random bits), the particle count, a name's length or bytes, or a
/// particle's value. Refused exactly when it is not what a simulator
/// writes (finite values, positive box and radii, a count that matches
/// the slice, names within their bytes and UTF-8).
pub fn fuzz_frame_records(target: &'static str, ci: u64) {
    let mut tally = harness::tally();
    for index in harness::cases(target, ci) {
        let mut rng = harness::rng(target, index);
        let n = 1 + below(&mut rng, 40);
        let mut run = SyntheticRun::new("shm", n, 1e-2, index);
        let frame = run.next_frame().clone();
        let (mut header, mut particles) = shm::to_shm(&frame).unwrap();
        let mut what = String::new();
        for _ in 0..below(&mut rng, 3) {
            match below(&mut rng, 6) {
                0 | 1 => set_value(&mut rng, &mut header, &mut what),
                2 => {
                    header.n = [u64::MAX, 1 << 40, n as u64 + 1, 0][below(&mut rng, 4)];
                    what.push_str(&format!("n = {}; ", header.n));
                }
                3 => {
                    // Names are private: rewrite the header's bytes where a name lies.
                    let mut bytes = header_bytes(&header);
                    let at = if below(&mut rng, 2) == 0 { 112 } else { 180 };
                    if below(&mut rng, 2) == 0 {
                        let len = [65u32, u32::MAX, 1 << 20][below(&mut rng, 3)];
                        bytes[at..at + 4].copy_from_slice(&len.to_le_bytes());
                        what.push_str(&format!("name at {at} of length {len}; "));
                    } else {
                        bytes[at..at + 4].copy_from_slice(&4u32.to_le_bytes());
                        bytes[at + 4..at + 8].copy_from_slice(&[0xff, 0xfe, 0x80, 0xc0]);
                        what.push_str(&format!("name at {at} not UTF-8; "));
                    }
                    header = header_from(&bytes);
                }
                4 if !particles.is_empty() => {
                    let i = below(&mut rng, particles.len());
                    let v = value(&mut rng);
                    let p = &mut particles[i];
                    let field = below(&mut rng, 7);
                    *[
                        &mut p.x,
                        &mut p.y,
                        &mut p.vx,
                        &mut p.vy,
                        &mut p.ux,
                        &mut p.uy,
                        &mut p.radius,
                    ][field] = v;
                    what.push_str(&format!("particle {i} field {field} = {v}; "));
                }
                _ => {
                    let keep = below(&mut rng, particles.len() + 1);
                    particles.truncate(keep);
                    what.push_str(&format!("slice of {keep}; "));
                }
            }
        }
        let input = header_bytes(&header);
        harness::run_case(
            &mut tally,
            target,
            index,
            &what,
            (&input, "bin"),
            1 << 20,
            move || {
                let mut back = v1::Frame::default();
                let read = shm::read_shm(&header, &particles, &mut back);
                match (read, genuine(&header, &particles)) {
                    (Ok(()), true) if back.x.len() != particles.len() => {
                        Some("a frame of the wrong size".into())
                    }
                    (Ok(()), false) => Some(format!("garbage was taken: {header:?}")),
                    (Err(e), true) => Some(format!("a genuine record was refused: {e}")),
                    _ => None,
                }
            },
        );
    }
    tally.finish(target);
}

fn header_bytes(h: &FrameHeader) -> Vec<u8> {
    let size = std::mem::size_of::<FrameHeader>();
    // SAFETY: FrameHeader is repr(C) of u64, f64, u32 and u8 fields without
    // padding (its size is asserted in shm's tests), so every byte is initialised.
    unsafe { std::slice::from_raw_parts((h as *const FrameHeader).cast::<u8>(), size) }.to_vec()
}

fn header_from(bytes: &[u8]) -> FrameHeader {
    assert_eq!(bytes.len(), std::mem::size_of::<FrameHeader>());
    // SAFETY: every bit pattern is a valid FrameHeader (integers, floats and bytes).
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<FrameHeader>()) }
}

/// What a simulator writes, judged independently of `read_shm`.
fn genuine(h: &FrameHeader, particles: &[Particle]) -> bool {
    let bytes = header_bytes(h);
    let name_ok = |at: usize| {
        let len = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        len <= MAX_NAME && std::str::from_utf8(&bytes[at + 4..at + 4 + len]).is_ok()
    };
    let finite = [
        h.time,
        h.strain,
        h.tilt,
        h.lx,
        h.ly,
        h.shear_rate,
        h.sigma_xx,
        h.sigma_xy,
        h.sigma_yy,
        h.energy,
        h.dissipation,
    ]
    .iter()
    .all(|v| v.is_finite());
    particles.len() as u64 == h.n
        && finite
        && h.lx > 0.0
        && h.ly > 0.0
        && h.shear_rate >= 0.0
        && name_ok(112)
        && name_ok(180)
        && particles.iter().all(|p| {
            [p.x, p.y, p.vx, p.vy, p.ux, p.uy, p.radius]
                .iter()
                .all(|v| v.is_finite())
                && p.radius > 0.0
        })
}

/// Observables records with garbage values: refused unless every value is finite.
pub fn fuzz_observables_records(target: &'static str, ci: u64) {
    let mut tally = harness::tally();
    for index in harness::cases(target, ci) {
        let mut rng = harness::rng(target, index);
        let mut run = SyntheticRun::new("obs", 4, 1e-2, index);
        run.next_frame();
        let mut r = ObservablesRecord::from(&run.observables());
        let mut what = String::new();
        for _ in 0..below(&mut rng, 3) {
            let v = value(&mut rng);
            let field = below(&mut rng, 15);
            *[
                &mut r.time,
                &mut r.strain,
                &mut r.tilt,
                &mut r.sigma_xx,
                &mut r.sigma_xy,
                &mut r.sigma_yy,
                &mut r.energy,
                &mut r.dissipation,
                &mut r.gamma,
                &mut r.max_overlap,
                &mut r.sigma_drag_xx,
                &mut r.sigma_drag_xy,
                &mut r.sigma_drag_yy,
                &mut r.step_dt,
                &mut r.solver_residual,
            ][field] = v;
            r.contacts = rng.next_u64();
            what.push_str(&format!("field {field} = {v}; "));
        }
        let input = format!("{r:?}").into_bytes();
        harness::run_case(
            &mut tally,
            target,
            index,
            &what,
            (&input, "txt"),
            1 << 20,
            move || {
                let finite = [
                    r.time,
                    r.strain,
                    r.tilt,
                    r.sigma_xx,
                    r.sigma_xy,
                    r.sigma_yy,
                    r.energy,
                    r.dissipation,
                    r.gamma,
                    r.max_overlap,
                    r.sigma_drag_xx,
                    r.sigma_drag_xy,
                    r.sigma_drag_yy,
                    r.step_dt,
                    r.solver_residual,
                ]
                .iter()
                .all(|v| v.is_finite());
                match (r.checked(), finite) {
                    (Ok(o), true) if ObservablesRecord::from(&o) != r => {
                        Some("the observables differ from the record".into())
                    }
                    (Ok(_), false) => Some(format!("garbage was taken: {r:?}")),
                    (Err(e), true) => Some(format!("a genuine record was refused: {e}")),
                    _ => None,
                }
            },
        );
    }
    tally.finish(target);
}
