//! Numbers as people read them, for terminal lines (progress, start and end
//! lines, `durian inspect`): `L=40.02`, `phi=0.9`, `gdot=1e-4` (as the sweep
//! names rates), strain to 4 decimals. Machine-readable outputs (JSON, logs, run ids) keep full
//! precision and do not use these.

/// Significant digits of [`num`].
const DIGITS: i32 = 4;

/// `x` to 4 significant digits, trailing zeros dropped: `40.02`, `0.9`,
/// `1240`, `0.05`; outside 0.01 .. 1e6 in short scientific form: `1e-4`,
/// `2.5e-5`, `1.235e7`.
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if (1e-2..1e6).contains(&a) {
        let int_digits = a.log10().floor() as i32 + 1;
        let decimals = (DIGITS - int_digits).max(0) as usize;
        trim(&format!("{x:.decimals$}")).into()
    } else {
        scientific(x)
    }
}

/// A shear rate: always the short scientific form, `1e-2`, `2.5e-4` (4
/// significant digits at most), as rates are named in sweeps and reports.
pub fn rate(x: f64) -> String {
    if !x.is_finite() || x == 0.0 {
        return num(x);
    }
    scientific(x)
}

fn scientific(x: f64) -> String {
    let s = format!("{x:.prec$e}", prec = (DIGITS - 1) as usize);
    let (mantissa, exponent) = s.split_once('e').expect("an exponent");
    format!("{}e{exponent}", trim(mantissa))
}

/// A strain: 4 decimals (`0.3750`), as the progress lines print it.
pub fn strain(x: f64) -> String {
    format!("{x:.4}")
}

/// `1.2500` -> `1.25`, `40.000` -> `40`.
fn trim(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::{num, rate, strain};

    #[test]
    fn numbers_print_with_four_significant_digits() {
        assert_eq!(num(40.0189220448277), "40.02");
        assert_eq!(num(0.9000000000000283), "0.9");
        assert_eq!(num(1e-4), "1e-4");
        assert_eq!(num(1.0000000000000002e-4), "1e-4");
        assert_eq!(num(2.5e-5), "2.5e-5");
        assert_eq!(num(0.1), "0.1");
        assert_eq!(num(0.05), "0.05");
        assert_eq!(num(0.03333333333), "0.03333");
        assert_eq!(num(1.5), "1.5");
        assert_eq!(num(1240.0), "1240");
        assert_eq!(num(123456.7), "123457");
        assert_eq!(num(12345678.0), "1.235e7");
        assert_eq!(num(9.99996), "10");
        assert_eq!(num(-0.25), "-0.25");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(num(f64::INFINITY), "inf");
        assert_eq!(rate(1e-2), "1e-2");
        assert_eq!(rate(2.5e-4), "2.5e-4");
        assert_eq!(rate(0.0), "0");
        assert_eq!(strain(0.375), "0.3750");
        assert_eq!(strain(1.5000000001), "1.5000");
    }
}
