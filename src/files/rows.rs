//! CSV rows of numbers written straight into a byte buffer, with the very
//! bytes the csv crate writes for the same row through serde
//! ([`super::csv_bytes`]): a header of the field names, fields separated by
//! `,`, rows ended by `\n`, nothing at all for no rows, an empty field for
//! `None`. Integers are formatted by `itoa` and floats by `zmij`, the
//! shortest representation that reads back to the same `f64` — the digits
//! `ryu` (csv's formatter) writes, in the same layout except that `zmij`
//! writes a positive exponent as `e+16` where `ryu` writes `e16`, so the `+`
//! is dropped. Numbers never need quoting; a text field
//! ([`RowWriter::text`]) is written as it is when it holds only letters,
//! digits and a few safe signs, and otherwise by the csv crate itself, so
//! that it is quoted exactly as serde's rows quote it. Per field this costs a bounds
//! check and the formatting; serde and csv add a dispatch, a quoting scan
//! and a record-length check per field, which is most of the cost of a
//! large mission's `targets.csv` (tests compare the bytes on random rows).
//!
//! Two things keep a crowd's files cheap (issue 28). A field that often
//! repeats its value from one row of the same key to the next (a stale
//! track's position and velocity in `targets.csv`: 97 % of the velocities
//! and 32 % of the positions of the dense 1,000-castaway mission are the
//! previous step's) is written by [`RowWriter::f64_memo`], which copies the
//! text of the previous value of its key when the bits are the same instead
//! of formatting it again; [`RowWriter::f64_recent`] does the same for a
//! value written a few rows before in any field, by a hash of its bits (the
//! plans every drone records in `plans.csv`). And [`write_rows`] streams the rows into the
//! file in pieces of [`CHUNK`] bytes instead of holding the whole file in
//! memory (0.95 GB for the 10,000-castaway mission's `targets.csv`).

use std::io::Write;
use std::path::Path;

use super::{write_atomic_with, OutputError};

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
    memo: &'a mut FieldMemo,
}

/// The longest text [`push_f64`] writes ("-2.2250738585072014e-308").
const LONGEST_F64: usize = 24;

/// Keys of [`RowWriter::f64_memo`] at or above this are written without
/// the memo (a bound on its memory, far beyond any row type's keys).
const MEMO_KEYS: usize = 1 << 18;

/// Slots of [`RowWriter::f64_recent`]: values written recently, by a hash
/// of their bits.
pub const RECENT_SLOTS: usize = 4096;

/// The slot of `x` among [`RECENT_SLOTS`]: the top bits of its bits times
/// a large odd constant (Fibonacci hashing).
fn recent_slot(x: f64) -> usize {
    (x.to_bits().wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 52) as usize
}

/// The text last written for each key of [`RowWriter::f64_memo`], and for
/// each slot of [`RowWriter::f64_recent`].
#[derive(Default)]
pub struct FieldMemo {
    keyed: Vec<MemoEntry>,
    recent: Vec<MemoEntry>,
}

#[derive(Clone, Copy)]
struct MemoEntry {
    bits: u64,
    len: u8,
    text: [u8; LONGEST_F64],
}

impl MemoEntry {
    /// Writes `x`: the kept text when `x` has the kept bits, else the
    /// formatted text, then kept.
    fn write(&mut self, out: &mut Vec<u8>, x: f64) {
        if self.len > 0 && self.bits == x.to_bits() {
            // A fixed-size copy, cut back to the text's length.
            let end = out.len() + usize::from(self.len);
            out.extend_from_slice(&self.text);
            out.truncate(end);
            return;
        }
        let start = out.len();
        push_f64(out, x);
        let text = &out[start..];
        if text.len() <= LONGEST_F64 {
            self.text[..text.len()].copy_from_slice(text);
            (self.bits, self.len) = (x.to_bits(), text.len() as u8);
        }
    }
}

/// An entry that holds no text yet (its length 0 marks it empty, whatever
/// its bits).
const EMPTY_MEMO: MemoEntry = MemoEntry {
    bits: u64::MAX,
    len: 0,
    text: [0; LONGEST_F64],
};

