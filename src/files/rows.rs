//! CSV rows of numbers written straight into a byte buffer, with the very
//! bytes the csv crate writes for the same row through serde
//! ([`super::csv_bytes`]): a header of the field names, fields separated by
//! `,`, rows ended by `\n`, nothing at all for no rows, an empty field for
//! `None`. Integers are formatted by `itoa` and floats by `zmij`, the
//! shortest representation that reads back to the same `f64` — the digits
//! `ryu` (csv's formatter) writes, in the same layout except that `zmij`
//! writes a positive exponent as `e+16` where `ryu` writes `e16`, so the `+`
//! is dropped. Numbers never need quoting. Per field this costs a bounds
//! check and the formatting; serde and csv add a dispatch, a quoting scan
//! and a record-length check per field, which is most of the cost of a
//! large mission's `targets.csv` (tests compare the bytes on random rows).

use std::path::Path;

use super::{write_atomic, OutputError};

/// A row type written by [`rows_bytes`]: its header and its fields in the
/// order of its serde field names.
pub trait CsvRow {
    /// The field names, as serde names them.
    const HEADER: &'static [&'static str];
    /// Writes the fields of the row (one call per field, in header order).
    fn write_fields(&self, w: &mut RowWriter<'_>);
}

/// The fields of one row being written.
pub struct RowWriter<'a> {
    out: &'a mut Vec<u8>,
    first: bool,
}

impl RowWriter<'_> {
    fn separate(&mut self) {
        if !std::mem::replace(&mut self.first, false) {
            self.out.push(b',');
        }
    }

    pub fn uint(&mut self, x: u64) {
        self.separate();
        self.out
            .extend_from_slice(itoa::Buffer::new().format(x).as_bytes());
    }

    pub fn usize(&mut self, x: usize) {
        self.uint(x as u64);
    }

    pub fn f64(&mut self, x: f64) {
        self.separate();
        push_f64(self.out, x);
    }

    /// [`RowWriter::f64`], returning where its digits lie in the output (for
    /// [`RowWriter::f64_or_copy`]).
    pub fn f64_kept(&mut self, x: f64) -> (usize, usize) {
        self.separate();
        let start = self.out.len();
        push_f64(self.out, x);
        (start, self.out.len())
    }

    /// [`RowWriter::f64`] of `x`, whose text is copied from an earlier field
    /// of this row (`digits` from [`RowWriter::f64_kept`], which wrote
    /// `earlier`) when the two have the same bits: the same bytes without
    /// formatting them again (a covariance's equal diagonal entries).
    pub fn f64_or_copy(&mut self, x: f64, earlier: f64, digits: (usize, usize)) {
        self.separate();
        if x.to_bits() == earlier.to_bits() && digits.0 <= digits.1 && digits.1 <= self.out.len() {
            self.out.extend_from_within(digits.0..digits.1);
        } else {
            push_f64(self.out, x);
        }
    }

    pub fn opt_f64(&mut self, x: Option<f64>) {
        match x {
            Some(x) => self.f64(x),
            None => self.separate(),
        }
    }

    pub fn opt_usize(&mut self, x: Option<usize>) {
        match x {
            Some(x) => self.usize(x),
            None => self.separate(),
        }
    }

    /// A fixed word of the program's own (a kind, never user text): written
    /// as it is, so it must need no CSV quoting.
    pub fn word(&mut self, w: &'static str) {
        debug_assert!(!w.is_empty() && w.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_'));
        self.separate();
        self.out.extend_from_slice(w.as_bytes());
    }
}

/// `x` as `ryu` formats it: `zmij`'s digits, without the `+` of a positive
/// exponent (written only from 1e16 on).
fn push_f64(out: &mut Vec<u8>, x: f64) {
    // +0.0 (a zero velocity or correlation, frequent in mission rows)
    // without the formatter; -0.0 goes through it ("-0.0").
    if x.to_bits() == 0 {
        out.extend_from_slice(b"0.0");
        return;
    }
    let mut buffer = zmij::Buffer::new();
    let text = buffer.format(x).as_bytes();
    if x.abs() >= 1e16 && x.is_finite() {
        out.extend(text.iter().copied().filter(|&b| b != b'+'));
    } else {
        out.extend_from_slice(text);
    }
}

/// The CSV bytes of `rows`: the header and one line per row; empty for no
/// rows (as the csv crate, which writes the header with the first row).
pub fn rows_bytes<T: CsvRow>(rows: &[T]) -> Vec<u8> {
    let mut out = Vec::new();
    if rows.is_empty() {
        return out;
    }
    // About 20 bytes per field.
    out.reserve(rows.len().saturating_mul(20 * T::HEADER.len()));
    out.extend_from_slice(T::HEADER.join(",").as_bytes());
    out.push(b'\n');
    for row in rows {
        row.write_fields(&mut RowWriter {
            out: &mut out,
            first: true,
        });
        out.push(b'\n');
    }
    out
}

/// Writes `rows` as a CSV file ([`rows_bytes`]) atomically.
///
/// # Errors
/// I/O errors, naming the file.
pub fn write_rows<T: CsvRow>(path: &Path, rows: &[T]) -> Result<(), OutputError> {
    write_atomic(path, &rows_bytes(rows))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[derive(Debug, serde::Serialize)]
    struct Row {
        step: usize,
        x: f64,
        y: Option<f64>,
        k: Option<usize>,
    }

    impl CsvRow for Row {
        const HEADER: &'static [&'static str] = &["step", "x", "y", "k"];
        fn write_fields(&self, w: &mut RowWriter<'_>) {
            w.usize(self.step);
            w.f64(self.x);
            w.opt_f64(self.y);
            w.opt_usize(self.k);
        }
    }

    fn serde_bytes(rows: &[Row]) -> Vec<u8> {
        super::super::csv_bytes(Path::new("t.csv"), rows).unwrap()
    }

    /// Floats of every kind: any bit pattern, and decimals of every exponent.
    fn float() -> impl Strategy<Value = f64> {
        prop_oneof![
            any::<u64>().prop_map(f64::from_bits),
            (-1e6..1e6f64, -30i32..30).prop_map(|(m, e)| m * 10f64.powi(e)),
            prop::sample::select(vec![
                0.0,
                -0.0,
                1.0,
                0.1,
                1e15,
                1e16,
                -1e16,
                9.999999999999998e15,
                1e-5,
                1e-7,
                f64::MAX,
                f64::MIN_POSITIVE,
                5e-324,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ]),
        ]
    }

    fn row() -> impl Strategy<Value = Row> {
        (
            any::<usize>(),
            float(),
            prop::option::of(float()),
            prop::option::of(any::<usize>()),
        )
            .prop_map(|(step, x, y, k)| Row { step, x, y, k })
    }

    #[test]
    fn no_rows_is_an_empty_file() {
        assert!(rows_bytes::<Row>(&[]).is_empty());
        assert!(serde_bytes(&[]).is_empty());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn bytes_equal_the_csv_crates(rows in prop::collection::vec(row(), 1..20)) {
            let (fast, serde) = (rows_bytes(&rows), serde_bytes(&rows));
            prop_assert_eq!(String::from_utf8_lossy(&fast), String::from_utf8_lossy(&serde));
        }
    }
}
