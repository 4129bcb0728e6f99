//! Typed CSV rows: one serde struct per kind of row, its header derived from
//! the struct, its cells written and read back by serde, so that a column the
//! code asks for and the file lacks is an error naming it, never a silent
//! empty cell.
//!
//! Floats of the experiment files (`runs.csv`, `timing.csv`) are written in
//! Rust's shortest round-trip `Display` form ([`display_float`]), so a value
//! read back and written again keeps its bytes; the serde default of the
//! `csv` crate (ryu) is kept by the mission files.

use serde::de::{DeserializeOwned, DeserializeSeed, IntoDeserializer, MapAccess, Visitor};
use serde::Serialize;

/// A row that does not fit its type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct CellError(pub String);

/// Serde helpers for an `f64` cell in `Display` form (`NaN`, `inf` included).
pub mod display_float {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(x)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        let text = String::deserialize(d)?;
        text.trim()
            .parse()
            .map_err(|_| serde::de::Error::custom(format!("`{text}` is not a number")))
    }

    /// An optional `f64` cell: empty when absent.
    pub mod opt {
        use serde::{Deserialize, Deserializer, Serializer};

        pub fn serialize<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
            match x {
                Some(v) => s.collect_str(v),
                None => s.serialize_str(""),
            }
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
            let text = String::deserialize(d)?;
            if text.is_empty() {
                return Ok(None);
            }
            text.trim()
                .parse()
                .map(Some)
                .map_err(|_| serde::de::Error::custom(format!("`{text}` is not a number")))
        }
    }
}

/// The column names of `T` (its serde field names, in order).
pub fn header_of<T: Serialize + Default>() -> Vec<String> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(true)
        .from_writer(Vec::new());
    if w.serialize(T::default()).is_err() {
        return Vec::new();
    }
    let bytes = w.into_inner().unwrap_or_default();
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(bytes.as_slice());
    match r.records().next() {
        Some(Ok(h)) => h.iter().map(str::to_string).collect(),
        _ => Vec::new(),
    }
}

/// The cells of `row` (as they are written to a file).
///
/// # Errors
/// A value the CSV serialiser refuses (a nested sequence, say).
pub fn to_cells<T: Serialize>(row: &T) -> Result<Vec<String>, CellError> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.serialize(row).map_err(|e| CellError(e.to_string()))?;
    let bytes = w.into_inner().map_err(|e| CellError(e.to_string()))?;
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(bytes.as_slice());
    match r.records().next() {
        Some(Ok(rec)) => Ok(rec.iter().map(str::to_string).collect()),
        Some(Err(e)) => Err(CellError(e.to_string())),
        None => Ok(Vec::new()),
    }
}

/// A `T` from the cells of one row of a file with columns `header`, by
/// column name (the row may hold other columns too).
///
/// # Errors
/// A column `T` needs that `header` lacks, or a cell that does not parse,
/// named.
pub fn from_cells<T: DeserializeOwned>(
    header: &[String],
    cells: &[String],
) -> Result<T, CellError> {
    if header.len() != cells.len() {
        return Err(CellError(format!(
            "{} cells under {} columns",
            cells.len(),
            header.len()
        )));
    }
    T::deserialize(RowDeserializer { header, cells })
}

impl serde::de::Error for CellError {
    fn custom<M: std::fmt::Display>(msg: M) -> Self {
        CellError(msg.to_string())
    }
}

/// A row as a map from column name to cell.
struct RowDeserializer<'a> {
    header: &'a [String],
    cells: &'a [String],
}

impl<'de> serde::Deserializer<'de> for RowDeserializer<'_> {
    type Error = CellError;
    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CellError> {
        visitor.visit_map(RowMap {
            header: self.header,
            cells: self.cells,
            next: 0,
        })
    }
    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf option unit unit_struct newtype_struct seq tuple
        tuple_struct map struct enum identifier ignored_any
    }
}

struct RowMap<'a> {
    header: &'a [String],
    cells: &'a [String],
    next: usize,
}