impl RowWriter<'_> {
    fn separate(&mut self) {
        if !std::mem::replace(&mut self.first, false) {
            self.out.push(b',');
        }
    }

    pub fn uint(&mut self, x: u64) {
        self.separate();
        // Steps, ids and counts are mostly below 1000: their digits directly.
        let digit = |d: u64| b'0' + (d % 10) as u8;
        match x {
            0..10 => self.out.push(digit(x)),
            10..100 => self.out.extend_from_slice(&[digit(x / 10), digit(x)]),
            100..1000 => self
                .out
                .extend_from_slice(&[digit(x / 100), digit(x / 10), digit(x)]),
            _ => self
                .out
                .extend_from_slice(itoa::Buffer::new().format(x).as_bytes()),
        }
    }

    pub fn usize(&mut self, x: usize) {
        self.uint(x as u64);
    }

    pub fn f64(&mut self, x: f64) {
        self.separate();
        push_f64(self.out, x);
    }

    /// [`RowWriter::f64`] of `x`, whose text is copied from an earlier field
    /// of this row (`digits` from [`RowWriter::f64_recent_kept`], which wrote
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

    /// [`RowWriter::f64`] of `x`, copying the text written for `key` last
    /// time when `x` has the same bits (a value that repeats from row to
    /// row, keyed by what it belongs to: the same bytes without formatting).
    pub fn f64_memo(&mut self, key: usize, x: f64) {
        self.separate();
        if key >= MEMO_KEYS {
            push_f64(self.out, x);
            return;
        }
        let keyed = &mut self.memo.keyed;
        if key >= keyed.len() {
            keyed.resize(key + 1, EMPTY_MEMO);
        }
        keyed[key].write(self.out, x);
    }

    /// [`RowWriter::f64`] of a value that may have been written a few rows
    /// before, in any field (a plan's positions, repeated by every drone
    /// that sees the plan): a memo like [`RowWriter::f64_memo`]'s whose slot
    /// is a hash of the value's bits into [`RECENT_SLOTS`] slots.
    pub fn f64_recent(&mut self, x: f64) {
        self.f64_recent_kept(x);
    }

    /// [`RowWriter::f64_recent`], returning where its digits lie in the
    /// output (for [`RowWriter::f64_or_copy`]).
    pub fn f64_recent_kept(&mut self, x: f64) -> (usize, usize) {
        self.separate();
        let start = self.out.len();
        let recent = &mut self.memo.recent;
        if recent.is_empty() {
            recent.resize(RECENT_SLOTS, EMPTY_MEMO);
        }
        recent[recent_slot(x)].write(self.out, x);
        (start, self.out.len())
    }

    /// [`RowWriter::f64_recent`] of a value, or an empty field.
    pub fn opt_f64_recent(&mut self, x: Option<f64>) {
        match x {
            Some(x) => self.f64_recent(x),
            None => self.separate(),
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

    pub fn opt_u64(&mut self, x: Option<u64>) {
        match x {
            Some(x) => self.uint(x),
            None => self.separate(),
        }
    }

    /// `true` or `false`, as serde writes a `bool`.
    pub fn bool(&mut self, x: bool) {
        self.separate();
        self.out
            .extend_from_slice(if x { b"true" } else { b"false" });
    }

    /// Any text (a name, an error message): as it is when it holds only
    /// letters, digits and `_ - . @ : +`, else quoted exactly as the csv
    /// crate quotes it (by the crate itself), so that no text can break a
    /// row.
    pub fn text(&mut self, s: &str) {
        self.separate();
        let plain = |b: u8| b.is_ascii_alphanumeric() || b"_-.@:+".contains(&b);
        if s.bytes().all(plain) {
            self.out.extend_from_slice(s.as_bytes());
        } else {
            self.out.extend_from_slice(&csv_field(s));
        }
    }

    /// [`RowWriter::text`] of a text, or an empty field.
    pub fn opt_text(&mut self, s: Option<&str>) {
        match s {
            Some(s) => self.text(s),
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

/// The bytes the csv crate writes for `s` as a field in the middle of a
/// record (a record `x,<s>` written and its first field and terminator cut
/// off, so that the rule for a record of one empty field never applies).
fn csv_field(s: &str) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let bytes = w
        .write_record(["x", s])
        .ok()
        .and_then(|()| w.into_inner().ok())
        .unwrap_or_default();
    let end = bytes
        .len()
        .saturating_sub(usize::from(bytes.ends_with(b"\n")));
    bytes.get(2..end).map(<[u8]>::to_vec).unwrap_or_default()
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

/// Rows are handed to the file in pieces of about this many bytes.
pub const CHUNK: usize = 1 << 20;

/// The CSV bytes of `rows` ([`rows_bytes`]) handed to `sink` in pieces of
/// about [`CHUNK`] bytes, in order; nothing for no rows.
///
/// # Errors
/// The first error of `sink`.
pub fn stream_rows<T: CsvRow, E>(
    rows: &[T],
    sink: impl FnMut(&[u8]) -> Result<(), E>,
) -> Result<(), E> {
    stream_rows_in_pieces(rows, CHUNK, sink)
}

fn stream_rows_in_pieces<T: CsvRow, E>(
    rows: &[T],
    chunk: usize,
    mut sink: impl FnMut(&[u8]) -> Result<(), E>,
) -> Result<(), E> {
    if rows.is_empty() {
        return Ok(());
    }
    let mut out = Vec::with_capacity(chunk.min(CHUNK) + 64 * T::HEADER.len());
    let mut memo = FieldMemo::default();
    out.extend_from_slice(T::HEADER.join(",").as_bytes());
    out.push(b'\n');
    for row in rows {
        row.write_fields(&mut RowWriter {
            out: &mut out,
            first: true,
            memo: &mut memo,
        });
        out.push(b'\n');
        if out.len() >= chunk {
            sink(&out)?;
            out.clear();
        }
    }
    sink(&out)
}

/// The CSV bytes of `rows`: the header and one line per row; empty for no
/// rows (as the csv crate, which writes the header with the first row).
pub fn rows_bytes<T: CsvRow>(rows: &[T]) -> Vec<u8> {
    let mut all = Vec::new();
    let streamed = stream_rows(rows, |piece| {
        all.extend_from_slice(piece);
        Ok::<(), std::convert::Infallible>(())
    });
    match streamed {
        Ok(()) => all,
        Err(never) => match never {},
    }
}

/// Writes `rows` as a CSV file ([`rows_bytes`]) atomically, streamed.
///
/// # Errors
/// I/O errors, naming the file.
pub fn write_rows<T: CsvRow>(path: &Path, rows: &[T]) -> Result<(), OutputError> {
    write_atomic_with(path, |file| {
        stream_rows(rows, |piece| file.write_all(piece))
    })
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
            prop_oneof![0..1200usize, any::<usize>()],
            float(),
            prop::option::of(float()),
            prop::option::of(any::<usize>()),
        )
            .prop_map(|(step, x, y, k)| Row { step, x, y, k })
    }

    #[test]
    fn small_and_large_integers_are_their_decimal_digits() {
        for x in (0..=1100).chain([9_999, 10_000, u64::MAX]) {
            let mut out = Vec::new();
            let mut memo = FieldMemo::default();
            RowWriter {
                out: &mut out,
                first: true,
                memo: &mut memo,
            }
            .uint(x);
            assert_eq!(out, x.to_string().into_bytes());
        }
    }

    #[test]
    fn no_rows_is_an_empty_file() {
        assert!(rows_bytes::<Row>(&[]).is_empty());
        assert!(serde_bytes(&[]).is_empty());
    }

    /// Rows memoised by key, with values drawn from a small pool so that
    /// they repeat (zeros of both signs, NaNs of two payloads).
    struct Keyed {
        key: usize,
        x: f64,
    }

    impl CsvRow for Keyed {
        const HEADER: &'static [&'static str] = &["key", "x", "again", "minus"];
        fn write_fields(&self, w: &mut RowWriter<'_>) {
            w.usize(self.key);
            w.f64_memo(self.key, self.x);
            w.f64_recent(self.x);
            w.opt_f64_recent(Some(-self.x).filter(|_| self.key.is_multiple_of(2)));
        }
    }

    #[test]
    fn memoised_fields_write_each_value_as_it_is() {
        // 1.5 and a value of the same recent slot, so that they evict each other.
        let twin = (1..1_000_000)
            .map(|k| f64::from(k) / 8.0)
            .find(|&v| v != 1.5 && recent_slot(v) == recent_slot(1.5))
            .unwrap();
        let pool = [
            0.0,
            -0.0,
            1.5,
            f64::NAN,
            f64::from_bits(0x7ff8_0000_0000_0001),
            1e300,
            twin,
        ];
        let rows: Vec<Keyed> = (0..200)
            .map(|k| Keyed {
                key: [0, 1, MEMO_KEYS, usize::MAX][k % 4],
                x: pool[(k * 3 + k / 5) % pool.len()],
            })
            .collect();
        let mut plain = b"key,x,again,minus\n".to_vec();
        for row in &rows {
            plain.extend_from_slice(format!("{},", row.key).as_bytes());
            push_f64(&mut plain, row.x);
            plain.push(b',');
            push_f64(&mut plain, row.x);
            plain.push(b',');
            if row.key.is_multiple_of(2) {
                push_f64(&mut plain, -row.x);
            }
            plain.push(b'\n');
        }
        assert_eq!(
            String::from_utf8_lossy(&rows_bytes(&rows)),
            String::from_utf8_lossy(&plain)
        );
    }

    #[test]
    fn pieces_join_to_the_whole_file() {
        let rows: Vec<Row> = (0..50)
            .map(|k| Row {
                step: k,
                x: k as f64 / 7.0,
                y: None,
                k: Some(k),
            })
            .collect();
        for chunk in [1, 10, 100, 1 << 20] {
            let mut joined = Vec::new();
            let mut pieces = 0;
            let streamed = stream_rows_in_pieces(&rows, chunk, |piece| {
                joined.extend_from_slice(piece);
                pieces += 1;
                Ok::<(), ()>(())
            });
            assert_eq!(streamed, Ok(()));
            assert_eq!(joined, rows_bytes(&rows), "pieces of {chunk}");
            assert!(chunk > 1000 || pieces > 1, "pieces of {chunk}: {pieces}");
        }
    }

    #[test]
    fn a_failing_sink_stops_the_stream() {
        let rows: Vec<Row> = (0..50)
            .map(|k| Row {
                step: k,
                x: 0.5,
                y: None,
                k: None,
            })
            .collect();
        let mut calls = 0;
        let streamed = stream_rows_in_pieces(&rows, 10, |_| {
            calls += 1;
            Err("disk full")
        });
        assert_eq!((streamed, calls), (Err("disk full"), 1));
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