impl<'de> MapAccess<'de> for RowMap<'_> {
    type Error = CellError;
    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, CellError> {
        let Some(name) = self.header.get(self.next) else {
            return Ok(None);
        };
        seed.deserialize(name.as_str().into_deserializer())
            .map(Some)
    }
    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, CellError> {
        let i = self.next;
        self.next += 1;
        let text = self.cells.get(i).map(String::as_str).unwrap_or("");
        seed.deserialize(CellDeserializer(text))
            .map_err(|e| CellError(format!("column `{}`: {e}", self.header[i])))
    }
}

/// One cell: numbers parsed from its text, an empty cell an absent option.
struct CellDeserializer<'a>(&'a str);

macro_rules! parse_number {
    ($($method:ident $visit:ident $t:ty, $what:literal;)*) => {$(
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CellError> {
            let x: $t = self.0.trim().parse().map_err(|_| {
                CellError(format!("`{}` is not {}", self.0, $what))
            })?;
            visitor.$visit(x)
        }
    )*};
}

impl<'de> serde::Deserializer<'de> for CellDeserializer<'_> {
    type Error = CellError;
    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CellError> {
        visitor.visit_str(self.0)
    }
    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CellError> {
        if self.0.is_empty() {
            visitor.visit_none()
        } else {
            visitor.visit_some(self)
        }
    }
    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, CellError> {
        visitor.visit_newtype_struct(self)
    }
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, CellError> {
        visitor.visit_enum(self.0.into_deserializer())
    }
    parse_number! {
        deserialize_u8 visit_u8 u8, "an unsigned integer";
        deserialize_u16 visit_u16 u16, "an unsigned integer";
        deserialize_u32 visit_u32 u32, "an unsigned integer";
        deserialize_u64 visit_u64 u64, "an unsigned integer";
        deserialize_i8 visit_i8 i8, "an integer";
        deserialize_i16 visit_i16 i16, "an integer";
        deserialize_i32 visit_i32 i32, "an integer";
        deserialize_i64 visit_i64 i64, "an integer";
        deserialize_f32 visit_f32 f32, "a number";
        deserialize_f64 visit_f64 f64, "a number";
        deserialize_bool visit_bool bool, "`true` or `false`";
    }
    serde::forward_to_deserialize_any! {
        i128 u128 char str string bytes byte_buf unit unit_struct seq tuple
        tuple_struct map struct identifier ignored_any
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Default, PartialEq, Serialize, Deserialize)]
    struct Sample {
        count: u64,
        #[serde(with = "display_float")]
        value: f64,
        #[serde(with = "display_float::opt")]
        maybe: Option<f64>,
    }

    #[test]
    fn rows_round_trip_and_floats_keep_their_display_form() {
        assert_eq!(header_of::<Sample>(), ["count", "value", "maybe"]);
        let row = Sample {
            count: 3,
            value: 1e-7,
            maybe: None,
        };
        let cells = to_cells(&row).unwrap();
        assert_eq!(cells, ["3", "0.0000001", ""]);
        let back: Sample = from_cells(&header_of::<Sample>(), &cells).unwrap();
        assert_eq!(back, row);
        let nan = to_cells(&Sample {
            value: f64::NAN,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(nan[1], "NaN");
    }

    #[test]
    fn a_missing_column_or_a_bad_cell_is_an_error_naming_it() {
        let header: Vec<String> = ["count", "value"].map(String::from).to_vec();
        let e = from_cells::<Sample>(&header, &["1".into(), "2".into()]).unwrap_err();
        assert!(e.0.contains("maybe"), "{e}");
        let header = header_of::<Sample>();
        let e = from_cells::<Sample>(&header, &["x".into(), "2".into(), "".into()]).unwrap_err();
        assert!(e.0.contains("count"), "{e}");
        let e = from_cells::<Sample>(&header, &["1".into(), "two".into(), "".into()]).unwrap_err();
        assert!(e.0.contains("value") && e.0.contains("two"), "{e}");
    }
}
